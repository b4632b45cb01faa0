# The seed paper's 3 m experiment (its Table 3, a real robot), for `navkf_bench table2
# --error-model FILE` (the "experiment: 3 m straight" row): fitted so that the encoder
# and encoder + gyro errors are the paper's 22.91 and 10.98 cm. The paper's robot drifted
# far more than its simulation: 7.6 deg of encoder heading and about 2 deg of gyro
# heading over 3 m (doc/benchmarks.md, "The paper's world"). Keys as in
# error_model_default.yaml, SI units.
odometry:
  e_d: 1.0081                    # wheel diameters 0.81 % apart: the encoders' lateral drift
  e_b: 1.01                      # (default; the spin test calibrates it away)
  radius_scale: 0.99             # 1 % small: the along-track error (below the paper's KF)
  slip_variance_m2_per_m: 1.0e-8 # (default)
gyro:
  bias_rad_s: 0.00099                              # 204 deg/h: the gyro's heading error
  bias_drift_rad_s_per_sqrt_s: 8.080228018492266e-07  # (default) 10 deg/h per sqrt(h)
  rate_noise_std_rad_s: 0.0008726646259971648      # (default) 0.05 deg/s per 100 Hz sample
  scale_factor_error: 0.0016                       # (as error_model_paper.yaml)
