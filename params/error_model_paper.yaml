# The seed paper's simulated world, for `navkf_bench table2 --error-model FILE`: fitted
# so that table2's encoder and encoder + gyro columns reproduce the paper's Table 2
# (10 m straight: 4.80 / 3.87 cm; (10 m, 10 m, 45 deg): 8.87 / 7.23 cm). Four numbers
# are fitted, one per error the two columns can tell apart (doc/benchmarks.md, "The
# paper's world"); everything else is the default CruizCore-class robot. Keys as in
# error_model_default.yaml, SI units.
odometry:
  e_d: 1.00014                   # wheel diameters 0.014 % apart: the encoders' lateral drift
  e_b: 1.01                      # (default; the spin test calibrates it away)
  radius_scale: 0.998            # (default) 0.2 % small: the along-track error both share
  slip_variance_m2_per_m: 2.0e-9 # a fifth of the default: the paper's runs scatter little
gyro:
  bias_rad_s: 6.5e-05                              # 13.4 deg/h, never removed by `gyro`
  bias_drift_rad_s_per_sqrt_s: 8.080228018492266e-07  # (default) 10 deg/h per sqrt(h)
  rate_noise_std_rad_s: 0.0008726646259971648      # (default) 0.05 deg/s per 100 Hz sample
  scale_factor_error: 0.0016                       # +0.16 %: what the 45 deg turn adds
