"""Physical constants shared by the flight code and the simulator (SI units)."""

#: standard gravity, m/s^2
GRAVITY_M_S2 = 9.80665

#: rotors of the hexarotor, numbered 1..N_ROTORS for users (CONVENTIONS.md)
N_ROTORS = 6
