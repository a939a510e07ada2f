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
from typing import Any, Callable, Sequence

import numpy as np

from onboard import params as params_mod
from onboard.bus import Bus
from onboard.commands import InjectFault, UploadMission, check_fault, check_rotor
from onboard.core.flight import FlightCore
from onboard.core.plan import FlightPlan, Waypoint, plan_from_mission
from onboard.core.vision import PadVision
from onboard.fdi.bank import FdiBank
from onboard.flight.reconfig import table_from_airframe
from onboard.flight.rotations import quat_to_euler, tilt4, yaw4
from onboard.msgs import FaultKind, FlightMode, FlightOutcome, FlightReport, Wind
from onboard.params import ParamError, ParamSet
from onboard.sim.link import SimFlightLink
from onboard.sim.vehicle import SimVehicle
from onboard.sim.camera_model import check_camera_mode, model_camera
from onboard.sim.lockstep_camera import Blinding, LockstepCamera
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
        check_rotor(self.rotor)
        check_fault(self.kind, self.factor if FaultKind(self.kind) == FaultKind.LOE else None)
        if (self.at_t_s is None) == (self.below_alt_m is None):
            raise ValueError("a fault needs exactly one trigger: a time (s) or an altitude (m) on the way down")
        if self.at_t_s is not None and not self.at_t_s >= 0.0:
            raise ValueError(f"fault time must be >= 0 s, got {self.at_t_s}")
        if self.below_alt_m is not None and not self.below_alt_m > 0.0:
            raise ValueError(f"fault altitude must be > 0 m, got {self.below_alt_m}")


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
    end: str = "land"  # land at land_ne_m, return home and land, or hold (onboard.core.plan.FlightPlan)
    return_alt_m: float = 10.0
    return_descend_alt_m: float = 6.0
    #: an airborne start (NED, m): the vehicle starts hovering here, its flight computer holding the point
    #: (:meth:`onboard.sim.vehicle.SimVehicle._start_hovering`); the take-off to ``takeoff_alt_m`` is then done at
    #: once and the flight core flies the rest of the plan as ever; None: on the gear at the origin
    start_ned_m: tuple[float, float, float] | None = None
    #: the mission a scenario of :func:`scenario_from_mission` flies (``onboard.mission.Mission``): uploaded to
    #: the flight core before the flight, as the runner does, so that its geofence is enforced and its rally
    #: points are where a return goes; None for the built-in scenarios
    mission: Any = field(default=None, compare=False)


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
    "pad-descent-fault": Scenario(
        "pad-descent-fault", "airborne start hovering 10 m above the pad (the bank running), settle 3 s, then the "
        "vision landing of mission-land from 10 m; rotor 1 (--fault-rotor) fails when descending through 4 m "
        "(--fault-alt-m) on the descent onto the pad: abort, recover, restart the landing",
        takeoff_alt_m=10.0, hold_after_takeoff_s=3.0, start_ned_m=(0.0, 0.0, -10.0), land_ne_m=(0.0, 0.0),
        duration_s=120.0, precision_landing=True, faults=(FaultPlan(rotor=1, below_alt_m=4.0),)),
}


def scenario_from_mission(mission, name: str = "mission", duration_s: float | None = None,
                          landing: ParamSet | None = None) -> Scenario:
    """The scenario that flies a mission (``onboard.mission.Mission``), as the runner flies it
    (:func:`onboard.core.plan.plan_from_mission`, with the end action and return altitudes of the
    ``landing`` parameters); a precision landing lands on a pad placed at the mission's landing point
    (home for a return to launch). Without ``duration_s``: twice the estimated flight time and a minute,
    at least 120 s (600 s for a mission that holds until the operator). The mission goes with the scenario:
    the flight core enforces its geofence (the ``landing.fence_*`` parameters) and returns to its rally points."""
    p = landing or params_mod.load("landing")
    plan = plan_from_mission(mission, p["mission_end"], p["rtl_alt_m"], p["rtl_descend_alt_m"])
    estimate = mission.to_local(end_action=p["mission_end"]).flight_time_s()
    time_s = duration_s if duration_s is not None else (
        max(120.0, 2.0 * estimate + 60.0) if math.isfinite(estimate) else 600.0)
    return Scenario(name, f"the mission of {name}", takeoff_alt_m=plan.takeoff_alt_m,
                    hold_after_takeoff_s=plan.hold_after_takeoff_s, waypoints=plan.waypoints,
                    land_ne_m=plan.land_ne_m, duration_s=time_s, precision_landing=plan.precision_landing,
                    end=plan.end, return_alt_m=plan.return_alt_m, return_descend_alt_m=plan.return_descend_alt_m,
                    mission=mission)


def _from_segment(pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Vector (m) to ``pos`` from the nearest point of the segment ``a``-``b``."""
    ab = b - a
    L2 = float(ab @ ab)
    s = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((pos - a) @ ab) / L2))
    return pos - (a + s * ab)


def _from_segment_kept(pos: np.ndarray, a: np.ndarray, b: np.ndarray, seg: tuple) -> tuple[np.ndarray, tuple]:
    """What :func:`_from_segment` computes, with the same operations (its dot products on the same arrays, the
    element-wise steps in floats, rounded alike), and the segment's own terms ``seg`` (from the last call: ``()``
    at first) kept while the segment stays: called on every runner tick and every sub-step after a fault."""
    px, py, pz = pos.tolist()
    ex, ey, ez, seg = _from_segment_floats(pos, px, py, pz, a, b, seg)
    return np.array((ex, ey, ez)), seg


def _from_segment_floats(pos: np.ndarray, px: float, py: float, pz: float, a: np.ndarray, b: np.ndarray,
                         seg: tuple) -> tuple[float, float, float, tuple]:
    """:func:`_from_segment_kept` for ``pos`` whose elements are ``px, py, pz``: the same operations, the vector
    as three floats (every physics sub-step after a fault comes here directly)."""
    la, lb = a.tolist(), b.tolist()
    if not seg or seg[0] != la or seg[1] != lb:
        ab = b - a
        seg = (la, lb, ab, ab.tolist(), float(ab @ ab))
    _, _, ab, (abx, aby, abz), L2 = seg
    s = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((pos - a) @ ab) / L2))
    ax, ay, az = la
    return px - (ax + s * abx), py - (ay + s * aby), pz - (az + s * abz), seg


#: a distance estimated in plain floats is computed again exactly (numpy's dot products) unless it falls short of
#: the maximum it might raise by more than this times (1 m plus the magnitudes of its coordinates, m): the two
#: differ by rounding, some 1e-16 of those magnitudes, so a value left out can never have been the maximum
_EXACT_WITHIN = 1e-9


@dataclass
class _Tracker:
    """Accumulates the report's metrics from the truth at every runner tick.

    Every runner tick of a flight passes here, so it computes what :func:`_from_segment` and
    ``np.linalg.norm`` would, with the same operations (the dot products on the same arrays; the
    element-wise steps in floats, rounded alike) and the segment's own terms kept while the segment stays.
    The per-tick entries (:meth:`hold_floats`, :meth:`leg_floats`) first estimate the distance in plain floats
    and do that only where it could raise the maximum (:data:`_EXACT_WITHIN`): the same maxima, bit for bit.
    """

    max_tilt_rad: float = 0.0
    max_hold_error_m: float = 0.0
    max_cross_track_m: float = 0.0
    min_wp_dist_m: list[float] = field(default_factory=list)
    _segment: tuple = ()  # (a, b as lists, a - b as an array and a list, |a - b|^2) of the last leg

    def hold(self, pos: np.ndarray, target: np.ndarray) -> None:
        e = pos - target
        self.max_hold_error_m = max(self.max_hold_error_m, math.sqrt(float(e @ e)))

    def leg(self, pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        e, self._segment = _from_segment_kept(pos, a, b, self._segment)
        self.max_cross_track_m = max(self.max_cross_track_m, math.sqrt(float(e @ e)))

    def hold_floats(self, pos: np.ndarray, px: float, py: float, pz: float, target: np.ndarray) -> None:
        """:meth:`hold` of ``pos`` (elements ``px, py, pz``): the same maximum."""
        tx, ty, tz = target.tolist()
        ex, ey, ez = px - tx, py - ty, pz - tz
        tol = _EXACT_WITHIN * (1.0 + abs(px) + abs(py) + abs(pz) + abs(tx) + abs(ty) + abs(tz))
        if math.sqrt(ex * ex + ey * ey + ez * ez) >= self.max_hold_error_m - tol or math.isnan(ex + ey + ez):
            self.hold(pos, target)

    def leg_floats(self, pos: np.ndarray, px: float, py: float, pz: float, a: np.ndarray, b: np.ndarray) -> None:
        """:meth:`leg` of ``pos`` (elements ``px, py, pz``): the same maximum."""
        la, lb = a.tolist(), b.tolist()
        seg = self._segment
        if not seg or seg[0] != la or seg[1] != lb:  # as _from_segment_floats keeps it
            ab = b - a
            seg = self._segment = (la, lb, ab, ab.tolist(), float(ab @ ab))
        _, _, _, (abx, aby, abz), L2 = seg
        ax, ay, az = la
        dx, dy, dz = px - ax, py - ay, pz - az
        s = 0.0 if L2 == 0.0 else min(1.0, max(0.0, (dx * abx + dy * aby + dz * abz) / L2))
        ex, ey, ez = px - (ax + s * abx), py - (ay + s * aby), pz - (az + s * abz)
        tol = _EXACT_WITHIN * (1.0 + abs(px) + abs(py) + abs(pz) + abs(ax) + abs(ay) + abs(az) + abs(abx)
                               + abs(aby) + abs(abz))
        if math.sqrt(ex * ex + ey * ey + ez * ez) >= self.max_cross_track_m - tol or math.isnan(ex + ey + ez):
            self.leg(pos, a, b)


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

    def __post_init__(self) -> None:
        self._z0 = float(self.pos_ned_m[2])

    def update(self, pos: np.ndarray, path_error: np.ndarray, yaw_rad: float, yaw_rate: float, tilt: float,
               descending: bool = False) -> None:
        if not descending:  # a landing loses height on purpose
            self.altitude_loss_m = max(self.altitude_loss_m, float(pos[2] - self.pos_ned_m[2]))
        ex, ey, ez = path_error.tolist()
        self._maxima(ex, ey, ez, yaw_rad, yaw_rate, tilt)

    def update_rb(self, rb: np.ndarray, flight: "_Flight", descending: bool) -> None:
        """:meth:`update` from the rigid-body state ``rb`` (NED, m; quaternion; body rates) and ``flight``'s planned
        path, with the same arithmetic on floats (:func:`onboard.flight.rotations.quat_to_euler`'s yaw and
        :func:`~onboard.flight.rotations.tilt_angle_rad`): every physics sub-step after a fault comes here."""
        px, py, pz, _, _, _, w, x, y, z, _, _, yaw_rate = rb[:13].tolist()
        if not descending:
            self.altitude_loss_m = max(self.altitude_loss_m, pz - self._z0)
        ex, ey, ez = flight._path_error_floats(rb[0:3], px, py, pz)
        self._maxima(ex, ey, ez, yaw4(w, x, y, z), yaw_rate, tilt4(w, x, y, z))

    def _maxima(self, ex: float, ey: float, ez: float, yaw_rad: float, yaw_rate: float, tilt: float) -> None:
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
                 progress: Callable[[float, float], None] | None = None, camera_mode: str = "rendered") -> FlightReport:
    """Fly ``scenario`` in lockstep and return its flight report.

    ``wind_m_s`` overrides the mean wind speed of the sim parameters; ``duration_s``
    the scenario's time limit (sim seconds); ``faults`` replace the scenario's own.
    With ``fdi_enabled`` the observer bank runs at ``fdi_rate_hz`` and an identified
    failure switches the allocation to the reconfiguration table's state.
    ``model_airframe`` is what the FDI bank believes the vehicle to be (default: the
    simulated ``airframe`` itself); give it a different one to study model errors.
    For a precision landing, ``pad_offset_m`` (north, east) moves the pad away from where
    the mission's last waypoint expects it, ``camera_degradation`` is clean, mild or
    random, and ``blinding`` over-exposes the camera for a while during the descent; ``camera_mode`` "model"
    replaces rendering and detection by the measured camera model (:mod:`onboard.sim.camera_model`). Every topic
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
                     fdi or params_mod.load("fdi"), landing or params_mod.load("landing"), fdi_enabled, bus or Bus(),
                     model_airframe, pad_offset_m, camera_degradation, blinding, check_camera_mode(camera_mode))
    return flight.run(progress)


class _Flight:
    """One lockstep flight: the simulated world (vehicle, wind, camera, the fault plan, the truth metrics)
    stepped around the flight core, which flies it through the simulated link as it would a real one."""

    def __init__(self, scn: Scenario, seed: int, wind_m_s: float | None, airframe: ParamSet,
                 controller: ParamSet, sim: ParamSet, fdi: ParamSet, landing: ParamSet, fdi_enabled: bool, bus: Bus,
                 model_airframe: ParamSet | None, pad_offset_m: tuple[float, float], camera_degradation: str,
                 blinding: Blinding | None, camera_mode: str = "rendered"):
        if wind_m_s is not None:
            sim = sim.with_values(wind_speed_m_s=float(wind_m_s))
        self.scn, self.seed, self.sim, self.controller, self.bus = scn, seed, sim, controller, bus
        seeds = np.random.SeedSequence(seed).spawn(3)
        self.vehicle = SimVehicle(airframe, controller, sim, np.random.default_rng(seeds[0]),
                                  reconfiguration=table_from_airframe(airframe), start_ned_m=scn.start_ned_m)
        self.link = SimFlightLink(self.vehicle)
        v = self.vehicle
        self.wind = WindModel.from_params(sim, v.block_steps * v.dt_s, np.random.default_rng(seeds[1]))
        sub_rate = None
        if fdi_enabled:
            FdiBank.check_rates(fdi, sim["physics_rate_hz"], sim["runner_rate_hz"], controller["control_rate_hz"])
            sub_rate = fdi["fdi_rate_hz"]
        elif scn.faults:
            sub_rate = controller["control_rate_hz"]  # faults still start on time without FDI
        self.sub_steps = v.block_steps if sub_rate is None else sim["physics_rate_hz"] // sub_rate
        camera = sr305_camera()
        pad = PadLayout()
        # the flight computer's table: what an identification switches to
        self.core = FlightCore(self.link, camera, bus, airframe=model_airframe or airframe, controller=controller,
                               fdi=fdi, landing=landing, pad=pad, fdi_enabled=fdi_enabled,
                               reconfiguration=v.reconfiguration, has_camera=scn.precision_landing)
        self.tr = _Tracker(min_wp_dist_m=[math.inf] * len(scn.waypoints))
        self.land_target = np.array([scn.land_ne_m[0], scn.land_ne_m[1]])
        self.camera: LockstepCamera | None = None
        self.vision: PadVision | None = None
        if scn.precision_landing:
            self.land_target = np.array([scn.land_ne_m[0] + pad_offset_m[0], scn.land_ne_m[1] + pad_offset_m[1]])
            if camera_mode == "model":  # the measured camera model instead of rendering and detecting
                self.camera, self.vision = model_camera(camera, pad, tuple(self.land_target.tolist()),
                                                        np.random.default_rng(seeds[2]), camera_degradation, blinding)
            else:
                self.camera = LockstepCamera(camera, pad, tuple(self.land_target.tolist()),
                                             np.random.default_rng(seeds[2]), camera_degradation, blinding)
                self.vision = PadVision(pad, camera)
        self.land_point = np.array([self.land_target[0], self.land_target[1], 0.0])  # on the ground (NED, m)
        self.frame_period_s = 1.0 / landing["camera_rate_hz"]
        self.latency_s = landing["processing_latency_s"]
        self.pending = list(scn.faults)
        self.after: _AfterFault | None = None
        self._segment: tuple = ()  # the path error's last segment (a, b as lists, b - a as an array and a list, |b - a|^2)
        self._rec_rb = 4 + 2 * v.geometry.n  # where the truth's rigid-body state starts in a vehicle record row

    def _path_error(self, pos: np.ndarray) -> np.ndarray:
        """Vector (NED, m) from the planned path to ``pos``: the held point, the nearest point of the leg,
        or (landing) the vertical line of the landing target.

        Every physics sub-step after a fault comes here (:func:`_from_segment_kept`)."""
        core = self.core
        if core.landing_started:
            a, b = core.prev_target, self.land_point
        elif core.holding:
            return pos - core.target
        else:
            a, b = core.prev_target, core.target
        e, self._segment = _from_segment_kept(pos, a, b, self._segment)
        return e

    def _path_error_floats(self, pos: np.ndarray, px: float, py: float, pz: float) -> tuple[float, float, float]:
        """:meth:`_path_error` of ``pos`` (elements ``px, py, pz``) as three floats, with the same arithmetic."""
        core = self.core
        if core.landing_started:
            a, b = core.prev_target, self.land_point
        elif core.holding:
            tx, ty, tz = core.target.tolist()
            return px - tx, py - ty, pz - tz
        else:
            a, b = core.prev_target, core.target
        ex, ey, ez, self._segment = _from_segment_floats(pos, px, py, pz, a, b, self._segment)
        return ex, ey, ez

    # ------------------------------------------------------------------ the fault plan, every sub-tick
    def _faults_due(self) -> None:
        v = self.vehicle
        rb = v.ws.rb
        alt = -rb.item(2)  # height of the centre of mass above the take-off point (CONVENTIONS.md)
        for plan in list(self.pending):
            due = (plan.at_t_s is not None and v.t_s >= plan.at_t_s - 1e-9) or (
                plan.below_alt_m is not None and v.airborne and rb.item(5) > 0.0 and alt <= plan.below_alt_m)
            if not due:
                continue
            self.pending.remove(plan)
            # the operator's command, as the API or the CLI would give it
            self.core.handle(InjectFault(plan.rotor, FaultKind(plan.kind), plan.factor))
            if self.after is None:
                yaw = quat_to_euler(v.ws.rb[6:10])[2]
                self.after = _AfterFault(v.t_s, v.ws.rb[0:3].copy(), yaw, during_landing=self.core.landing_started)

    def _fault_bounds(self, k: int) -> tuple[int, float]:
        """For up to ``k`` sub-steps in one call with faults pending: how many may go (a fault due by time at the
        start of a later one ends them before it) and the altitude (m) below which the call must stop to check
        the faults (``SimVehicle.advance_recorded``); the same tests :meth:`_faults_due` makes at each start."""
        v, sub = self.vehicle, self.sub_steps
        stop_below_m = -math.inf
        for plan in self.pending:
            if plan.at_t_s is not None:
                for j in range(1, k):  # v.t_s at the start of sub-step j from now
                    if (v.step_count + j * sub) * v.dt_s >= plan.at_t_s - 1e-9:
                        k = j
                        break
            if plan.below_alt_m is not None and v.airborne:  # airborne changes only between runner ticks
                stop_below_m = max(stop_below_m, float(plan.below_alt_m))
        return k, stop_below_m

    def _sub_steps_recorded(self, k: int, stop_below_m: float) -> int:
        """Up to ``k`` sub-steps in one compiled call (:meth:`SimVehicle.advance_recorded`, stopping after one that
        ends descending at or below ``stop_below_m``), then what each would have been followed by: its FDI sample
        to the core (or, once the decision is final, the newest time) and the truth metrics after a fault. The same
        numbers and calls as single sub-steps, provided none but the last sample can reconfigure the vehicle
        (``FlightCore.fdi_free_samples``) and no fault is due by time before the last (:meth:`_fault_bounds`).
        Returns the sub-steps done."""
        v, core, link, sub = self.vehicle, self.core, self.link, self.sub_steps
        rec = v.advance_recorded(k * sub, sub, stop_below_m)
        if core.bank is not None:
            if core.fdi_final():
                core.fdi_time(v.imu_t_s)
            else:
                core.fdi_block(link.fdi_sample_block(rec, sub))
        self._after_rows(rec)
        return rec.shape[0]

    def _after_rows(self, rec: np.ndarray) -> None:
        """The truth metrics after a fault, after each sub-step of the record ``rec`` (``vehicle.REC_COLUMNS``)."""
        after = self.after
        if after is not None:
            rb0 = self._rec_rb
            for row in rec:
                if row.item(-1) == 0.0:  # no touchdown yet (SimVehicle.touchdown)
                    after.update_rb(row[rb0:rb0 + 13], self, self.core.landing_started)

    def _sub_steps_quiet(self, k: int, stop_below_m: float, bank) -> int:
        """Up to ``k`` sub-steps in one compiled call that hands the FDI ``bank`` each sample as it is made
        (:meth:`SimVehicle.advance_fdi`, while ``FlightCore.fdi_feed`` admits it), stopping after the first loud one
        (its decision goes to the core before the vehicle moves on) or after one that ends descending at or below
        ``stop_below_m``; then the truth metrics after a fault. The same numbers and calls as
        :meth:`_sub_steps_recorded`. Returns the sub-steps done."""
        v, sub = self.vehicle, self.sub_steps
        rec, taken, active = v.advance_fdi(k * sub, sub, stop_below_m, bank.feed_inputs())
        # the last sample is the newest IMU sample (its time as FdiSampleBlock's)
        self.core.fdi_fed(taken, active, v.imu_t_s, lambda: self.link.fdi_sample_block(rec, sub))
        self._after_rows(rec)
        return rec.shape[0]

    # ------------------------------------------------------------------ the truth metrics, every runner tick
    def _track(self, t: float, rb: np.ndarray) -> None:
        """The truth metrics of the rigid-body state ``rb`` (the vehicle's: NED, m; quaternion) at ``t``."""
        v, tr, core = self.vehicle, self.tr, self.core
        pos = rb[0:3]
        px, py, pz, _, _, _, w, x, y, z = rb[:10].tolist()
        tr.max_tilt_rad = max(tr.max_tilt_rad, tilt4(w, x, y, z))  # v.tilt_rad
        for i, wp in enumerate(self.scn.waypoints):
            wx, wy, wz = wp.pos_ned_m
            d = math.sqrt((px - wx) ** 2 + (py - wy) ** 2 + (pz - wz) ** 2)
            if d < tr.min_wp_dist_m[i]:
                tr.min_wp_dist_m[i] = d
        if not core.landing_started:
            leg = core.legs[core.leg_i]
            if leg.kind == "hold" or core.reached_t is not None:
                settle = SETTLE_S if leg.kind == "hold" else min(SETTLE_S, 0.5 * leg.hold_s)
                if t - (core.reached_t if core.reached_t is not None else core.leg_t0) > settle:
                    tr.hold_floats(pos, px, py, pz, leg.target)
            else:
                tr.leg_floats(pos, px, py, pz, core.prev_target, leg.target)
        elif v.mode in (FlightMode.LAND, FlightMode.VELOCITY):
            tr.leg_floats(pos, px, py, pz, core.prev_target, self.land_point)

    def _frame(self, t: float, st) -> None:
        """A camera frame now: rendered from the truth, detected as the runner's vision thread would."""
        img = self.camera.capture(t, self.vehicle.ws.rb, self.core.loop.active)
        if img is None:
            self.core.observe(t, None)
            return
        det = self.vision.detect(img, t, st.q_ned_frd)
        self.core.observe(t + self.latency_s, det.pad)

    # ------------------------------------------------------------------ the flight
    def run(self, progress: Callable[[float, float], None] | None) -> FlightReport:
        v, scn, bus, core, link = self.vehicle, self.scn, self.bus, self.core, self.link
        outcome: FlightOutcome | None = None
        crash_reason: str | None = None
        done_t: float | None = None
        next_progress = 0.0
        next_frame_t = 0.0
        n_sub = v.block_steps // self.sub_steps
        sub = self.sub_steps
        if self.camera is not None and bus.wanted("truth/pad"):
            bus.publish("truth/pad", self.camera.pad_truth(0.0))
        if scn.mission is not None:  # the runner's upload: the flight core takes the mission's fence and rally
            core.handle(UploadMission(scn.mission))
        core.fly(FlightPlan.of(scn), link.vehicle_state())
        wall0 = time.perf_counter()
        try:
            while v.t_s < scn.duration_s - 1e-9:
                self.wind.step_into(v.wind_ned_m_s)
                i = 0
                while i < n_sub:
                    if self.pending:
                        self._faults_due()
                    bank = core.fdi_feed() if core.bank is not None else None
                    # while nothing is detected, the rest of the tick (up to a sub-step at whose start a fault could
                    # be due) goes in one compiled call that hands the bank each sample, up to the first loud one;
                    # else the sub-steps up to the next one whose sample could reconfigure the vehicle
                    k = n_sub - i if bank is not None else core.fdi_free_samples(n_sub - i)
                    stop_below_m = -math.inf
                    if self.pending and k > 1:
                        k, stop_below_m = self._fault_bounds(k)
                    if bank is not None:
                        i += self._sub_steps_quiet(k, stop_below_m, bank)
                    elif k == 1:
                        v.advance(sub)
                        if core.bank is not None:
                            if core.fdi_final():  # the sample would change nothing but the core's clock
                                core.fdi_time(v.imu_t_s)
                            else:
                                core.fdi(link.fdi_sample())
                        if self.after is not None and v.touchdown() is None:
                            self.after.update_rb(v.ws.rb, self, core.landing_started)
                        i += 1
                    else:
                        i += self._sub_steps_recorded(k, stop_below_m)
                v.update_modes(v.block_steps * v.dt_s)
                t = v.t_s
                st = link.vehicle_state()
                if self.camera is not None and core.loop_armed and t >= next_frame_t - 1e-9:
                    next_frame_t = t + self.frame_period_s
                    self._frame(t, st)
                self._track(t, v.ws.rb)
                core.step(st)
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
                    core.crashed(crash_reason or "crash")
                    break
                if v.disarmed_after_landing and td is not None:
                    if done_t is None:
                        done_t = t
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
        v, scn, tr, core = self.vehicle, self.scn, self.tr, self.core
        td = v.touchdown()
        landed = outcome == FlightOutcome.LANDED
        a = self.after
        report = FlightReport(
            scenario=scn.name,
            seed=int(self.seed),
            outcome=outcome,
            landing_error_m=landing_error_m(td, self.land_target) if (td and landed) else None,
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
            fault=core.fault_summary(),
            fdi=core.fdi_summary() if core.bank is not None else None,
            altitude_loss_m=a.altitude_loss_m if (a and not a.during_landing) else None,
            landing=None if self.camera is None else core.loop.report(td.t_s if td else None),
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
                "fdi_enabled": core.bank is not None,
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


def landing_error_m(td, target_ne_m) -> float:
    """Horizontal distance (m) of touchdown ``td`` from the landing target (north, east, m): the pad's truth."""
    return float(np.linalg.norm(np.array(td.pos_ne_m) - np.asarray(target_ne_m, dtype=float)))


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


#: topics the simulated world publishes every runner tick (the flight core publishes the flight computer's
#: state and commands it receives through the link), and how each message is built
VEHICLE_TOPICS = {
    "truth/vehicle_state": SimVehicle.truth,
    "sensors/imu": SimVehicle.imu_sample,
    "truth/motor_thrusts": SimVehicle.motor_thrusts,
    "fc/allocation_status": SimVehicle.allocation_status,
}


def _publish(bus: Bus, vehicle: SimVehicle) -> None:
    for topic, build in VEHICLE_TOPICS.items():
        if bus.wanted(topic):
            bus.publish(topic, build(vehicle))


__all__ = ["SCENARIOS", "Scenario", "Waypoint", "FaultPlan", "run_scenario", "scenario_from_mission", "ParamError"]
