# A campaign that costs seconds: hovers cut at 2 s (timeout rows), two winds, random gusts.
name: smoke
scenario: hover
seed: 500
repeats: 2
fixed:
  duration_s: 2.0
grid:
  wind_m_s: [0.0, 3.0]
random:
  gust_intensity: {uniform: [0.0, 0.5]}
