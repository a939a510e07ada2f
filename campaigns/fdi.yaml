# scripts/bench_fdi.py's fault flights as a campaign: fault-hover, a total loss of each rotor at 15 s,
# 3 m/s mean wind with 30 % gusts, 10 seeds per rotor: detection and identification latency, drift.
# bench_fdi.py flies each rotor as its own campaign of seed 1000 x rotor (its historical seeds).
name: fdi
description: total loss of each rotor in a hover at 15 s, 3 m/s wind
scenario: fault-hover
seed: 1000
repeats: 10
fixed:
  wind_m_s: 3.0
  fault_at_s: 15.0
grid:
  fault_rotor: [1, 2, 3, 4, 5, 6]
