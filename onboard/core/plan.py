"""The flight plan the core flies: take-off, a hold, waypoints, the point above the landing, the landing.

A plan comes from a mission file (:func:`plan_from_mission`) or from a lockstep scenario
(:mod:`onboard.sim.scenarios`, whose scenarios carry the same fields). :func:`plan_legs` turns it
into the legs the mission progress steps through.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Waypoint:
    """A point to fly to (NED, m), at up to ``speed_m_s``, reached within ``acceptance_radius_m``, then held."""

    pos_ned_m: tuple[float, float, float]
    speed_m_s: float = 5.0
    acceptance_radius_m: float = 1.0
    hold_s: float = 1.0


@dataclass(frozen=True)
class FlightPlan:
    """Climb to ``takeoff_alt_m`` (m above the take-off point), hold ``hold_after_takeoff_s``, fly the
    waypoints, go above ``land_ne_m`` (north, east, m) and land there: on the pad by vision when
    ``precision_landing``."""

    takeoff_alt_m: float
    hold_after_takeoff_s: float = 2.0
    waypoints: tuple[Waypoint, ...] = ()
    land_ne_m: tuple[float, float] = (0.0, 0.0)
    precision_landing: bool = False

    @classmethod
    def of(cls, scenario) -> "FlightPlan":
        """The plan of anything with the same fields (a lockstep scenario)."""
        return cls(scenario.takeoff_alt_m, scenario.hold_after_takeoff_s, tuple(scenario.waypoints),
                   tuple(scenario.land_ne_m), scenario.precision_landing)


@dataclass(frozen=True)
class Leg:
    """One leg of the flight: ``kind`` takeoff / hold / waypoint / to_land, its target (NED, m) and waypoint."""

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


def plan_legs(plan: FlightPlan, start: np.ndarray) -> list[Leg]:
    """The legs of ``plan`` flown from ``start`` (NED, m): take-off above it, hold, waypoints, to the land point."""
    climb = np.array([start[0], start[1], -plan.takeoff_alt_m])
    legs = [Leg("takeoff", climb, None), Leg("hold", climb, None)]
    for wp in plan.waypoints:
        legs.append(Leg("waypoint", np.array(wp.pos_ned_m, dtype=float), wp))
    last = legs[-1].target
    land_above = np.array([plan.land_ne_m[0], plan.land_ne_m[1], last[2]])
    if np.linalg.norm(land_above[:2] - last[:2]) > 0.5:
        legs.append(Leg("to_land", land_above, None))
    return legs


def plan_from_mission(mission) -> FlightPlan:
    """The plan of a mission (:class:`onboard.mission.Mission`); a precision landing lands on the pad at its land point."""
    local = mission.to_local()
    wps = tuple(Waypoint((w.north_m, w.east_m, w.down_m), w.speed_m_s, w.acceptance_radius_m, w.hold_s)
                for w in local.waypoints)
    return FlightPlan(local.takeoff_alt_m, 1.0, wps, tuple(local.land_ne_m), local.precision_landing)

