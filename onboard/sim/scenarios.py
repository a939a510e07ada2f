"""Lockstep scenarios: a simulated flight from take-off to touchdown, and its flight report.

One process steps the world, the flight-computer model and the mission logic
deterministically, as fast as the CPU allows; the same seed gives the same
report (every field but the wall-clock ones, ``wall_s`` and ``realtime_factor``).

Metrics (all from the simulator's truth):

- ``max_position_error_m``: the largest distance from the planned path: during a
  hold, the distance to the held point (after ``SETTLE_S`` to settle); on a leg
  between two points, the cross-track distance from the straight segment.
  ``extra.max_hold_error_m`` and ``extra.max_cross_track_m`` give the two parts.
- ``landing_error_m``: horizontal distance of the first touchdown from the landing target.
- ``touchdown_speed_m_s``: downward speed at the first touchdown.
- ``outcome``: ``crashed`` when a rotor touches the ground, or the first touchdown
  is faster, more tilted or sliding more than the ``crash_*`` limits of the sim
  parameters; ``landed`` when the flight computer disarmed on the ground;
  ``timeout`` when ``duration_s`` ran out first; ``aborted`` when the run was interrupted.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from onboard import params as params_mod
from onboard.flight.reconfig import table_from_airframe
from onboard.msgs import Event, FlightMode, FlightOutcome, FlightReport, PositionSetpoint, Wind
from onboard.params import ParamError, ParamSet
from onboard.runner import Bus
from onboard.sim.vehicle import SimVehicle
from onboard.sim.wind import WindModel

SETTLE_S = 2.0


@dataclass(frozen=True)
class Waypoint:
    """A point to fly to (NED, m), at up to ``speed_m_s``, reached within ``acceptance_radius_m``, then held."""

    pos_ned_m: tuple[float, float, float]
    speed_m_s: float = 5.0
    acceptance_radius_m: float = 1.0
    hold_s: float = 1.0


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    takeoff_alt_m: float
    hold_after_takeoff_s: float = 2.0
    waypoints: tuple[Waypoint, ...] = ()
    land_ne_m: tuple[float, float] = (0.0, 0.0)
    duration_s: float = 120.0


SCENARIOS: dict[str, Scenario] = {
    "hover": Scenario("hover", "take off to 6 m, hold 10 s, land where it took off",
                      takeoff_alt_m=6.0, hold_after_takeoff_s=10.0, duration_s=60.0),
    "waypoints": Scenario(
        "waypoints", "take off to 10 m, fly a 20 m square of 4 waypoints at 5 m/s, land at the start",
        takeoff_alt_m=10.0, hold_after_takeoff_s=1.0,
        waypoints=(Waypoint((20.0, 0.0, -10.0)), Waypoint((20.0, 20.0, -10.0)),
                   Waypoint((0.0, 20.0, -10.0)), Waypoint((0.0, 0.0, -10.0))),
        duration_s=90.0),
}


@dataclass
class _Tracker:
    """Accumulates the report's metrics from the truth at every runner tick."""

    max_tilt_rad: float = 0.0
    max_hold_error_m: float = 0.0
    max_cross_track_m: float = 0.0
    min_wp_dist_m: list[float] = field(default_factory=list)

    def hold(self, pos: np.ndarray, target: np.ndarray) -> None:
        self.max_hold_error_m = max(self.max_hold_error_m, float(np.linalg.norm(pos - target)))

    def leg(self, pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        ab = b - a
        L2 = float(ab @ ab)
        s = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((pos - a) @ ab) / L2))
        self.max_cross_track_m = max(self.max_cross_track_m, float(np.linalg.norm(pos - (a + s * ab))))


def _plan(scn: Scenario, start: np.ndarray) -> list[tuple[str, np.ndarray, Waypoint | None]]:
    """The legs of the flight: (kind, target, waypoint) with kind takeoff / hold / waypoint / to_land."""
    climb = np.array([start[0], start[1], -scn.takeoff_alt_m])
    legs: list[tuple[str, np.ndarray, Waypoint | None]] = [("takeoff", climb, None), ("hold", climb, None)]
    for wp in scn.waypoints:
        legs.append(("waypoint", np.array(wp.pos_ned_m, dtype=float), wp))
    last = legs[-1][1]
    land_above = np.array([scn.land_ne_m[0], scn.land_ne_m[1], last[2]])
    if np.linalg.norm(land_above[:2] - last[:2]) > 0.5:
        legs.append(("to_land", land_above, None))
    return legs


def run_scenario(scenario: str | Scenario, seed: int = 0, wind_m_s: float | None = None,
                 duration_s: float | None = None, airframe: ParamSet | None = None,
                 controller: ParamSet | None = None, sim: ParamSet | None = None, bus: Bus | None = None,
                 progress: Callable[[float, float], None] | None = None) -> FlightReport:
    """Fly ``scenario`` in lockstep and return its flight report.

    ``wind_m_s`` overrides the mean wind speed of the sim parameters; ``duration_s``
    the scenario's time limit (sim seconds). Every topic goes to ``bus`` if given
    (attach a log writer to it). ``progress(t_s, duration_s)`` is called about once
    per simulated second.
    """
    scn = SCENARIOS.get(scenario) if isinstance(scenario, str) else scenario
    if scn is None:
        raise ValueError(f"unknown scenario '{scenario}' (known: {', '.join(SCENARIOS)})")
    if duration_s is not None:
        if not duration_s > 0:
            raise ValueError(f"duration must be positive, got {duration_s} s")
        scn = replace(scn, duration_s=float(duration_s))
    airframe = airframe or params_mod.load("airframe")
    controller = controller or params_mod.load("controller")
    sim = sim or params_mod.load("sim")
    if wind_m_s is not None:
        sim = sim.with_values(wind_speed_m_s=float(wind_m_s))
    bus = bus or Bus()

    seeds = np.random.SeedSequence(seed).spawn(2)
    vehicle = SimVehicle(airframe, controller, sim, np.random.default_rng(seeds[0]),
                         reconfiguration=table_from_airframe(airframe))
    tick_s = vehicle.block_steps * vehicle.dt_s
    wind = WindModel.from_params(sim, tick_s, np.random.default_rng(seeds[1]))
    start = vehicle.ws.rb[0:3].copy()
    legs = _plan(scn, start)
    tr = _Tracker(min_wp_dist_m=[math.inf] * len(scn.waypoints))
    land_target = np.array([scn.land_ne_m[0], scn.land_ne_m[1]])
    wp_pos = [wp.pos_ned_m for wp in scn.waypoints]

    def event(kind: str, text: str) -> None:
        if bus.wanted("events"):
            bus.publish("events", Event(vehicle.t_s, kind, text))

    leg_i = 0
    leg_start_t = 0.0
    reached_t: float | None = None
    prev_target = start.copy()
    landing = False
    outcome: FlightOutcome | None = None
    crash_reason: str | None = None
    done_t: float | None = None
    next_progress = 0.0

    vehicle.takeoff(scn.takeoff_alt_m)
    event("mode", f"take-off to {scn.takeoff_alt_m:g} m")
    wall0 = time.perf_counter()
    try:
        while vehicle.t_s < scn.duration_s - 1e-9:
            vehicle.wind_ned_m_s[:] = wind.step()
            vehicle.step()
            t = vehicle.t_s
            pos = vehicle.ws.rb[0:3]
            tr.max_tilt_rad = max(tr.max_tilt_rad, vehicle.tilt_rad)
            px, py, pz = pos.tolist()
            for i, (wx, wy, wz) in enumerate(wp_pos):
                d = math.sqrt((px - wx) ** 2 + (py - wy) ** 2 + (pz - wz) ** 2)
                if d < tr.min_wp_dist_m[i]:
                    tr.min_wp_dist_m[i] = d

            # mission logic, on the flight computer's estimate (as on the vehicle)
            if not landing:
                kind, target, wp = legs[leg_i]
                est = vehicle.fs.pos_est
                if kind == "hold" or reached_t is not None:
                    if t - (reached_t if reached_t is not None else leg_start_t) > SETTLE_S:
                        tr.hold(pos, target)
                else:
                    tr.leg(pos, prev_target, target)
                radius = wp.acceptance_radius_m if wp else 0.3
                if kind == "takeoff":
                    done = vehicle.mode == FlightMode.POSITION
                    hold_s = 0.0
                elif kind == "hold":
                    done = t - leg_start_t >= scn.hold_after_takeoff_s
                    hold_s = 0.0
                else:
                    if reached_t is None and np.linalg.norm(est - target) <= radius:
                        reached_t = t
                        event("waypoint", f"reached {kind} {leg_i - 1} at {np.round(target, 2).tolist()}")
                    hold_s = wp.hold_s if wp else 1.0
                    done = reached_t is not None and t - reached_t >= hold_s
                if done:
                    prev_target = target
                    leg_i += 1
                    leg_start_t = t
                    reached_t = None
                    if leg_i < len(legs):
                        kind, target, wp = legs[leg_i]
                        if kind != "hold":
                            vehicle.goto(target, speed_m_s=wp.speed_m_s if wp else None)
                        if bus.wanted("fc/position_setpoint"):
                            bus.publish("fc/position_setpoint",
                                        PositionSetpoint(t, tuple(target.tolist()), float(vehicle.sp.yaw_rad[0])))
                    else:
                        landing = True
                        vehicle.land(land_target)
                        event("mode", "land")
            elif vehicle.mode == FlightMode.LAND:
                tr.leg(pos, prev_target, np.array([prev_target[0], prev_target[1], 0.0]))

            _publish(bus, vehicle)
            if bus.wanted("truth/wind"):
                bus.publish("truth/wind", Wind(t, tuple(vehicle.wind_ned_m_s.tolist())))

            # outcome
            td = vehicle.touchdown()
            if vehicle.rotor_strike:
                outcome, crash_reason = FlightOutcome.CRASHED, "rotor strike"
            elif td is not None and outcome is None:
                reason = _crash_reason(td, sim)
                if reason:
                    outcome, crash_reason = FlightOutcome.CRASHED, reason
            if outcome == FlightOutcome.CRASHED:
                event("crash", crash_reason or "crash")
                break
            if vehicle.disarmed_after_landing and td is not None:
                if done_t is None:
                    done_t = t
                    event("landed", "touchdown, disarmed")
                elif t - done_t >= 1.0:
                    outcome = FlightOutcome.LANDED
                    break
            if progress and t >= next_progress:
                progress(t, scn.duration_s)
                next_progress = t + 1.0
    except KeyboardInterrupt:
        outcome = FlightOutcome.ABORTED
    wall = time.perf_counter() - wall0
    if outcome is None:
        outcome = FlightOutcome.TIMEOUT

    td = vehicle.touchdown()
    landed = outcome == FlightOutcome.LANDED
    report = FlightReport(
        scenario=scn.name,
        seed=int(seed),
        outcome=outcome,
        landing_error_m=float(np.linalg.norm(np.array(td.pos_ne_m) - land_target)) if (td and landed) else None,
        touchdown_speed_m_s=float(td.vertical_speed_m_s) if td else None,
        max_tilt_deg=math.degrees(tr.max_tilt_rad),
        max_position_error_m=max(tr.max_hold_error_m, tr.max_cross_track_m),
        sim_duration_s=vehicle.t_s,
        wall_s=wall,
        realtime_factor=vehicle.t_s / wall if wall > 0 else math.inf,
        wind_m_s=float(sim["wind_speed_m_s"]),
        waypoints_reached=sum(d <= wp.acceptance_radius_m for d, wp in zip(tr.min_wp_dist_m, scn.waypoints)),
        waypoints_total=len(scn.waypoints),
        crash_reason=crash_reason,
        extra={
            "max_hold_error_m": tr.max_hold_error_m,
            "max_cross_track_m": tr.max_cross_track_m,
            "waypoint_min_distance_m": [round(d, 4) for d in tr.min_wp_dist_m],
            "touchdown_t_s": td.t_s if td else None,
            "touchdown_tilt_deg": math.degrees(td.tilt_rad) if td else None,
            "touchdown_horizontal_speed_m_s": td.horizontal_speed_m_s if td else None,
            "physics_rate_hz": sim["physics_rate_hz"],
            "control_rate_hz": controller["control_rate_hz"],
        },
    )
    if bus.wanted("report"):
        bus.publish("report", report)
    return report


def _crash_reason(td, sim: ParamSet) -> str | None:
    if td.vertical_speed_m_s > sim["crash_vertical_speed_m_s"]:
        return f"hit the ground at {td.vertical_speed_m_s:.2f} m/s (limit {sim['crash_vertical_speed_m_s']:g} m/s)"
    if td.horizontal_speed_m_s > sim["crash_horizontal_speed_m_s"]:
        return (f"touched down sliding at {td.horizontal_speed_m_s:.2f} m/s "
                f"(limit {sim['crash_horizontal_speed_m_s']:g} m/s)")
    tilt = math.degrees(td.tilt_rad)
    if tilt > sim["crash_tilt_deg"]:
        return f"touched down tilted {tilt:.1f} deg (limit {sim['crash_tilt_deg']:g} deg)"
    return None


#: topics the simulated vehicle publishes every runner tick, and how each message is built
VEHICLE_TOPICS = {
    "truth/vehicle_state": SimVehicle.truth,
    "fc/vehicle_state": SimVehicle.estimate,
    "sensors/imu": SimVehicle.imu_sample,
    "fc/motor_commands": SimVehicle.motor_commands,
    "truth/motor_thrusts": SimVehicle.motor_thrusts,
    "fc/allocation_status": SimVehicle.allocation_status,
}


def _publish(bus: Bus, vehicle: SimVehicle) -> None:
    for topic, build in VEHICLE_TOPICS.items():
        if bus.wanted(topic):
            bus.publish(topic, build(vehicle))


__all__ = ["SCENARIOS", "Scenario", "Waypoint", "run_scenario", "ParamError"]
