"""The flight plan the core flies: take-off, a hold, waypoints, and the end: the landing, a return to launch, a hold.

A plan comes from a mission file (:func:`plan_from_mission`) or from a lockstep scenario
(:mod:`onboard.sim.scenarios`, whose scenarios carry the same fields). :func:`plan_legs` turns it
into the legs the mission progress steps through; :func:`return_legs` are the legs home from
anywhere (a RETURN_TO_LAUNCH item, a mission that ends by returning, a fence breach).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the ends a plan may have: land at ``land_ne_m``; return home (``land_ne_m``) and land; hold at the last point
PLAN_ENDS = ("land", "return", "hold")


@dataclass(frozen=True)
class Waypoint:
    """A point to fly to (NED, m), at up to ``speed_m_s``, reached within ``acceptance_radius_m``, then held
    ``hold_s`` (inf: until the operator); flown with heading ``yaw_deg`` (deg from north; relative to the
    heading the vehicle has when the leg starts if ``yaw_relative``; ``None``: keep the heading)."""

    pos_ned_m: tuple[float, float, float]
    speed_m_s: float = 5.0
    acceptance_radius_m: float = 1.0
    hold_s: float = 1.0
    yaw_deg: float | None = None
    yaw_relative: bool = False


@dataclass(frozen=True)
class FlightPlan:
    """Climb to ``takeoff_alt_m`` (m above the take-off point), hold ``hold_after_takeoff_s``, fly the
    waypoints, then the ``end``: ``land`` above ``land_ne_m`` (north, east, m) and land there, on the pad
    by vision when ``precision_landing``; ``return`` climb to at least ``return_alt_m`` above home, fly
    above ``land_ne_m`` (home), descend to ``return_descend_alt_m`` and land there the same way; ``hold``
    at the last point until the operator commands."""

    takeoff_alt_m: float
    hold_after_takeoff_s: float = 2.0
    waypoints: tuple[Waypoint, ...] = ()
    land_ne_m: tuple[float, float] = (0.0, 0.0)
    precision_landing: bool = False
    end: str = "land"
    return_alt_m: float = 10.0
    return_descend_alt_m: float = 6.0
    #: payload items for the flight computer, in order: (waypoints flown before it, MAVLink command, frame,
    #: 7 params), as :attr:`onboard.mission.LocalPlan.payload`; handed over with the waypoints (``fc_mission``)
    payload: tuple[tuple[int, int, int, tuple[float, ...]], ...] = ()

    def __post_init__(self) -> None:
        if self.end not in PLAN_ENDS:
            raise ValueError(f"a plan's end is one of {', '.join(PLAN_ENDS)}, not {self.end!r}")

    @classmethod
    def of(cls, scenario) -> "FlightPlan":
        """The plan of anything with the same fields (a lockstep scenario)."""
        return cls(scenario.takeoff_alt_m, scenario.hold_after_takeoff_s, tuple(scenario.waypoints),
                   tuple(scenario.land_ne_m), scenario.precision_landing, scenario.end, scenario.return_alt_m,
                   scenario.return_descend_alt_m)


@dataclass(frozen=True)
class Leg:
    """One leg of the flight: ``kind`` takeoff / hold / waypoint / to_land / return_climb / return /
    return_descend, its target (NED, m) and waypoint."""

    kind: str
    target: np.ndarray
    waypoint: Waypoint | None

    @property
    def speed_m_s(self) -> float | None:
        return self.waypoint.speed_m_s if self.waypoint else None

    @property
    def radius_m(self) -> float:
        return self.waypoint.acceptance_radius_m if self.waypoint else 0.3

    @property
    def hold_s(self) -> float:
        return self.waypoint.hold_s if self.waypoint else 1.0


def return_legs(plan: FlightPlan, here: np.ndarray) -> list[Leg]:
    """The legs home from ``here`` (NED, m): up to at least ``return_alt_m``, above ``land_ne_m``, down to
    ``return_descend_alt_m`` (each only where it moves the vehicle)."""
    legs = []
    alt = max(-float(here[2]), plan.return_alt_m)
    climb = np.array([here[0], here[1], -alt])
    if abs(climb[2] - here[2]) > 0.3:
        legs.append(Leg("return_climb", climb, None))
    above = np.array([plan.land_ne_m[0], plan.land_ne_m[1], -alt])
    if np.linalg.norm(above[:2] - climb[:2]) > 0.5:
        legs.append(Leg("return", above, None))
    if alt > plan.return_descend_alt_m + 0.3:
        legs.append(Leg("return_descend", np.array([above[0], above[1], -plan.return_descend_alt_m]), None))
    return legs


def plan_legs(plan: FlightPlan, start: np.ndarray) -> list[Leg]:
    """The legs of ``plan`` flown from ``start`` (NED, m): take-off above it, hold, waypoints, then to the land
    point (end ``land``), home (end ``return``) or nothing more (end ``hold``)."""
    climb = np.array([start[0], start[1], -plan.takeoff_alt_m])
    legs = [Leg("takeoff", climb, None), Leg("hold", climb, None)]
    for wp in plan.waypoints:
        legs.append(Leg("waypoint", np.array(wp.pos_ned_m, dtype=float), wp))
    last = legs[-1].target
    if plan.end == "return":
        legs.extend(return_legs(plan, last))
    elif plan.end == "land":
        land_above = np.array([plan.land_ne_m[0], plan.land_ne_m[1], last[2]])
        if np.linalg.norm(land_above[:2] - last[:2]) > 0.5:
            legs.append(Leg("to_land", land_above, None))
    return legs


def plan_from_mission(mission, end_action: str = "hold", return_alt_m: float = 10.0,
                      return_descend_alt_m: float = 6.0) -> FlightPlan:
    """The plan of a mission (:class:`onboard.mission.Mission`, flown as :meth:`~onboard.mission.Mission.to_local`
    says); a precision landing lands on the pad at its land point; ``end_action`` is what a mission without a
    landing or a return does at its end (the ``landing.mission_end`` parameter), the return altitudes are
    ``landing.rtl_alt_m`` and ``landing.rtl_descend_alt_m``."""
    local = mission.to_local(end_action=end_action)
    wps = tuple(Waypoint((w.north_m, w.east_m, w.down_m), w.speed_m_s, w.acceptance_radius_m, w.hold_s,
                         w.yaw_deg, w.yaw_relative)
                for w in local.waypoints)
    return FlightPlan(local.takeoff_alt_m, 1.0, wps, tuple(local.land_ne_m), local.precision_landing, local.end,
                      return_alt_m, return_descend_alt_m, local.payload)


def heading_error_rad(yaw_rad: float, target_rad: float) -> float:
    """|yaw - target| wrapped to 0..pi (rad)."""
    return abs((yaw_rad - target_rad + math.pi) % (2.0 * math.pi) - math.pi)
