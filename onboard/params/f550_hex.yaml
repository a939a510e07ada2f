# Airframe of the paper's vehicle: a DJI F550-class hexarotor with 2212/920KV motors
# (about 1 kg of thrust each), a tilt servo on the arms named in `reconfiguration`.
# This file is the definition of every airframe parameter: other airframe files are
# checked against its units and ranges (see onboard/params/__init__.py).
# Rotor numbering, azimuths and spins: CONVENTIONS.md.
airframe: f550_hex
params:
  mass_kg: {value: 2.8, unit: kg, min: 0.2, max: 50.0,
    description: "Take-off mass including battery, companion computer and camera."}
  arm_length_m: {value: 0.275, unit: m, min: 0.05, max: 2.0,
    description: "Distance d from the centre of mass to each rotor hub, in the rotor plane."}
  rotor_azimuth_deg: {value: [30.0, -30.0, -90.0, -150.0, 150.0, 90.0], unit: deg, min: -180.0, max: 180.0,
    description: "Azimuth of rotors 1..6, from body x toward body y (the paper's matrix A layout)."}
  rotor_spin: {value: [1, -1, 1, -1, 1, -1], unit: "1", min: -1, max: 1,
    description: "Spin sign of rotors 1..6: +1 counter-clockwise seen from above (positive yaw reaction), -1 clockwise; 0 is not allowed."}
  max_thrust_n: {value: 9.81, unit: N, min: 0.1, max: 500.0,
    description: "Static thrust of one rotor at full command (1 kgf for the paper's motors)."}
  yaw_moment_coeff_m: {value: 0.016, unit: m, min: 0.0, max: 0.2,
    description: "k_t: rotor drag torque per unit thrust, the yaw row of matrix A."}
  inertia_kg_m2: {value: [0.045, 0.045, 0.085], unit: kg m^2, min: 0.0001, max: 20.0,
    description: "Principal moments of inertia about body x, y, z (the frame is symmetric, products neglected)."}
  motor_time_constant_s: {value: 0.04, unit: s, min: 0.001, max: 0.5,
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

# Reconfiguration table: after rotor `failed_rotor` (1..6) stops, the servo on
# `tilted_rotor` tilts it by `tilt_deg` about its arm (sign: CONVENTIONS.md) and the
# allocation switches to that failure state. `servo_rotors` carry a tilt servo.
# Produced by `ftground analyze allocation` (maximises the worst-case torque margin at
# hover, onboard/flight/reconfig.py); regenerate after changing this airframe with
#   ftground analyze allocation --airframe onboard/params/f550_hex.yaml
# and copy the values it prints (the command warns when this table is out of date).
reconfiguration:
  servo_rotors: [1, 2]
  table:
    - {failed_rotor: 1, tilted_rotor: 2, tilt_deg: 4.84}
    - {failed_rotor: 2, tilted_rotor: 1, tilt_deg: -4.84}
    - {failed_rotor: 3, tilted_rotor: 1, tilt_deg: 9.53}
    - {failed_rotor: 4, tilted_rotor: 2, tilt_deg: -9.53}
    - {failed_rotor: 5, tilted_rotor: 1, tilt_deg: 9.53}
    - {failed_rotor: 6, tilted_rotor: 2, tilt_deg: -9.53}
