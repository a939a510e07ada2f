# Fault detection and identification: the bank of observers (onboard/fdi/bank.py).
# One observer per hypothesis (nominal, rotor 1..6 failed) predicts the body rates
# from the motor and servo commands; its residual is the filtered norm of the
# difference between the measured and the predicted rates (rad/s).
# This file is the definition of every FDI parameter (units, ranges).
params:
  fdi_rate_hz: {value: 250, unit: Hz, min: 50, max: 2000,
    description: "Rate of the observer bank; must divide control_rate_hz and be a multiple of runner_rate_hz."}
  observer_gain_1_s: {value: 40.0, unit: 1/s, min: 1.0, max: 500.0,
    description: "Output-injection bandwidth of each observer: how fast its rate estimate is pulled to the gyro."}
  residual_time_constant_s: {value: 0.008, unit: s, min: 0.0, max: 1.0,
    description: "Time constant of the low-pass filter on each residual."}
  detect_threshold_rad_s: {value: 0.08, unit: rad/s, min: 0.001, max: 10.0,
    description: "The nominal residual above this, for detect_persistence_s, is a detected failure."}
  model_uncertainty: {value: 0.25, unit: "1", min: 0.0, max: 2.0,
    description: "Relative error of the rotor and inertia model that must not raise an alarm; the threshold grows by what this error would cause at the predicted angular acceleration."}
  detect_persistence_s: {value: 0.012, unit: s, min: 0.0, max: 2.0,
    description: "How long the nominal residual must stay above its threshold before a failure is declared."}
  onset_fraction: {value: 0.5, unit: "1", min: 0.05, max: 1.0,
    description: "While the nominal residual is below this fraction of the threshold, the failure hypotheses are re-anchored on the nominal observer."}
  onset_backdate_s: {value: 0.016, unit: s, min: 0.0, max: 0.2,
    description: "When the nominal residual starts to rise, the failure hypotheses restart this long in the past (the rise lags the failure)."}
  identify_ratio: {value: 0.5, unit: "1", min: 0.01, max: 1.0,
    description: "A hypothesis is identified when its residual is below this fraction of every other failure hypothesis's and below the nominal one."}
  identify_persistence_s: {value: 0.008, unit: s, min: 0.0, max: 2.0,
    description: "How long the same hypothesis must stay identified before the rotor is declared failed."}
  release_s: {value: 0.5, unit: s, min: 0.01, max: 10.0,
    description: "A detection that is not identified is withdrawn after the nominal residual stays below onset for this long."}
  min_altitude_m: {value: 0.5, unit: m, min: 0.0, max: 20.0,
    description: "The bank runs only while airborne and at least this high above the take-off point (ground contact is not modelled)."}
