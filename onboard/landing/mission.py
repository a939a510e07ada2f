"""Missions: a take-off, waypoints, and the final (precision) landing at the pad.

The model
---------
A :class:`Mission` is a tuple of :class:`MissionItem` (kinds ``TAKEOFF``,
``WAYPOINT``, ``LAND``), an optional :class:`Home` (latitude, longitude in degrees,
altitude in m above mean sea level) and a frame:

- ``local``: positions are ``LocalPosition(north_m, east_m)`` from the take-off
  point, in the NED world frame of CONVENTIONS.md;
- ``global``: positions are ``GlobalPosition(lat_deg, lon_deg)``; a home is required.

In both frames an altitude (``alt_m``) is metres **above home** (the take-off point),
so the NED down coordinate is ``-alt_m`` (CONVENTIONS.md). A waypoint's
``speed_m_s`` is the horizontal speed on the leg *to* that waypoint (``None``: the
vehicle's default), its ``acceptance_radius_m`` the distance at which it counts as
reached (``None``: the vehicle's default), ``hold_s`` how long the vehicle holds there.

Global <-> local
----------------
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

Files
-----
- QGroundControl ``.plan`` (JSON, ``fileType`` "Plan", ``version`` 1,
  ``mission.version`` 2): read and written. See :func:`mission_to_plan` for the fields.
- ``QGC WPL 110`` (``.waypoints``, ``.txt``): read and written. Line 0 is home, in
  an absolute (AMSL) frame; see :func:`mission_from_wpl`.
- YAML (``.yaml``, ``.yml``): the readable list of :func:`mission_to_yaml`.

Item numbers in messages are 1-based as QGroundControl shows them; where the file's
numbering differs (a ``DO_CHANGE_SPEED`` item of a .plan occupies a number, a WPL
file's home is line 0) the message gives the file's number too.

This module is pure: only :func:`load_mission` and :func:`save_mission` touch files.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import yaml


class MissionError(ValueError):
    """A mission file is malformed, or a mission breaks the limits; the message names the item and the rule."""


# ----------------------------------------------------------------------------------------------- model

class ItemKind(str, enum.Enum):
    TAKEOFF = "takeoff"
    WAYPOINT = "waypoint"
    LAND = "land"


class MissionFrame(str, enum.Enum):
    LOCAL = "local"
    GLOBAL = "global"


class Home(NamedTuple):
    """Where the vehicle takes off: latitude and longitude in degrees (WGS-84), altitude in m above sea level."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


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


@dataclass(frozen=True)
class MissionItem:
    """One step of a mission. Build with :meth:`takeoff`, :meth:`waypoint` or :meth:`land`.

    ``alt_m``: m above home (take-off and waypoint; ``None`` for a landing, which ends
    on the ground). ``speed_m_s``: horizontal speed on the leg to a waypoint, ``None``
    for the vehicle's default. ``acceptance_radius_m``: a waypoint is reached within
    this distance (m), ``None`` for the vehicle's default. ``hold_s``: time held at a
    waypoint. ``precision``: a landing on the pad guided by the camera (required
    precision landing, MAV_CMD_NAV_LAND param2 = 2) rather than a plain one.
    ``source`` says where the item came from ("plan item 4"), for messages; it is not
    part of equality. :meth:`land` makes a precision landing unless told otherwise.
    """

    kind: ItemKind
    position: Position | None = None
    alt_m: float | None = None
    speed_m_s: float | None = None
    acceptance_radius_m: float | None = None
    hold_s: float = 0.0
    precision: bool = False
    source: str | None = field(default=None, compare=False, repr=False)

    @classmethod
    def takeoff(cls, alt_m: float, source: str | None = None) -> MissionItem:
        return cls(ItemKind.TAKEOFF, alt_m=alt_m, source=source)

    @classmethod
    def waypoint(cls, position: Position, alt_m: float, speed_m_s: float | None = None,
                 acceptance_radius_m: float | None = None, hold_s: float = 0.0,
                 source: str | None = None) -> MissionItem:
        return cls(ItemKind.WAYPOINT, position=position, alt_m=alt_m, speed_m_s=speed_m_s,
                   acceptance_radius_m=acceptance_radius_m, hold_s=hold_s, source=source)

    @classmethod
    def land(cls, position: Position, precision: bool = True, source: str | None = None) -> MissionItem:
        return cls(ItemKind.LAND, position=position, precision=precision, source=source)

    def __post_init__(self) -> None:
        try:
            kind = ItemKind(self.kind)
        except ValueError:
            raise MissionError(f"unknown item kind {self.kind!r} (known: takeoff, waypoint, land)") from None
        object.__setattr__(self, "kind", kind)
        name = kind.value

        def no(attr: str, default: Any) -> None:
            if getattr(self, attr) != default:
                raise MissionError(f"a {name} item has no {attr}")

        if kind == ItemKind.TAKEOFF:
            no("position", None)
        elif not isinstance(self.position, (LocalPosition, GlobalPosition)):
            raise MissionError(f"a {name} item needs a LocalPosition or GlobalPosition, not {self.position!r}")
        if kind == ItemKind.LAND:
            no("alt_m", None)
        else:
            if self.alt_m is None:
                raise MissionError(f"a {name} item needs alt_m (m above home)")
            object.__setattr__(self, "alt_m", _number(self.alt_m, "alt_m"))
        if kind == ItemKind.WAYPOINT:
            for attr in ("speed_m_s", "acceptance_radius_m"):
                if getattr(self, attr) is not None:
                    object.__setattr__(self, attr, _number(getattr(self, attr), attr))
            object.__setattr__(self, "hold_s", _number(self.hold_s, "hold_s"))
        else:
            no("speed_m_s", None)
            no("acceptance_radius_m", None)
            no("hold_s", 0.0)
        if kind == ItemKind.LAND:
            if not isinstance(self.precision, bool):
                raise MissionError(f"precision must be true or false, not {self.precision!r}")
        else:
            no("precision", False)


class LocalWaypoint(NamedTuple):
    """A waypoint as the simulator flies it: NED position (m), speed (m/s), acceptance radius (m), hold (s)."""

    north_m: float
    east_m: float
    down_m: float
    speed_m_s: float
    acceptance_radius_m: float
    hold_s: float


#: converted positions are rounded to this many decimals of a metre / of a degree (Mission.in_frame)
LOCAL_DECIMALS = 6
GLOBAL_DECIMALS = 12
#: what a waypoint without its own speed / acceptance radius gets in :meth:`Mission.to_local`
#: (the simulator's ``Waypoint`` defaults in onboard/sim/scenarios.py)
DEFAULT_SPEED_M_S = 5.0
DEFAULT_ACCEPTANCE_M = 1.0
#: speeds of the rough flight-time estimate (the controller's take-off rate; a slow vision descent), m/s
ESTIMATE_CLIMB_M_S = 1.2
ESTIMATE_VERTICAL_M_S = 1.5
ESTIMATE_DESCENT_M_S = 0.5


@dataclass(frozen=True)
class LocalPlan:
    """A mission as the simulator flies it, in the NED world frame (m, origin at the take-off point).

    To build the simulator's scenario (onboard/sim/scenarios.py)::

        Scenario(name, text, takeoff_alt_m=p.takeoff_alt_m, land_ne_m=p.land_ne_m,
                 waypoints=tuple(Waypoint((w.north_m, w.east_m, w.down_m), w.speed_m_s,
                                          w.acceptance_radius_m, w.hold_s) for w in p.waypoints))
    """

    takeoff_alt_m: float
    waypoints: tuple[LocalWaypoint, ...]
    land_ne_m: tuple[float, float]
    precision_landing: bool

    def path_length_m(self) -> float:
        """Length (m) of the straight path: up to the take-off altitude, through the waypoints, down at the target."""
        total = 0.0
        here = (0.0, 0.0, -self.takeoff_alt_m)
        total += self.takeoff_alt_m
        for w in self.waypoints:
            total += math.dist(here, (w.north_m, w.east_m, w.down_m))
            here = (w.north_m, w.east_m, w.down_m)
        total += math.dist(here[:2], self.land_ne_m) - here[2]
        return total

    def flight_time_s(self, climb_m_s: float = ESTIMATE_CLIMB_M_S, vertical_m_s: float = ESTIMATE_VERTICAL_M_S,
                      descent_m_s: float = ESTIMATE_DESCENT_M_S, default_speed_m_s: float = DEFAULT_SPEED_M_S) -> float:
        """A rough flight time (s): constant speeds, no acceleration, no wind, no alignment over the pad.

        Climb to the take-off altitude at ``climb_m_s``; each leg at the waypoint's
        speed, or at ``vertical_m_s`` where the altitude change takes longer; the holds;
        the flight to the landing target at the last speed; the descent at ``descent_m_s``.
        """
        t = self.takeoff_alt_m / climb_m_s
        here = (0.0, 0.0, -self.takeoff_alt_m)
        speed = default_speed_m_s
        for w in self.waypoints:
            h = math.dist(here[:2], (w.north_m, w.east_m))
            t += max(h / w.speed_m_s, abs(w.down_m - here[2]) / vertical_m_s) + w.hold_s
            here, speed = (w.north_m, w.east_m, w.down_m), w.speed_m_s
        t += math.dist(here[:2], self.land_ne_m) / speed - here[2] / descent_m_s
        return t


@dataclass(frozen=True)
class Mission:
    """Items, the home they refer to, and whether their positions are local (m) or global (deg); see the module doc."""

    items: tuple[MissionItem, ...]
    home: Home | None = None
    frame: MissionFrame = MissionFrame.LOCAL

    def __post_init__(self) -> None:
        items = tuple(self.items)
        for it in items:
            if not isinstance(it, MissionItem):
                raise MissionError(f"a mission holds MissionItem objects, not {type(it).__name__}")
        object.__setattr__(self, "items", items)
        try:
            frame = MissionFrame(self.frame)
        except ValueError:
            raise MissionError(f"unknown frame {self.frame!r} (known: local, global)") from None
        object.__setattr__(self, "frame", frame)
        if self.home is not None:
            if len(self.home) != 3:
                raise MissionError(f"home is (lat_deg, lon_deg, alt_amsl_m), not {self.home!r}")
            lat = _number(self.home[0], "home latitude (deg)")
            lon = _number(self.home[1], "home longitude (deg)")
            alt = _number(self.home[2], "home altitude (m above sea level)")
            GlobalPosition(lat, lon)  # range check
            object.__setattr__(self, "home", Home(lat, lon, alt))
        elif frame == MissionFrame.GLOBAL:
            raise MissionError("a global mission (latitude/longitude) needs a home: its altitudes are above home")
        want = LocalPosition if frame == MissionFrame.LOCAL else GlobalPosition
        for i, it in enumerate(items, 1):
            if it.position is not None and not isinstance(it.position, want):
                raise MissionError(f"{describe(it, i)}: a {frame.value} mission needs a {want.__name__}, "
                                   f"not {type(it.position).__name__}")

    # --------------------------------------------------------------------------- frames
    def local_ne_m(self, item: MissionItem) -> tuple[float, float]:
        """(north_m, east_m) of an item's position from home / the take-off point."""
        p = item.position
        if p is None:
            return (0.0, 0.0)
        if isinstance(p, LocalPosition):
            return (p.north_m, p.east_m)
        assert self.home is not None
        return global_to_local(p.lat_deg, p.lon_deg, self.home)

    def with_home(self, home: Home | Sequence[float] | None) -> Mission:
        return replace(self, home=None if home is None else Home(*home))

    def in_frame(self, frame: MissionFrame | str, home: Home | Sequence[float] | None = None) -> Mission:
        """The same mission with local (m) or global (deg) positions; ``home`` replaces the mission's own.

        Converted positions are rounded to ``LOCAL_DECIMALS`` (1 um) or ``GLOBAL_DECIMALS``
        (1e-12 deg, 0.1 um), so that files stay readable.
        """
        frame = MissionFrame(frame)
        m = self.with_home(home) if home is not None else self
        if frame == m.frame:
            return m
        if m.home is None:
            raise MissionError("a local mission needs a home (lat, lon, alt above sea level) to be given "
                               "latitudes/longitudes")
        items = []
        for i, it in enumerate(m.items, 1):
            if it.position is not None:
                if frame == MissionFrame.GLOBAL:
                    assert isinstance(it.position, LocalPosition)
                    try:
                        lat, lon = local_to_global(it.position.north_m, it.position.east_m, m.home)
                    except MissionError as exc:
                        raise MissionError(f"{describe(it, i)}: {exc}") from None
                    pos: Position = GlobalPosition(round(lat, GLOBAL_DECIMALS), round(lon, GLOBAL_DECIMALS))
                else:
                    n, e = m.local_ne_m(it)
                    pos = LocalPosition(round(n, LOCAL_DECIMALS) + 0.0, round(e, LOCAL_DECIMALS) + 0.0)
                it = replace(it, position=pos)
            items.append(it)
        return Mission(tuple(items), m.home, frame)

    def to_local(self, default_speed_m_s: float = DEFAULT_SPEED_M_S,
                 default_acceptance_m: float = DEFAULT_ACCEPTANCE_M) -> LocalPlan:
        """What the simulator flies: the take-off altitude (m), the waypoints in NED (m) and the landing target.

        Needs a take-off as item 1 and a landing as the last item (what :func:`validate`
        checks with the default limits). Waypoints without a speed or acceptance radius
        get ``default_speed_m_s`` / ``default_acceptance_m``.
        """
        if not self.items or self.items[0].kind != ItemKind.TAKEOFF:
            raise MissionError("the mission does not start with a take-off")
        if self.items[-1].kind != ItemKind.LAND:
            raise MissionError("the mission does not end with a landing")
        wps = []
        for i, it in enumerate(self.items[1:-1], 2):
            if it.kind != ItemKind.WAYPOINT:
                raise MissionError(f"{describe(it, i)}: only waypoints may lie between the take-off and the landing")
            n, e = self.local_ne_m(it)
            assert it.alt_m is not None
            wps.append(LocalWaypoint(n, e, -it.alt_m,
                                     default_speed_m_s if it.speed_m_s is None else it.speed_m_s,
                                     default_acceptance_m if it.acceptance_radius_m is None else it.acceptance_radius_m,
                                     it.hold_s))
        land = self.items[-1]
        takeoff_alt = self.items[0].alt_m
        assert takeoff_alt is not None
        return LocalPlan(takeoff_alt, tuple(wps), self.local_ne_m(land), land.precision)


def describe(item: MissionItem, number: int) -> str:
    """"item 3 (waypoint)", with the file's own number where it differs: "item 3 (waypoint, plan item 4)"."""
    src = f", {item.source}" if item.source and item.source.split()[-1] != str(number) else ""
    return f"item {number} ({item.kind.value}{src})"


# ----------------------------------------------------------------------------------------------- geodesy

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


# ----------------------------------------------------------------------------------------------- limits

@dataclass(frozen=True)
class MissionLimits:
    """What :func:`validate` allows. Altitudes in m above home, distances in m horizontally from home."""

    min_alt_m: float = 1.0
    max_alt_m: float = 120.0  # the open category's ceiling in the EU
    max_distance_m: float = 1000.0
    max_items: int = 100
    min_speed_m_s: float = 0.5
    max_speed_m_s: float = 12.0
    min_acceptance_m: float = 0.1
    max_acceptance_m: float = 50.0
    max_hold_s: float = 600.0
    #: item 1 must be a take-off / the last item must be a landing (what Mission.to_local needs)
    require_takeoff: bool = True
    require_land: bool = True


def validate(mission: Mission, limits: MissionLimits = MissionLimits()) -> None:
    """Raise :class:`MissionError` at the first rule ``mission`` breaks; the message names the item and the range.

    Rules: at least one item and at most ``max_items``; a take-off only as item 1
    (and there if ``require_takeoff``); a landing only as the last item (and there if
    ``require_land``); take-off and waypoint altitudes within ``min_alt_m..max_alt_m``;
    every position within ``max_distance_m`` of home; speeds, acceptance radii and
    holds, where given, within their ranges.
    """
    items = mission.items
    n = len(items)
    if n == 0:
        raise MissionError("the mission has no items")
    if n > limits.max_items:
        raise MissionError(f"the mission has {n} items, more than the limit of {limits.max_items}")
    for i, it in enumerate(items, 1):
        where = describe(it, i)
        if it.kind == ItemKind.TAKEOFF and i != 1:
            raise MissionError(f"{where}: a take-off can only be item 1")
        if it.kind == ItemKind.LAND and i != n:
            more = n - i
            raise MissionError(f"{where}: the landing must be the last item, but {more} more item"
                               f"{'s' if more > 1 else ''} follow{'' if more > 1 else 's'} it")
    if limits.require_takeoff and items[0].kind != ItemKind.TAKEOFF:
        raise MissionError(f"{describe(items[0], 1)}: the mission must start with a take-off")
    if limits.require_land and items[-1].kind != ItemKind.LAND:
        raise MissionError(f"{describe(items[-1], n)}: the mission must end with a landing (at the pad)")

    def check(where: str, what: str, value: float, lo: float, hi: float, unit: str) -> None:
        if not lo <= value <= hi:
            side = "above" if value > hi else "below"
            raise MissionError(f"{where}: {what} {value:g} {unit} is {side} the limit (allowed {lo:g}..{hi:g} {unit})")

    for i, it in enumerate(items, 1):
        where = describe(it, i)
        if it.alt_m is not None:
            check(where, "altitude", it.alt_m, limits.min_alt_m, limits.max_alt_m, "m above home")
        if it.position is not None:
            d = math.hypot(*mission.local_ne_m(it))
            if d > limits.max_distance_m:
                raise MissionError(f"{where}: {d:.0f} m from home, more than the limit of {limits.max_distance_m:g} m")
        if it.speed_m_s is not None:
            check(where, "speed", it.speed_m_s, limits.min_speed_m_s, limits.max_speed_m_s, "m/s")
        if it.acceptance_radius_m is not None:
            check(where, "acceptance radius", it.acceptance_radius_m, limits.min_acceptance_m,
                  limits.max_acceptance_m, "m")
        if it.kind == ItemKind.WAYPOINT:
            check(where, "hold", it.hold_s, 0.0, limits.max_hold_s, "s")


# ----------------------------------------------------------------------------------------------- MAVLink items

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0  # altitude above mean sea level
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
#: NAV_LAND param2: precision-land mode
PRECISION_LAND_DISABLED, PRECISION_LAND_OPPORTUNISTIC, PRECISION_LAND_REQUIRED = 0, 1, 2
#: DO_CHANGE_SPEED param1 (ground speed, as QGC writes for multicopters) and param2 special values
SPEED_TYPE_GROUND = 1
SPEED_NO_CHANGE, SPEED_DEFAULT = -1.0, -2.0

_COMMANDS = {MAV_CMD_NAV_WAYPOINT: "WAYPOINT", MAV_CMD_NAV_LAND: "LAND", MAV_CMD_NAV_TAKEOFF: "TAKEOFF",
             MAV_CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}
_SUPPORTED = ", ".join(f"{c} {name}" for c, name in sorted(_COMMANDS.items()))
_KNOWN_UNSUPPORTED = {
    17: "LOITER_UNLIM", 18: "LOITER_TURNS", 19: "LOITER_TIME", 20: "RETURN_TO_LAUNCH", 82: "SPLINE_WAYPOINT",
    84: "VTOL_TAKEOFF", 85: "VTOL_LAND", 93: "DELAY", 112: "CONDITION_DELAY", 177: "DO_JUMP",
    183: "DO_SET_SERVO", 189: "DO_LAND_START", 201: "DO_SET_ROI", 203: "DO_DIGICAM_CONTROL",
    205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST", 530: "SET_CAMERA_MODE", 2000: "IMAGE_START_CAPTURE",
    2001: "IMAGE_STOP_CAPTURE", 2500: "VIDEO_START_CAPTURE", 2501: "VIDEO_STOP_CAPTURE",
}
_GLOBAL_FRAMES = {MAV_FRAME_GLOBAL: "absolute", MAV_FRAME_GLOBAL_INT: "absolute",
                  MAV_FRAME_GLOBAL_RELATIVE_ALT: "relative", MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "relative"}


@dataclass(frozen=True)
class _RawItem:
    """One MAVLink mission item as a file holds it; ``label`` is the file's name for it ("plan item 3")."""

    label: str
    frame: int
    command: int
    params: tuple[float, ...]  # 7 values, NaN where the file has null / nan
    autocontinue: bool


def _from_raw(raw: Iterable[_RawItem], home: Home, src: str) -> Mission:
    """Mission items from MAVLink items: frames to altitudes above home, DO_CHANGE_SPEED to waypoint speeds."""
    items: list[MissionItem] = []
    speed: float | None = None
    frame_kind: str | None = None  # "local" or "global", from the first navigation item
    for r in raw:
        where = f"{src}: {r.label}"
        cmd, p = r.command, r.params
        if cmd not in _COMMANDS:
            if cmd in _KNOWN_UNSUPPORTED:
                raise MissionError(f"{where}: command {cmd} ({_KNOWN_UNSUPPORTED[cmd]}) is not supported "
                                   f"(supported: {_SUPPORTED})")
            raise MissionError(f"{where}: unknown command {cmd} (supported: {_SUPPORTED})")
        if not r.autocontinue:
            raise MissionError(f"{where}: autoContinue is false (pause at this item), which is not supported")
        if cmd == MAV_CMD_DO_CHANGE_SPEED:
            s = p[1]
            if math.isnan(s) or s == SPEED_NO_CHANGE:
                continue
            if s == SPEED_DEFAULT:
                speed = None
            elif s > 0 and math.isfinite(s):
                speed = s
            else:
                raise MissionError(f"{where}: DO_CHANGE_SPEED speed (param2) {s:g} m/s must be > 0, "
                                   "-1 (no change) or -2 (the vehicle's default)")
            continue
        name = _COMMANDS[cmd]
        if r.frame == MAV_FRAME_LOCAL_NED:
            kind = "local"
        elif r.frame in _GLOBAL_FRAMES:
            kind = "global"
        elif r.frame == MAV_FRAME_GLOBAL_TERRAIN_ALT:
            raise MissionError(f"{where}: {name} in frame 10 (altitude above terrain) is not supported; "
                               "use altitudes relative to home (frame 3)")
        else:
            raise MissionError(f"{where}: {name} in frame {r.frame} is not supported (frames: 3 relative to home, "
                               "0 above sea level, 1 local NED)")
        if frame_kind is None:
            frame_kind = kind
        elif kind != frame_kind:
            raise MissionError(f"{where}: a {kind} frame ({r.frame}) in a mission whose first items are {frame_kind}; "
                               "mixing local NED and latitude/longitude items is not supported")

        if cmd == MAV_CMD_NAV_TAKEOFF:
            items.append(MissionItem.takeoff(_alt_above_home(r, kind, home, where), source=r.label))
        elif cmd == MAV_CMD_NAV_WAYPOINT:
            hold = 0.0 if math.isnan(p[0]) else p[0]
            acc = None if (math.isnan(p[1]) or p[1] == 0.0) else p[1]
            if not math.isfinite(hold) or (acc is not None and not math.isfinite(acc)):
                raise MissionError(f"{where}: hold (param1) or acceptance radius (param2) is not a number")
            items.append(MissionItem.waypoint(_position(r, kind, where), _alt_above_home(r, kind, home, where),
                                              speed_m_s=speed, acceptance_radius_m=acc, hold_s=hold, source=r.label))
        else:  # LAND
            mode = PRECISION_LAND_DISABLED if math.isnan(p[1]) else p[1]
            if mode not in (PRECISION_LAND_DISABLED, PRECISION_LAND_OPPORTUNISTIC, PRECISION_LAND_REQUIRED):
                raise MissionError(f"{where}: LAND precision mode (param2) {_show(mode)} is not 0 (off), "
                                   "1 (opportunistic) or 2 (required)")
            items.append(MissionItem.land(_position(r, kind, where), precision=mode != PRECISION_LAND_DISABLED,
                                          source=r.label))
    frame = MissionFrame.LOCAL if frame_kind == "local" else MissionFrame.GLOBAL
    return Mission(tuple(items), home, frame)


def _alt_above_home(r: _RawItem, kind: str, home: Home, where: str) -> float:
    z = r.params[6]
    if not math.isfinite(z):
        raise MissionError(f"{where}: {_COMMANDS[r.command]} altitude (param7) is {_show(z)}, not a number")
    if kind == "local":
        return -z  # MAV_FRAME_LOCAL_NED: z is down
    return z if _GLOBAL_FRAMES[r.frame] == "relative" else z - home.alt_amsl_m


def _position(r: _RawItem, kind: str, where: str) -> Position:
    x, y = r.params[4], r.params[5]
    if not (math.isfinite(x) and math.isfinite(y)):
        what = "x, y (params 5, 6)" if kind == "local" else "latitude, longitude (params 5, 6)"
        raise MissionError(f"{where}: {_COMMANDS[r.command]} {what} are {_show(x)}, {_show(y)}: "
                           "a position is required")
    try:
        return LocalPosition(x, y) if kind == "local" else GlobalPosition(x, y)
    except MissionError as exc:
        raise MissionError(f"{where}: {exc}") from None


def _show(x: float) -> str:
    return "null (NaN)" if math.isnan(x) else f"{x:g}"


def _to_raw(mission: Mission) -> tuple[Home, list[tuple[int, int, list[float]]]]:
    """(home, [(frame, command, params[7])]) of a mission in latitude/longitude, altitudes relative to home."""
    if mission.home is None:
        raise MissionError("a local mission needs a home to be written with latitudes/longitudes "
                           "(.plan, .waypoints): give one, e.g. ftground mission convert --home LAT,LON,ALT")
    m = mission.in_frame(MissionFrame.GLOBAL)
    home = m.home
    assert home is not None
    nan = math.nan
    out: list[tuple[int, int, list[float]]] = []
    speed: float | None = None
    rel = MAV_FRAME_GLOBAL_RELATIVE_ALT
    for it in m.items:
        if it.kind == ItemKind.TAKEOFF:
            assert it.alt_m is not None
            out.append((rel, MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, nan, home.lat_deg, home.lon_deg, it.alt_m]))
            continue
        pos = it.position
        assert isinstance(pos, GlobalPosition)
        if it.kind == ItemKind.WAYPOINT:
            if it.speed_m_s != speed:  # applies to the leg to this waypoint and the ones after
                s = SPEED_DEFAULT if it.speed_m_s is None else it.speed_m_s
                out.append((MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED,
                            [SPEED_TYPE_GROUND, s, -1.0, 0.0, 0.0, 0.0, 0.0]))
                speed = it.speed_m_s
            assert it.alt_m is not None
            acc = 0.0 if it.acceptance_radius_m is None else it.acceptance_radius_m
            out.append((rel, MAV_CMD_NAV_WAYPOINT, [it.hold_s, acc, 0.0, nan, pos.lat_deg, pos.lon_deg, it.alt_m]))
        else:
            mode = PRECISION_LAND_REQUIRED if it.precision else PRECISION_LAND_DISABLED
            out.append((rel, MAV_CMD_NAV_LAND, [0.0, float(mode), 0.0, nan, pos.lat_deg, pos.lon_deg, 0.0]))
    return home, out


# ----------------------------------------------------------------------------------------------- QGC .plan

#: written into .plan files: MAV_AUTOPILOT_PX4, MAV_TYPE_HEXAROTOR, QGC's "relative to launch" altitude mode
PLAN_FIRMWARE_TYPE = 12
PLAN_VEHICLE_TYPE = 13
PLAN_ALTITUDE_MODE_RELATIVE = 1
PLAN_CRUISE_SPEED_M_S = 15.0  # fixed-wing speed QGC writes by default; unused by a multicopter


def mission_to_plan(mission: Mission) -> dict[str, Any]:
    """The QGroundControl .plan object (JSON), as QGC 4.x writes it. The mission needs a home.

    Written: ``fileType`` "Plan", ``groundStation`` "ftground", ``version`` 1;
    ``mission``: ``cruiseSpeed`` 15, ``hoverSpeed`` (5 m/s, for QGC's time estimate),
    ``firmwareType`` 12 (PX4), ``vehicleType`` 13 (hexarotor), ``globalPlanAltitudeMode``
    1 (relative), ``plannedHomePosition`` [lat, lon, alt AMSL], ``version`` 2, and
    ``items``: ``SimpleItem`` with ``command``, ``frame`` 3 (2 for DO_CHANGE_SPEED),
    ``params`` (7, NaN as null), ``autoContinue`` true, ``doJumpId`` 1, 2, ..., and for
    navigation items ``Altitude``, ``AltitudeMode`` 1, ``AMSLAltAboveTerrain`` null.
    Take-off: params [0, 0, 0, NaN, home lat, home lon, alt]; waypoint: [hold s,
    acceptance m (0 = vehicle default), 0, NaN yaw, lat, lon, alt]; a waypoint whose
    speed differs from the one before is preceded by DO_CHANGE_SPEED [1 (ground
    speed), m/s (-2 = back to the vehicle's default), -1, 0, 0, 0, 0]; land: [0, 2
    (required precision landing) or 0, 0, NaN, lat, lon, 0]. ``geoFence`` (empty
    ``circles``, ``polygons``, ``version`` 2) and ``rallyPoints`` (empty ``points``,
    ``version`` 2) are always written: MAVSDK's importer rejects a plan without them.
    """
    home, raw = _to_raw(mission)
    items = []
    for k, (frame, cmd, params) in enumerate(raw, 1):
        item: dict[str, Any] = {"autoContinue": True, "command": cmd, "doJumpId": k, "frame": frame,
                                "params": [None if math.isnan(x) else x for x in params], "type": "SimpleItem"}
        if cmd != MAV_CMD_DO_CHANGE_SPEED:
            item.update({"AMSLAltAboveTerrain": None, "Altitude": params[6],
                         "AltitudeMode": PLAN_ALTITUDE_MODE_RELATIVE})
        items.append(item)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "ftground",
        "mission": {
            "cruiseSpeed": PLAN_CRUISE_SPEED_M_S,
            "firmwareType": PLAN_FIRMWARE_TYPE,
            "globalPlanAltitudeMode": PLAN_ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": DEFAULT_SPEED_M_S,
            "items": items,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_amsl_m],
            "vehicleType": PLAN_VEHICLE_TYPE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def mission_from_plan(obj: Any, src: str = "plan") -> Mission:
    """A mission from a parsed .plan object; ``src`` (the file name) starts every error message.

    Read: ``fileType`` (must be "Plan"), ``version`` (1), ``mission.version`` (2),
    ``mission.plannedHomePosition`` [lat, lon, alt AMSL], ``mission.items``; of each
    item ``type`` (``SimpleItem``; a ``ComplexItem`` such as a survey is refused),
    ``command``, ``frame``, ``params`` (7 numbers or null) and ``autoContinue``.
    ``doJumpId``, ``Altitude``/``AltitudeMode`` (QGC derives them from ``params``),
    ``cruiseSpeed``/``hoverSpeed`` (QGC's time estimate), a waypoint's yaw (param4)
    and pass radius (param3), and the take-off's latitude/longitude are ignored. A
    LAND's param2 1 (opportunistic precision landing) reads as a precision landing, like 2.
    A missing ``geoFence`` or ``rallyPoints`` is accepted; a non-empty one is refused
    rather than dropped.
    """
    def bad(msg: str) -> MissionError:
        return MissionError(f"{src}: {msg}")

    if not isinstance(obj, dict):
        raise bad(f"not a QGroundControl plan: the top level is a {_json_type(obj)}, not an object")
    if "fileType" not in obj:
        raise bad("not a QGroundControl plan: no 'fileType'")
    if obj["fileType"] != "Plan":
        raise bad(f"fileType is {obj['fileType']!r}, not 'Plan' (a QGroundControl plan)")
    if obj.get("version") != 1:
        raise bad(f"plan version {obj.get('version')!r} is not supported (only 1, QGroundControl 3.3 and later)")
    mission = obj.get("mission")
    if mission is None:
        raise bad("no 'mission' in the plan")
    if not isinstance(mission, dict):
        raise bad(f"'mission' is a {_json_type(mission)}, not an object")
    if mission.get("version") != 2:
        raise bad(f"mission version {mission.get('version')!r} is not supported (only 2)")
    for key, inner in (("geoFence", ("polygons", "circles")), ("rallyPoints", ("points",))):
        section = obj.get(key)
        if section is None:
            continue
        if not isinstance(section, dict):
            raise bad(f"'{key}' is a {_json_type(section)}, not an object")
        for sub in inner:
            if section.get(sub):
                raise bad(f"{key} has {len(section[sub])} {sub}: missions here carry no geofence or rally "
                          "points; remove them (they would be dropped)")
    hp = mission.get("plannedHomePosition")
    if hp is None:
        raise bad("no 'mission.plannedHomePosition' ([lat, lon, alt above sea level])")
    if (not isinstance(hp, list) or len(hp) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in hp)):
        raise bad(f"mission.plannedHomePosition is {hp!r}, not [lat, lon, alt above sea level] (3 numbers)")
    try:
        home = Home(*(float(x) for x in hp))
        GlobalPosition(home.lat_deg, home.lon_deg)
    except MissionError as exc:
        raise bad(f"mission.plannedHomePosition: {exc}") from None
    items = mission.get("items")
    if items is None:
        raise bad("no 'mission.items'")
    if not isinstance(items, list):
        raise bad(f"mission.items is a {_json_type(items)}, not a list")
    raw = []
    for k, it in enumerate(items, 1):
        label = f"plan item {k}"
        if not isinstance(it, dict):
            raise bad(f"{label} is a {_json_type(it)}, not an object")
        kind = it.get("type")
        if kind == "ComplexItem":
            what = it.get("complexItemType", "complex item")
            raise bad(f"{label} is a ComplexItem ({what}): only simple items (take-off, waypoint, speed change, "
                      "land) are supported; in QGroundControl, replace it with waypoints")
        if kind != "SimpleItem":
            raise bad(f"{label} has type {kind!r}, not 'SimpleItem'")
        for key in ("command", "frame", "params"):
            if key not in it:
                raise bad(f"{label} has no '{key}'")
        cmd, frame, params = it["command"], it["frame"], it["params"]
        for key, value in (("command", cmd), ("frame", frame)):
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad(f"{label}: '{key}' is {value!r}, not an integer")
        if not isinstance(params, list) or len(params) != 7:
            raise bad(f"{label}: 'params' must be a list of 7 numbers or null, not {params!r}")
        values = []
        for j, x in enumerate(params, 1):
            if x is None:
                values.append(math.nan)
            elif isinstance(x, (int, float)) and not isinstance(x, bool):
                values.append(float(x))
            else:
                raise bad(f"{label}: param{j} is {x!r}, not a number or null")
        auto = it.get("autoContinue", True)
        if not isinstance(auto, bool):
            raise bad(f"{label}: 'autoContinue' is {auto!r}, not true or false")
        raw.append(_RawItem(label, frame, cmd, tuple(values), auto))
    return _from_raw(raw, home, src)


def _json_type(x: Any) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null"}.get(
        type(x), "number" if isinstance(x, (int, float)) else type(x).__name__)


def plan_to_text(mission: Mission) -> str:
    return json.dumps(mission_to_plan(mission), indent=4, sort_keys=True, allow_nan=False) + "\n"


def plan_from_text(text: str, src: str = "plan") -> Mission:
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(f"{src}: not a JSON file (line {exc.lineno} column {exc.colno}: {exc.msg})") from None
    return mission_from_plan(obj, src)


# ----------------------------------------------------------------------------------------------- QGC WPL 110

WPL_HEADER = "QGC WPL 110"


def mission_from_wpl(text: str, src: str = "waypoints") -> Mission:
    """A mission from a ``QGC WPL 110`` file (MAVProxy, Mission Planner, QGC's old text format).

    After the header line, one item a line, 12 fields separated by tabs (any white
    space is accepted): index, current, frame, command, param1..param4, x/latitude,
    y/longitude, z/altitude, autocontinue. Line 0 is home, a WAYPOINT (16) in frame 0,
    its altitude above sea level; it is not an item of the mission. The other items'
    altitudes are converted by their frame: 3 (and 6) are relative to home, 0 (and 5)
    above sea level (altitude - home altitude), 1 local NED (-z).
    """
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1) if line.strip()]
    if not lines or not lines[0][1].strip().startswith("QGC WPL"):
        raise MissionError(f"{src}: not a waypoint file: the first line is not '{WPL_HEADER}'")
    if lines[0][1].split() != WPL_HEADER.split():
        raise MissionError(f"{src}: '{lines[0][1].strip()}' is not supported (only '{WPL_HEADER}')")
    rows = []
    for n, line in lines[1:]:
        f = line.split()
        if len(f) != 12:
            raise MissionError(f"{src}: line {n} has {len(f)} fields, not 12 (index, current, frame, command, "
                               "param1..4, lat, lon, alt, autocontinue)")
        try:
            ints = [int(f[i]) for i in (0, 1, 2, 3, 11)]
        except ValueError:
            raise MissionError(f"{src}: line {n}: index, current, frame, command and autocontinue must be "
                               "integers") from None
        try:
            params = tuple(float(x) for x in f[4:11])
        except ValueError:
            raise MissionError(f"{src}: line {n}: param1..4, lat, lon, alt must be numbers") from None
        rows.append((n, ints, params))
    if not rows:
        raise MissionError(f"{src}: no home line (index 0) after the header")
    for expect, (n, ints, _) in enumerate(rows):
        if ints[0] != expect:
            raise MissionError(f"{src}: line {n} has index {ints[0]}, expected {expect}")
    n, ints, p = rows[0]
    if ints[2] not in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT):
        raise MissionError(f"{src}: line {n}: home (index 0) must be in frame 0 (altitude above sea level), "
                           f"not {ints[2]}")
    if not all(math.isfinite(x) for x in p[4:7]):
        raise MissionError(f"{src}: line {n}: home position is not a number")
    try:
        home = Home(p[4], p[5], p[6])
        GlobalPosition(home.lat_deg, home.lon_deg)
    except MissionError as exc:
        raise MissionError(f"{src}: line {n}: home: {exc}") from None
    raw = [_RawItem(f"waypoints index {ints[0]}", ints[2], ints[3], params, ints[4] != 0)
           for _, ints, params in rows[1:]]
    return _from_raw(raw, home, src)


def mission_to_wpl(mission: Mission) -> str:
    """``QGC WPL 110`` text: home as index 0 (frame 0, AMSL), then the items of :func:`mission_to_plan` in frame 3."""
    home, raw = _to_raw(mission)

    def num(x: float) -> str:
        return "nan" if math.isnan(x) else repr(float(x))

    lines = [WPL_HEADER,
             "\t".join(["0", "1", str(MAV_FRAME_GLOBAL), str(MAV_CMD_NAV_WAYPOINT), "0", "0", "0", "0",
                        num(home.lat_deg), num(home.lon_deg), num(home.alt_amsl_m), "1"])]
    for k, (frame, cmd, params) in enumerate(raw, 1):
        lines.append("\t".join([str(k), "0", str(frame), str(cmd), *(num(x) for x in params), "1"]))
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------- YAML

_YAML_KEYS = {
    ItemKind.TAKEOFF: ("alt_m",),
    ItemKind.WAYPOINT: ("alt_m", "speed_m_s", "acceptance_m", "hold_s"),
    ItemKind.LAND: ("precision",),
}
_YAML_POS = {MissionFrame.LOCAL: ("north_m", "east_m"), MissionFrame.GLOBAL: ("lat", "lon")}

YAML_HEADER = """\
# ftground mission. alt_m: m above home (the take-off point); speed_m_s: m/s on the leg to the waypoint
# (left out: the vehicle's default); acceptance_m: reached within this many m (left out: the default);
# hold_s: s held there; precision: land on the pad with the camera. Local positions north_m/east_m
# are m from the take-off point (NED, CONVENTIONS.md); global ones lat/lon in degrees (WGS-84).
# home (optional for a local mission): lat/lon in degrees, alt_m above sea level.
"""


def mission_to_yaml(mission: Mission) -> str:
    """The readable YAML list (see the module doc and :data:`YAML_HEADER`); round-trips exactly."""
    def flow(d: dict[str, Any]) -> str:
        return yaml.safe_dump(d, default_flow_style=True, sort_keys=False, width=1 << 30).strip()

    lines = [YAML_HEADER.rstrip("\n")]
    if mission.home is not None:
        h = mission.home
        lines.append(f"home: {flow({'lat': h.lat_deg, 'lon': h.lon_deg, 'alt_m': h.alt_amsl_m})}")
    lines.append(f"frame: {mission.frame.value}")
    lines.append("items:")
    for it in mission.items:
        d: dict[str, Any] = {}
        if isinstance(it.position, LocalPosition):
            d.update(north_m=it.position.north_m, east_m=it.position.east_m)
        elif isinstance(it.position, GlobalPosition):
            d.update(lat=it.position.lat_deg, lon=it.position.lon_deg)
        if it.alt_m is not None:
            d["alt_m"] = it.alt_m
        if it.kind == ItemKind.WAYPOINT:
            if it.speed_m_s is not None:
                d["speed_m_s"] = it.speed_m_s
            if it.acceptance_radius_m is not None:
                d["acceptance_m"] = it.acceptance_radius_m
            d["hold_s"] = it.hold_s
        if it.kind == ItemKind.LAND:
            d["precision"] = it.precision
        lines.append(f"  - {it.kind.value}: {flow(d)}")
    return "\n".join(lines) + "\n"


def mission_from_yaml(text: str, src: str = "yaml") -> Mission:
    """A mission from the readable YAML list. Unknown keys are refused (a typo would otherwise vanish).

    ``frame`` defaults to ``local``; ``precision`` of a landing defaults to true, ``hold_s`` to 0.
    """
    def bad(msg: str) -> MissionError:
        return MissionError(f"{src}: {msg}")

    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1} column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise bad(f"not a YAML file{at}: {problem}") from None
    if not isinstance(doc, dict):
        raise bad(f"not a mission: the top level is {type(doc).__name__}, not a mapping with 'items'")
    extra = set(doc) - {"home", "frame", "items"}
    if extra:
        raise bad(f"unknown key(s) {', '.join(sorted(map(str, extra)))} (known: home, frame, items)")
    home = None
    if doc.get("home") is not None:
        h = doc["home"]
        if not isinstance(h, dict) or set(h) != {"lat", "lon", "alt_m"}:
            raise bad(f"home must be {{lat: deg, lon: deg, alt_m: m above sea level}}, not {h!r}")
        try:
            home = Home(_number(h["lat"], "home lat"), _number(h["lon"], "home lon"), _number(h["alt_m"], "home alt_m"))
            GlobalPosition(home.lat_deg, home.lon_deg)
        except MissionError as exc:
            raise bad(f"home: {exc}") from None
    try:
        frame = MissionFrame(doc.get("frame", "local"))
    except ValueError:
        raise bad(f"frame is {doc.get('frame')!r}, not local or global") from None
    items_doc = doc.get("items")
    if not isinstance(items_doc, list):
        raise bad("'items' must be a list (of takeoff, waypoint, land)")
    pos_keys = _YAML_POS[frame]
    other_keys = _YAML_POS[MissionFrame.GLOBAL if frame == MissionFrame.LOCAL else MissionFrame.LOCAL]
    items = []
    for k, entry in enumerate(items_doc, 1):
        label = f"item {k}"
        if not isinstance(entry, dict) or len(entry) != 1:
            raise bad(f"{label} must be one of '- takeoff: {{...}}', '- waypoint: {{...}}', '- land: {{...}}', "
                      f"not {entry!r}")
        (name, fields), = entry.items()
        try:
            kind = ItemKind(name)
        except ValueError:
            raise bad(f"{label}: unknown kind {name!r} (known: takeoff, waypoint, land)") from None
        label = f"item {k} ({name})"
        fields = {} if fields is None else fields
        if not isinstance(fields, dict):
            raise bad(f"{label}: the fields must be a mapping, not {fields!r}")
        known = _YAML_KEYS[kind] if kind == ItemKind.TAKEOFF else pos_keys + _YAML_KEYS[kind]
        unknown = [key for key in fields if key not in known]
        if unknown:
            hint = ""
            if any(key in other_keys for key in unknown):
                hint = f"; the mission's frame is {frame.value}: positions are {' and '.join(pos_keys)}"
            raise bad(f"{label}: unknown key(s) {', '.join(map(str, unknown))} (known: {', '.join(known)}){hint}")
        try:
            pos: Position | None = None
            if kind != ItemKind.TAKEOFF:
                missing = [key for key in pos_keys if key not in fields]
                if missing:
                    raise MissionError(f"needs {' and '.join(pos_keys)} (missing {', '.join(missing)})")
                a, b = (_number(fields[key], key) for key in pos_keys)
                pos = LocalPosition(a, b) if frame == MissionFrame.LOCAL else GlobalPosition(a, b)
            if kind != ItemKind.LAND and "alt_m" not in fields:
                raise MissionError("needs alt_m (m above home)")
            if kind == ItemKind.TAKEOFF:
                item = MissionItem.takeoff(fields["alt_m"], source=f"yaml item {k}")
            elif kind == ItemKind.WAYPOINT:
                assert pos is not None
                item = MissionItem.waypoint(pos, fields["alt_m"], fields.get("speed_m_s"), fields.get("acceptance_m"),
                                            fields.get("hold_s", 0.0), source=f"yaml item {k}")
            else:
                assert pos is not None
                item = MissionItem.land(pos, fields.get("precision", True), source=f"yaml item {k}")
        except MissionError as exc:
            raise bad(f"{label}: {exc}") from None
        items.append(item)
    try:
        return Mission(tuple(items), home, frame)
    except MissionError as exc:
        raise bad(str(exc)) from None


# ----------------------------------------------------------------------------------------------- files

FORMATS = ("plan", "wpl", "yaml")
_EXTENSIONS = {".plan": "plan", ".waypoints": "wpl", ".txt": "wpl", ".yaml": "yaml", ".yml": "yaml"}


def format_for_path(path: str | Path) -> str | None:
    """"plan", "wpl" or "yaml" from a file name's extension; None for another extension."""
    return _EXTENSIONS.get(Path(path).suffix.lower())


def sniff_format(text: str) -> str:
    """The format a file's content looks like: "wpl" (first line QGC WPL), "plan" (a JSON object) or "yaml"."""
    head = text.lstrip("\ufeff \t\r\n")
    if head.startswith("QGC WPL"):
        return "wpl"
    if head.startswith("{"):
        return "plan"
    return "yaml"


def parse_mission(text: str, fmt: str, src: str = "mission") -> Mission:
    """A mission from the text of a file in ``fmt`` ("plan", "wpl", "yaml"); ``src`` names it in errors."""
    if fmt == "plan":
        return plan_from_text(text, src)
    if fmt == "wpl":
        return mission_from_wpl(text, src)
    if fmt == "yaml":
        return mission_from_yaml(text, src)
    raise MissionError(f"unknown mission format {fmt!r} (known: {', '.join(FORMATS)})")


def format_mission(mission: Mission, fmt: str) -> str:
    """The text of ``mission`` in ``fmt`` ("plan", "wpl", "yaml")."""
    if fmt == "plan":
        return plan_to_text(mission)
    if fmt == "wpl":
        return mission_to_wpl(mission)
    if fmt == "yaml":
        return mission_to_yaml(mission)
    raise MissionError(f"unknown mission format {fmt!r} (known: {', '.join(FORMATS)})")


def read_mission_text(path: str | Path) -> tuple[str, str]:
    """(text, format) of a mission file: a file that starts with 'QGC WPL' is WPL whatever its name; otherwise
    the extension decides, and the content where the extension is not one of .plan, .waypoints, .txt, .yaml, .yml."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise MissionError(f"{path}: not a text file (not UTF-8)") from None
    fmt = format_for_path(path)
    sniffed = sniff_format(text)
    if sniffed == "wpl" or fmt is None:
        fmt = sniffed
    return text, fmt


def load_mission(path: str | Path) -> Mission:
    """Read a .plan, .waypoints/.txt (QGC WPL 110) or .yaml/.yml mission file (see :func:`read_mission_text`)."""
    text, fmt = read_mission_text(path)
    return parse_mission(text, fmt, str(path))


def save_mission(mission: Mission, path: str | Path) -> str:
    """Write ``mission`` in the format of ``path``'s extension; returns the format. .plan and WPL need a home."""
    fmt = format_for_path(path)
    if fmt is None:
        raise MissionError(f"{path}: unknown mission file extension {Path(path).suffix!r} "
                           "(use .plan, .waypoints, .txt, .yaml or .yml)")
    text = format_mission(mission, fmt)
    Path(path).write_text(text, encoding="utf-8")
    return fmt


__all__ = [
    "DEFAULT_ACCEPTANCE_M", "DEFAULT_SPEED_M_S", "FORMATS", "GlobalPosition", "Home", "ItemKind", "LocalPlan",
    "LocalPosition", "LocalWaypoint", "Mission", "MissionError", "MissionFrame", "MissionItem", "MissionLimits",
    "describe", "format_for_path", "format_mission", "global_to_local", "load_mission", "local_to_global",
    "mission_from_plan", "mission_from_wpl", "mission_from_yaml", "mission_to_plan", "mission_to_wpl",
    "mission_to_yaml", "parse_mission", "plan_from_text", "plan_to_text", "read_mission_text", "save_mission",
    "sniff_format", "validate",
]
