"""MAVLink mission items <-> :class:`Mission`, shared by the .plan and the QGC WPL 110 formats."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from onboard.mission.errors import MissionError
from onboard.mission.geodesy import Home
from onboard.mission.mavlink import (
    _COMMANDS,
    _GLOBAL_FRAMES,
    _KNOWN_UNSUPPORTED,
    _SUPPORTED,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_MISSION,
    PRECISION_LAND_DISABLED,
    PRECISION_LAND_OPPORTUNISTIC,
    PRECISION_LAND_REQUIRED,
    SPEED_DEFAULT,
    SPEED_NO_CHANGE,
    SPEED_TYPE_GROUND,
)
from onboard.mission.model import GlobalPosition, ItemKind, LocalPosition, Mission, MissionFrame, MissionItem, Position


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
