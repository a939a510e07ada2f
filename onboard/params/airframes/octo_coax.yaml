# Coaxial octorotor X8 (PX4's "Octocopter Coaxial" geometry): four arms, two rotors each, 3.5 kg.
# A layout for FDI on flight logs (`ftground fdi replay`, `ftground airframe fit`): any number of rotors,
# loaded by onboard.flight.airframe.load_multirotor; flight itself stays the hexarotor's.
# Rotors are numbered as listed here: 1 front right top CCW, 2 front left top CW, 3 rear left top CCW, 4 rear right top CW, 5 front left bottom CCW, 6 front right bottom CW, 7 rear right bottom CCW, 8 rear left bottom CW.
# Spin +1 = counter-clockwise seen from above (PX4's CCW), -1 clockwise (CONVENTIONS.md).
# Mass, inertia, thrust and motor time constant are typical values: fit them from a log with
#   ftground airframe fit LOG --airframe onboard/params/airframes/octo_coax.yaml --out mine.yaml
airframe: octo_coax
params:
  mass_kg: {value: 3.5, unit: kg, min: 0.2, max: 50.0,
    description: "Take-off mass including battery, companion computer and camera."}
  arm_length_m: {value: 0.3, unit: m, min: 0.05, max: 2.0,
    description: "Distance d from the centre of mass to each rotor hub, in the rotor plane."}
  rotor_azimuth_deg: {value: [45.0, -45.0, -135.0, 135.0, -45.0, 45.0, 135.0, -135.0], unit: deg, min: -180.0, max: 180.0,
    description: "Azimuth of each rotor, from body x toward body y."}
  rotor_spin: {value: [1, -1, 1, -1, 1, -1, 1, -1], unit: "1", min: -1, max: 1,
    description: "Spin sign of each rotor: +1 counter-clockwise seen from above (positive yaw reaction), -1 clockwise; 0 is not allowed."}
  max_thrust_n: {value: 10.0, unit: N, min: 0.1, max: 500.0,
    description: "Static thrust of one rotor at full command (1 kgf for the paper's motors)."}
  yaw_moment_coeff_m: {value: 0.016, unit: m, min: 0.0, max: 0.2,
    description: "k_t: rotor drag torque per unit thrust, the yaw row of matrix A."}
  inertia_kg_m2: {value: [0.08, 0.08, 0.14], unit: kg m^2, min: 0.0001, max: 20.0,
    description: "Principal moments of inertia about body x, y, z (the frame is symmetric, products neglected)."}
  motor_time_constant_s: {value: 0.05, unit: s, min: 0.001, max: 0.5,
    description: "First-order time constant from thrust command to thrust (ESC, motor and propeller)."}
  tilt_servo_rate_deg_s: {value: 300.0, unit: deg/s, min: 1.0, max: 3000.0,
    description: "Slew rate of a tilt servo; the servo moves at this rate toward its command."}
  tilt_servo_max_deg: {value: 45.0, unit: deg, min: 0.0, max: 90.0,
    description: "Largest tilt a servo can reach either way about its arm."}
  rotor_height_m: {value: 0.05, unit: m, min: 0.0, max: 1.0,
    description: "Height of the rotor plane above the centre of mass (used for rotor-strike checks)."}
  gear_height_m: {value: 0.20, unit: m, min: 0.01, max: 2.0,
    description: "Height of the centre of mass above flat ground when the vehicle stands on its gear."}
  gear_radius_m: {value: 0.15, unit: m, min: 0.01, max: 2.0,
    description: "Horizontal distance from the centre to the gear's ground contacts (sets how the gear levels the vehicle on the ground)."}
  drag_coeff_h_n_s2_m2: {value: 0.10, unit: N s^2/m^2, min: 0.0, max: 10.0,
    description: "Horizontal quadratic drag: force = -c v|v| with v the airspeed component."}
  drag_coeff_v_n_s2_m2: {value: 0.15, unit: N s^2/m^2, min: 0.0, max: 10.0,
    description: "Vertical quadratic drag coefficient, as for the horizontal one."}

# PX4's motor number (actuator_outputs / actuator_motors order, 1-based) of rotor 1..n of this file.
# PWM range and THR_MDL_FAC come from the log's parameters (PWM_MAIN_MIN/MAX, THR_MDL_FAC) unless set here.
px4:
  motor_of_rotor: [1, 2, 3, 4, 5, 6, 7, 8]
