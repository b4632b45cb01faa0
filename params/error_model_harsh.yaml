# A harsher world for `navkf_bench table2 --error-model FILE`: the same robot with a
# worse gyro (a low-cost MEMS part without the CruizCore's internal compensation).
# Keys as in error_model_default.yaml, SI units.
odometry:
  e_d: 1.003
  e_b: 1.01
  radius_scale: 0.998
  slip_variance_m2_per_m: 1.0e-8
gyro:
  bias_rad_s: 0.003490658503988659                 # 0.2 deg/s (720 deg/h) turn-on bias
  bias_drift_rad_s_per_sqrt_s: 2.42406840554768e-06   # 30 deg/h per sqrt(h)
  rate_noise_std_rad_s: 0.0017453292519943296      # 0.1 deg/s per 100 Hz sample
  scale_factor_error: 0.02                         # +2 %
estimator:                       # what the filters are told about this gyro (its data
                                 # sheet, as the node's parameters would say), not the truth
  gyro_arw_rad_per_sqrt_s: 0.00017453292519943296  # 0.1 deg/s per 100 Hz sample
  gyro_scale_std: 0.02                             # "scale factor within 2 %"
  gyro_bias_walk_rad_s_per_sqrt_s: 7.27220521664304e-06  # 3 x 30 deg/h per sqrt(h)
  gyro_bias_std_rad_s: 8.726646259971648e-03    # turn-on bias within 0.5 deg/s
