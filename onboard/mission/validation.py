"""The limits a mission must keep (:class:`MissionLimits`) and :func:`validate`, which checks them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from onboard.mission.errors import MissionError
from onboard.mission.fence import check_geofence
from onboard.mission.model import MAX_FLOWN_ITEMS, ItemKind, Mission, describe


@dataclass(frozen=True)
class MissionLimits:
    """What :func:`validate` allows. Altitudes in m above home, distances in m horizontally from home.

    A speed above ``max_speed_m_s`` is not refused: it is flown at ``max_speed_m_s`` (as PX4 limits a
    DO_CHANGE_SPEED to its maximum), and :func:`onboard.mission.review.review` says so.
    """

    min_alt_m: float = 1.0
    max_alt_m: float = 120.0  # the open category's ceiling in the EU
    max_distance_m: float = 1000.0
    max_items: int = 100
    min_speed_m_s: float = 0.5
    max_speed_m_s: float = 12.0
    min_acceptance_m: float = 0.1
    max_acceptance_m: float = 50.0
    max_hold_s: float = 600.0
    #: items flown once the jumps are unrolled (each DO_JUMP's loop repeated)
    max_flown_items: int = MAX_FLOWN_ITEMS
    #: the first item that flies must be a take-off / the last item must be a landing
    require_takeoff: bool = False
    require_land: bool = False


_MOVES = (ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.LOITER)
_ENDS = {ItemKind.LAND: "the landing", ItemKind.RETURN: "the return to launch"}


def validate(mission: Mission, limits: MissionLimits = MissionLimits()) -> None:
    """Raise :class:`MissionError` at the first rule ``mission`` breaks; the message names the item and the range.

    Rules: at least one item and at most ``max_items``; something to fly (a take-off, a
    waypoint or a loiter); a take-off only as the first item that flies (and there if
    ``require_takeoff``); a landing or a return to launch only as the last item (and a
    landing there if ``require_land``); take-off, waypoint and loiter altitudes within
    ``min_alt_m..max_alt_m``; every position within ``max_distance_m`` of home; speeds of at
    least ``min_speed_m_s``, acceptance radii and holds, where given, within their ranges;
    jumps to an item that exists, at most ``max_flown_items``
    items flown once unrolled; rally points' altitudes within the altitude range; the
    geofence's rules (:func:`onboard.mission.fence.check_geofence`).
    """
    items = mission.items
    n = len(items)
    if n == 0:
        if not mission.geofence.is_empty or mission.rally:
            raise MissionError(f"the file holds a geofence ({len(mission.geofence.fences())} fence(s)) and "
                               f"{len(mission.rally)} rally point(s) but no mission items: a geofence or rally "
                               "file on its own is not a mission (put its items into the mission's file)")
        raise MissionError("the mission has no items")
    if n > limits.max_items:
        raise MissionError(f"the mission has {n} items, more than the limit of {limits.max_items}")
    if not any(it.kind in _MOVES for it in items):
        kinds = ", ".join(sorted({it.kind.value for it in items}))
        raise MissionError(f"the mission has nothing to fly: no take-off, waypoint or loiter (only {kinds})")
    first_flying = next(i for i, it in enumerate(items, 1) if it.kind not in (ItemKind.PAYLOAD, ItemKind.HEADING))
    for i, it in enumerate(items, 1):
        where = describe(it, i)
        if it.kind == ItemKind.TAKEOFF and i != first_flying:
            raise MissionError(f"{where}: a take-off can only be the first item that flies (item {first_flying})")
        if it.kind in _ENDS and i != n:
            more = n - i
            why = (" (landing and taking off again mid-mission is not supported: split it into two missions)"
                   if any(x.kind in _MOVES for x in items[i:]) else "")
            raise MissionError(f"{where}: {_ENDS[it.kind]} must be the last item, but {more} more item"
                               f"{'s' if more > 1 else ''} follow{'' if more > 1 else 's'} it{why}")
    if limits.require_takeoff and items[first_flying - 1].kind != ItemKind.TAKEOFF:
        raise MissionError(f"{describe(items[first_flying - 1], first_flying)}: the mission must start with a "
                           "take-off")
    if limits.require_land and items[-1].kind != ItemKind.LAND:
        raise MissionError(f"{describe(items[-1], n)}: the mission must end with a landing (at the pad)")

    def check(where: str, what: str, value: float, lo: float, hi: float, unit: str) -> None:
        if not lo <= value <= hi:
            side = "above" if value > hi else "below"
            raise MissionError(f"{where}: {what} {value:g} {unit} is {side} the limit (allowed {lo:g}..{hi:g} {unit})")

    for i, it in enumerate(items, 1):
        where = describe(it, i)
        if it.alt_m is not None and it.kind in _MOVES:
            check(where, "altitude", it.alt_m, limits.min_alt_m, limits.max_alt_m, "m above home")
        if it.position is not None and it.kind != ItemKind.HEADING:
            d = math.hypot(*mission.local_ne_m(it))
            if d > limits.max_distance_m:
                raise MissionError(f"{where}: {d:.0f} m from home, more than the limit of {limits.max_distance_m:g} m")
        if it.speed_m_s is not None:
            check(where, "speed", it.speed_m_s, limits.min_speed_m_s, math.inf, "m/s")
        if it.acceptance_radius_m is not None:
            check(where, "acceptance radius", it.acceptance_radius_m, limits.min_acceptance_m,
                  limits.max_acceptance_m, "m")
        if it.kind in (ItemKind.WAYPOINT, ItemKind.LOITER, ItemKind.DELAY) and it.hold_s is not None:
            check(where, "hold", it.hold_s, 0.0, limits.max_hold_s, "s")
    mission.unrolled(limits.max_flown_items)  # jumps: targets exist, the unrolled mission within the limit
    for k, r in enumerate(mission.rally, 1):
        check(f"rally point {k}", "altitude", r.alt_m, limits.min_alt_m, limits.max_alt_m, "m above home")
    check_geofence(mission)  # fences simple; home, items, legs, rally points inside (onboard.mission.fence)
