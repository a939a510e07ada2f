# Precision landing: the companion computer's landing controller (onboard/landing/controller.py)
# and the vision loop that feeds it. Heights are of the vehicle's centre of mass above the
# pad, from the vision estimate. This file is the definition of every landing parameter.
params:
  camera_rate_hz: {value: 25, unit: Hz, min: 1, max: 120,
    description: "Frames the vision loop processes per second in simulation (the SR305 gives 60; on the 2-core development machine a simulated frame costs about 60 ms to render and 13 ms to detect)."}
  processing_latency_s: {value: 0.03, unit: s, min: 0.0, max: 0.5,
    description: "Delay from a frame's exposure to its pad observation reaching the estimator."}
  max_speed_h_m_s: {value: 1.5, unit: m/s, min: 0.1, max: 10.0,
    description: "Largest horizontal speed the landing controller commands."}
  gain_h_1_s: {value: 2.0, unit: 1/s, min: 0.05, max: 5.0,
    description: "Horizontal gain: commanded speed toward the pad per metre of horizontal error."}
  wind_vel_feedback: {value: 1.0, unit: "1", min: 0.0, max: 3.0,
    description: "Wind compensation: the horizontal velocity error the flight computer has not corrected yet (setpoint minus its velocity) is added to the setpoint this many times over (in effect a stiffer velocity loop), in full from a steady disturbance of wind_full_accel_m_s2."}
  wind_ff_gain: {value: 0.0, unit: "1", min: 0.0, max: 3.0,
    description: "Wind compensation: the estimated gust acceleration (onboard/landing/wind.py) is cancelled ahead of the flight computer's velocity loop with this share (setpoint minus gain times gust over fc_vel_gain_1_s)."}
  fc_vel_gain_1_s: {value: 3.5, unit: 1/s, min: 0.1, max: 20.0,
    description: "The flight computer's horizontal velocity gain (acceleration per m/s of velocity error; PX4 MPC_XY_VEL_P_ACC): how a setpoint change turns into acceleration, for the gust feed-forward."}
  disturbance_bandwidth_rad_s: {value: 4.0, unit: rad/s, min: 0.1, max: 50.0,
    description: "Low-pass bandwidth of the disturbance estimate (velocity change minus the tilt's thrust acceleration)."}
  disturbance_mean_time_s: {value: 3.0, unit: s, min: 0.1, max: 60.0,
    description: "Averaging time of the steady part of the disturbance (the wind's drag, which the flight computer's integrator trims)."}
  wind_full_accel_m_s2: {value: 0.3, unit: m/s^2, min: 0.0, max: 10.0,
    description: "Steady disturbance (drag per unit mass; about 0.3 m/s^2 in a 3 m/s wind for the F550) from which the wind compensation applies in full; below it in proportion, so that a calm landing is flown on vision alone. 0: always in full."}
  integral_gain_h_1_s2: {value: 3.0, unit: 1/s^2, min: 0.0, max: 10.0,
    description: "Wind compensation: below integral_height_m the horizontal error is also integrated into the setpoint (commanded speed per metre-second of error): the push of a gust that the flight computer's own, slower velocity integrator has not trimmed yet. Weighed, as the other wind terms, by the steady disturbance (in full from wind_full_accel_m_s2), so a calm landing flies on vision alone; at 3 it brought bench_landing's 3 m/s median from 1.88 to 1.48 cm and p95 from 3.19 to 2.93 cm (model mode, 20 seeds). 0: off."}
  integral_min_accel_m_s2: {value: 0.1, unit: m/s^2, min: 0.0, max: 10.0,
    description: "Steady disturbance (the wind estimate's mean, drag per unit mass) from which the integral of the horizontal error (integral_gain_h_1_s2) may grow; below it, and after a rotor failure in the landing, it stays as it is (zero in calm). Measured below 2.5 m in bench_landing's flights: calm 0.001-0.082, 3 m/s 0.12-0.63, 6 m/s about 1.3 m/s^2. 0: whenever the wind weight is not zero."}
  integral_height_m: {value: 2.5, unit: m, min: 0.0, max: 20.0,
    description: "Height below which the horizontal error is integrated (integral_gain_h_1_s2); the integral starts from zero at each alignment and is held, not grown, while the end is dead-reckoned."}
  integral_limit_m_s: {value: 0.3, unit: m/s, min: 0.0, max: 2.0,
    description: "Largest speed, each horizontal axis (north, east), that the integral of the horizontal error may add to the setpoint."}
  vel_error_gain: {value: 1.0, unit: "1", min: 0.0, max: 1.0,
    description: "Share of the flight computer's velocity error (its velocity minus the rate of the vision estimate, low-passed at vel_error_bandwidth_rad_s) added to the horizontal setpoint below vel_error_height_m while descending and in the final phase (not while aligning): the flight computer flies its own velocity estimate, whose error (2-3 cm/s, about 0.26 s correlation in the simulator) moves the vehicle where the vision loop, held to gain_h_1_s by the flight computer's lag, cannot follow. 0: off."}
  vel_error_bandwidth_rad_s: {value: 30.0, unit: rad/s, min: 0.1, max: 100.0,
    description: "Low-pass bandwidth of the flight computer's velocity error (vel_error_gain): the rate of the vision estimate jumps at each observation, so this smooths those jumps over about one frame. bench_landing's calm median (model mode, 20 seeds) by bandwidth: 0.98 cm without the compensation, 0.83 at 4, 0.67 at 8, 0.59 at 16, 0.52 at 30 rad/s."}
  vel_error_height_m: {value: 2.5, unit: m, min: 0.0, max: 20.0,
    description: "Height below which the flight computer's velocity error is compensated (vel_error_gain); it is estimated at every height, from observations only (held while the end is dead-reckoned)."}
  vel_error_limit_m_s: {value: 0.1, unit: m/s, min: 0.0, max: 1.0,
    description: "Largest velocity error, each horizontal axis (north, east), that vel_error_gain may add to the setpoint (an estimator reset moves the estimate by a jump, not a velocity)."}
  gain_z_1_s: {value: 1.0, unit: 1/s, min: 0.05, max: 5.0,
    description: "Vertical gain while holding a height (align, abort, re-acquire)."}
  align_radius_m: {value: 0.05, unit: m, min: 0.005, max: 2.0,
    description: "Horizontal error below which the vehicle counts as aligned over the pad (plus align_radius_per_height times the height)."}
  align_radius_per_height: {value: 0.02, unit: "1", min: 0.0, max: 0.5,
    description: "How much the alignment radius grows per metre of height."}
  align_time_s: {value: 1.0, unit: s, min: 0.0, max: 10.0,
    description: "How long the vehicle must stay aligned before the descent starts."}
  descent_rate_1_s: {value: 0.25, unit: 1/s, min: 0.01, max: 2.0,
    description: "Descent speed per metre of height (slower near the pad)."}
  max_descent_m_s: {value: 0.8, unit: m/s, min: 0.05, max: 3.0,
    description: "Largest descent speed."}
  min_descent_m_s: {value: 0.15, unit: m/s, min: 0.01, max: 1.0, at_most: max_descent_m_s,
    description: "Smallest descent speed while descending."}
  stop_error_factor: {value: 3.0, unit: "1", min: 1.0, max: 20.0,
    description: "The descent stops while the horizontal error exceeds this many alignment radii."}
  handover_height_m: {value: 2.5, unit: m, min: 0.3, max: 10.0,
    description: "Height below which the inner marker takes over (the phase is called hand-over until it is seen)."}
  final_height_m: {value: 0.6, unit: m, min: 0.2, max: 3.0, at_most: handover_height_m,
    description: "Height below which the final, slow descent at final_speed_m_s begins."}
  final_speed_m_s: {value: 0.25, unit: m/s, min: 0.05, max: 1.0,
    description: "Descent speed of the final phase and of a landing that cannot be restarted."}
  final_align_radius_m: {value: 0.0, unit: m, min: 0.0, max: 0.5,
    description: "Timing the touchdown: in the final phase, above final_commit_height_m, the descent slows and stops while the horizontal error exceeds this radius (stopped at stop_error_factor times it), so that the vehicle goes down the last metres when it is over the pad; 0 (the default: on at 0.004 it brought the 3 m/s median from 1.9 to 1.2 cm but made calm and 6 m/s worse, bench_landing model mode): the final phase uses the alignment radius, as the descent above it."}
  final_commit_height_m: {value: 0.36, unit: m, min: 0.0, max: 3.0, at_most: final_height_m,
    description: "Height below which the final descent no longer waits for final_align_radius_m (nor below touchdown_height_m, where a stalled descent counts as touchdown): the last part is flown straight down at final_speed_m_s."}
  final_gate_max_s: {value: 5.0, unit: s, min: 0.0, max: 60.0,
    description: "Longest time, in all, the final descent may wait for final_align_radius_m; then it goes down regardless (a gusty wind that never lets it align)."}
  touchdown_height_m: {value: 0.35, unit: m, min: 0.05, max: 1.0, at_most: final_height_m,
    description: "Height below which a stalled descent counts as touchdown (the centre of mass is about gear_height_m above the pad on the ground)."}
  touchdown_time_s: {value: 0.4, unit: s, min: 0.05, max: 5.0,
    description: "How long the descent must be stalled near the pad before touchdown is declared and the motors are disarmed."}
  lost_timeout_s: {value: 0.5, unit: s, min: 0.05, max: 10.0,
    description: "Without an accepted observation for this long the target counts as lost: hold."}
  hold_before_climb_s: {value: 1.0, unit: s, min: 0.0, max: 20.0,
    description: "After losing the target, hold this long before climbing to re-acquire."}
  reacquire_climb_m: {value: 2.0, unit: m, min: 0.0, max: 20.0,
    description: "How far the vehicle climbs, at most, to see the pad again."}
  reacquire_speed_m_s: {value: 0.5, unit: m/s, min: 0.05, max: 3.0,
    description: "Climb speed while re-acquiring."}
  max_retries: {value: 3, unit: "1", min: 0, max: 20,
    description: "Re-acquisitions allowed before the fallback."}
  fallback: {value: "land", unit: "1", choices: [land, hold],
    description: "What to do when the pad stays lost: land (a plain landing where the vehicle is) or hold."}
  abort_climb_m: {value: 1.0, unit: m, min: 0.0, max: 10.0,
    description: "After a rotor failure during the landing, climb this much while the vehicle recovers."}
  recover_time_s: {value: 2.0, unit: s, min: 0.0, max: 20.0,
    description: "After the reconfiguration, how long the vehicle must fly steadily before the landing restarts."}
  min_restart_height_m: {value: 1.5, unit: m, min: 0.0, max: 20.0,
    description: "Below this height a failure cannot be waited out: the vehicle continues straight down at final_speed_m_s."}
  max_landing_s: {value: 120.0, unit: s, min: 5.0, max: 3600.0,
    description: "A landing still not done after this long falls back (see fallback)."}
  mission_end: {value: "hold", unit: "1", choices: [hold, return, land],
    description: "What a mission that does not end with a landing or a return to launch does after its last item: hold there (until the operator commands), return (fly home and land there, as RETURN_TO_LAUNCH) or land (a plain landing below the last point)."}
  rtl_alt_m: {value: 10.0, unit: m, min: 2.0, max: 120.0,
    description: "Return to launch: the vehicle first climbs to at least this height above home, then flies home (as PX4's RTL_RETURN_ALT)."}
  rtl_descend_alt_m: {value: 6.0, unit: m, min: 1.0, max: 120.0, at_most: rtl_alt_m,
    description: "Return to launch: over home the vehicle descends to this height above home, then lands: on the pad by vision when it has a camera, else a plain landing (as PX4's RTL_DESCEND_ALT)."}
  fence_action: {value: "hold", unit: "1", choices: [hold, return, land],
    description: "What the runner does when the vehicle breaches the mission's geofence (outside its inclusion fences or inside an exclusion fence, onboard/core/fence.py): hold where it is (until the operator commands; PX4's GF_ACTION default), return (to home or the nearest rally point, and land) or land (a plain landing where it is). A landing in progress is not interrupted."}
  fence_predict: {value: true, unit: "1",
    description: "Act on the point where the vehicle would stop (its horizontal speed braked at the controller's max_acc_xy_m_s2), so that it stops before the fence line; false: act when the vehicle itself crosses it (it then stops past the line by its braking distance)."}
