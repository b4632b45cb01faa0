# Error model of the simulated world for `navkf_bench table2 --error-model FILE`.
# Sections: odometry (navkf_ros.sim.simulator.OdometryErrorModel) and gyro
# (navkf_ros.sim.gyro_model.GyroErrorModel); keys are their fields, SI units.
# This file spells out the built-in defaults (what table2 uses without --error-model).
odometry:
  e_d: 1.003                     # right/left wheel diameter ratio (UMBmark E_d)
  e_b: 1.01                      # true/nominal wheelbase (UMBmark E_b)
  radius_scale: 0.998            # mean true wheel radius / nominal
  slip_variance_m2_per_m: 1.0e-8 # per-wheel slip variance per metre rolled
gyro:                            # CruizCore family figures
  bias_rad_s: 2.42406840554768e-05                 # 5 deg/h residual turn-on bias
  bias_drift_rad_s_per_sqrt_s: 8.080228018492266e-07  # 10 deg/h per sqrt(h)
  rate_noise_std_rad_s: 0.0008726646259971648      # 0.05 deg/s per 100 Hz sample
  scale_factor_error: 0.005                        # +0.5 %
