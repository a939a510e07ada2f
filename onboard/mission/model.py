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
from onboard.mission.fence import Geofence, RallyPoint, convert_rally, return_destination
from onboard.mission.geodesy import Home, global_to_local, local_to_global
from onboard.mission.positions import (GLOBAL_DECIMALS, LOCAL_DECIMALS, GlobalPosition, LocalPosition,  # re-exported
                                       Position, _number)


class ItemKind(str, enum.Enum):
    """What an item does (the module doc says how each is flown)."""

    TAKEOFF = "takeoff"
    WAYPOINT = "waypoint"
    LOITER = "loiter"
    DELAY = "delay"
    HEADING = "heading"
    JUMP = "jump"
    RETURN = "return"
    LAND = "land"
    PAYLOAD = "payload"


class MissionFrame(str, enum.Enum):
    LOCAL = "local"
    GLOBAL = "global"

@dataclass(frozen=True)
class MissionItem:
    """One step of a mission. Build with the class methods (:meth:`takeoff`, :meth:`waypoint`, :meth:`land`, ...).

    ``alt_m``: m above home (take-off, waypoint, loiter; the point a heading item faces);
    ``None`` for a landing, which ends on the ground. ``speed_m_s``: horizontal speed on
    the leg to a waypoint or loiter, ``None`` for the vehicle's default.
    ``acceptance_radius_m``: a waypoint is reached within this distance (m), ``None`` for
    the vehicle's default. ``hold_s``: time held at a waypoint, at a loiter (``None``:
    until the operator commands), or where the vehicle is (a delay). ``precision``: a
    landing on the pad guided by the camera (required precision landing,
    MAV_CMD_NAV_LAND param2 = 2) rather than a plain one. ``yaw_deg``: the heading to
    turn to (deg, 0 = north, 90 = east; of a heading item relative to the heading it
    has when ``yaw_relative``), or of a waypoint the heading held there. A heading item
    with a ``position`` faces that point from then on (a region of interest); one with
    neither stops facing it. ``pitch_deg``: a take-off's param1 (minimum pitch of planes),
    kept for the file's round trip, unused by a multicopter. A jump goes back to item
    ``jump_to`` (1-based) ``repeat`` more times. A payload item carries a MAVLink
    ``command``, its ``frame`` and its 7 ``params`` as the file gave them, for the flight
    computer. ``source`` says where the item came from ("plan item 4"), for messages; it
    is not part of equality. :meth:`land` makes a precision landing unless told otherwise.
    """

    kind: ItemKind
    position: Position | None = None
    alt_m: float | None = None
    speed_m_s: float | None = None
    acceptance_radius_m: float | None = None
    hold_s: float | None = 0.0
    precision: bool = False
    yaw_deg: float | None = None
    yaw_relative: bool = False
    pitch_deg: float = 0.0
    jump_to: int | None = None
    repeat: int | None = None
    command: int | None = None
    frame: int | None = None
    params: tuple[float, ...] | None = None
    source: str | None = field(default=None, compare=False, repr=False)

    @classmethod
    def takeoff(cls, alt_m: float, source: str | None = None, position: Position | None = None,
                pitch_deg: float = 0.0) -> MissionItem:
        return cls(ItemKind.TAKEOFF, alt_m=alt_m, position=position, pitch_deg=pitch_deg, source=source)

    @classmethod
    def waypoint(cls, position: Position, alt_m: float, speed_m_s: float | None = None,
                 acceptance_radius_m: float | None = None, hold_s: float = 0.0,
                 source: str | None = None, yaw_deg: float | None = None) -> MissionItem:
        return cls(ItemKind.WAYPOINT, position=position, alt_m=alt_m, speed_m_s=speed_m_s,
                   acceptance_radius_m=acceptance_radius_m, hold_s=hold_s, yaw_deg=yaw_deg, source=source)

    @classmethod
    def loiter(cls, position: Position, alt_m: float, hold_s: float | None, speed_m_s: float | None = None,
               source: str | None = None) -> MissionItem:
        """Fly there and hold ``hold_s`` (LOITER_TIME), or until the operator commands (``None``, LOITER_UNLIM)."""
        return cls(ItemKind.LOITER, position=position, alt_m=alt_m, hold_s=hold_s, speed_m_s=speed_m_s, source=source)

    @classmethod
    def delay(cls, hold_s: float, source: str | None = None) -> MissionItem:
        """Hold where the vehicle is for ``hold_s`` (NAV_DELAY, CONDITION_DELAY)."""
        return cls(ItemKind.DELAY, hold_s=hold_s, source=source)

    @classmethod
    def heading(cls, yaw_deg: float | None = None, relative: bool = False, position: Position | None = None,
                alt_m: float | None = None, source: str | None = None) -> MissionItem:
        """Turn to ``yaw_deg`` (CONDITION_YAW), face ``position`` from now on (DO_SET_ROI_LOCATION), or, with
        neither, stop facing a point (DO_SET_ROI_NONE)."""
        return cls(ItemKind.HEADING, yaw_deg=yaw_deg, yaw_relative=relative, position=position, alt_m=alt_m,
                   source=source)

    @classmethod
    def jump(cls, jump_to: int, repeat: int, source: str | None = None) -> MissionItem:
        return cls(ItemKind.JUMP, jump_to=jump_to, repeat=repeat, source=source)

    @classmethod
    def return_to_launch(cls, source: str | None = None) -> MissionItem:
        return cls(ItemKind.RETURN, hold_s=0.0, source=source)

    @classmethod
    def land(cls, position: Position, precision: bool = True, source: str | None = None) -> MissionItem:
        return cls(ItemKind.LAND, position=position, precision=precision, source=source)

    @classmethod
    def payload(cls, command: int, params: Sequence[float], frame: int = 2, source: str | None = None) -> MissionItem:
        """A payload command (camera, gimbal, gripper, servo, relay) for the flight computer, as the file gave it."""
        return cls(ItemKind.PAYLOAD, command=command, frame=frame, params=tuple(params), source=source)

    def __post_init__(self) -> None:
        try:
            kind = ItemKind(self.kind)
        except ValueError:
            known = ", ".join(k.value for k in ItemKind)
            raise MissionError(f"unknown item kind {self.kind!r} (known: {known})") from None
        object.__setattr__(self, "kind", kind)
        name = kind.value
        allowed = _FIELDS[kind]
        for attr, default in _DEFAULTS.items():
            if attr not in allowed and getattr(self, attr) != default:
                raise MissionError(f"a {name} item has no {attr}")
        if kind in (ItemKind.WAYPOINT, ItemKind.LOITER, ItemKind.LAND):
            if not isinstance(self.position, (LocalPosition, GlobalPosition)):
                raise MissionError(f"a {name} item needs a LocalPosition or GlobalPosition, not {self.position!r}")
        elif self.position is not None and not isinstance(self.position, (LocalPosition, GlobalPosition)):
            raise MissionError(f"a {name} item's position is a LocalPosition or GlobalPosition, not {self.position!r}")
        if kind in (ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.LOITER) and self.alt_m is None:
            raise MissionError(f"a {name} item needs alt_m (m above home)")
        for attr in ("alt_m", "speed_m_s", "acceptance_radius_m", "yaw_deg"):
            if getattr(self, attr) is not None:
                object.__setattr__(self, attr, _number(getattr(self, attr), attr))
        if self.hold_s is None:
            if kind != ItemKind.LOITER:
                raise MissionError(f"a {name} item needs hold_s (s); only a loiter may hold until the operator (None)")
        else:
            object.__setattr__(self, "hold_s", _number(self.hold_s, "hold_s"))
        object.__setattr__(self, "pitch_deg", _number(self.pitch_deg, "pitch_deg"))
        for attr in ("precision", "yaw_relative"):
            if not isinstance(getattr(self, attr), bool):
                raise MissionError(f"{attr} must be true or false, not {getattr(self, attr)!r}")
        if kind == ItemKind.WAYPOINT and self.yaw_deg is not None:
            object.__setattr__(self, "yaw_deg", self.yaw_deg % 360.0)  # a heading, 0..360 deg
        if kind == ItemKind.HEADING and self.yaw_deg is not None and self.position is not None:
            raise MissionError("a heading item turns to yaw_deg or faces a position, not both")
        if kind == ItemKind.HEADING and self.yaw_deg is None and self.yaw_relative:
            raise MissionError("a heading item that is relative needs yaw_deg")
        if kind == ItemKind.JUMP:
            for attr in ("jump_to", "repeat"):
                v = getattr(self, attr)
                if isinstance(v, bool) or not isinstance(v, int):
                    raise MissionError(f"a jump item needs {attr} as a whole number, not {v!r}")
        if kind == ItemKind.PAYLOAD:
            for attr in ("command", "frame"):
                v = getattr(self, attr)
                if isinstance(v, bool) or not isinstance(v, int):
                    raise MissionError(f"a payload item needs {attr} as a whole number, not {v!r}")
            ps = self.params
            if (not isinstance(ps, tuple) or len(ps) != 7
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in ps)):
                raise MissionError(f"a payload item needs params as 7 numbers (NaN where unset), not {ps!r}")
            # NaN (unset) as the one math.nan object, so that equal items compare equal
            object.__setattr__(self, "params", tuple(math.nan if math.isnan(x) else float(x) for x in ps))

    @property
    def flies(self) -> bool:
        """The item moves the vehicle or sets how it flies (not a payload command for the flight computer)."""
        return self.kind != ItemKind.PAYLOAD


_DEFAULTS: dict[str, Any] = {"position": None, "alt_m": None, "speed_m_s": None, "acceptance_radius_m": None,
                             "hold_s": 0.0, "precision": False, "yaw_deg": None, "yaw_relative": False,
                             "pitch_deg": 0.0, "jump_to": None, "repeat": None, "command": None, "frame": None,
                             "params": None}
#: the fields each kind of item has (the others keep their defaults)
_FIELDS: dict[ItemKind, frozenset[str]] = {
    ItemKind.TAKEOFF: frozenset({"alt_m", "position", "pitch_deg"}),
    ItemKind.WAYPOINT: frozenset({"position", "alt_m", "speed_m_s", "acceptance_radius_m", "hold_s", "yaw_deg"}),
    ItemKind.LOITER: frozenset({"position", "alt_m", "speed_m_s", "hold_s"}),
    ItemKind.DELAY: frozenset({"hold_s"}),
    ItemKind.HEADING: frozenset({"yaw_deg", "yaw_relative", "position", "alt_m"}),
    ItemKind.JUMP: frozenset({"jump_to", "repeat"}),
    ItemKind.RETURN: frozenset(),
    ItemKind.LAND: frozenset({"position", "precision"}),
    ItemKind.PAYLOAD: frozenset({"command", "frame", "params"}),
}


class LocalWaypoint(NamedTuple):
    """A waypoint as the simulator flies it: NED position (m), speed (m/s), acceptance radius (m), hold (s; inf:
    until the operator), and the heading to fly it with (deg from north, ``None``: keep the heading; relative
    to the heading the vehicle has when ``yaw_relative``)."""

    north_m: float
    east_m: float
    down_m: float
    speed_m_s: float
    acceptance_radius_m: float
    hold_s: float
    yaw_deg: float | None = None
    yaw_relative: bool = False


#: what a waypoint without its own speed / acceptance radius gets in :meth:`Mission.to_local`
#: (the simulator's ``Waypoint`` defaults in onboard/sim/scenarios.py)
DEFAULT_SPEED_M_S = 5.0
DEFAULT_ACCEPTANCE_M = 1.0
#: speeds of the rough flight-time estimate (the controller's take-off rate; a slow vision descent), m/s
ESTIMATE_CLIMB_M_S = 1.2
ESTIMATE_VERTICAL_M_S = 1.5
ESTIMATE_DESCENT_M_S = 0.5
#: what a mission that does not end with a landing or a return does at its end (the flight core's
#: ``landing.mission_end`` parameter chooses): hold at the last point, return home and land, land there
END_ACTIONS = ("hold", "return", "land")
#: a mission unrolled (its DO_JUMP loops repeated) may fly at most this many items
MAX_FLOWN_ITEMS = 1000
#: a mission file may hold at most this many items; counted as the file is read, before any item is built, so
#: a file of 100,000 waypoints is refused at once (validation's own limit, ``MissionLimits.max_items``, is lower)
MAX_FILE_ITEMS = 1000


def check_item_count(n: int, src: str) -> None:
    """Refuse a file of more than :data:`MAX_FILE_ITEMS` items before its items are read one by one."""
    if n > MAX_FILE_ITEMS:
        raise MissionError(f"{src}: {n} items, more than a mission file may hold ({MAX_FILE_ITEMS}); refused "
                           "before reading them")


@dataclass(frozen=True)
class LocalPlan:
    """A mission as the simulator flies it, in the NED world frame (m, origin at the take-off point).

    ``end``: ``land`` (at ``land_ne_m``, on the pad when ``precision_landing``), ``return`` (back to
    home, ``land_ne_m`` (0, 0), and land there: the flight core's return altitudes) or ``hold`` (at the
    last point, until the operator commands). The flight core's plan is built from it by
    :func:`onboard.core.plan.plan_from_mission`.
    """

    takeoff_alt_m: float
    waypoints: tuple[LocalWaypoint, ...]
    land_ne_m: tuple[float, float]
    precision_landing: bool
    end: str = "land"
    #: the payload items, in order: (waypoints flown before it, MAVLink command, frame, its 7 params); the flight
    #: computer carries them out between those waypoints (``onboard run --fc-mission``)
    payload: tuple[tuple[int, int, int, tuple[float, ...]], ...] = ()

    def _last(self) -> tuple[float, float, float]:
        w = self.waypoints[-1] if self.waypoints else None
        return (0.0, 0.0, -self.takeoff_alt_m) if w is None else (w.north_m, w.east_m, w.down_m)

    def path_length_m(self) -> float:
        """Length (m) of the straight path: up to the take-off altitude, through the waypoints, down at the target
        (a mission that ends holding: to its last point)."""
        total = 0.0
        here = (0.0, 0.0, -self.takeoff_alt_m)
        total += self.takeoff_alt_m
        for w in self.waypoints:
            total += math.dist(here, (w.north_m, w.east_m, w.down_m))
            here = (w.north_m, w.east_m, w.down_m)
        if self.end != "hold":
            total += math.dist(here[:2], self.land_ne_m) - here[2]
        return total

    def flight_time_s(self, climb_m_s: float = ESTIMATE_CLIMB_M_S, vertical_m_s: float = ESTIMATE_VERTICAL_M_S,
                      descent_m_s: float = ESTIMATE_DESCENT_M_S, default_speed_m_s: float = DEFAULT_SPEED_M_S) -> float:
        """A rough flight time (s): constant speeds, no acceleration, no wind, no alignment over the pad.

        Climb to the take-off altitude at ``climb_m_s``; each leg at the waypoint's
        speed, or at ``vertical_m_s`` where the altitude change takes longer; the holds;
        the flight to the landing target at the last speed; the descent at ``descent_m_s``
        (a mission that ends holding: until it holds at its last point; inf with a
        loiter until the operator).
        """
        t = self.takeoff_alt_m / climb_m_s
        here = (0.0, 0.0, -self.takeoff_alt_m)
        speed = default_speed_m_s
        for w in self.waypoints:
            h = math.dist(here[:2], (w.north_m, w.east_m))
            t += max(h / w.speed_m_s, abs(w.down_m - here[2]) / vertical_m_s) + w.hold_s
            here, speed = (w.north_m, w.east_m, w.down_m), w.speed_m_s
        if self.end != "hold":
            t += math.dist(here[:2], self.land_ne_m) / speed - here[2] / descent_m_s
        return t


@dataclass(frozen=True)
class Mission:
    """Items, the home they refer to, and whether their positions are local (m) or global (deg); see the module doc."""

    items: tuple[MissionItem, ...]
    home: Home | None = None
    frame: MissionFrame = MissionFrame.LOCAL
    #: what reading the file decided (an ArduPilot convention applied, a terrain frame read as relative):
    #: for ``ftground mission validate`` to say; not part of equality
    notes: tuple[str, ...] = field(default=(), compare=False)
    #: items of the file that have no effect and were left out, with why (DO_CHANGE_SPEED -1: no change)
    skipped: tuple[str, ...] = field(default=(), compare=False)
    #: polygon and circle fences, and rally points (onboard.mission.fence), in the mission's frame
    geofence: Geofence = Geofence()
    rally: tuple[RallyPoint, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "notes", tuple(self.notes))
        object.__setattr__(self, "skipped", tuple(self.skipped))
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
        if not isinstance(self.geofence, Geofence):
            raise MissionError(f"a mission's geofence is a Geofence, not {type(self.geofence).__name__}")
        if self.geofence.frame not in (None, frame.value):
            raise MissionError(f"a {frame.value} mission needs a geofence with {want.__name__}s")
        # type checks; rally points in another frame are refused (no home is given here)
        object.__setattr__(self, "rally", convert_rally(self.rally, frame.value, None))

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
        return replace(m, items=tuple(items), frame=frame, geofence=m.geofence.in_frame(frame.value, m.home),
                       rally=convert_rally(m.rally, frame.value, m.home))

    def unrolled(self, max_items: int = MAX_FLOWN_ITEMS) -> list[tuple[int, MissionItem]]:
        """(item number, item) in the order they are flown: each jump sends the vehicle back ``repeat`` times
        (its own count, not reset by an outer loop, as PX4 counts), and is not itself in the list.

        Raises :class:`MissionError` when more than ``max_items`` items would be flown, or a jump
        goes to an item that does not exist (what :func:`validate` checks).
        """
        items = self.items
        n = len(items)
        jumps_done = [0] * n
        out: list[tuple[int, MissionItem]] = []
        i = 0
        while i < n:
            it = items[i]
            if it.kind == ItemKind.JUMP:
                assert it.jump_to is not None and it.repeat is not None
                if not 1 <= it.jump_to <= n:
                    raise MissionError(f"{describe(it, i + 1)}: jumps to item {it.jump_to}, which does not exist "
                                       f"(items 1..{n})")
                if jumps_done[i] < it.repeat:
                    jumps_done[i] += 1
                    i = it.jump_to - 1
                else:
                    i += 1
                continue
            out.append((i + 1, it))
            if len(out) > max_items:
                raise MissionError(f"unrolled, its jumps repeated, the mission flies more than {max_items} items "
                                   f"(the limit): fewer repeats, or split it")
            i += 1
        return out

    def to_local(self, default_speed_m_s: float = DEFAULT_SPEED_M_S,
                 default_acceptance_m: float = DEFAULT_ACCEPTANCE_M, end_action: str = "hold") -> LocalPlan:
        """What the simulator flies: the take-off altitude (m), the waypoints in NED (m) and the end.

        The items are flown in their :meth:`unrolled` order. A mission that does not begin with
        a take-off climbs to its first waypoint's altitude first (as PX4 does); a take-off with
        a position away from home flies there after the climb. Loiters and delays become
        waypoints that hold (a delay where the vehicle is; a loiter until the operator: inf);
        heading items become a turn where the vehicle is, and set the heading of the
        waypoints after them (facing a region of interest: the bearing from each waypoint).
        Payload items are not flown here: they go into the plan's ``payload``, placed after the waypoints flown
        before them, for the flight computer to carry out (an item after the landing or return is not). A mission
        that ends without a landing or a return ends as ``end_action`` says
        (:data:`END_ACTIONS`; "land": a plain landing at the last point). Waypoints without a
        speed or acceptance radius get ``default_speed_m_s`` / ``default_acceptance_m``.
        """
        if end_action not in END_ACTIONS:
            raise MissionError(f"end action {end_action!r} is not one of {', '.join(END_ACTIONS)}")
        flown = self.unrolled()
        moves = [it for _, it in flown if it.kind in (ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.LOITER)]
        if not moves:
            raise MissionError("the mission has nothing to fly: no take-off, waypoint or loiter")
        takeoff_alt = moves[0].alt_m
        assert takeoff_alt is not None
        wps: list[LocalWaypoint] = []
        here = (0.0, 0.0, -takeoff_alt)
        yaw: float | None = None  # the heading waypoints are flown with (None: keep)
        roi: tuple[float, float] | None = None

        def facing(n: float, e: float) -> float | None:
            if roi is None:
                return yaw
            if math.hypot(roi[0] - n, roi[1] - e) < default_acceptance_m:
                return None
            return math.degrees(math.atan2(roi[1] - e, roi[0] - n)) % 360.0

        def add(n: float, e: float, d: float, speed: float | None, acc: float | None, hold: float,
                heading: float | None, relative: bool = False) -> None:
            nonlocal here
            wps.append(LocalWaypoint(n, e, d, default_speed_m_s if speed is None else speed,
                                     default_acceptance_m if acc is None else acc, hold, heading, relative))
            here = (n, e, d)

        last_speed: float | None = None
        end, land_ne, precision = end_action, here[:2], False
        payload: list[tuple[int, int, int, tuple[float, ...]]] = []
        for _, it in flown:
            k = it.kind
            if k == ItemKind.PAYLOAD:
                assert it.command is not None and it.frame is not None and it.params is not None
                payload.append((len(wps), it.command, it.frame, it.params))
                continue
            if k == ItemKind.TAKEOFF:
                if it.position is not None:
                    n, e = self.local_ne_m(it)
                    if math.hypot(n, e) > default_acceptance_m:
                        add(n, e, -takeoff_alt, None, None, 0.0, yaw)
                continue
            if k in (ItemKind.WAYPOINT, ItemKind.LOITER):
                n, e = self.local_ne_m(it)
                assert it.alt_m is not None
                heading = it.yaw_deg if it.yaw_deg is not None else facing(n, e)
                hold = math.inf if it.hold_s is None else it.hold_s
                last_speed = it.speed_m_s
                add(n, e, -it.alt_m, it.speed_m_s, it.acceptance_radius_m, hold, heading)
            elif k == ItemKind.DELAY:
                assert it.hold_s is not None
                add(*here, last_speed, None, it.hold_s, yaw if roi is None else None)
            elif k == ItemKind.HEADING:
                if it.yaw_deg is not None:
                    roi = None
                    if it.yaw_relative:
                        yaw = None
                        add(*here, last_speed, None, 0.0, it.yaw_deg, True)
                    else:
                        yaw = it.yaw_deg % 360.0
                        add(*here, last_speed, None, 0.0, yaw)
                elif it.position is not None:
                    roi, yaw = self.local_ne_m(it), None
                    turn = facing(here[0], here[1])
                    if turn is not None:
                        add(*here, last_speed, None, 0.0, turn)
                else:
                    roi = None
            elif k == ItemKind.RETURN:
                end = "return"
                land_ne, precision = self._return_end(here)
                break
            elif k == ItemKind.LAND:
                end, land_ne, precision = "land", self.local_ne_m(it), it.precision
                break
        else:
            if end_action == "return":
                land_ne, precision = self._return_end(here)
            else:
                land_ne = here[:2]
        return LocalPlan(takeoff_alt, tuple(wps), tuple(land_ne), precision, end, tuple(payload))


    def _return_end(self, here: Sequence[float]) -> tuple[tuple[float, float], bool]:
        """Where a return from ``here`` lands (the nearest of home and the rally points,
        :func:`onboard.mission.fence.return_destination`, the rule validation checks the return leg by), and
        whether that is a precision landing (only at home, where the pad is)."""
        rally = convert_rally(self.rally, "local", self.home)
        ne, k = return_destination(here, [(r.position.north_m, r.position.east_m) for r in rally])
        return ne, k is None


def describe(item: MissionItem, number: int) -> str:
    """"item 3 (waypoint)", with the file's own number where it differs: "item 3 (waypoint, plan item 4)"."""
    src = f", {item.source}" if item.source and item.source.split()[-1] != str(number) else ""
    return f"item {number} ({item.kind.value}{src})"
