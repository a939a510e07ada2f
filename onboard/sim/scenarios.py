"""Lockstep scenarios: a simulated flight from take-off to touchdown, and its flight report.

One process steps the world, the flight-computer model and the mission logic
deterministically, as fast as the CPU allows; the same seed gives the same
report (every field but the wall-clock ones, ``wall_s`` and ``realtime_factor``).

Metrics (all from the simulator's truth):

- ``max_position_error_m``: the largest distance from the planned path: during a
  hold, the distance to the held point (after ``SETTLE_S`` to settle, or half the
  hold at a waypoint when that is shorter); on a leg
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
from typing import Callable, Sequence

import numpy as np

from onboard import params as params_mod
from onboard.fdi.bank import FdiBank
from onboard.fdi.handling import fdi_update
from onboard.flight.geometry import rotor_index
from onboard.flight.reconfig import table_from_airframe
from onboard.flight.rotations import quat_to_euler
from onboard.links.sim import SimFlightLink
from onboard.msgs import (Event, FaultEvent, FaultKind, FlightMode, FlightOutcome, FlightReport,
                          PositionSetpoint, Wind)
from onboard.params import ParamError, ParamSet
from onboard.runner import Bus
from onboard.sim.vehicle import SimVehicle
from onboard.sim.vision_landing import Blinding, VisionLanding
from onboard.sim.wind import WindModel
from onboard.vision.camera import sr305_camera
from onboard.vision.pad import PadLayout

SETTLE_S = 2.0


@dataclass(frozen=True)
class FaultPlan:
    """A fault to inject: rotor 1..6, at a sim time or when descending through an altitude.

    ``kind`` LOSS is a total loss (thrust factor 0), LOE a partial loss of
    effectiveness with thrust factor ``factor`` (0 < factor < 1). Exactly one of
    ``at_t_s`` (s) and ``below_alt_m`` (height of the centre of mass above the take-off
    point, m, crossed on the way down) is set.
    """

    rotor: int
    at_t_s: float | None = None
    below_alt_m: float | None = None
    kind: FaultKind = FaultKind.LOSS
    factor: float = 0.0

    def __post_init__(self) -> None:
        rotor_index(self.rotor)
        if (self.at_t_s is None) == (self.below_alt_m is None):
            raise ValueError("a fault needs exactly one trigger: a time (s) or an altitude (m) on the way down")
        if self.at_t_s is not None and not self.at_t_s >= 0.0:
            raise ValueError(f"fault time must be >= 0 s, got {self.at_t_s}")
        if self.below_alt_m is not None and not self.below_alt_m > 0.0:
            raise ValueError(f"fault altitude must be > 0 m, got {self.below_alt_m}")
        if FaultKind(self.kind) == FaultKind.LOE and not 0.0 < self.factor < 1.0:
            raise ValueError(f"a loss of effectiveness needs a thrust factor in (0, 1), got {self.factor}")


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
    faults: tuple[FaultPlan, ...] = ()
    precision_landing: bool = False  # land on the pad with vision (the pad lies at land_ne_m)


SCENARIOS: dict[str, Scenario] = {
    "hover": Scenario("hover", "take off to 6 m, hold 10 s, land where it took off",
                      takeoff_alt_m=6.0, hold_after_takeoff_s=10.0, duration_s=60.0),
    "waypoints": Scenario(
        "waypoints", "take off to 10 m, fly a 20 m square of 4 waypoints at 5 m/s, land at the start",
        takeoff_alt_m=10.0, hold_after_takeoff_s=1.0,
        waypoints=(Waypoint((20.0, 0.0, -10.0)), Waypoint((20.0, 20.0, -10.0)),
                   Waypoint((0.0, 20.0, -10.0)), Waypoint((0.0, 0.0, -10.0))),
        duration_s=90.0),
    "mission-land": Scenario(
        "mission-land", "take off to 10 m, two waypoints, the last one 6 m above the pad (30 m north, 10 m east), "
        "then a vision landing on the pad",
        takeoff_alt_m=10.0, hold_after_takeoff_s=1.0,
        waypoints=(Waypoint((15.0, 0.0, -10.0)), Waypoint((30.0, 10.0, -6.0), speed_m_s=3.0, hold_s=2.0)),
        land_ne_m=(30.0, 10.0), duration_s=150.0, precision_landing=True),
    "fault-landing": Scenario(
        "fault-landing", "mission-land, and rotor 1 (--fault-rotor) fails when descending through 4 m "
        "(--fault-alt-m): abort, recover, restart the landing",
        takeoff_alt_m=10.0, hold_after_takeoff_s=1.0,
        waypoints=(Waypoint((15.0, 0.0, -10.0)), Waypoint((30.0, 10.0, -6.0), speed_m_s=3.0, hold_s=2.0)),
        land_ne_m=(30.0, 10.0), duration_s=180.0, precision_landing=True,
        faults=(FaultPlan(rotor=1, below_alt_m=4.0),)),
    "fault-hover": Scenario(
        "fault-hover", "take off to 10 m, hold; rotor 1 (--fault-rotor) fails at 15 s (--fault-at-s); "
        "detect, identify, reconfigure, hold 10 s more, land",
        takeoff_alt_m=10.0, hold_after_takeoff_s=15.0, duration_s=90.0,
        faults=(FaultPlan(rotor=1, at_t_s=15.0),)),
}


def scenario_from_mission(mission, name: str = "mission", duration_s: float | None = None) -> Scenario:
    """The scenario that flies a mission (``onboard.landing.mission.Mission``); a precision landing
    lands on a pad placed at the mission's landing point."""
    plan = mission.to_local()
    wps = tuple(Waypoint((w.north_m, w.east_m, w.down_m), w.speed_m_s, w.acceptance_radius_m, w.hold_s)
                for w in plan.waypoints)
    time_s = duration_s if duration_s is not None else max(120.0, 2.0 * plan.flight_time_s() + 60.0)
    return Scenario(name, f"the mission of {name}", takeoff_alt_m=plan.takeoff_alt_m, hold_after_takeoff_s=1.0,
                    waypoints=wps, land_ne_m=tuple(plan.land_ne_m), duration_s=time_s,
                    precision_landing=plan.precision_landing)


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


def plan_legs(scn: Scenario, start: np.ndarray) -> list[tuple[str, np.ndarray, Waypoint | None]]:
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


@dataclass
class _AfterFault:
    """Truth metrics from the first fault until touchdown.

    Drift and error are measured from the planned path (the held point, the leg being
    flown, or the vertical line of the landing), so they mean the same in a hover, on a
    mission and in a landing; the altitude loss is the largest drop below the height at
    the fault before the landing starts (``None`` when the fault came during the landing).
    """

    t_s: float
    pos_ned_m: np.ndarray
    yaw_rad: float
    during_landing: bool = False
    altitude_loss_m: float = 0.0
    max_drift_m: float = 0.0
    max_error_m: float = 0.0
    max_heading_error_rad: float = 0.0
    max_yaw_rate_rad_s: float = 0.0
    max_tilt_rad: float = 0.0

    def update(self, pos: np.ndarray, path_error: np.ndarray, yaw_rad: float, yaw_rate: float, tilt: float,
               descending: bool = False) -> None:
        if not descending:  # a landing loses height on purpose
            self.altitude_loss_m = max(self.altitude_loss_m, float(pos[2] - self.pos_ned_m[2]))
        ex, ey, ez = path_error.tolist()
        self.max_drift_m = max(self.max_drift_m, math.hypot(ex, ey))
        self.max_error_m = max(self.max_error_m, math.sqrt(ex * ex + ey * ey + ez * ez))
        dyaw = abs((yaw_rad - self.yaw_rad + math.pi) % (2.0 * math.pi) - math.pi)
        self.max_heading_error_rad = max(self.max_heading_error_rad, dyaw)
        self.max_yaw_rate_rad_s = max(self.max_yaw_rate_rad_s, abs(yaw_rate))
        self.max_tilt_rad = max(self.max_tilt_rad, tilt)


def run_scenario(scenario: str | Scenario, seed: int = 0, wind_m_s: float | None = None,
                 duration_s: float | None = None, airframe: ParamSet | None = None,
                 controller: ParamSet | None = None, sim: ParamSet | None = None, fdi: ParamSet | None = None,
                 faults: Sequence[FaultPlan] | None = None, fdi_enabled: bool = True,
                 model_airframe: ParamSet | None = None, landing: ParamSet | None = None,
                 pad_offset_m: tuple[float, float] = (0.0, 0.0), camera_degradation: str = "mild",
                 blinding: Blinding | None = None, bus: Bus | None = None,
                 progress: Callable[[float, float], None] | None = None) -> FlightReport:
    """Fly ``scenario`` in lockstep and return its flight report.

    ``wind_m_s`` overrides the mean wind speed of the sim parameters; ``duration_s``
    the scenario's time limit (sim seconds); ``faults`` replace the scenario's own.
    With ``fdi_enabled`` the observer bank runs at ``fdi_rate_hz`` and an identified
    failure switches the allocation to the reconfiguration table's state.
    ``model_airframe`` is what the FDI bank believes the vehicle to be (default: the
    simulated ``airframe`` itself); give it a different one to study model errors.
    For a precision landing, ``pad_offset_m`` (north, east) moves the pad away from where
    the mission's last waypoint expects it, ``camera_degradation`` is clean, mild or
    random, and ``blinding`` over-exposes the camera for a while during the descent. Every topic
    goes to ``bus`` if given (attach a log writer to it). ``progress(t_s, duration_s)``
    is called about once per simulated second.
    """
    scn = SCENARIOS.get(scenario) if isinstance(scenario, str) else scenario
    if scn is None:
        raise ValueError(f"unknown scenario '{scenario}' (known: {', '.join(SCENARIOS)})")
    if duration_s is not None:
        if not duration_s > 0:
            raise ValueError(f"duration must be positive, got {duration_s} s")
        scn = replace(scn, duration_s=float(duration_s))
    if faults is not None:
        scn = replace(scn, faults=tuple(faults))
    flight = _Flight(scn, seed, wind_m_s, airframe or params_mod.load("airframe"),
                     controller or params_mod.load("controller"), sim or params_mod.load("sim"),
                     fdi or params_mod.load("fdi"), fdi_enabled, bus or Bus(), model_airframe)
    if scn.precision_landing:
        pad_ne = (scn.land_ne_m[0] + pad_offset_m[0], scn.land_ne_m[1] + pad_offset_m[1])
        flight.vision = VisionLanding(sr305_camera(), PadLayout(), pad_ne, landing or params_mod.load("landing"),
                                      flight.link, flight.vehicle, np.random.default_rng(flight.seeds[2]),
                                      camera_degradation, blinding, flight.bus)
        flight.land_target = np.array(pad_ne)
    return flight.run(progress)


class _Flight:
    """One lockstep flight: the vehicle, its link, the FDI bank, the mission and the metrics."""

    def __init__(self, scn: Scenario, seed: int, wind_m_s: float | None, airframe: ParamSet,
                 controller: ParamSet, sim: ParamSet, fdi: ParamSet, fdi_enabled: bool, bus: Bus,
                 model_airframe: ParamSet | None = None):
        if wind_m_s is not None:
            sim = sim.with_values(wind_speed_m_s=float(wind_m_s))
        self.scn, self.seed, self.sim, self.controller, self.bus = scn, seed, sim, controller, bus
        seeds = self.seeds = np.random.SeedSequence(seed).spawn(3)
        self.vehicle = SimVehicle(airframe, controller, sim, np.random.default_rng(seeds[0]),
                                  reconfiguration=table_from_airframe(airframe))
        self.link = SimFlightLink(self.vehicle)
        v = self.vehicle
        self.wind = WindModel.from_params(sim, v.block_steps * v.dt_s, np.random.default_rng(seeds[1]))
        self.bank: FdiBank | None = None
        sub_rate = None
        if fdi_enabled:
            FdiBank.check_rates(fdi, sim["physics_rate_hz"], sim["runner_rate_hz"], controller["control_rate_hz"])
            self.bank = FdiBank(model_airframe or airframe, fdi)
            sub_rate = fdi["fdi_rate_hz"]
        elif scn.faults:
            sub_rate = controller["control_rate_hz"]  # faults still start on time without FDI
        self.sub_steps = v.block_steps if sub_rate is None else sim["physics_rate_hz"] // sub_rate
        self.start = v.ws.rb[0:3].copy()
        self.legs = plan_legs(scn, self.start)
        self.tr = _Tracker(min_wp_dist_m=[math.inf] * len(scn.waypoints))
        self.land_target = np.array([scn.land_ne_m[0], scn.land_ne_m[1]])
        self.pending = list(scn.faults)
        self.injected: list[FaultEvent] = []
        self.after: _AfterFault | None = None
        self.false_alarms = 0
        self.landing = False
        self.target = self.start.copy()
        self.prev_target = self.start.copy()
        self.holding = False
        self.vision: VisionLanding | None = None

    # ------------------------------------------------------------------ helpers
    def event(self, kind: str, text: str) -> None:
        if self.bus.wanted("events"):
            self.bus.publish("events", Event(self.vehicle.t_s, kind, text))

    def _path_error(self, pos: np.ndarray) -> np.ndarray:
        """Vector (NED, m) from the planned path to ``pos``: the held point, or the nearest point of the leg."""
        if self.holding:
            return pos - self.target
        a, b = self.prev_target, self.target
        ab = b - a
        L2 = float(ab @ ab)
        s = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((pos - a) @ ab) / L2))
        return pos - (a + s * ab)

    # ------------------------------------------------------------------ faults and FDI, every sub-tick
    def _faults_due(self) -> None:
        v = self.vehicle
        alt = -float(v.ws.rb[2])  # height of the centre of mass above the take-off point (CONVENTIONS.md)
        for plan in list(self.pending):
            due = (plan.at_t_s is not None and v.t_s >= plan.at_t_s - 1e-9) or (
                plan.below_alt_m is not None and v.airborne and v.ws.rb[5] > 0.0 and alt <= plan.below_alt_m)
            if not due:
                continue
            self.pending.remove(plan)
            ev = self.link.inject_fault(plan.rotor, plan.kind, plan.factor)
            self.injected.append(ev)
            if self.bus.wanted("faults"):
                self.bus.publish("faults", ev)
            what = "total loss" if ev.kind == FaultKind.LOSS else f"loss of effectiveness, factor {ev.factor:g}"
            self.event("fault", f"rotor {plan.rotor}: {what} injected")
            if self.after is None:
                yaw = quat_to_euler(v.ws.rb[6:10])[2]
                self.after = _AfterFault(v.t_s, v.ws.rb[0:3].copy(), yaw, during_landing=self.landing)

    def _fdi(self) -> None:
        bank = self.bank
        if fdi_update(bank, self.link, self.link.fdi_sample(), self.event) and not self.injected:
            self.false_alarms += 1
        if self.bus.wanted("fdi/status"):
            self.bus.publish("fdi/status", bank.status())

    # ------------------------------------------------------------------ the flight
    def run(self, progress: Callable[[float, float], None] | None) -> FlightReport:
        v, scn, bus, tr = self.vehicle, self.scn, self.bus, self.tr
        wp_pos = [wp.pos_ned_m for wp in scn.waypoints]
        leg_i = 0
        leg_start_t = 0.0
        reached_t: float | None = None
        outcome: FlightOutcome | None = None
        crash_reason: str | None = None
        done_t: float | None = None
        next_progress = 0.0
        n_sub = v.block_steps // self.sub_steps
        self.target = self.legs[0][1]
        self.link.takeoff(scn.takeoff_alt_m)
        self.event("mode", f"take-off to {scn.takeoff_alt_m:g} m")
        wall0 = time.perf_counter()
        try:
            while v.t_s < scn.duration_s - 1e-9:
                v.wind_ned_m_s[:] = self.wind.step()
                for _ in range(n_sub):
                    if self.pending:
                        self._faults_due()
                    v.advance(self.sub_steps)
                    if self.bank is not None:
                        self._fdi()
                    if self.after is not None and v.touchdown() is None:
                        rb = v.ws.rb
                        self.after.update(rb[0:3], self._path_error(rb[0:3]), quat_to_euler(rb[6:10])[2],
                                          float(rb[12]), v.tilt_rad, descending=self.landing)
                v.update_modes(v.block_steps * v.dt_s)
                t = v.t_s
                if self.vision is not None and leg_i >= len(self.legs) - 1:
                    d = self.bank.decision if self.bank is not None else None
                    self.vision.tick(t, d is not None and d.detected_t_s is not None,
                                     d is not None and d.handled_rotor is not None)
                pos = v.ws.rb[0:3]
                tr.max_tilt_rad = max(tr.max_tilt_rad, v.tilt_rad)
                px, py, pz = pos.tolist()
                for i, (wx, wy, wz) in enumerate(wp_pos):
                    d = math.sqrt((px - wx) ** 2 + (py - wy) ** 2 + (pz - wz) ** 2)
                    if d < tr.min_wp_dist_m[i]:
                        tr.min_wp_dist_m[i] = d

                # mission logic, on the flight computer's estimate (as on the vehicle)
                if not self.landing:
                    kind, target, wp = self.legs[leg_i]
                    est = v.fs.pos_est
                    self.holding = kind == "hold" or reached_t is not None
                    if self.holding:
                        settle = SETTLE_S if kind == "hold" else min(SETTLE_S, 0.5 * (wp.hold_s if wp else 1.0))
                        if t - (reached_t if reached_t is not None else leg_start_t) > settle:
                            tr.hold(pos, target)
                    else:
                        tr.leg(pos, self.prev_target, target)
                    radius = wp.acceptance_radius_m if wp else 0.3
                    if kind == "takeoff":
                        done = v.mode == FlightMode.POSITION
                    elif kind == "hold":
                        done = t - leg_start_t >= scn.hold_after_takeoff_s
                    else:
                        if reached_t is None and np.linalg.norm(est - target) <= radius:
                            reached_t = t
                            self.event("waypoint", f"reached {kind} {leg_i - 1} at {np.round(target, 2).tolist()}")
                        hold_s = wp.hold_s if wp else 1.0
                        done = reached_t is not None and t - reached_t >= hold_s
                    if done:
                        self.prev_target = target
                        leg_i += 1
                        leg_start_t = t
                        reached_t = None
                        if leg_i < len(self.legs):
                            kind, target, wp = self.legs[leg_i]
                            self.target = target
                            self.holding = kind == "hold"
                            if kind != "hold":
                                self.link.goto(target, speed_m_s=wp.speed_m_s if wp else None)
                            if bus.wanted("fc/position_setpoint"):
                                bus.publish("fc/position_setpoint",
                                            PositionSetpoint(t, tuple(target.tolist()), float(v.sp.yaw_rad[0])))
                        else:
                            self.landing = True
                            self.holding = False
                            self.target = np.array([self.land_target[0], self.land_target[1], 0.0])
                            if self.vision is not None:
                                self.vision.start(t)
                                self.event("mode", "precision landing (vision)")
                            else:
                                self.link.land(self.land_target)
                                self.event("mode", "land")
                elif v.mode in (FlightMode.LAND, FlightMode.VELOCITY):
                    tr.leg(pos, self.prev_target, self.target)

                _publish(bus, v)
                if bus.wanted("truth/wind"):
                    bus.publish("truth/wind", Wind(t, tuple(v.wind_ned_m_s.tolist())))

                # outcome
                td = v.touchdown()
                if v.rotor_strike:
                    outcome, crash_reason = FlightOutcome.CRASHED, "rotor strike"
                elif td is not None and outcome is None:
                    reason = _crash_reason(td, self.sim)
                    if reason:
                        outcome, crash_reason = FlightOutcome.CRASHED, reason
                if outcome == FlightOutcome.CRASHED:
                    self.event("crash", crash_reason or "crash")
                    break
                if v.disarmed_after_landing and td is not None:
                    if done_t is None:
                        done_t = t
                        self.event("landed", "touchdown, disarmed")
                    elif t - done_t >= 1.0:
                        outcome = FlightOutcome.LANDED
                        break
                if progress and t >= next_progress:
                    progress(t, scn.duration_s)
                    next_progress = t + 1.0
        except KeyboardInterrupt:
            outcome = FlightOutcome.ABORTED
        wall = time.perf_counter() - wall0
        return self._report(outcome or FlightOutcome.TIMEOUT, crash_reason, wall)

    def _report(self, outcome: FlightOutcome, crash_reason: str | None, wall: float) -> FlightReport:
        v, scn, tr = self.vehicle, self.scn, self.tr
        td = v.touchdown()
        landed = outcome == FlightOutcome.LANDED
        fault = fdi = None
        if self.injected:
            first = self.injected[0]
            fault = {"rotor": first.rotor, "t_s": first.t_s, "kind": first.kind.value, "factor": first.factor}
        if self.bank is not None:
            d = self.bank.decision
            t_f = self.injected[0].t_s if self.injected else None
            fdi = {
                "detected_t_s": d.detected_t_s,
                "identified_rotor": d.identified_rotor,
                "detection_latency_s": (d.detected_t_s - t_f) if (t_f is not None and d.detected_t_s is not None)
                else None,
                "identification_latency_s": (d.identified_t_s - t_f) if (t_f is not None and d.identified_t_s
                                                                         is not None) else None,
                "reconfigured_t_s": d.handled_t_s,
                "false_alarms": self.false_alarms,
                "withdrawn_detections": d.withdrawn,
            }
        a = self.after
        report = FlightReport(
            scenario=scn.name,
            seed=int(self.seed),
            outcome=outcome,
            landing_error_m=float(np.linalg.norm(np.array(td.pos_ne_m) - self.land_target)) if (td and landed)
            else None,
            touchdown_speed_m_s=float(td.vertical_speed_m_s) if td else None,
            max_tilt_deg=math.degrees(tr.max_tilt_rad),
            max_position_error_m=max(tr.max_hold_error_m, tr.max_cross_track_m),
            sim_duration_s=v.t_s,
            wall_s=wall,
            realtime_factor=v.t_s / wall if wall > 0 else math.inf,
            wind_m_s=float(self.sim["wind_speed_m_s"]),
            waypoints_reached=sum(d <= wp.acceptance_radius_m for d, wp in zip(tr.min_wp_dist_m, scn.waypoints)),
            waypoints_total=len(scn.waypoints),
            crash_reason=crash_reason,
            fault=fault,
            fdi=fdi,
            altitude_loss_m=a.altitude_loss_m if (a and not a.during_landing) else None,
            landing=None if self.vision is None else self.vision.report(td.t_s if td else None),
            max_position_error_after_fault_m=a.max_error_m if a else None,
            extra={
                "max_hold_error_m": tr.max_hold_error_m,
                "max_cross_track_m": tr.max_cross_track_m,
                "waypoint_min_distance_m": [round(d, 4) for d in tr.min_wp_dist_m],
                "touchdown_t_s": td.t_s if td else None,
                "touchdown_tilt_deg": math.degrees(td.tilt_rad) if td else None,
                "touchdown_horizontal_speed_m_s": td.horizontal_speed_m_s if td else None,
                "physics_rate_hz": self.sim["physics_rate_hz"],
                "control_rate_hz": self.controller["control_rate_hz"],
                "fdi_enabled": self.bank is not None,
                "after_fault": None if a is None else {
                    "max_horizontal_drift_m": a.max_drift_m,
                    "max_heading_error_deg": math.degrees(a.max_heading_error_rad),
                    "max_yaw_rate_deg_s": math.degrees(a.max_yaw_rate_rad_s),
                    "max_tilt_deg": math.degrees(a.max_tilt_rad),
                },
            },
        )
        if self.bus.wanted("report"):
            self.bus.publish("report", report)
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
