"""What every job of the simulated autopilot shares: identity, the loop rate, home and coordinates.

Identity: system 1, component 1 (MAV_COMP_ID_AUTOPILOT1). Coordinates: NED from the take-off point
(CONVENTIONS.md) with ``home`` as the latitude/longitude/altitude of that point
(:mod:`onboard.mission` conversions).

``mavlink`` is the pymavlink common dialect, MAVLink 2; the other modules of the package take it from here, so
that ``MAVLINK20`` is set before pymavlink is first imported.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402  (MAVLink 2, the common dialect)

from onboard.mission import Home, global_to_local  # noqa: E402

SYSTEM_ID, COMPONENT_ID = 1, mavlink.MAV_COMP_ID_AUTOPILOT1
#: PX4 SITL's default home (Zurich), latitude and longitude in degrees, altitude in m above sea level
DEFAULT_HOME = Home(47.397742, 8.545594, 488.0)
LOOP_RATE_HZ = 50.0
GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL: "amsl", mavlink.MAV_FRAME_GLOBAL_INT: "amsl",
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: "rel", mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "rel"}


class Coordinates:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: MAVLink coordinates to NED from the take-off point.

    Uses ``origin`` (the take-off point) and ``home_ned_m`` (home, which DO_SET_HOME moves).
    """

    def _global_ne(self, lat_deg: float, lon_deg: float) -> np.ndarray:
        return np.array(global_to_local(lat_deg, lon_deg, self.origin))

    def _alt_above_home(self, frame: int, z: float) -> float:
        """Metres above the take-off point of an altitude in ``frame`` (relative frames: above home)."""
        if GLOBAL_FRAMES.get(frame) == "rel":
            return float(z) - float(self.home_ned_m[2])
        return float(z) - self.origin.alt_amsl_m
