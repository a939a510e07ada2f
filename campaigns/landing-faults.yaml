# scripts/bench_landing.py's second part as a campaign: a total rotor loss when descending through
# 1, 2, 3, 4 and 6 m on the way down to the pad, 3 m/s mean wind (30 % gusts), the rotors in turn.
# Flight i is rotor 1 + (i // 5) % 6 at height i % 5 (the height varies fastest), so the first 5 N
# flights give every height N flights. bench_landing.py flies each height as its own campaign of
# seed 7000 + 10 x height (its historical seeds), rotor 1 + (i % 6).
name: landing-faults
description: total loss of a rotor when descending through 1-6 m, 3 m/s wind, vision landing on the pad
scenario: fault-landing
seed: 7000
repeats: 2
fixed:
  wind_m_s: 3.0
  fault_kind: loss
grid:
  fault_rotor: [1, 2, 3, 4, 5, 6]
  fault_below_m: [1.0, 2.0, 3.0, 4.0, 6.0]
