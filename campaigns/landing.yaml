# scripts/bench_landing.py's first part as a campaign: precision landings without a fault,
# 20 seeds in each of 0, 3 and 6 m/s of mean wind (30 % gusts), mild camera degradation.
# bench_landing.py flies each wind as its own campaign of seed 100 x wind (its historical seeds).
name: landing
description: vision landings on the pad without a fault, by wind
scenario: mission-land
seed: 100
repeats: 20
fixed:
  camera_degradation: mild
grid:
  wind_m_s: [0.0, 3.0, 6.0]
