"""``QGC WPL 110`` text files (.waypoints, .txt): read and written."""

from __future__ import annotations

import math

from onboard.mission.errors import MissionError
from onboard.mission.fence import fence_to_mavlink, rally_to_mavlink
from onboard.mission.formats.mavitems import _from_raw, _RawItem, _to_raw
from onboard.mission.geodesy import Home
from onboard.mission.mavlink import (_GLOBAL_FRAMES, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT,
                                     command_name)
from onboard.mission.model import GlobalPosition, Mission, check_item_count

WPL_HEADER = "QGC WPL 110"


def mission_from_wpl(text: str, src: str = "waypoints") -> Mission:
    """A mission from a ``QGC WPL 110`` file (MAVProxy, Mission Planner, QGC's old text format).

    After the header line, one item a line, 12 fields separated by tabs (any white
    space is accepted): index, current, frame, command, param1..param4, x/latitude,
    y/longitude, z/altitude, autocontinue. Line 0 is home when it is a WAYPOINT (16):
    in frame 0 or 5 its altitude is above sea level; in another frame (3, relative to
    home) home's altitude above sea level is unknown, and so is it without a home line,
    or with a home of 0, 0 (ArduPilot's "not set"): then items above sea level cannot be
    placed and are refused. A line 0 that is another command (a TAKEOFF, as MAVSDK's
    Mission Planner sample has) is the mission's first item, not home; home is then the
    first latitude/longitude of the file. The items are read with ArduPilot's conventions
    (:mod:`onboard.mission.formats.mavitems`); each choice made is a note of the mission. Fence and rally items
    (5000-5004, 5100: MAVProxy's ``fence save`` / ``rally save`` files, or among the mission's) become the
    mission's geofence and rally points; a file of only those is a mission without items, which validate refuses.
    """
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1) if line.strip()]
    if not lines or not lines[0][1].strip().startswith("QGC WPL"):
        raise MissionError(f"{src}: not a waypoint file: the first line is not '{WPL_HEADER}'")
    if lines[0][1].split() != WPL_HEADER.split():
        raise MissionError(f"{src}: '{lines[0][1].strip()}' is not supported (only '{WPL_HEADER}')")
    check_item_count(len(lines) - 1, src)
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
        raise MissionError(f"{src}: no items after the header")
    for expect, (n, ints, _) in enumerate(rows):
        if ints[0] != expect:
            raise MissionError(f"{src}: line {n} has index {ints[0]}, expected {expect}")
    notes: list[str] = []
    n, ints, p = rows[0]
    home: Home | None = None
    amsl = False
    if ints[3] == MAV_CMD_NAV_WAYPOINT:
        items = rows[1:]
        if not all(math.isfinite(x) for x in p[4:7]):
            raise MissionError(f"{src}: line {n}: home position is not a number")
        if p[4] == 0.0 and p[5] == 0.0:
            notes.append("home line at latitude/longitude 0, 0 (ArduPilot: not set): home is the first position "
                         "of the file")
        else:
            try:
                GlobalPosition(p[4], p[5])
            except MissionError as exc:
                raise MissionError(f"{src}: line {n}: home: {exc}") from None
            amsl = ints[2] in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT)
            home = Home(p[4], p[5], p[6] if amsl else 0.0)
            if not amsl:
                notes.append(f"home line in frame {ints[2]}, not above sea level: home's altitude above sea level "
                             "is unknown")
    else:
        items = rows
        notes.append(f"line {n} (index 0) is {command_name(ints[3])}, not a home position: it is the mission's "
                     "first item, and home is the first position of the file")
    if home is None:
        first = next(((q[4], q[5]) for _, i2, q in items if i2[2] in _GLOBAL_FRAMES
                      and math.isfinite(q[4]) and math.isfinite(q[5]) and (q[4], q[5]) != (0.0, 0.0)), (0.0, 0.0))
        try:
            GlobalPosition(*first)
        except MissionError as exc:
            raise MissionError(f"{src}: home from the first position: {exc}") from None
        home = Home(first[0], first[1], 0.0)
    raw = [_RawItem(f"waypoints index {i2[0]}", i2[2], i2[3], params, i2[4] != 0, jump_id=i2[0])
           for _, i2, params in items]
    return _from_raw(raw, home, src, ardupilot=True, home_amsl_known=amsl, notes=notes)


def mission_to_wpl(mission: Mission) -> str:
    """``QGC WPL 110`` text: home as index 0 (frame 0, AMSL), then the items of :func:`mission_to_plan` in frame 3,
    then the geofence's items (5001-5004 in frame 0, the return point 5000 in frame 3) and the rally points (5100,
    frame 3), as the MAVLink fence and rally lists carry them (:func:`onboard.mission.fence.fence_to_mavlink`).
    This reader takes them back; a ground station that uploads the whole file as one mission list would send
    them as mission items (MAVProxy: ``fence load`` and ``rally load`` take files of those items only)."""
    home, raw = _to_raw(mission)
    if not mission.geofence.is_empty or mission.rally:
        g = mission.in_frame("global")
        for f in [*fence_to_mavlink(g.geofence), *rally_to_mavlink(g.rally)]:
            raw.append((f.frame, f.command, [f.param1, f.param2, f.param3, f.param4, f.lat_deg, f.lon_deg, f.alt_m]))

    def num(x: float) -> str:
        return "nan" if math.isnan(x) else repr(float(x))

    lines = [WPL_HEADER,
             "\t".join(["0", "1", str(MAV_FRAME_GLOBAL), str(MAV_CMD_NAV_WAYPOINT), "0", "0", "0", "0",
                        num(home.lat_deg), num(home.lon_deg), num(home.alt_amsl_m), "1"])]
    for k, (frame, cmd, params) in enumerate(raw, 1):
        lines.append("\t".join([str(k), "0", str(frame), str(cmd), *(num(x) for x in params), "1"]))
    return "\n".join(lines) + "\n"
