"""The flight core: the onboard flight logic, thread-free, the same for the real-time runner and lockstep.

- :mod:`onboard.core.flight`: :class:`FlightCore` (mission progress, operator commands, FDI handling and
  reconfiguration, the landing loop, events, the flight's figures);
- :mod:`onboard.core.plan`: the flight plan and its legs, from a mission file or a scenario;
- :mod:`onboard.core.vision`: pad detection on one frame with the attitude at its exposure.
"""

from onboard.core.flight import FlightCore

__all__ = ["FlightCore"]
