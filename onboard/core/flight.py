"""The flight core: mission progress, operator commands, FDI handling, the landing loop, events and the
flight's own figures, with no thread and no clock of its own.

It is stepped with what arrived: :meth:`FlightCore.step` with each new vehicle state (telemetry),
:meth:`FlightCore.fdi` with each FDI sample (gyro and motor commands), :meth:`FlightCore.observe`
with each processed camera frame (in real time followed by :meth:`FlightCore.landing_step`, so that the
setpoint that uses it goes out at once rather than at the next telemetry), :meth:`FlightCore.handle` with each operator command. What it
sends goes through the flight link it was given (:class:`onboard.links.FlightLink`): set-points,
take-off, land, the reconfiguration after an identification, fault injection.

Two clocks drive it and nothing else differs:

- in real time, :class:`onboard.rt.Runner` calls it from its control thread, on each telemetry
  update of a MAVLink, UART or simulated link, with frames from the vision thread;
- in lockstep, :mod:`onboard.sim.scenarios` steps the simulated world and calls it at the same
  points of each runner period, through the same simulated link and camera.

Every topic it publishes is in :mod:`onboard.topics`.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from onboard.commands import (Abort, ClearFault, Command, CommandError, Hold, InjectFault, Land,
                              SetLandingParams, StartMission, UploadMission)
from onboard.core.fence import FenceGuard
from onboard.core.plan import FlightPlan, Leg, heading_error_rad, plan_from_mission, plan_legs, return_legs
from onboard.fdi.bank import FdiBank, FdiSampleBlock
from onboard.fdi.handling import fdi_update
from onboard.flight.geometry import FailureState
from onboard.flight.reconfig import table_from_airframe
from onboard.flight.rotations import quat_to_euler
from onboard.landing.loop import LandingLoop
from onboard.links import FdiSample, refuse_fault_kind
from onboard.mission import LocalPosition, MissionError, describe, global_to_local
from onboard.mission.fence import return_destination
from onboard.msgs import (Event, FaultEvent, FdiStatus, FlightMode, MissionWaypoints, PadObservation,
                          PositionSetpoint, VehicleState, VelocitySetpoint, fault_text, to_dict)
from onboard.params import ParamSet
from onboard.topics import topic_of
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout

#: what the mission is doing (the API's ``mission.state``)
MISSION_STATES = ("idle", "takeoff", "waypoint", "landing", "landed", "holding", "aborted", "crashed")
_FLYING = ("takeoff", "waypoint", "landing")
#: a waypoint with a heading is done once the heading is within this of it, or this long after it was reached
HEADING_TOLERANCE_RAD = math.radians(10.0)
HEADING_TIMEOUT_S = 15.0


def _within(pos_ned_m: tuple, target: np.ndarray, radius_m: float) -> bool:
    """``np.linalg.norm(np.array(pos_ned_m) - target) <= radius_m``, the same answer: estimated in plain floats, and
    computed so only where the distance comes within 1e-9 of the radius (times 1 m plus the coordinates'
    magnitudes), where the two could round to different sides (they differ by some 1e-16 of those magnitudes)."""
    # Python floats (float64) whatever the inputs' types, so that the band holds (float32 would round coarser)
    px, py, pz = (float(c) for c in pos_ned_m)
    tx, ty, tz = target.tolist()
    r = float(radius_m)
    ex, ey, ez = px - tx, py - ty, pz - tz
    d = math.sqrt(ex * ex + ey * ey + ez * ez)
    tol = 1e-9 * (1.0 + abs(px) + abs(py) + abs(pz) + abs(tx) + abs(ty) + abs(tz) + r)
    if d > r + tol:
        return False
    if d < r - tol:
        return True
    return bool(np.linalg.norm(np.array(pos_ned_m) - target) <= radius_m)  # near the edge, or not a number


class FlightCore:
    """The onboard flight logic around one flight link (see the module docstring).

    ``airframe`` is what the FDI bank believes the vehicle to be; ``reconfiguration`` the table
    (failed rotor -> failure state) an identification switches the allocation to (default: the
    airframe's). ``has_camera``: a landing may be flown by vision (otherwise a plain one).
    ``allow_faults`` permits fault injection on a real vehicle (always permitted when the link
    says it is simulated). ``fc_mission``: the flight computer flies the waypoints in its own
    mission mode (a link whose capabilities say so), with the mission's payload items in their place
    between them, and the core takes over for the landing.
    """

    def __init__(self, link, camera: CameraModel, bus, *, airframe: ParamSet, controller: ParamSet, fdi: ParamSet,
                 landing: ParamSet, pad: PadLayout | None = None, fdi_enabled: bool = True,
                 reconfiguration: dict[int, FailureState] | None = None, has_camera: bool = True,
                 allow_faults: bool = False, fc_mission: bool = False):
        self.link, self.camera, self.bus = link, camera, bus
        caps = link.capabilities
        self.simulated = caps.simulated
        self.allow_faults = allow_faults or caps.simulated
        if fc_mission and not caps.fc_mission:
            raise ValueError(f"the {link.name} link cannot hand a mission to the flight computer")
        self.fc_mission = fc_mission
        self.has_camera = has_camera
        self.landing_params = landing
        self.pad = pad or PadLayout()
        self.bank = FdiBank(airframe, fdi) if fdi_enabled else None
        self.reconfiguration = table_from_airframe(airframe) if reconfiguration is None else reconfiguration
        self.fc_limits = (controller["max_speed_xy_m_s"], controller["max_climb_m_s"], controller["max_descent_m_s"])
        self._inner_ids = {m.marker_id for m in self.pad.inners}
        self.loop = self._new_loop()
        #: the landing loop is predicted and stepped: from the last leg of a precision mission, or a landing
        self.loop_armed = False
        self.mission = None  # the uploaded mission (onboard.mission.Mission)
        self.plan: FlightPlan | None = None  # the plan being flown
        self.state = "idle"
        self.legs: list[Leg] = []
        self.leg_i = 0
        self.leg_t0 = 0.0
        self.reached_t: float | None = None
        self.prev_target: np.ndarray | None = None
        self.target: np.ndarray | None = None
        self.holding = False  # on the plan: holding a point (not flying a leg)
        self.landing_started = False  # the mission ended in a landing (plain or by vision)
        self.injected: list[FaultEvent] = []
        self.false_alarms = 0
        self.crash: str | None = None
        self.t_s = 0.0  # the newest time the core has heard of (vehicle clock, s)
        self.fc_fdi: FdiStatus | None = None  # the flight computer's own FDI, where the link reports it
        self._fc_items = 0
        #: called with each uploaded mission's plan (the simulated world lays its pad at the land point)
        self.on_plan: Callable[[FlightPlan], None] | None = None
        self.fence_guard = FenceGuard(self, controller["max_acc_xy_m_s2"])

    # ------------------------------------------------------------------ what arrived
    def handle(self, cmd: Command) -> dict:
        """Carry out an operator command now; its result, or CommandError saying why not."""
        st = self.link.vehicle_state()
        self.t_s = max(self.t_s, st.t_s)
        do = self._HANDLERS.get(type(cmd))
        if do is None:
            raise CommandError(f"unknown command {type(cmd).__name__}", 400)
        return do(self, cmd, st)

    def _upload(self, cmd: UploadMission, st: VehicleState) -> dict:
        if self.state in _FLYING and st.armed:
            raise CommandError("a mission is being flown: abort or land before uploading another", 409)
        try:
            plan = plan_from_mission(cmd.mission, **self._plan_options())
        except MissionError as exc:
            raise CommandError(f"the mission cannot be flown: {exc}", 422) from None
        self.fence_guard.upload(cmd.mission)  # to a flight computer that takes it (onboard.core.fence)
        self.mission = cmd.mission
        if self.on_plan is not None:
            self.on_plan(plan)
        self._publish(MissionWaypoints(self.t_s, tuple(w.pos_ned_m for w in plan.waypoints), tuple(plan.land_ne_m)))
        return {"items": len(cmd.mission.items), "waypoints": len(plan.waypoints),
                "precision_landing": plan.precision_landing,
                "summary": [describe(item, i + 1) for i, item in enumerate(cmd.mission.items)],
                "payload_items": len(plan.payload),
                "geofence": [name for name, _ in cmd.mission.geofence.fences()],
                "rally_points": len(cmd.mission.rally)}

    def _start(self, cmd: StartMission, st: VehicleState) -> dict:
        if self.mission is None:
            raise CommandError("no mission loaded: upload one first", 404)
        if self.state in _FLYING or (st.armed and not st.on_ground):
            raise CommandError(f"the vehicle is flying (mission {self.state}): land before starting a mission", 409)
        self.fly(plan_from_mission(self.mission, **self._plan_options()), st)
        return {"ok": True}

    def _land(self, cmd: Land, st: VehicleState) -> dict:
        self._require_airborne(st)
        if not self.has_camera:
            self.loop.active = False
            self.link.land()
            self.state = "landing"
            self.event("mode", "land (no camera: plain landing)")
        else:
            self._start_landing(st.t_s)
        return {"ok": True}

    def _abort(self, cmd: Abort, st: VehicleState) -> dict:
        self._require_airborne(st)
        self.loop.active = False
        pos = np.array(st.pos_ned_m)
        pos[2] -= self.landing_params["abort_climb_m"]
        self.link.goto(pos)
        self.state = "aborted"
        self.event("mode", f"abort: climb {self.landing_params['abort_climb_m']:g} m and hold")
        return {"ok": True}

    def _hold(self, cmd: Hold, st: VehicleState) -> dict:
        self._require_airborne(st)
        self.loop.active = False
        self.link.hold()
        self.state = "holding"
        self.event("mode", "hold")
        return {"ok": True}

    def _fault(self, cmd: InjectFault | ClearFault, st: VehicleState) -> dict:
        if not self.allow_faults:
            raise CommandError("fault injection is refused on a real vehicle unless the runner was started "
                               "with --allow-faults", 403)
        if isinstance(cmd, InjectFault):
            refuse_fault_kind(self.link, cmd)
            ev = self.link.inject_fault(cmd)
            self.injected.append(ev)
        else:
            ev = self.link.clear_fault(cmd)
        self._publish(ev, "faults")
        self.event("fault", fault_text(ev))
        return to_dict(ev)

    def _set_landing_params(self, cmd: SetLandingParams, st: VehicleState) -> dict:
        self.landing_params = self.landing_params.with_values(**cmd.values)
        if not self.loop.active:
            self.loop = self._new_loop()
        else:  # a landing in progress flies on with the new values from its next step
            self.loop.p = self.loop.controller.p = self.landing_params
        return {f"landing.{k}": self.landing_params[k] for k in cmd.values}

    _HANDLERS: dict[type, Callable[["FlightCore", Any, VehicleState], dict]] = {
        UploadMission: _upload, StartMission: _start, Land: _land, Abort: _abort, Hold: _hold,
        InjectFault: _fault, ClearFault: _fault, SetLandingParams: _set_landing_params,
    }

    def fdi(self, s) -> None:
        """One FDI sample (:class:`onboard.links.FdiSample`) through the observer bank; reconfigure on identification."""
        if self.fdi_final():
            self.fdi_time(s.t_s)
            return
        if s.t_s > self.t_s:
            self.t_s = s.t_s
        bank, bus = self.bank, self.bus
        wanted = bus.wanted("fdi/status")
        if fdi_update(bank, self.link, s, self.event, self.reconfiguration) and not self.injected:
            self.false_alarms += 1
        if wanted:
            bus.publish("fdi/status", bank.status())

    def fdi_block(self, block: FdiSampleBlock) -> None:
        """:meth:`fdi` on each sample of ``block`` (oldest first); a world that feeds the bank in its own compiled
        call while nothing is detected uses :meth:`fdi_feed` instead."""
        for j in range(len(block)):
            self.fdi(self._block_sample(block, j))

    def fdi_feed(self) -> FdiBank | None:
        """The bank, where a world may hand it the samples it makes in its own compiled call (``FdiBank.feed_inputs``)
        and then tell :meth:`fdi_fed` what it did: nobody listens on fdi/status and the bank admits it
        (``FdiBank.feed_ready``: nothing detected); else None."""
        bank = self.bank
        if bank is None or not bank.feed_ready() or self.bus.wanted("fdi/status"):
            return None
        return bank

    def fdi_fed(self, taken: int, active: bool, t_s: float, block: Callable[[], FdiSampleBlock]) -> None:
        """A world has handed the bank (:meth:`fdi_feed`) its samples, the last at ``t_s``, in its compiled call,
        which stepped the observers on ``taken`` of them and left the bank running or not (``active``): what
        :meth:`fdi` on each would have done, the decision on a loud last one here (``block()`` gives the samples,
        called only then)."""
        loud = self.bank.fed(taken, active, t_s)
        if t_s > self.t_s:
            self.t_s = t_s
        if not loud:
            return
        b = block()
        if fdi_update(self.bank, self.link, self._block_sample(b, len(b) - 1), self.event, self.reconfiguration,
                      stepped=True) and not self.injected:
            self.false_alarms += 1

    @staticmethod
    def _block_sample(b: FdiSampleBlock, j: int) -> FdiSample:
        return FdiSample(b.t_s[j], b.gyro_frd_rad_s[j], b.thrust_cmd_n[j], b.tilt_cmd_rad[j], b.airborne,
                         b.altitude_m[j])

    def fdi_final(self) -> bool:
        """Whether :meth:`fdi` takes only the time of a sample now: identified and the allocation switched, the
        decision is final (FdiBank.step changes nothing of it any more), so stepping the observers on would only keep
        their residuals for a listener on fdi/status, and there is none (a lockstep campaign flight: most of its
        samples come after the fault). Should one come, the observers restart from that sample (FdiBank.step resets
        an inactive bank). A lockstep world then hands :meth:`fdi_time` the time instead of building the sample."""
        return self.bank.decision.handled_rotor is not None and not self.bus.wanted("fdi/status")

    def fdi_free_samples(self, limit: int) -> int:
        """How many FDI samples (1 to ``limit``) may be made before :meth:`fdi` is handed any: none but the last of
        them can bring an identification and so reconfigure the link (``FdiBank.samples_before_decision``); ``limit``
        without a bank. A lockstep world advances that many sub-steps in one call."""
        return limit if self.bank is None else self.bank.samples_before_decision(limit)

    def fdi_time(self, t_s: float) -> None:
        """What :meth:`fdi` does with a sample at ``t_s`` while :meth:`fdi_final` holds."""
        if t_s > self.t_s:
            self.t_s = t_s
        self.bank.active = False

    def observe(self, arrival_t_s: float, obs: PadObservation | None) -> None:
        """A processed frame (``obs`` None: no pad in it) reaches the landing loop at ``arrival_t_s`` (vehicle clock).

        Frames before the landing loop is armed are not kept: the estimator starts on the last leg.
        Safe to call from another thread than :meth:`step`'s.
        """
        if obs is not None and self.bus.wanted("vision/pad"):
            self.bus.publish("vision/pad", obs)
        if self.loop_armed:
            self.loop.observe(arrival_t_s, obs)

    def step(self, st: VehicleState, fc_fdi: FdiStatus | None = None) -> None:
        """One tick on a new vehicle state: the landing loop, the mission, the landing's end, what to publish.

        ``fc_fdi`` is the flight computer's own FDI status where the link reports one (no bank here).
        """
        self.t_s = st.t_s
        if fc_fdi is not None:
            self.fc_fdi = fc_fdi
        if self.loop_armed and (self._loop_t is None or st.t_s > self._loop_t):  # not stepped at it already
            self._loop_step(st)
        self._mission_step(st)
        self.fence_guard.check(st)  # the mission's geofence (onboard.core.fence)
        if self.state == "landing" and not st.armed and (self.loop.done or (not self.loop.active and st.on_ground)):
            self.state = "landed"
            self.event("landed", "touchdown, disarmed" if self.loop.done else "landed, disarmed")
        self._publish(st, "fc/vehicle_state")
        if self.link.capabilities.motor_commands and self.bus.wanted("fc/motor_commands"):
            self.bus.publish("fc/motor_commands", self.link.motor_commands())
        self._publish_setpoint(st.t_s)

    def landing_step(self, st: VehicleState) -> bool:
        """A pad observation has arrived (real time): the landing loop steps now, on the newest vehicle state ``st``,
        rather than at the next telemetry (:meth:`step` does not step it again at the same time). False, and
        nothing done, when the loop is not armed or ``st`` is not newer than the loop's last step (the next
        state, or the next telemetry, applies the observation)."""
        if not self.loop_armed or (self._loop_t is not None and st.t_s <= self._loop_t):
            return False
        self.t_s = max(self.t_s, st.t_s)
        self._loop_step(st)
        self._publish_setpoint(st.t_s)
        return True

    def _loop_step(self, st: VehicleState) -> None:
        """The landing loop on ``st``: predict the estimator, apply the observations due, one controller step."""
        self._loop_t = st.t_s
        vel = st.vel_ned_m_s  # tuples of floats: the estimator checks them (one place), the loop reads them as floats
        self.loop.predict(st.t_s, vel, st.q_ned_frd)
        detected, handled = self.fdi_flags()
        # the body-rate magnitude from omega, computed by the controller only where it needs it (after an abort)
        self.loop.control(st.t_s, vel, None, detected, handled, st.omega_frd_rad_s)

    def _publish_setpoint(self, t_s: float) -> None:
        sp = self.loop.last_setpoint_ned_m_s
        if self.loop.active and not self.loop.done and sp is not None:
            self._publish(VelocitySetpoint(t_s, tuple(float(x) for x in sp), 0.0))

    def land_where_it_is(self, st: VehicleState, why: str) -> bool:
        """Hold, then land where the vehicle is (the runner stopping); False when it is not flying."""
        if not st.armed or st.on_ground or self.crash is not None:
            return False
        self.event("mode", f"{why}: hold, then land where the vehicle is")
        self.loop.active = False
        self.link.hold()
        self.link.land()
        self.state = "landing"
        return True

    def crashed(self, reason: str) -> None:
        """The vehicle crashed (a simulated world's truth says so)."""
        if self.crash is None:
            self.crash = reason
            self.state = "crashed"
            self.event("crash", reason)

    # ------------------------------------------------------------------ the mission
    def fly(self, plan: FlightPlan, st: VehicleState) -> None:
        """Start flying ``plan`` from where the vehicle is: take off (or hand it to the flight computer)."""
        self.plan = plan
        self.legs = plan_legs(plan, np.array(st.pos_ned_m))
        self.leg_i, self.leg_t0, self.reached_t = 0, st.t_s, None
        self.prev_target = np.array(st.pos_ned_m)
        self.target = self.legs[0].target
        self.holding = False
        self.landing_started = False
        self.leg_yaw_rad = None
        self.loop = self._new_loop()
        self.loop_armed = False
        self.state = "takeoff"
        if self.fc_mission:
            wps = [(leg.target, leg.speed_m_s, leg.radius_m, leg.hold_s) for leg in self.legs
                   if leg.kind not in ("takeoff", "hold")]
            self._fc_items = self.link.fly_mission(plan.takeoff_alt_m, wps, payload=plan.payload)
            extra = f" and {len(plan.payload)} payload items" if plan.payload else ""
            self.event("mode", f"mission handed to the flight computer: take-off to {plan.takeoff_alt_m:g} m, "
                                f"{len(wps)} waypoints{extra} in its mission mode")
            return
        self.link.takeoff(plan.takeoff_alt_m)
        self.event("mode", f"mission started: take-off to {plan.takeoff_alt_m:g} m")

    def _mission_step(self, st: VehicleState) -> None:
        if self.state not in ("takeoff", "waypoint") or not self.legs:
            return
        if self._fc_items:
            self._fc_mission_step(st)
            return
        t = st.t_s
        leg = self.legs[self.leg_i]
        self.holding = leg.kind == "hold" or self.reached_t is not None
        if leg.kind == "takeoff":
            done = st.mode == FlightMode.POSITION
        elif leg.kind == "hold":
            done = t - self.leg_t0 >= self.plan.hold_after_takeoff_s
        else:
            if self.reached_t is None and _within(st.pos_ned_m, leg.target, leg.radius_m):
                self.reached_t = t
                self.event("waypoint", f"reached {leg.kind} {self.leg_i - 1} at {np.round(leg.target, 2).tolist()}")
            done = self.reached_t is not None and t - self.reached_t >= leg.hold_s
            if done and self.leg_yaw_rad is not None and t - self.reached_t < HEADING_TIMEOUT_S:
                yaw = float(quat_to_euler(np.array(st.q_ned_frd))[2])
                done = heading_error_rad(yaw, self.leg_yaw_rad) <= HEADING_TOLERANCE_RAD
        if not done:
            return
        self.prev_target = leg.target
        self.leg_i += 1
        self.leg_t0, self.reached_t = t, None
        if self.leg_i < len(self.legs):
            nxt = self.legs[self.leg_i]
            self.target = nxt.target
            self.holding = nxt.kind == "hold"
            self.state = "waypoint"
            self.leg_yaw_rad = self._leg_heading(nxt, st)
            if nxt.kind != "hold":
                if self.leg_yaw_rad is None:
                    self.link.goto(nxt.target, speed_m_s=nxt.speed_m_s)
                else:
                    self.link.goto(nxt.target, speed_m_s=nxt.speed_m_s, yaw_rad=self.leg_yaw_rad)
            if self.bus.wanted("fc/position_setpoint"):
                yaw = float(quat_to_euler(np.array(st.q_ned_frd))[2])
                self.bus.publish("fc/position_setpoint", PositionSetpoint(t, tuple(nxt.target.tolist()), yaw))
            if self.leg_i >= len(self.legs) - 1 and self.plan.precision_landing and self.has_camera:
                self.loop_armed = True  # the pad comes into view on the last leg: the estimator starts now
        else:
            self._mission_end(t)

    def _fc_mission_step(self, st: VehicleState) -> None:
        """The flight computer flies the waypoints: follow its progress, land once it has reached the last."""
        reached, total = self.link.mission_progress()
        if self.state == "takeoff" and -st.pos_ned_m[2] >= 0.8 * self.plan.takeoff_alt_m:
            self.state = "waypoint"
        if self.leg_i != reached and reached > 0:
            self.event("waypoint", f"the flight computer reached mission item {reached} of {total}")
            self.leg_i = reached
        if total == self._fc_items and reached >= total and self.state == "waypoint":
            self._fc_items = 0
            self._mission_end(st.t_s)

    def _mission_end(self, t: float) -> None:
        """The last leg is done: hold (a plan that ends holding), else a precision landing with a camera, else a
        plain one at the land point."""
        if self.plan.end == "hold":
            self.leg_i, self.reached_t = len(self.legs) - 1, t  # holding the last leg's point
            self.link.hold()
            self.holding = True
            self.state = "holding"
            self.event("mode", "mission done, no landing in it: hold at the last point (landing.mission_end = hold)")
            return
        self.landing_started = True
        self.holding = False
        if self.plan.precision_landing and self.has_camera:
            self._start_landing(t)
        else:
            self.link.land(np.array(self.plan.land_ne_m, dtype=float))
            self.state = "landing"
            self.event("mode", "land")

    def _plan_options(self) -> dict:
        """How a mission's plan ends and returns: the ``landing`` parameters (``mission_end``, ``rtl_alt_m``,
        ``rtl_descend_alt_m``)."""
        p = self.landing_params
        return {"end_action": p["mission_end"], "return_alt_m": p["rtl_alt_m"],
                "return_descend_alt_m": p["rtl_descend_alt_m"]}

    def _leg_heading(self, leg: Leg, st: VehicleState) -> float | None:
        """The heading (rad) to fly ``leg`` with: its waypoint's, resolved now if relative; None: keep the heading
        (also where the link carries no heading)."""
        wp = leg.waypoint
        if wp is None or wp.yaw_deg is None:
            return None
        if not self.link.capabilities.heading:
            self.event("mode", f"heading {wp.yaw_deg:g} deg not flown: the {self.link.name} link carries no heading")
            return None
        yaw = math.radians(wp.yaw_deg)
        if wp.yaw_relative:
            yaw += float(quat_to_euler(np.array(st.q_ned_frd))[2])
        return (yaw + math.pi) % (2.0 * math.pi) - math.pi

    def return_to_launch(self, reason: str) -> None:
        """Fly home and land (a fence breach, an operator; a mission's RETURN_TO_LAUNCH is its plan's end): climb
        to at least ``landing.rtl_alt_m``, fly above home (the nearest rally point where the mission has rally
        points), descend to ``landing.rtl_descend_alt_m`` and land: on the pad by vision at home with a camera,
        else a plain landing. Nothing happens on the ground; ``reason`` goes into the event."""
        st = self.link.vehicle_state()
        self.t_s = max(self.t_s, st.t_s)
        if not st.armed or st.on_ground or self.crash is not None:
            return
        here = np.array(st.pos_ned_m, dtype=float)
        rally = self.mission.rally if self.mission is not None else ()
        target, k = return_destination(here[:2], [self._rally_ne(r) for r in rally])  # as validation checked it
        where = "home" if k is None else f"rally point {k}"
        p = self.landing_params
        base = self.plan or FlightPlan(takeoff_alt_m=max(-float(here[2]), 1.0))
        self.plan = replace(base, waypoints=(), land_ne_m=tuple(target), end="return",
                            precision_landing=where == "home", return_alt_m=p["rtl_alt_m"],
                            return_descend_alt_m=p["rtl_descend_alt_m"])
        self._fc_items = 0
        self.loop.active = False
        self.loop = self._new_loop()
        self.loop_armed = False
        self.legs = return_legs(self.plan, here) or [Leg("return", here, None)]
        self.leg_i, self.leg_t0, self.reached_t, self.leg_yaw_rad = 0, st.t_s, None, None
        self.prev_target = here
        self.target = self.legs[0].target
        self.landing_started = False
        self.holding = False
        self.state = "waypoint"
        if self.plan.precision_landing and self.has_camera and len(self.legs) == 1:
            self.loop_armed = True
        self.event("mode", f"return to launch ({reason}): at {max(-float(here[2]), p['rtl_alt_m']):.1f} m to "
                           f"{where}, then land")
        self.link.goto(self.target)

    def _rally_ne(self, rally) -> tuple[float, float]:
        """(north, east) m of a rally point from home."""
        pos = rally.position
        if isinstance(pos, LocalPosition):
            return (pos.north_m, pos.east_m)
        return global_to_local(pos.lat_deg, pos.lon_deg, self.mission.home)

    def _start_landing(self, t: float) -> None:
        if not self.loop_armed or self.loop.started_t is not None:
            self.loop = self._new_loop()
            self.loop_armed = True
        d = self.bank.decision if self.bank is not None else None
        if d is not None and d.handled_rotor is not None:  # flown on since: the landing need not abort for it
            self.loop.controller.failure_handled_before_start()
        self.loop.start(t)
        self.state = "landing"
        self.event("mode", "precision landing (vision)")

    def _new_loop(self) -> LandingLoop:
        self._loop_t: float | None = None  # the vehicle time the loop was last stepped at (a new loop: never)
        return LandingLoop(self.camera, self._inner_ids, self.landing_params, self.link, self.fc_limits, self.bus)

    def _require_airborne(self, st: VehicleState) -> None:
        if not st.armed or st.on_ground:
            raise CommandError("the vehicle is on the ground", 409)

    # ------------------------------------------------------------------ figures
    def fdi_flags(self) -> tuple[bool, bool]:
        """(a failure is detected, it has been handled): the bank's, else the flight computer's where reported."""
        if self.bank is not None:
            d = self.bank.decision
            return d.detected_t_s is not None, d.handled_rotor is not None
        f = self.fc_fdi
        return (f is not None and f.detected), (f is not None and f.handled_rotor is not None)

    def fault_summary(self) -> dict | None:
        """The first injected fault: rotor, t_s, kind, factor (None: none injected)."""
        if not self.injected:
            return None
        ev = self.injected[0]
        return {"rotor": ev.rotor, "t_s": ev.t_s, "kind": ev.kind.value, "factor": ev.factor}

    def fdi_summary(self) -> dict | None:
        """What the observer bank concluded, when, and its latencies from the first injected fault."""
        if self.bank is None:
            f = self.fc_fdi
            return None if f is None else {"source": "flight computer", "detected": f.detected,
                                           "handled_rotor": f.handled_rotor}
        d = self.bank.decision
        t_f = self.injected[0].t_s if self.injected else None
        return {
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

    def mission_summary(self) -> dict[str, Any]:
        return {"loaded": self.mission is not None, "items": 0 if self.mission is None else len(self.mission.items),
                "state": self.state, "leg": self.leg_i, "legs": len(self.legs)}

    # ------------------------------------------------------------------ publishing
    def event(self, kind: str, text: str) -> None:
        """Publish an event (``events``) stamped with the newest time the core has heard of."""
        self._publish(Event(self.t_s, kind, text), "events")

    def _publish(self, msg, topic: str | None = None) -> None:
        name = topic or topic_of(type(msg))
        if self.bus.wanted(name):
            self.bus.publish(name, msg)
