"""What a mission will do, item by item: :func:`review`, the content of ``ftground mission validate``.

Four lists: what is **flown** (each item that moves the vehicle or sets how it flies, in words),
what is **passed through** (payload items: kept, written back to every file, listed, and uploaded to
the flight computer in their place among the waypoints when it flies the mission, which a note says), what
was **skipped** and why, and the **notes** (conventions applied while reading the
file, a terrain frame flown as relative to home, speeds above the vehicle's maximum), and how the
mission **ends** (its landing, its return to launch, or, without either, the ``end_action``
parameter: hold, return or land), and its **geofence** and **rally points** in words. Pure: no files, no
printing.
"""

from __future__ import annotations

import math
from typing import Any

from onboard.mission.fence import FencePolygon
from onboard.mission.mavlink import command_name
from onboard.mission.model import ItemKind, Mission, MissionItem
from onboard.mission.validation import MissionLimits

#: where the end action of a mission without a landing comes from (the flight core's parameter)
END_PARAMETER = "landing.mission_end"


def _where(mission: Mission, it: MissionItem) -> str:
    n, e = mission.local_ne_m(it)
    return f"{n:.1f} m north, {e:.1f} m east of home"


def _speed(it: MissionItem, limits: MissionLimits) -> str:
    if it.speed_m_s is None:
        return ""
    if it.speed_m_s > limits.max_speed_m_s:
        return f", at {limits.max_speed_m_s:g} m/s (the file asks {it.speed_m_s:g})"
    return f", at {it.speed_m_s:g} m/s"


def describe_item(mission: Mission, it: MissionItem, limits: MissionLimits = MissionLimits()) -> str:
    """One item in words: "fly to 20.0 m north, 0.0 m east of home at 10 m, at 5 m/s, hold 1 s"."""
    k = it.kind
    if k == ItemKind.TAKEOFF:
        text = f"take off to {it.alt_m:g} m above home"
        if it.position is not None:
            text += f", then fly to the take-off position ({_where(mission, it)})"
        return text
    if k == ItemKind.WAYPOINT:
        text = f"fly to {_where(mission, it)} at {it.alt_m:g} m{_speed(it, limits)}"
        if it.hold_s:
            text += f", hold {it.hold_s:g} s"
        if it.yaw_deg is not None:
            text += f", heading {it.yaw_deg:g} deg"
        return text
    if k == ItemKind.LOITER:
        hold = "until the operator commands (LOITER_UNLIM)" if it.hold_s is None else f"{it.hold_s:g} s"
        return f"fly to {_where(mission, it)} at {it.alt_m:g} m{_speed(it, limits)} and hold {hold}"
    if k == ItemKind.DELAY:
        return f"hold {it.hold_s:g} s where the vehicle is"
    if k == ItemKind.HEADING:
        if it.yaw_deg is not None:
            if it.yaw_relative:
                side = "right (clockwise)" if it.yaw_deg >= 0 else "left (counter-clockwise)"
                return f"turn {abs(it.yaw_deg):g} deg {side}, then keep that heading"
            return f"turn to heading {it.yaw_deg:g} deg (0 north, 90 east) and keep it"
        if it.position is not None:
            return f"face {_where(mission, it)} from each point after this (region of interest)"
        return "stop facing a point: keep the heading"
    if k == ItemKind.JUMP:
        return f"go back to item {it.jump_to}, {it.repeat} more time{'s' if it.repeat != 1 else ''}"
    if k == ItemKind.RETURN:
        return ("return to launch: climb to at least landing.rtl_alt_m, fly home, descend to "
                "landing.rtl_descend_alt_m, land on the pad at home by vision (a plain landing without a camera)")
    if k == ItemKind.LAND:
        how = "on the pad by vision (precision landing)" if it.precision else "a plain landing"
        return f"land at {_where(mission, it)}: {how}"
    return f"{command_name(it.command or 0)}: for the flight computer"


def review(mission: Mission, limits: MissionLimits = MissionLimits(), end_action: str = "hold") -> dict[str, Any]:
    """What ``mission`` will do (the module doc), as a JSON-able dict; call :func:`validate` first.

    Keys: ``flown`` and ``passed_through`` (lists of ``{"item", "kind" or "command", "what"}``),
    ``skipped`` and ``notes`` (sentences), ``end`` (``{"action", "by", "what"}``), ``flown_items``
    (the number of items flown once the jumps are unrolled, payload items not counted),
    ``loops`` (the jumps), ``geofence`` and ``rally`` (:func:`review_geofence`).
    """
    flown, passed, loops = [], [], []
    notes = list(mission.notes)
    for i, it in enumerate(mission.items, 1):
        src = {"item": i, "source": it.source}
        if it.kind == ItemKind.PAYLOAD:
            passed.append({**src, "command": it.command, "name": command_name(it.command or 0),
                           "params": [None if math.isnan(x) else x for x in it.params or ()],
                           "what": describe_item(mission, it, limits)})
            continue
        if it.kind == ItemKind.JUMP:
            loops.append({**src, "to": it.jump_to, "repeat": it.repeat})
        flown.append({**src, "kind": it.kind.value, "what": describe_item(mission, it, limits)})
        if it.yaw_deg is not None and abs(it.yaw_deg) >= 360.0:
            notes.append(f"item {i}: a {'turn' if it.yaw_relative else 'heading'} of {it.yaw_deg:g} deg is flown as "
                         f"{it.yaw_deg % 360.0 if it.yaw_deg > 0 else -(-it.yaw_deg % 360.0):g} deg (whole turns left out)")
        if it.speed_m_s is not None and it.speed_m_s > limits.max_speed_m_s:
            notes.append(f"item {i}: speed {it.speed_m_s:g} m/s is above this vehicle's {limits.max_speed_m_s:g} "
                         f"m/s: flown at {limits.max_speed_m_s:g} m/s")
    skipped = list(mission.skipped)
    if passed:
        notes.append(f"{len(passed)} payload item(s) go to the flight computer with the waypoints, in their place, "
                     "and it carries them out in order when it flies the mission (onboard run --fc-mission); a "
                     "mission flown by the companion with offboard setpoints (the default) does not send them")
    unrolled = [it for _, it in mission.unrolled(limits.max_flown_items) if it.kind != ItemKind.PAYLOAD]
    if loops:
        notes.append(f"the jumps unrolled: {len(unrolled)} items flown (at most {limits.max_flown_items}; a jump "
                     "repeats at most 100 times)")
    last = mission.items[-1]
    n = len(mission.items)
    if last.kind == ItemKind.LAND:
        end = {"action": "land", "by": f"item {n}", "what": describe_item(mission, last, limits)}
    elif last.kind == ItemKind.RETURN:
        end = {"action": "return", "by": f"item {n}", "what": describe_item(mission, last, limits)}
    else:
        what = {"hold": "hold at the last point until the operator commands (land, return, abort)",
                "return": "return to launch and land at home (as RETURN_TO_LAUNCH)",
                "land": "a plain landing below the last point"}[end_action]
        end = {"action": end_action, "by": f"{END_PARAMETER} = {end_action} (the mission has no landing)",
               "what": what}
    fence, rally = review_geofence(mission)
    return {"flown": flown, "passed_through": passed, "skipped": skipped, "notes": notes, "end": end,
            "flown_items": len(unrolled), "loops": loops, "geofence": fence, "rally": rally}


def review_geofence(mission: Mission) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The mission's fences (``{"fence", "what"}``: "inclusion polygon 1", its vertices or centre and radius, in
    m from home; the return point last) and rally points (``{"rally", "what"}``), in words."""
    if mission.geofence.is_empty and not mission.rally:
        return [], []
    local = mission.in_frame("local") if mission.home is not None else mission
    if local.frame.value != "local":
        return [], []

    def at(p) -> str:
        return f"{p.north_m:.1f} m north, {p.east_m:.1f} m east"

    fences: list[dict[str, Any]] = []
    for name, f in local.geofence.fences():
        if isinstance(f, FencePolygon):
            what = f"{len(f.vertices)} vertices: " + "; ".join(at(v) for v in f.vertices)
        else:
            what = f"centre {at(f.center)}, radius {f.radius_m:g} m"
        fences.append({"fence": name, "inclusion": f.inclusion, "what": what})
    rp = local.geofence.return_point
    if rp is not None:
        fences.append({"fence": "return point", "inclusion": None,
                       "what": f"{at(rp.position)} at {rp.alt_m:g} m (kept for the flight computer; a return goes "
                               "home or to a rally point)"})
    rally = [{"rally": i, "what": f"{at(r.position)} at {r.alt_m:g} m above home"}
             for i, r in enumerate(local.rally, 1)]
    return fences, rally
