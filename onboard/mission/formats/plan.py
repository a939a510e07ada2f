"""QGroundControl ``.plan`` files (JSON): read and written."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

from onboard.mission.errors import MissionError
from onboard.mission.fence import (Geofence, convert_rally, geofence_from_plan, geofence_to_plan, rally_from_plan,
                                   rally_to_plan)
from onboard.mission.formats.mavitems import _from_raw, _RawItem, _to_raw
from onboard.mission.geodesy import Home
from onboard.mission.mavlink import MAV_FRAME_MISSION
from onboard.mission.model import DEFAULT_SPEED_M_S, GlobalPosition, Mission, MissionFrame, check_item_count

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
    ``items``: ``SimpleItem`` with ``command``, ``frame`` 3 (2 for items without a position),
    ``params`` (7, NaN as null), ``autoContinue`` true, ``doJumpId`` 1, 2, ..., and for
    items with a position ``Altitude``, ``AltitudeMode`` 1, ``AMSLAltAboveTerrain`` null.
    Take-off: params [pitch, 0, 0, NaN, lat, lon (home's unless it has its own), alt];
    waypoint: [hold s, acceptance m (0 = vehicle default), 0, yaw (NaN: keep), lat, lon,
    alt]; LOITER_TIME [s, 0, 0, NaN, lat, lon, alt], LOITER_UNLIM; NAV_DELAY [s, -1, -1, -1];
    CONDITION_YAW [deg, 0, direction, relative]; DO_SET_ROI_LOCATION [0, 0, 0, 0, lat, lon,
    alt], DO_SET_ROI_NONE; DO_JUMP [doJumpId of the target, repeats]; RETURN_TO_LAUNCH;
    payload items as they were read; a waypoint or loiter whose
    speed differs from the one before is preceded by DO_CHANGE_SPEED [1 (ground
    speed), m/s (-2 = back to the vehicle's default), -1, 0, 0, 0, 0]; land: [0, 2
    (required precision landing) or 0, 0, NaN, lat, lon, 0]. ``geoFence`` (the mission's
    ``polygons`` and ``circles``, ``version`` 2) and ``rallyPoints`` (``points``, ``version`` 2),
    as :func:`onboard.mission.fence.geofence_to_plan` / ``rally_to_plan`` write them, are always
    written, empty when the mission has none: MAVSDK's importer rejects a plan without them.
    """
    home, raw = _to_raw(mission)
    fenced = mission.in_frame(MissionFrame.GLOBAL)
    items = []
    for k, (frame, cmd, params) in enumerate(raw, 1):
        item: dict[str, Any] = {"autoContinue": True, "command": cmd, "doJumpId": k, "frame": frame,
                                "params": [None if math.isnan(x) else x for x in params], "type": "SimpleItem"}
        if frame != MAV_FRAME_MISSION:  # an item with a position
            item.update({"AMSLAltAboveTerrain": None, "Altitude": params[6],
                         "AltitudeMode": PLAN_ALTITUDE_MODE_RELATIVE})
        items.append(item)
    return {
        "fileType": "Plan",
        "geoFence": geofence_to_plan(fenced.geofence),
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
        "rallyPoints": rally_to_plan(fenced.rally),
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
    and pass radius (param3) are ignored; the commands are read as
    :mod:`onboard.mission.formats.mavitems` says (a DO_JUMP names its target by ``doJumpId``). A
    LAND's param2 1 (opportunistic precision landing) reads as a precision landing, like 2.
    ``geoFence`` and ``rallyPoints`` become the mission's geofence and rally points
    (:func:`onboard.mission.fence.geofence_from_plan`, ``rally_from_plan``); either may be missing.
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
    try:
        fence, rally = geofence_from_plan(obj.get("geoFence")), rally_from_plan(obj.get("rallyPoints"))
    except MissionError as exc:
        raise bad(str(exc)) from None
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
    check_item_count(len(items), src)
    raw = []
    for k, it in enumerate(items, 1):
        label = f"plan item {k}"
        if not isinstance(it, dict):
            raise bad(f"{label} is a {_json_type(it)}, not an object")
        kind = it.get("type")
        if kind == "ComplexItem":
            what = it.get("complexItemType", "complex item")
            raise bad(f"{label} is a ComplexItem ({what}) that QGroundControl has not expanded: survey and "
                      "structure-scan patterns are not flown here; in QGroundControl, replace it with waypoints")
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
        jump_id = it.get("doJumpId", k)
        if isinstance(jump_id, bool) or not isinstance(jump_id, int):
            raise bad(f"{label}: 'doJumpId' is {jump_id!r}, not an integer")
        raw.append(_RawItem(label, frame, cmd, tuple(values), auto, jump_id=jump_id))
    m = _from_raw(raw, home, src)
    try:
        fence, rally = fence.in_frame(m.frame.value, home), convert_rally(rally, m.frame.value, home)
        if not m.geofence.is_empty or m.rally:  # fence or rally items among the mission's: with the sections'
            fence = Geofence(m.geofence.polygons + fence.polygons, m.geofence.circles + fence.circles,
                             m.geofence.return_point or fence.return_point)
            rally = m.rally + rally
        return replace(m, geofence=fence, rally=rally)
    except MissionError as exc:
        raise bad(str(exc)) from None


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
    except RecursionError:
        raise MissionError(f"{src}: nested too deeply to be a .plan file") from None
    return mission_from_plan(obj, src)
