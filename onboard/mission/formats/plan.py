"""QGroundControl ``.plan`` files (JSON): read and written."""

from __future__ import annotations

import json
import math
from typing import Any

from onboard.mission.errors import MissionError
from onboard.mission.formats.mavitems import _from_raw, _RawItem, _to_raw
from onboard.mission.geodesy import Home
from onboard.mission.mavlink import MAV_CMD_DO_CHANGE_SPEED
from onboard.mission.model import DEFAULT_SPEED_M_S, GlobalPosition, Mission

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
