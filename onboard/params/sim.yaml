# Simulated world: physics, sensors, wind and ground. This file is the definition
# of every simulation parameter (units, ranges). Noise figures are one standard
# deviation per sample.
params:
  physics_rate_hz: {value: 500, unit: Hz, min: 500, max: 10000,
    description: "Rate of the rigid-body integrator (classic Runge-Kutta 4); every other rate divides it."}
  runner_rate_hz: {value: 50, unit: Hz, min: 1, max: 1000,
    description: "Rate at which the lockstep runner publishes messages and updates modes and setpoints."}
  gnss_rate_hz: {value: 10, unit: Hz, min: 1, max: 100,
    description: "Rate of GNSS-like position fixes."}
  gyro_noise_rad_s: {value: 0.01, unit: rad/s, min: 0.0, max: 1.0,
    description: "White noise on each gyro sample (sensor noise plus frame vibration)."}
  gyro_bias_rad_s: {value: 0.003, unit: rad/s, min: 0.0, max: 0.5,
    description: "Standard deviation of the constant gyro bias drawn for each flight."}
  accel_noise_m_s2: {value: 0.2, unit: m/s^2, min: 0.0, max: 10.0,
    description: "White noise on each accelerometer sample (sensor noise plus vibration)."}
  accel_bias_m_s2: {value: 0.03, unit: m/s^2, min: 0.0, max: 2.0,
    description: "Standard deviation of the constant accelerometer bias drawn for each flight."}
  gnss_noise_h_m: {value: 0.02, unit: m, min: 0.0, max: 20.0,
    description: "Horizontal GNSS position noise (0.02 m is an RTK fix; a plain GPS is about 1 m)."}
  gnss_noise_v_m: {value: 0.03, unit: m, min: 0.0, max: 30.0,
    description: "Vertical GNSS position noise."}
  attitude_aid_noise_rad: {value: 0.01, unit: rad, min: 0.0, max: 0.5,
    description: "Noise of the aiding attitude (accelerometer/magnetometer/GNSS heading) that corrects gyro integration."}
  wind_speed_m_s: {value: 0.0, unit: m/s, min: 0.0, max: 30.0,
    description: "Mean wind speed (the CLI's --wind-m-s sets it)."}
  wind_from_deg: {value: 270.0, unit: deg, min: 0.0, max: 360.0,
    description: "Direction the mean wind blows from, clockwise from north (270 = from the west)."}
  gust_intensity: {value: 0.3, unit: "1", min: 0.0, max: 2.0,
    description: "Standard deviation of the gusts as a fraction of the mean wind speed, each axis."}
  gust_time_constant_s: {value: 1.5, unit: s, min: 0.05, max: 60.0,
    description: "Correlation time of the gusts (first-order Gauss-Markov process)."}
  ground_stiffness_n_per_m: {value: 20000.0, unit: N/m, min: 100.0, max: 1000000.0,
    description: "Spring constant of the landing gear against the ground."}
  ground_damping_n_s_per_m: {value: 450.0, unit: N s/m, min: 0.0, max: 100000.0,
    description: "Damping of the landing gear against the ground."}
  ground_friction_n_s_per_m: {value: 40.0, unit: N s/m, min: 0.0, max: 100000.0,
    description: "Viscous friction of the gear on the ground, per m/s of sliding speed."}
  crash_vertical_speed_m_s: {value: 2.0, unit: m/s, min: 0.1, max: 20.0,
    description: "A touchdown faster than this (downward) is a crash."}
  crash_horizontal_speed_m_s: {value: 2.0, unit: m/s, min: 0.1, max: 20.0,
    description: "A touchdown sliding faster than this is a crash (the gear catches and the vehicle flips)."}
  crash_tilt_deg: {value: 30.0, unit: deg, min: 1.0, max: 90.0,
    description: "A touchdown with the vehicle tilted more than this is a crash (it tips over)."}
