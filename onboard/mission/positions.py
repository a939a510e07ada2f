"""Horizontal positions of missions and geofences: local (m from the take-off point) or global (degrees).

Re-exported by :mod:`onboard.mission.model`; they live here so that both the mission model and the
geofence model (:mod:`onboard.mission.fence`) can use them without importing each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from onboard.mission.errors import MissionError

#: converted positions are rounded to this many decimals of a metre / of a degree (Mission.in_frame, Geofence.in_frame)
LOCAL_DECIMALS = 6
GLOBAL_DECIMALS = 12


@dataclass(frozen=True)
class LocalPosition:
    """Horizontal position in the NED world frame, m from the take-off point (CONVENTIONS.md)."""

    north_m: float
    east_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "north_m", _number(self.north_m, "north_m"))
        object.__setattr__(self, "east_m", _number(self.east_m, "east_m"))


@dataclass(frozen=True)
class GlobalPosition:
    """Horizontal position on the WGS-84 ellipsoid, degrees."""

    lat_deg: float
    lon_deg: float

    def __post_init__(self) -> None:
        lat, lon = _number(self.lat_deg, "lat_deg"), _number(self.lon_deg, "lon_deg")
        if not -90.0 <= lat <= 90.0:
            raise MissionError(f"latitude {lat:g} deg is outside -90..90 deg")
        if not -180.0 <= lon <= 180.0:
            raise MissionError(f"longitude {lon:g} deg is outside -180..180 deg")
        object.__setattr__(self, "lat_deg", lat)
        object.__setattr__(self, "lon_deg", lon)


Position = LocalPosition | GlobalPosition


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionError(f"{what} must be a number, not {type(value).__name__} {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise MissionError(f"{what} is {x} (not a finite number)")
    return x
