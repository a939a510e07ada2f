"""The mission model: items, positions, the mission, and the local plan the simulator flies.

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

Conversions between the frames use :mod:`onboard.mission.geodesy`, where :class:`Home` lives.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from onboard.mission.errors import MissionError
from onboard.mission.geodesy import Home, global_to_local, local_to_global


class ItemKind(str, enum.Enum):
    TAKEOFF = "takeoff"
    WAYPOINT = "waypoint"
    LAND = "land"


class MissionFrame(str, enum.Enum):
    LOCAL = "local"
    GLOBAL = "global"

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
