"""MAVLink mission items <-> :class:`Mission`, shared by the .plan and the QGC WPL 110 formats.

Reading (:func:`_from_raw`), command by command (numbers in :mod:`onboard.mission.mavlink`):

- TAKEOFF: the altitude; its latitude/longitude are kept as the take-off position unless
  they are home's (or unset); param1 (a plane's pitch) is kept for the round trip.
- WAYPOINT (SPLINE_WAYPOINT is flown and written as one): hold (param1), acceptance
  radius (param2, 0 = the vehicle's default), heading (param4, deg 0..360; NaN keeps the
  heading, and so does 0 in a WPL file, ArduPilot's default: north is written as 360).
- LOITER_TIME (param1 s) and LOITER_UNLIM (until the operator): a loiter there.
- NAV_DELAY (param1 s): a hold where the vehicle is. DO_CHANGE_SPEED: the speed of the
  waypoints and loiters after it (param2 m/s, -1 no change, -2 the default).
- CONDITION_YAW (param1 deg, param3 direction, param4 1 = relative), DO_SET_ROI_LOCATION,
  DO_SET_ROI (mode 0 or 3), DO_SET_ROI_NONE: heading items.
- DO_JUMP (param1 the target: a .plan's doJumpId, a WPL's index; param2 repeats, at most
  :data:`~onboard.mission.mavlink.MAX_JUMP_REPEAT`, -1 "for ever" refused).
- RETURN_TO_LAUNCH, LAND (param2: precision mode).
- payload commands (:data:`~onboard.mission.mavlink.PAYLOAD`): kept as they are.
- fence (FENCE_POLYGON_VERTEX_*, FENCE_CIRCLE_*, FENCE_RETURN_POINT, 5000-5004) and RALLY_POINT (5100) items,
  which MAVProxy and QGC write into WPL files of their own or among the mission's: the mission's geofence and
  rally points (:func:`onboard.mission.fence.fence_from_mavlink`; a message names the item by its place among
  the fence items, from 0).
- what this vehicle cannot fly (:data:`~onboard.mission.mavlink.REFUSED`: VTOL, fixed-wing, ...)
  and unknown commands: refused with the item, the reason and what to do.

Frames: 0/5 above sea level, 3/6 above home, 10/11 above terrain (without a terrain model
flown as above home, which the mission's notes say), 1 local NED. A WPL file follows
ArduPilot's conventions (``ardupilot=True``): a latitude/longitude of 0, 0 is where the
vehicle is (the previous position), an altitude of 0 keeps the altitude; an altitude left
unset (NaN) keeps it in every format. Each convention applied is a note of the mission.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

from onboard.mission.errors import MissionError
from onboard.mission.fence import (FENCE_COMMANDS, MAV_CMD_NAV_RALLY_POINT, FenceItem, Geofence, convert_rally,
                                   fence_from_mavlink, rally_from_mavlink)
from onboard.mission.geodesy import Home
from onboard.mission.mavlink import (
    _GLOBAL_FRAMES,
    FLOWN,
    MAV_CMD_CONDITION_YAW,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_DO_SET_ROI,
    MAV_CMD_DO_SET_ROI_LOCATION,
    MAV_CMD_DO_SET_ROI_NONE,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_SPLINE_WAYPOINT,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_MISSION,
    MAX_JUMP_REPEAT,
    PAYLOAD,
    PRECISION_LAND_DISABLED,
    PRECISION_LAND_OPPORTUNISTIC,
    PRECISION_LAND_REQUIRED,
    REFUSED,
    ROI_MODE_LOCATION,
    ROI_MODE_NONE,
    SPEED_DEFAULT,
    SPEED_NO_CHANGE,
    SPEED_TYPE_GROUND,
    command_name,
)
from onboard.mission.model import (GlobalPosition, ItemKind, LocalPosition, Mission, MissionFrame, MissionItem,
                                   Position)

#: commands whose params 5-7 are a position the vehicle flies to (or faces)
_POSITIONED = {MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_SPLINE_WAYPOINT, MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_LOITER_UNLIM,
               MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF, MAV_CMD_DO_SET_ROI_LOCATION}
#: a take-off within this of home (deg, about 1 cm) is a take-off at home: no position of its own
_AT_HOME_DEG = 1e-7


@dataclass(frozen=True)
class _RawItem:
    """One MAVLink mission item as a file holds it; ``label`` is the file's name for it ("plan item 3"),
    ``jump_id`` the number a DO_JUMP of the file names it by (a .plan's doJumpId, a WPL's index)."""

    label: str
    frame: int
    command: int
    params: tuple[float, ...]  # 7 values, NaN where the file has null / nan
    autocontinue: bool
    jump_id: int | None = None


class _Reader:
    """The state of reading one file's items: the position and altitude so far, the speed, the notes."""

    def __init__(self, home: Home, src: str, ardupilot: bool, home_amsl_known: bool):
        self.home, self.src, self.ardupilot, self.home_amsl_known = home, src, ardupilot, home_amsl_known
        self.frame_kind: str | None = None  # "local" or "global", from the first positioned item
        self.prev_pos: Position | None = None
        self.prev_alt: float | None = None
        self.notes: list[str] = []
        self.terrain: list[str] = []

    def kind_of(self, r: _RawItem, where: str) -> str:
        name = FLOWN.get(r.command) or command_name(r.command)
        if r.frame == MAV_FRAME_LOCAL_NED:
            kind = "local"
        elif r.frame in _GLOBAL_FRAMES:
            kind = "global"
        else:
            raise MissionError(f"{where}: {name} in frame {r.frame} is not supported (frames: 3/6 relative to home, "
                               "0/5 above sea level, 10/11 above terrain, 1 local NED)")
        if self.frame_kind is None:
            self.frame_kind = kind
        elif kind != self.frame_kind:
            raise MissionError(f"{where}: a {kind} frame ({r.frame}) in a mission whose first items are "
                               f"{self.frame_kind}; mixing local NED and latitude/longitude items is not supported")
        return kind

    def alt(self, r: _RawItem, kind: str, where: str, keep_zero: bool = True) -> float:
        """Metres above home of param7, by the frame; NaN (and 0 in an ArduPilot file) keeps the altitude."""
        z = r.params[6]
        name = FLOWN.get(r.command) or command_name(r.command)
        keep = math.isnan(z) or (self.ardupilot and keep_zero and z == 0.0)
        if keep:
            if self.prev_alt is None:
                raise MissionError(f"{where}: {name} altitude (param7) is {_show(z)}, which keeps the altitude, "
                                   "but no altitude comes before it")
            why = "unset" if math.isnan(z) else "0 (ArduPilot: keep the altitude)"
            self.notes.append(f"{r.label}: altitude {why}: flown at {self.prev_alt:g} m above home")
            return self.prev_alt
        if not math.isfinite(z):
            raise MissionError(f"{where}: {name} altitude (param7) is {_show(z)}, not a number")
        if kind == "local":
            return -z  # MAV_FRAME_LOCAL_NED: z is down
        how = _GLOBAL_FRAMES[r.frame]
        if how == "terrain":
            self.terrain.append(r.label)
            return z
        if how == "relative":
            return z
        if not self.home_amsl_known:
            raise MissionError(f"{where}: altitude {z:g} m above sea level (frame {r.frame}), but the file gives no "
                               "home altitude above sea level to place it: use altitudes relative to home (frame 3)")
        return z - self.home.alt_amsl_m

    def position(self, r: _RawItem, kind: str, where: str, here_if_zero: bool = True) -> Position:
        x, y = r.params[4], r.params[5]
        name = FLOWN.get(r.command) or command_name(r.command)
        if self.ardupilot and here_if_zero and x == 0.0 and y == 0.0 and kind == "global":
            pos = self.prev_pos or GlobalPosition(self.home.lat_deg, self.home.lon_deg)
            self.notes.append(f"{r.label}: latitude/longitude 0, 0 (ArduPilot: where the vehicle is): "
                              f"{'the previous position' if self.prev_pos else 'home'}")
            return pos
        if not (math.isfinite(x) and math.isfinite(y)):
            what = "x, y (params 5, 6)" if kind == "local" else "latitude, longitude (params 5, 6)"
            raise MissionError(f"{where}: {name} {what} are {_show(x)}, {_show(y)}: a position is required")
        try:
            return LocalPosition(x, y) if kind == "local" else GlobalPosition(x, y)
        except MissionError as exc:
            raise MissionError(f"{where}: {exc}") from None


def _from_raw(raw: Iterable[_RawItem], home: Home, src: str, *, ardupilot: bool = False,
              home_amsl_known: bool = True, notes: Iterable[str] = ()) -> Mission:
    """Mission items from MAVLink items (the module doc); ``ardupilot``: the file follows ArduPilot's conventions;
    ``home_amsl_known``: home's altitude above sea level is known (items above sea level can be placed)."""
    rd = _Reader(home, src, ardupilot, home_amsl_known)
    rd.notes.extend(notes)
    items: list[MissionItem] = []
    speed: float | None = None
    id_to_item: dict[int, int] = {}  # a file's jump number -> index of the item made at or after it
    pending: list[int] = []
    jumps: list[tuple[int, int, str]] = []  # (item index, the file's target number, where)
    skipped: list[str] = []
    fence_raw: list[FenceItem] = []  # fence (5000-5004) and rally (5100) items among the file's
    rally_raw: list[FenceItem] = []
    fence_labels: list[str] = []

    def emit(item: MissionItem) -> None:
        for jid in pending:
            id_to_item[jid] = len(items)
        pending.clear()
        items.append(item)

    for r in raw:
        where = f"{src}: {r.label}"
        cmd, p = r.command, r.params
        if r.jump_id is not None:
            pending.append(r.jump_id)
        if cmd in FENCE_COMMANDS or cmd == MAV_CMD_NAV_RALLY_POINT:
            (rally_raw if cmd == MAV_CMD_NAV_RALLY_POINT else fence_raw).append(FenceItem(cmd, r.frame, *p))
            fence_labels.append(r.label)
            continue
        if cmd in REFUSED:
            name, why = REFUSED[cmd]
            raise MissionError(f"{where}: {cmd} {name} is not flown: {why}")
        if cmd not in FLOWN and cmd not in PAYLOAD:
            raise MissionError(f"{where}: unknown command {cmd}: neither flown here nor a known payload command, "
                               "so it is refused rather than dropped; remove it")
        if not r.autocontinue:
            raise MissionError(f"{where}: autoContinue is false (pause at this item), which is not supported")
        name = command_name(cmd)
        if cmd in PAYLOAD:
            emit(MissionItem.payload(cmd, tuple(p), r.frame, source=r.label))
            continue
        if cmd == MAV_CMD_DO_CHANGE_SPEED:
            s = p[1]
            if math.isnan(s) or s == SPEED_NO_CHANGE:
                skipped.append(f"{r.label}: DO_CHANGE_SPEED without a speed (param2 {_show(s)}: no change)")
                continue
            if s == SPEED_DEFAULT:
                speed = None
            elif s > 0 and math.isfinite(s):
                speed = s
            else:
                raise MissionError(f"{where}: DO_CHANGE_SPEED speed (param2) {s:g} m/s must be > 0, "
                                   "-1 (no change) or -2 (the vehicle's default)")
            continue
        if cmd == MAV_CMD_DO_JUMP:
            target, repeat = p[0], p[1]
            if not (math.isfinite(target) and target == int(target) and target >= 0):
                raise MissionError(f"{where}: DO_JUMP target (param1) {_show(target)} is not an item number")
            if repeat == -1:
                raise MissionError(f"{where}: DO_JUMP repeats for ever (param2 -1): a mission is unrolled before "
                                   f"it flies, so give a repeat count (at most {MAX_JUMP_REPEAT})")
            if not (math.isfinite(repeat) and repeat == int(repeat) and 0 <= repeat <= MAX_JUMP_REPEAT):
                raise MissionError(f"{where}: DO_JUMP repeat count (param2) {_show(repeat)} is not a whole number "
                                   f"0..{MAX_JUMP_REPEAT}")
            jumps.append((len(items), int(target), where))
            emit(MissionItem.jump(1, int(repeat), source=r.label))  # the target is set below
            continue
        if cmd == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            emit(MissionItem.return_to_launch(source=r.label))
            continue
        if cmd == MAV_CMD_NAV_DELAY:
            if not (math.isfinite(p[0]) and p[0] >= 0):
                raise MissionError(f"{where}: NAV_DELAY waits until a time of day (param1 {_show(p[0])}); only a "
                                   "delay in seconds (param1 >= 0) is supported")
            emit(MissionItem.delay(p[0], source=r.label))
            continue
        if cmd == MAV_CMD_CONDITION_YAW:
            angle, direction, relative = p[0], p[2], p[3]
            if not math.isfinite(angle):
                raise MissionError(f"{where}: CONDITION_YAW angle (param1) is {_show(angle)}, not a number")
            rel = math.isfinite(relative) and relative != 0
            yaw = -abs(angle) if rel and direction == -1 else angle
            emit(MissionItem.heading(yaw, relative=rel, source=r.label))
            continue
        if cmd in (MAV_CMD_DO_SET_ROI_NONE, MAV_CMD_DO_SET_ROI) and (
                cmd == MAV_CMD_DO_SET_ROI_NONE or p[0] == ROI_MODE_NONE):
            emit(MissionItem.heading(source=r.label))
            continue
        if cmd == MAV_CMD_DO_SET_ROI and p[0] != ROI_MODE_LOCATION:
            raise MissionError(f"{where}: DO_SET_ROI mode (param1) {_show(p[0])} is not supported (0 none, "
                               "3 a location); use DO_SET_ROI_LOCATION (195) or CONDITION_YAW (115)")
        # the items with a position
        kind = rd.kind_of(r, where)
        if cmd in (MAV_CMD_DO_SET_ROI_LOCATION, MAV_CMD_DO_SET_ROI):
            pos = rd.position(r, kind, where, here_if_zero=False)
            z = p[6]
            alt = None if not math.isfinite(z) else rd.alt(r, kind, where, keep_zero=False)
            emit(MissionItem.heading(position=pos, alt_m=alt, source=r.label))
            continue
        if cmd == MAV_CMD_NAV_TAKEOFF:
            alt = rd.alt(r, kind, where, keep_zero=False)
            tpos: Position | None = None
            x, y = p[4], p[5]
            if math.isfinite(x) and math.isfinite(y) and not (ardupilot and x == 0.0 and y == 0.0):
                tpos = rd.position(r, kind, where)
                if isinstance(tpos, GlobalPosition) and abs(x - home.lat_deg) < _AT_HOME_DEG \
                        and abs(y - home.lon_deg) < _AT_HOME_DEG:
                    tpos = None
            pitch = p[0] if math.isfinite(p[0]) else 0.0
            emit(MissionItem.takeoff(alt, source=r.label, position=tpos, pitch_deg=pitch))
            rd.prev_alt = alt
            if tpos is not None:
                rd.prev_pos = tpos
            continue
        if cmd == MAV_CMD_NAV_LAND:
            mode = PRECISION_LAND_DISABLED if math.isnan(p[1]) else p[1]
            if mode not in (PRECISION_LAND_DISABLED, PRECISION_LAND_OPPORTUNISTIC, PRECISION_LAND_REQUIRED):
                raise MissionError(f"{where}: LAND precision mode (param2) {_show(mode)} is not 0 (off), "
                                   "1 (opportunistic) or 2 (required)")
            emit(MissionItem.land(rd.position(r, kind, where), precision=mode != PRECISION_LAND_DISABLED,
                                  source=r.label))
            continue
        # WAYPOINT, SPLINE_WAYPOINT, LOITER_TIME, LOITER_UNLIM
        pos = rd.position(r, kind, where)
        alt = rd.alt(r, kind, where)
        if cmd == MAV_CMD_NAV_LOITER_TIME:
            if not (math.isfinite(p[0]) and p[0] >= 0):
                raise MissionError(f"{where}: LOITER_TIME time (param1) {_show(p[0])} s is not a number >= 0")
            item = MissionItem.loiter(pos, alt, p[0], speed_m_s=speed, source=r.label)
        elif cmd == MAV_CMD_NAV_LOITER_UNLIM:
            item = MissionItem.loiter(pos, alt, None, speed_m_s=speed, source=r.label)
        else:
            hold = 0.0 if math.isnan(p[0]) else p[0]
            acc = None if (math.isnan(p[1]) or p[1] == 0.0) else p[1]
            if not math.isfinite(hold) or (acc is not None and not math.isfinite(acc)):
                raise MissionError(f"{where}: hold (param1) or acceptance radius (param2) is not a number")
            # param4 0 is ArduPilot's "no heading" (Mission Planner writes it): a heading of north is written 360
            yaw = None if (not math.isfinite(p[3]) or (ardupilot and p[3] == 0.0)) else p[3] % 360.0
            if cmd == MAV_CMD_NAV_SPLINE_WAYPOINT:
                rd.notes.append(f"{r.label}: SPLINE_WAYPOINT flown (and written) as a straight-line waypoint")
            item = MissionItem.waypoint(pos, alt, speed_m_s=speed, acceptance_radius_m=acc, hold_s=hold,
                                        source=r.label, yaw_deg=yaw)
        emit(item)
        rd.prev_pos, rd.prev_alt = pos, alt
    for index, target, where in jumps:
        if target not in id_to_item:
            raise MissionError(f"{where}: DO_JUMP to item {target}, which is not an item of the file"
                               + (" (or only a speed change at its end)" if target in pending else ""))
        items[index] = replace(items[index], jump_to=id_to_item[target] + 1)
    if rd.terrain:
        rd.notes.insert(0, f"{len(rd.terrain)} item(s) in a terrain frame (10/11, first {rd.terrain[0]}): without "
                        "a terrain model their altitudes are flown as above home (the ground taken as flat at "
                        "home's altitude)")
    frame = MissionFrame.LOCAL if rd.frame_kind == "local" else MissionFrame.GLOBAL
    fence, rally = Geofence(), ()
    if fence_raw or rally_raw:
        at = home if home_amsl_known else None  # places items above sea level
        fence = fence_from_mavlink(fence_raw, at, f"{src}: fence")
        rally = rally_from_mavlink(rally_raw, at, f"{src}: rally")
        if frame == MissionFrame.LOCAL:
            fence, rally = fence.in_frame("local", home), convert_rally(rally, "local", home)
        rd.notes.append(f"{len(fence_raw) + len(rally_raw)} fence and rally item(s) (first {fence_labels[0]}): "
                        f"the mission's geofence ({len(fence.polygons)} polygon(s), {len(fence.circles)} circle(s)) "
                        f"and {len(rally)} rally point(s)")
    return Mission(tuple(items), home, frame, notes=tuple(rd.notes), skipped=tuple(skipped), geofence=fence,
                   rally=rally)


def _show(x: float) -> str:
    return "null (NaN)" if math.isnan(x) else f"{x:g}"


def _to_raw(mission: Mission) -> tuple[Home, list[tuple[int, int, list[float]]]]:
    """(home, [(frame, command, params[7])]) of a mission in latitude/longitude, altitudes relative to home.

    A jump's param1 is the 1-based number of its target among the written items (a WPL index,
    a .plan doJumpId): the written numbering, with its speed changes, not the mission's.
    """
    if mission.home is None:
        raise MissionError("a local mission needs a home to be written with latitudes/longitudes "
                           "(.plan, .waypoints): give one, e.g. ftground mission convert --home LAT,LON,ALT")
    m = mission.in_frame(MissionFrame.GLOBAL)
    home = m.home
    assert home is not None
    nan = math.nan
    out: list[tuple[int, int, list[float]]] = []
    first_of: list[int] = []  # the written number of each mission item's first raw item
    speed: float | None = None
    rel, mis = MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_MISSION
    for it in m.items:
        first_of.append(len(out) + 1)
        k = it.kind
        pos = it.position
        lat, lon = (pos.lat_deg, pos.lon_deg) if isinstance(pos, GlobalPosition) else (nan, nan)
        if k in (ItemKind.WAYPOINT, ItemKind.LOITER) and it.speed_m_s != speed:
            # applies to the leg to this item and the ones after
            s = SPEED_DEFAULT if it.speed_m_s is None else it.speed_m_s
            out.append((mis, MAV_CMD_DO_CHANGE_SPEED, [SPEED_TYPE_GROUND, s, -1.0, 0.0, 0.0, 0.0, 0.0]))
            speed = it.speed_m_s
        if k == ItemKind.TAKEOFF:
            assert it.alt_m is not None
            if pos is None:
                lat, lon = home.lat_deg, home.lon_deg
            out.append((rel, MAV_CMD_NAV_TAKEOFF, [it.pitch_deg, 0.0, 0.0, nan, lat, lon, it.alt_m]))
        elif k == ItemKind.WAYPOINT:
            assert it.alt_m is not None
            acc = 0.0 if it.acceptance_radius_m is None else it.acceptance_radius_m
            yaw = nan if it.yaw_deg is None else (it.yaw_deg % 360.0 or 360.0)
            out.append((rel, MAV_CMD_NAV_WAYPOINT, [it.hold_s, acc, 0.0, yaw, lat, lon, it.alt_m]))
        elif k == ItemKind.LOITER:
            assert it.alt_m is not None
            if it.hold_s is None:
                out.append((rel, MAV_CMD_NAV_LOITER_UNLIM, [0.0, 0.0, 0.0, nan, lat, lon, it.alt_m]))
            else:
                out.append((rel, MAV_CMD_NAV_LOITER_TIME, [it.hold_s, 0.0, 0.0, nan, lat, lon, it.alt_m]))
        elif k == ItemKind.DELAY:
            out.append((mis, MAV_CMD_NAV_DELAY, [it.hold_s, -1.0, -1.0, -1.0, 0.0, 0.0, 0.0]))
        elif k == ItemKind.HEADING:
            if it.yaw_deg is not None:
                if it.yaw_relative:
                    out.append((mis, MAV_CMD_CONDITION_YAW, [abs(it.yaw_deg), 0.0, -1.0 if it.yaw_deg < 0 else 1.0,
                                                             1.0, 0.0, 0.0, 0.0]))
                else:
                    out.append((mis, MAV_CMD_CONDITION_YAW, [it.yaw_deg, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
            elif pos is not None:
                alt = 0.0 if it.alt_m is None else it.alt_m
                out.append((rel, MAV_CMD_DO_SET_ROI_LOCATION, [0.0, 0.0, 0.0, 0.0, lat, lon, alt]))
            else:
                out.append((mis, MAV_CMD_DO_SET_ROI_NONE, [0.0] * 7))
        elif k == ItemKind.JUMP:
            out.append((mis, MAV_CMD_DO_JUMP, [float(it.jump_to), float(it.repeat), 0.0, 0.0, 0.0, 0.0, 0.0]))
        elif k == ItemKind.RETURN:
            out.append((mis, MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0] * 7))
        elif k == ItemKind.LAND:
            mode = PRECISION_LAND_REQUIRED if it.precision else PRECISION_LAND_DISABLED
            out.append((rel, MAV_CMD_NAV_LAND, [0.0, float(mode), 0.0, nan, lat, lon, 0.0]))
        else:  # PAYLOAD
            assert it.command is not None and it.frame is not None and it.params is not None
            out.append((it.frame, it.command, list(it.params)))
    for i, it in enumerate(m.items):
        if it.kind == ItemKind.JUMP:
            assert it.jump_to is not None
            out[first_of[i] - 1][2][0] = float(first_of[it.jump_to - 1])
    return home, out
