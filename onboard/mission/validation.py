"""The limits a mission must keep (:class:`MissionLimits`) and :func:`validate`, which checks them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from onboard.mission.errors import MissionError
from onboard.mission.model import ItemKind, Mission, describe


@dataclass(frozen=True)
class MissionLimits:
    """What :func:`validate` allows. Altitudes in m above home, distances in m horizontally from home."""

    min_alt_m: float = 1.0
    max_alt_m: float = 120.0  # the open category's ceiling in the EU
    max_distance_m: float = 1000.0
    max_items: int = 100
    min_speed_m_s: float = 0.5
    max_speed_m_s: float = 12.0
    min_acceptance_m: float = 0.1
    max_acceptance_m: float = 50.0
    max_hold_s: float = 600.0
    #: item 1 must be a take-off / the last item must be a landing (what Mission.to_local needs)
    require_takeoff: bool = True
    require_land: bool = True


def validate(mission: Mission, limits: MissionLimits = MissionLimits()) -> None:
    """Raise :class:`MissionError` at the first rule ``mission`` breaks; the message names the item and the range.

    Rules: at least one item and at most ``max_items``; a take-off only as item 1
    (and there if ``require_takeoff``); a landing only as the last item (and there if
    ``require_land``); take-off and waypoint altitudes within ``min_alt_m..max_alt_m``;
    every position within ``max_distance_m`` of home; speeds, acceptance radii and
    holds, where given, within their ranges.
    """
    items = mission.items
    n = len(items)
    if n == 0:
        raise MissionError("the mission has no items")
    if n > limits.max_items:
        raise MissionError(f"the mission has {n} items, more than the limit of {limits.max_items}")
    for i, it in enumerate(items, 1):
        where = describe(it, i)
        if it.kind == ItemKind.TAKEOFF and i != 1:
            raise MissionError(f"{where}: a take-off can only be item 1")
        if it.kind == ItemKind.LAND and i != n:
            more = n - i
            raise MissionError(f"{where}: the landing must be the last item, but {more} more item"
                               f"{'s' if more > 1 else ''} follow{'' if more > 1 else 's'} it")
    if limits.require_takeoff and items[0].kind != ItemKind.TAKEOFF:
        raise MissionError(f"{describe(items[0], 1)}: the mission must start with a take-off")
    if limits.require_land and items[-1].kind != ItemKind.LAND:
        raise MissionError(f"{describe(items[-1], n)}: the mission must end with a landing (at the pad)")

    def check(where: str, what: str, value: float, lo: float, hi: float, unit: str) -> None:
        if not lo <= value <= hi:
            side = "above" if value > hi else "below"
            raise MissionError(f"{where}: {what} {value:g} {unit} is {side} the limit (allowed {lo:g}..{hi:g} {unit})")

    for i, it in enumerate(items, 1):
        where = describe(it, i)
        if it.alt_m is not None:
            check(where, "altitude", it.alt_m, limits.min_alt_m, limits.max_alt_m, "m above home")
        if it.position is not None:
            d = math.hypot(*mission.local_ne_m(it))
            if d > limits.max_distance_m:
                raise MissionError(f"{where}: {d:.0f} m from home, more than the limit of {limits.max_distance_m:g} m")
        if it.speed_m_s is not None:
            check(where, "speed", it.speed_m_s, limits.min_speed_m_s, limits.max_speed_m_s, "m/s")
        if it.acceptance_radius_m is not None:
            check(where, "acceptance radius", it.acceptance_radius_m, limits.min_acceptance_m,
                  limits.max_acceptance_m, "m")
        if it.kind == ItemKind.WAYPOINT:
            check(where, "hold", it.hold_s, 0.0, limits.max_hold_s, "s")
