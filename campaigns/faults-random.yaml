# Random draws over the whole fault and camera space of the fault-landing scenario (an example of `random:`).
name: faults-random
description: random rotor, fault kind and thrust left, failure height, wind, gusts, pad offset, camera, blinding
scenario: fault-landing
seed: 300000
repeats: 500
random:
  fault_rotor: {integers: [1, 6]}
  fault_kind: {choice: [loss]}
  fault_below_m: {uniform: [0.5, 8.0]}
  wind_m_s: {uniform: [0.0, 6.0]}
  gust_intensity: {uniform: [0.0, 0.6]}
  pad_offset_n_m: {uniform: [-0.5, 0.5]}
  pad_offset_e_m: {uniform: [-0.5, 0.5]}
  camera_degradation: {choice: [clean, mild, random]}
  blind_below_m: {uniform: [1.0, 4.0]}
  blind_s: {uniform: [0.0, 1.0]}
