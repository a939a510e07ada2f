"""The project's YAML mission files (.yaml, .yml): read and written."""

from __future__ import annotations

from typing import Any

import yaml

from onboard.files import InputFileError, load_yaml
from onboard.mission.errors import MissionError
from onboard.mission.fence import YAML_HEADER as FENCE_YAML_HEADER
from onboard.mission.fence import geofence_from_yaml, geofence_to_yaml_lines
from onboard.mission.geodesy import Home
from onboard.mission.model import (
    MAX_FILE_ITEMS,
    GlobalPosition,
    check_item_count,
    ItemKind,
    LocalPosition,
    Mission,
    MissionFrame,
    MissionItem,
    Position,
    describe,
    _number,
)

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
    """The readable YAML list (see the module doc and :data:`YAML_HEADER`); round-trips exactly.

    It holds take-off, waypoint and land items; a mission with more (loiters, headings, jumps, a
    return, payload items, a take-off position or a waypoint heading) is refused rather than
    written without them: write it as .plan or .waypoints.
    """
    for i, it in enumerate(mission.items, 1):
        extra = it.kind not in _YAML_KEYS or it.yaw_deg is not None or (
            it.kind == ItemKind.TAKEOFF and (it.position is not None or it.pitch_deg != 0.0))
        if extra:
            what = "a take-off position or param1" if it.kind == ItemKind.TAKEOFF else (
                "a heading" if it.kind == ItemKind.WAYPOINT else f"a {it.kind.value} item")
            raise MissionError(f"{describe(it, i)}: the project's YAML holds take-off, waypoint and land items, not "
                               f"{what}: write the mission as .plan or .waypoints")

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
    fence_lines = geofence_to_yaml_lines(mission.geofence, mission.rally, flow)
    if fence_lines:
        lines[1:1] = FENCE_YAML_HEADER.rstrip("\n").splitlines()
    return "\n".join(lines + fence_lines) + "\n"


#: the largest YAML mission text: far above MAX_FILE_ITEMS items of the project's YAML (about 60 bytes each)
MAX_YAML_CHARS = 256 * 1024


def mission_from_yaml(text: str, src: str = "yaml") -> Mission:
    """A mission from the readable YAML list. Unknown keys are refused (a typo would otherwise vanish).

    ``frame`` defaults to ``local``; ``precision`` of a landing defaults to true, ``hold_s`` to 0.
    """
    def bad(msg: str) -> MissionError:
        return MissionError(f"{src}: {msg}")

    if len(text) > MAX_YAML_CHARS:  # YAML is built in Python, about 10 s per MB: bounded before it starts
        raise bad(f"{len(text) // 1024} KiB of YAML, more than a mission file holds ({MAX_YAML_CHARS // 1024} KiB for "
                  f"{MAX_FILE_ITEMS} items); refused before reading")
    try:
        doc = load_yaml(text, src, "mission file")  # the project's one YAML rule: a key twice, nesting too deep
    except InputFileError as exc:
        raise MissionError(str(exc)) from None
    if not isinstance(doc, dict):
        raise bad(f"not a mission: the top level is {type(doc).__name__}, not a mapping with 'items'")
    extra = set(doc) - {"home", "frame", "items", "geofence", "rally"}
    if extra:
        raise bad(f"unknown key(s) {', '.join(sorted(map(str, extra)))} (known: home, frame, items, geofence, rally)")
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
    check_item_count(len(items_doc), src)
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
        fence, rally = geofence_from_yaml(doc.get("geofence"), doc.get("rally"), frame)
        return Mission(tuple(items), home, frame, geofence=fence, rally=rally)
    except MissionError as exc:
        raise bad(str(exc)) from None
