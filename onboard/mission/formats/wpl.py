"""``QGC WPL 110`` text files (.waypoints, .txt): read and written."""

from __future__ import annotations

import math

from onboard.mission.errors import MissionError
from onboard.mission.formats.mavitems import _from_raw, _RawItem, _to_raw
from onboard.mission.geodesy import Home
from onboard.mission.mavlink import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT
from onboard.mission.model import GlobalPosition, Mission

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
