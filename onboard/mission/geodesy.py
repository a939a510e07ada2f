"""Home and the WGS-84 <-> local north/east conversions of missions.

:func:`global_to_local` and :func:`local_to_global` use the local tangent plane of
the WGS-84 ellipsoid at home: north/east are the horizontal coordinates, in the
plane touching the ellipsoid at home's latitude/longitude (at home's altitude), of
the point at the same latitude/longitude; the inverse is solved by Newton steps to
1e-8 m. Against the WGS-84 geodesic (Vincenty), bearings from home agree and
distances are short by d^3/6R^2, 0.5 mm at 5 km (checked at latitudes 0 to 70 deg). Altitudes
stay above home instead of following the plane's "down", which falls below the
ground by d^2/2R (8 cm at 1 km): an autopilot flies altitudes, not the plane.
Home's altitude above sea level is used for the ellipsoid's height (the geoid
separation, < 110 m, changes distances by < 2e-5, 2 cm per km). Fine for missions
of a few km; refused beyond 100 km from home.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from onboard.mission.errors import MissionError


class Home(NamedTuple):
    """Where the vehicle takes off: latitude and longitude in degrees (WGS-84), altitude in m above sea level."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)
#: farther than this from home the tangent plane is refused (m)
MAX_CONVERSION_DISTANCE_M = 100_000.0


def _ecef(lat_rad: float, lon_rad: float, h_m: float) -> tuple[float, float, float]:
    s = math.sin(lat_rad)
    n = WGS84_A_M / math.sqrt(1.0 - _E2 * s * s)
    c = math.cos(lat_rad)
    return ((n + h_m) * c * math.cos(lon_rad), (n + h_m) * c * math.sin(lon_rad), (n * (1.0 - _E2) + h_m) * s)


def _ne(lat_rad: float, lon_rad: float, home: Home) -> tuple[float, float]:
    lat0, lon0 = math.radians(home.lat_deg), math.radians(home.lon_deg)
    x0, y0, z0 = _ecef(lat0, lon0, home.alt_amsl_m)
    x, y, z = _ecef(lat_rad, lon_rad, home.alt_amsl_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    sl, cl, sp, cp = math.sin(lon0), math.cos(lon0), math.sin(lat0), math.cos(lat0)
    east = -sl * dx + cl * dy
    north = -sp * cl * dx - sp * sl * dy + cp * dz
    return north, east


def global_to_local(lat_deg: float, lon_deg: float, home: Home | Sequence[float]) -> tuple[float, float]:
    """(north_m, east_m) of a latitude/longitude (deg) from home, in the WGS-84 tangent plane (module doc)."""
    home = Home(*home)
    return _ne(math.radians(lat_deg), math.radians(lon_deg), home)


def local_to_global(north_m: float, east_m: float, home: Home | Sequence[float]) -> tuple[float, float]:
    """(lat_deg, lon_deg) of a point north_m/east_m from home, the inverse of :func:`global_to_local`."""
    home = Home(*home)
    if math.hypot(north_m, east_m) > MAX_CONVERSION_DISTANCE_M:
        raise MissionError(f"({north_m:g}, {east_m:g}) m is more than {MAX_CONVERSION_DISTANCE_M / 1000:g} km "
                           "from home: too far for the local tangent plane")
    if north_m == 0.0 and east_m == 0.0:
        return home.lat_deg, home.lon_deg
    lat0 = math.radians(home.lat_deg)
    if abs(home.lat_deg) > 89.0:
        raise MissionError(f"home latitude {home.lat_deg:g} deg is too close to a pole for north/east positions")
    lat, lon = lat0, math.radians(home.lon_deg)
    for _ in range(20):
        n, e = _ne(lat, lon, home)
        dn, de = north_m - n, east_m - e
        if abs(dn) < 1e-8 and abs(de) < 1e-8:  # float noise of the ECEF differences is ~1e-9 m
            break
        s = math.sin(lat)
        w = math.sqrt(1.0 - _E2 * s * s)
        m_radius = WGS84_A_M * (1.0 - _E2) / w ** 3 + home.alt_amsl_m
        n_radius = WGS84_A_M / w + home.alt_amsl_m
        lat += dn / m_radius
        lon += de / (n_radius * math.cos(lat))
    else:  # pragma: no cover - converges in 3-4 steps within MAX_CONVERSION_DISTANCE_M
        raise MissionError(f"({north_m:g}, {east_m:g}) m from home: no latitude/longitude found (did not converge)")
    lon_deg = (math.degrees(lon) + 180.0) % 360.0 - 180.0
    return math.degrees(lat), lon_deg
