"""Onboard software of the fault-tolerant hexarotor, and the simulated world it flies in.

Frames, units and rotor numbering: CONVENTIONS.md at the top of the repository.
"""

__version__ = "0.1.0"
