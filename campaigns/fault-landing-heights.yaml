# The lowest safe failure height (issue 15): a total rotor loss on the way down to the pad, every rotor,
# failure heights 0.5-8 m, mean winds 0-6 m/s (gusts 30 % of the mean), 16 flights per cell: 2016 flights.
# At 16 flights a cell shows P(unsafe) below 17 % at 95 % (one-sided); raise repeats to 29 for 10 %.
name: fault-landing-heights
description: total loss of each rotor when descending through 0.5-8 m, winds 0-6 m/s, vision landing on the pad
scenario: fault-landing
camera_mode: model  # the measured camera model (onboard/params/camera_noise.yaml)
seed: 150000
repeats: 16
fixed:
  fault_kind: loss
  camera_degradation: mild
grid:
  fault_rotor: [1, 2, 3, 4, 5, 6]
  fault_below_m: [0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0]
  wind_m_s: [0.0, 3.0, 6.0]
report:
  confidence: 0.95
  risk: 0.1
