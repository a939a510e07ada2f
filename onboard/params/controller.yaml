# Flight-controller model: the paper's nested PID loops (position -> velocity ->
# attitude -> body rates -> wrench -> allocation) and its on-board state estimate.
# This file is the definition of every controller parameter (units, ranges).
params:
  control_rate_hz: {value: 250, unit: Hz, min: 50, max: 2000,
    description: "Rate of the whole control cascade and the allocation; must divide physics_rate_hz."}
  pos_p_xy_1_s: {value: 1.0, unit: 1/s, min: 0.0, max: 10.0,
    description: "Horizontal position gain: velocity setpoint per metre of position error."}
  pos_p_z_1_s: {value: 1.2, unit: 1/s, min: 0.0, max: 10.0,
    description: "Vertical position gain."}
  vel_p_xy_1_s: {value: 3.5, unit: 1/s, min: 0.0, max: 20.0,
    description: "Horizontal velocity gain: acceleration setpoint per m/s of velocity error."}
  vel_i_xy_1_s2: {value: 1.2, unit: 1/s^2, min: 0.0, max: 20.0,
    description: "Horizontal velocity integral gain (trims out wind and a tilted rotor's side force)."}
  vel_d_xy: {value: 0.05, unit: "1", min: 0.0, max: 2.0,
    description: "Horizontal velocity derivative gain (acceleration setpoint per m/s^2 of error rate)."}
  vel_p_z_1_s: {value: 4.0, unit: 1/s, min: 0.0, max: 30.0,
    description: "Vertical velocity gain."}
  vel_i_z_1_s2: {value: 2.0, unit: 1/s^2, min: 0.0, max: 30.0,
    description: "Vertical velocity integral gain (trims the hover thrust)."}
  vel_int_limit_m_s2: {value: 3.0, unit: m/s^2, min: 0.0, max: 10.0,
    description: "Bound on each velocity integrator's contribution to the acceleration setpoint."}
  max_speed_xy_m_s: {value: 5.0, unit: m/s, min: 0.1, max: 30.0,
    description: "Largest horizontal speed the position loop asks for."}
  max_climb_m_s: {value: 2.0, unit: m/s, min: 0.1, max: 10.0,
    description: "Largest climb rate the position loop asks for."}
  max_descent_m_s: {value: 1.5, unit: m/s, min: 0.1, max: 10.0,
    description: "Largest descent rate the position loop asks for."}
  max_acc_xy_m_s2: {value: 4.0, unit: m/s^2, min: 0.1, max: 20.0,
    description: "Largest horizontal acceleration setpoint."}
  max_tilt_deg: {value: 30.0, unit: deg, min: 5.0, max: 60.0,
    description: "Largest tilt of the thrust vector from vertical that the velocity loop commands."}
  att_p_rp_1_s: {value: 6.0, unit: 1/s, min: 0.0, max: 30.0,
    description: "Roll/pitch attitude gain: rate setpoint per radian of attitude error."}
  att_p_yaw_1_s: {value: 2.5, unit: 1/s, min: 0.0, max: 30.0,
    description: "Yaw attitude gain."}
  rate_p_rp_1_s: {value: 16.0, unit: 1/s, min: 0.0, max: 100.0,
    description: "Roll/pitch rate gain: angular acceleration per rad/s of rate error."}
  rate_i_rp_1_s2: {value: 8.0, unit: 1/s^2, min: 0.0, max: 200.0,
    description: "Roll/pitch rate integral gain."}
  rate_d_rp: {value: 0.25, unit: "1", min: 0.0, max: 5.0,
    description: "Roll/pitch rate derivative gain (on the measured rate)."}
  rate_p_yaw_1_s: {value: 6.0, unit: 1/s, min: 0.0, max: 100.0,
    description: "Yaw rate gain."}
  rate_i_yaw_1_s2: {value: 2.0, unit: 1/s^2, min: 0.0, max: 200.0,
    description: "Yaw rate integral gain."}
  rate_int_limit_rad_s2: {value: 8.0, unit: rad/s^2, min: 0.0, max: 100.0,
    description: "Bound on each rate integrator's contribution to the angular acceleration."}
  max_rate_rp_deg_s: {value: 200.0, unit: deg/s, min: 10.0, max: 1000.0,
    description: "Largest roll/pitch rate setpoint."}
  max_rate_yaw_deg_s: {value: 90.0, unit: deg/s, min: 5.0, max: 1000.0,
    description: "Largest yaw rate setpoint."}
  takeoff_speed_m_s: {value: 1.2, unit: m/s, min: 0.1, max: 5.0,
    description: "Climb rate during an automatic take-off."}
  land_speed_m_s: {value: 0.8, unit: m/s, min: 0.1, max: 3.0,
    description: "Descent rate of a plain (non-vision) landing above land_slow_alt_m."}
  land_slow_speed_m_s: {value: 0.35, unit: m/s, min: 0.05, max: 2.0, at_most: land_speed_m_s,
    description: "Descent rate of a plain landing below land_slow_alt_m."}
  land_slow_alt_m: {value: 2.0, unit: m, min: 0.5, max: 20.0,
    description: "Height (of the estimate) below which a plain landing descends slowly."}
  land_detect_time_s: {value: 0.5, unit: s, min: 0.05, max: 5.0,
    description: "How long low thrust and no vertical motion must last before the FC declares landed and disarms."}
  est_pos_bandwidth_rad_s: {value: 1.5, unit: rad/s, min: 0.05, max: 20.0,
    description: "Bandwidth of the position, velocity and accelerometer-bias estimate's correction toward GNSS (triple pole)."}
  ahrs_gain_1_s: {value: 1.0, unit: 1/s, min: 0.0, max: 50.0,
    description: "Rate at which the attitude estimate (gyro integration) is pulled toward the aiding attitude."}
