# The lowest safe failure height (issue 15): a total rotor loss on the way down to the pad, every rotor,
# failure heights 0.5-8 m, mean winds 0-6 m/s (gusts 30 % of the mean), 16 flights per cell: 2016 flights.
#
# Scenario: pad-descent-fault (`ftground sim list`): the vehicle starts airborne, hovering 10 m above the pad
# with the flight computer holding position and the FDI bank running, settles 3 s, then flies the same vision
# landing (the same flight core, landing loop and bank as every other scenario) from 10 m down onto the pad; the
# rotor fails when the vehicle descends through the failure height. Every failure height of the grid, 8 m
# included, is therefore crossed during the descent onto the pad, which is the question asked. The older
# `fault-landing` scenario (take-off, cruise, the landing from 6 m) fails the rotors at 6 and 8 m on the cruise
# leg descending from 10 to 6 m, before any landing has started, so it answers another question there.
# Each row's replay command (`ftground sim run pad-descent-fault ...`) flies the same flight alone.
#
# At 16 flights a cell, none unsafe bounds P(unsafe) at 17.1 % (95 %, one-sided), so the report shows a height
# safe per rotor and wind at risk 20 %; the report's cells print the bound reached (the "all" row pools the six
# rotors: 96 flights a cell). Raise repeats to 29 (3654 flights) to show 10 % per rotor and wind.
name: fault-landing-heights
description: total loss of each rotor when descending onto the pad through 0.5-8 m, winds 0-6 m/s, vision landing
scenario: pad-descent-fault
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
  risk: 0.2
