"""The real-time onboard runner: threads around the flight link and the camera source.

As the paper describes and DESIGN.md section 9 asks:

- the acquisition thread reads frames as fast as the camera delivers them and
  keeps only the newest (a slow detector never makes the camera wait, and never
  works on an old frame while a newer one is there);
- the vision thread detects the pad in the newest frame and hands the pad
  observation to the landing loop (stamped with the frame's exposure time);
- the control thread, at the runner rate (on each telemetry update where the link says when one
  arrives), feeds every FDI sample of the link to
  the observer bank (reconfiguring on identification), steps the mission, the
  estimator and the landing controller, and sends setpoints through the link;
- operator commands (from the API, in other threads) are queued and carried out
  by the control thread, so the flight logic has one thread.

Every topic goes to the bus, and from there to the log and the API's stream.
:meth:`Runner.stop` (Ctrl-C, SIGTERM) commands a landing where the vehicle is,
waits for it on a simulated vehicle (a real flight computer lands by itself),
closes the log and returns the flight report.
"""

from __future__ import annotations

import base64
import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import cv2
import numpy as np

from onboard.fdi.bank import FdiBank
from onboard.fdi.handling import fdi_update
from onboard.flight.reconfig import table_from_airframe
from onboard.flight.rotations import quat_to_dcm
from onboard.landing.loop import LandingLoop
from onboard.landing.mission import Mission, describe
from onboard.msgs import Event, FaultEvent, FaultKind, FlightMode, PadTruth, VelocitySetpoint, to_dict
from onboard.params import ParamSet
from onboard.runner import Bus
from onboard.sim.scenarios import Scenario, plan_legs, scenario_from_mission
from onboard.sources import CameraSource, Frame
from onboard.vision.camera import CameraModel
from onboard.vision.detector import PadDetector
from onboard.vision.pad import PadLayout

#: the API's camera/frame topic: at most this many frames a second, reduced to this width
CAMERA_TOPIC_HZ = 5.0
CAMERA_TOPIC_WIDTH_PX = 480

MISSION_STATES = ("idle", "takeoff", "waypoint", "landing", "landed", "holding", "aborted", "crashed")


class CommandError(ValueError):
    """An operator command that cannot be carried out now; ``status`` is the HTTP status that says why."""

    def __init__(self, message: str, status: int = 409):
        super().__init__(message)
        self.status = status


@dataclass
class _Leg:
    kind: str  # takeoff / hold / waypoint / to_land
    target: np.ndarray
    speed_m_s: float | None
    radius_m: float
    hold_s: float


class Runner:
    """The onboard software around one flight link and one camera source (see the module docstring).

    ``world`` is the simulated world behind a simulated link (for the truth topics and
    the flight report), None with real hardware. ``allow_faults`` permits fault
    injection on a real vehicle (always permitted in simulation).
    """

    def __init__(self, link, camera: CameraModel, source: CameraSource | None, bus: Bus, *,
                 airframe: ParamSet, controller: ParamSet, fdi: ParamSet, landing: ParamSet,
                 pad: PadLayout | None = None, world=None, pad_truth_ne_m: tuple[float, float] | None = None,
                 allow_faults: bool = False, fdi_enabled: bool = True, rate_hz: float = 50.0,
                 fc_mission: bool = False):
        self.link, self.camera, self.source, self.bus = link, camera, source, bus
        self.world = world
        self.simulated = bool(getattr(link, "simulated", False))
        self.allow_faults = allow_faults or self.simulated
        self.airframe, self.controller, self.fdi_params, self.landing_params = airframe, controller, fdi, landing
        self.pad = pad or PadLayout()
        self.pad_truth_ne_m = pad_truth_ne_m
        self.detector = PadDetector(self.pad, camera)
        self.bank = FdiBank(airframe, fdi) if fdi_enabled else None
        self.reconfiguration = table_from_airframe(airframe)  # what the bank's identification switches to
        self.period_s = 1.0 / rate_hz
        self.fc_limits = (controller["max_speed_xy_m_s"], controller["max_climb_m_s"],
                          controller["max_descent_m_s"])
        self._inner_ids = {m.marker_id for m in self.pad.inners}
        self.loop = self._new_loop()
        self.mission: Mission | None = None
        self.mission_state = "idle"
        self._legs: list[_Leg] = []
        self._leg_i = 0
        self._leg_t0 = 0.0
        self._reached_t: float | None = None
        self._precision = False
        self._land_ne: np.ndarray | None = None
        self._commands: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._frame_lock = threading.Condition()
        self._newest: Frame | None = None
        self.frames_read = 0
        self.frames_skipped = 0  # overwritten by a newer frame before the vision thread took them
        self.frames_processed = 0
        self.control_overruns = 0
        self.latency_s: list[float] = []  # frame exposure -> the setpoint that used it (wall-clock, s)
        self._frame_wall: dict[float, float] = {}
        self._last_camera_pub = -math.inf
        self._last_obs_wall: float | None = None
        self.false_alarms = 0
        self.injected: list[FaultEvent] = []
        self.crash: str | None = None
        self.t_s = 0.0
        self.error: BaseException | None = None
        self.on_mission: Callable[[Scenario], None] | None = None  # called with each uploaded mission
        #: the flight computer flies the waypoints in its own mission mode (a link with fly_mission, MAVLink);
        #: the runner takes over for the landing
        self.fc_mission = fc_mission
        if fc_mission and not hasattr(link, "fly_mission"):
            raise ValueError(f"the {getattr(link, 'name', 'flight')} link cannot hand a mission to the flight computer")
        self._fc_items = 0
        self._takeoff_alt_m = 0.0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        for name, target in (("control", self._control_thread), ("vision", self._vision_thread),
                             ("acquisition", self._acquisition_thread)):
            if name != "control" and self.source is None:
                continue
            th = threading.Thread(target=target, name=f"onboard-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        self.publish_pad_truth()

    def publish_pad_truth(self) -> None:
        """Simulation: where the pad really lies (for the dashboard and the report)."""
        if self.world is not None and self.pad_truth_ne_m is not None:
            ne = self.pad_truth_ne_m
            self.bus.publish("truth/pad", PadTruth(self.link.vehicle_state().t_s, (float(ne[0]), float(ne[1]), 0.0),
                                                   0.0, self.pad.board_size_m))

    def stop(self, land_timeout_s: float = 60.0) -> None:
        """Land where the vehicle is (hold first), wait for it on a simulated vehicle, stop every thread."""
        st = self.link.vehicle_state()
        if st.armed and not st.on_ground and self.crash is None:
            self._event("mode", "runner stopping: hold, then land where the vehicle is")
            self.loop.active = False
            self.link.hold()
            self.link.land()
            self.mission_state = "landing"
            if self.simulated:
                t_end = time.monotonic() + land_timeout_s
                while time.monotonic() < t_end and self.crash is None and self.mission_state != "landed":
                    time.sleep(0.05)  # the control thread sees the touchdown and says so
        self._stop.set()
        if self.source is not None:
            self.source.close()
        with self._frame_lock:
            self._frame_lock.notify_all()
        for th in self._threads:
            th.join(timeout=5.0)

    @property
    def running(self) -> bool:
        return any(th.is_alive() for th in self._threads) and not self._stop.is_set()

    # ------------------------------------------------------------------ operator commands (any thread)
    def command(self, name: str, **kwargs: Any) -> Any:
        """Carry out an operator command on the control thread; returns its result or raises CommandError."""
        if self._stop.is_set():
            raise CommandError("the runner is stopping", 409)
        reply: queue.Queue = queue.Queue(maxsize=1)
        self._commands.put((name, kwargs, reply))
        try:
            ok, value = reply.get(timeout=5.0)
        except queue.Empty:
            raise CommandError("the control loop did not answer within 5 s", 503) from None
        if not ok:
            raise value
        return value

    def _do_command(self, name: str, kw: dict) -> Any:
        st = self.link.vehicle_state()
        if name == "upload_mission":
            if self.mission_state in ("takeoff", "waypoint", "landing") and st.armed:
                raise CommandError("a mission is being flown: abort or land before uploading another", 409)
            self.mission = kw["mission"]
            scn = scenario_from_mission(self.mission)
            if self.on_mission is not None:
                self.on_mission(scn)
            self._publish_waypoints(scn)
            return {"items": len(self.mission.items), "waypoints": len(scn.waypoints),
                    "precision_landing": scn.precision_landing,
                    "summary": [describe(item, i + 1) for i, item in enumerate(self.mission.items)]}
        if name == "start_mission":
            if self.mission is None:
                raise CommandError("no mission loaded: upload one first", 404)
            if self.mission_state in ("takeoff", "waypoint", "landing") or (st.armed and not st.on_ground):
                raise CommandError(f"the vehicle is flying (mission {self.mission_state}): land before starting "
                                   "a mission", 409)
            self._start_mission(self.mission, st)
            return {"ok": True}
        if name == "land":
            if not st.armed or st.on_ground:
                raise CommandError("the vehicle is on the ground", 409)
            if self.source is None:  # no camera: a plain landing where the vehicle is
                self.loop.active = False
                self.link.land()
                self.mission_state = "landing"
                self._event("mode", "land (no camera: plain landing)")
            else:
                self._start_landing(st.t_s)
            return {"ok": True}
        if name in ("abort", "hold"):
            if not st.armed or st.on_ground:
                raise CommandError("the vehicle is on the ground", 409)
            self.loop.active = False
            if name == "abort":
                pos = np.array(st.pos_ned_m)
                pos[2] -= self.landing_params["abort_climb_m"]
                self.link.goto(pos)
                self.mission_state = "aborted"
                self._event("mode", f"abort: climb {self.landing_params['abort_climb_m']:g} m and hold")
            else:
                self.link.hold()
                self.mission_state = "holding"
                self._event("mode", "hold")
            return {"ok": True}
        if name == "inject_fault":
            if not self.allow_faults:
                raise CommandError("fault injection is refused on a real vehicle unless the runner was started "
                                   "with --allow-faults", 403)
            ev = self.link.inject_fault(kw["rotor"], FaultKind(kw["kind"]), kw.get("factor") or 0.0)
            self.injected.append(ev)
            self.bus.publish("faults", ev)
            what = "total loss" if ev.kind == FaultKind.LOSS else f"loss of effectiveness, factor {ev.factor:g}"
            self._event("fault", f"rotor {ev.rotor}: {what} injected")
            return to_dict(ev)
        if name == "clear_fault":
            if not self.allow_faults:
                raise CommandError("fault injection is refused on a real vehicle unless the runner was started "
                                   "with --allow-faults", 403)
            ev = self.link.clear_fault(kw.get("rotor"))
            self.bus.publish("faults", ev)
            self._event("fault", "faults cleared" if ev.rotor is None else f"rotor {ev.rotor}: fault cleared")
            return to_dict(ev)
        if name == "set_landing_params":
            self.landing_params = self.landing_params.with_values(**kw["values"])
            if not self.loop.active:
                self.loop = self._new_loop()
            return {f"landing.{k}": self.landing_params[k] for k in kw["values"]}
        raise CommandError(f"unknown command {name!r}", 400)

    # ------------------------------------------------------------------ mission
    def _start_mission(self, mission: Mission, st) -> None:
        scn: Scenario = scenario_from_mission(mission)
        start = np.array(st.pos_ned_m)
        self._legs = []
        for kind, target, wp in plan_legs(scn, start):
            self._legs.append(_Leg(kind, target, wp.speed_m_s if wp else None,
                                   wp.acceptance_radius_m if wp else 0.3, wp.hold_s if wp else 1.0))
        self._hold_after_takeoff_s = scn.hold_after_takeoff_s
        self._precision = scn.precision_landing
        self._land_ne = np.array(scn.land_ne_m, dtype=float)
        self._leg_i, self._leg_t0, self._reached_t = 0, st.t_s, None
        self.loop = self._new_loop()
        self._takeoff_alt_m = scn.takeoff_alt_m
        if self.fc_mission:
            wps = [(leg.target, leg.speed_m_s, leg.radius_m, leg.hold_s) for leg in self._legs
                   if leg.kind in ("waypoint", "to_land")]
            self.link.fly_mission(scn.takeoff_alt_m, wps)
            self._fc_items = len(wps)
            self.mission_state = "takeoff"
            self._event("mode", f"mission handed to the flight computer: take-off to {scn.takeoff_alt_m:g} m, "
                                f"{len(wps)} waypoints in its mission mode")
            return
        self.link.takeoff(scn.takeoff_alt_m)
        self.mission_state = "takeoff"
        self._event("mode", f"mission started: take-off to {scn.takeoff_alt_m:g} m")

    def _fc_mission_step(self, st) -> None:
        """The flight computer flies the waypoints: follow its progress, land once it has reached the last."""
        reached, total = self.link.mission_progress()
        if self.mission_state == "takeoff" and -st.pos_ned_m[2] >= 0.8 * self._takeoff_alt_m:
            self.mission_state = "waypoint"
        if self._leg_i != reached and reached > 0:
            self._event("waypoint", f"the flight computer reached mission item {reached} of {total}")
            self._leg_i = reached
        if total == self._fc_items and reached >= total and self.mission_state == "waypoint":
            self._fc_items = 0
            self._land_here_or_by_vision(st.t_s)

    def _mission_step(self, st) -> None:
        if self.mission_state not in ("takeoff", "waypoint") or not self._legs:
            return
        if self._fc_items:
            self._fc_mission_step(st)
            return
        t = st.t_s
        leg = self._legs[self._leg_i]
        pos = np.array(st.pos_ned_m)
        if leg.kind == "takeoff":
            done = st.mode == FlightMode.POSITION
        elif leg.kind == "hold":
            done = t - self._leg_t0 >= self._hold_after_takeoff_s
        else:
            if self._reached_t is None and np.linalg.norm(pos - leg.target) <= leg.radius_m:
                self._reached_t = t
                self._event("waypoint", f"reached {leg.kind} {self._leg_i - 1} at {np.round(leg.target, 2).tolist()}")
            done = self._reached_t is not None and t - self._reached_t >= leg.hold_s
        if not done:
            return
        self._leg_i += 1
        self._leg_t0, self._reached_t = t, None
        if self._leg_i < len(self._legs):
            nxt = self._legs[self._leg_i]
            self.mission_state = "waypoint"
            if nxt.kind != "hold":
                self.link.goto(nxt.target, speed_m_s=nxt.speed_m_s)
        else:
            self._land_here_or_by_vision(t)

    def _land_here_or_by_vision(self, t: float) -> None:
        """The mission's end: a precision landing with a camera, else a plain one at the land point."""
        if self._precision and self.source is not None:
            self._start_landing(t)
        else:
            self.link.land(self._land_ne)
            self.mission_state = "landing"
            self._event("mode", "land")

    def _start_landing(self, t: float) -> None:
        self.loop = self._new_loop()
        d = self.bank.decision if self.bank is not None else None
        if d is not None and d.handled_rotor is not None:  # flown on since: the landing need not abort for it
            self.loop.controller.failure_handled_before_start()
        self.loop.start(t)
        self.mission_state = "landing"
        self._event("mode", "precision landing (vision)")

    def _new_loop(self) -> LandingLoop:
        return LandingLoop(self.camera, self._inner_ids, self.landing_params, self.link, self.fc_limits, self.bus)

    # ------------------------------------------------------------------ threads
    def _guard(self, fn: Callable[[], None]) -> None:
        try:
            fn()
        except BaseException as exc:  # a dead thread must not go unnoticed: stop everything, keep the cause
            self.error = exc
            self._event("error", f"{threading.current_thread().name}: {exc.__class__.__name__}: {exc}")
            self._stop.set()
            raise

    def _acquisition_thread(self) -> None:
        def run() -> None:
            while not self._stop.is_set():
                frame = self.source.read()
                if frame is None:
                    if self._stop.is_set():
                        return
                    self._event("camera", "the camera source ended")
                    return
                with self._frame_lock:
                    if self._newest is not None:
                        self.frames_skipped += 1
                    self._newest = frame
                    self.frames_read += 1
                    self._frame_wall[frame.t_s] = time.monotonic()
                    self._frame_lock.notify()
        self._guard(run)

    def _vision_thread(self) -> None:
        def run() -> None:
            while not self._stop.is_set():
                with self._frame_lock:
                    while self._newest is None and not self._stop.is_set():
                        self._frame_lock.wait(0.5)
                    frame, self._newest = self._newest, None
                if frame is None:
                    return
                st = self.link.vehicle_state()
                R_nb = quat_to_dcm(np.array(st.q_ned_frd))
                normal_cam = (R_nb @ self.camera.R_b_c).T @ np.array([0.0, 0.0, -1.0])
                det = self.detector.detect(frame.image, frame.t_s, expected_normal_cam=normal_cam)
                self.frames_processed += 1
                # the observation reaches the estimator now: the real processing time is the latency
                self.loop.observe(self.link.vehicle_state().t_s, det.pad)
                if det.pad is not None:
                    self._last_obs_wall = self._frame_wall.get(frame.t_s)
                    self.bus.publish("vision/pad", det.pad)
                self._frame_wall.pop(frame.t_s, None)
                if len(self._frame_wall) > 100:
                    self._frame_wall.clear()
                self._publish_frame(frame, det)
        self._guard(run)

    def _control_thread(self) -> None:
        wait = getattr(self.link, "wait_telemetry", None)

        def run() -> None:
            next_wall = time.monotonic()
            while not self._stop.is_set():
                if wait is not None:  # run as the telemetry arrives, as a flight computer's stream drives it
                    wait(2.0 * self.period_s)
                    self._control_tick()
                    continue
                self._control_tick()
                next_wall += self.period_s
                delay = next_wall - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    self.control_overruns += 1
                    next_wall = time.monotonic()
        self._guard(run)

    def _control_tick(self) -> None:
        while True:
            try:
                name, kw, reply = self._commands.get_nowait()
            except queue.Empty:
                break
            try:
                reply.put((True, self._do_command(name, kw)))
            except (CommandError, ValueError) as exc:
                reply.put((False, exc if isinstance(exc, CommandError) else CommandError(str(exc), 400)))
        if self.bank is not None:
            for s in self.link.fdi_samples():
                self._fdi(s)
        for kind, text in getattr(self.link, "take_events", list)():  # the flight computer's own reports
            self._event(kind, text)
        fc_fdi = self.link.fc_fdi_status() if self.bank is None and hasattr(self.link, "fc_fdi_status") else None
        if fc_fdi is not None:
            self.bus.publish("fdi/status", fc_fdi)
        st = self.link.vehicle_state()
        if st.t_s <= self.t_s and self.t_s > 0.0:
            return  # no new telemetry since the last tick (the flight computer's clock has not moved)
        self.t_s = st.t_s
        self._mission_step(st)
        self.loop.predict(st.t_s, np.array(st.vel_ned_m_s), np.array(st.q_ned_frd))
        d = self.bank.decision if self.bank is not None else None
        if d is not None:
            detected, handled = d.detected_t_s is not None, d.handled_rotor is not None
        else:  # the flight computer's FDI, where the link reports it
            detected = fc_fdi is not None and fc_fdi.detected
            handled = fc_fdi is not None and fc_fdi.handled_rotor is not None
        was_active = self.loop.active and not self.loop.done
        obs_wall = self._last_obs_wall
        self.loop.control(st.t_s, np.array(st.vel_ned_m_s), float(np.linalg.norm(st.omega_frd_rad_s)),
                          detected, handled)
        if was_active and obs_wall is not None and self.loop.last_obs_t is not None:
            self.latency_s.append(time.monotonic() - obs_wall)
            self._last_obs_wall = None
            if len(self.latency_s) > 10_000:
                del self.latency_s[:5000]
        if self.loop.done and self.mission_state == "landing" and not st.armed:
            self.mission_state = "landed"
            self._event("landed", "touchdown, disarmed")
        elif self.mission_state == "landing" and not self.loop.active and not st.armed and st.on_ground:
            self.mission_state = "landed"
            self._event("landed", "landed, disarmed")
        if self.world is not None and self.world.crashed and self.crash is None:
            self.crash = self.world.crashed
            self.mission_state = "crashed"
            self._event("crash", self.crash)
        self._publish_vehicle(st)

    def _fdi(self, s) -> None:
        if fdi_update(self.bank, self.link, s, self._event, self.reconfiguration) and not self.injected:
            self.false_alarms += 1
        self.bus.publish("fdi/status", self.bank.status())

    # ------------------------------------------------------------------ publishing
    def _event(self, kind: str, text: str) -> None:
        self.bus.publish("events", Event(self.t_s, kind, text))

    def _publish_vehicle(self, st) -> None:
        bus = self.bus
        bus.publish("fc/vehicle_state", st)
        mc = self.link.motor_commands()
        if mc is not None:  # None: the link does not carry them (MAVLink)
            bus.publish("fc/motor_commands", mc)
        v = getattr(self.link, "vehicle", None)
        if self.world is not None and v is not None:
            with self.world.lock:
                truth, thrusts, alloc = v.truth(), v.motor_thrusts(), v.allocation_status()
            bus.publish("truth/vehicle_state", truth)
            bus.publish("truth/motor_thrusts", thrusts)
            bus.publish("fc/allocation_status", alloc)
            bus.publish("truth/wind", self.world.wind_message())
        sp = self.loop.last_setpoint_ned_m_s
        if self.loop.active and not self.loop.done and sp is not None:
            bus.publish("companion/velocity_setpoint", VelocitySetpoint(st.t_s, tuple(float(x) for x in sp), 0.0))

    def _publish_frame(self, frame: Frame, det) -> None:
        now = time.monotonic()
        if now - self._last_camera_pub < 1.0 / CAMERA_TOPIC_HZ or not self.bus.wanted("camera/frame"):
            return
        self._last_camera_pub = now
        h, w = frame.image.shape[:2]
        scale = CAMERA_TOPIC_WIDTH_PX / w
        small = cv2.resize(frame.image, (CAMERA_TOPIC_WIDTH_PX, round(h * scale)), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 70])
        if not ok:
            return
        self.bus.publish("camera/frame", {
            "t_s": frame.t_s, "width": w, "height": h, "jpeg_b64": base64.b64encode(buf.tobytes()).decode(),
            "markers": [{"id": m.marker_id, "corners_px": [list(c) for c in m.corners_px]} for m in det.markers]})

    def _publish_waypoints(self, scn: Scenario) -> None:
        self.bus.publish("mission/waypoints", {"t_s": self.t_s,
                                               "waypoints_ned_m": [list(w.pos_ned_m) for w in scn.waypoints],
                                               "land_ne_m": list(scn.land_ne_m)})

    # ------------------------------------------------------------------ status and report
    def status(self) -> dict:
        st = self.link.vehicle_state()
        latest = self.bus.latest
        fdi = latest("fdi/status")
        landing = latest("landing/status")
        pad = latest("truth/pad")
        return {
            "t_s": st.t_s, "simulated": self.simulated, "faults_allowed": self.allow_faults,
            "link": getattr(self.link, "name", type(self.link).__name__),
            "vehicle": to_dict(st), "mode": st.mode.value, "armed": st.armed,
            "mission": {"loaded": self.mission is not None,
                        "items": 0 if self.mission is None else len(self.mission.items),
                        "state": self.mission_state, "leg": self._leg_i, "legs": len(self._legs)},
            "landing": None if landing is None else to_dict(landing),
            "fdi": None if fdi is None else to_dict(fdi),
            "pad_truth": None if pad is None else to_dict(pad),
            "crash": self.crash,
            "report": self.report() if self.mission_state in ("landed", "crashed") else None,
            "threads": {th.name: th.is_alive() for th in self._threads},
            "frames": {"read": self.frames_read, "processed": self.frames_processed, "skipped": self.frames_skipped},
            "frame_to_command_ms": self.latency_summary_ms(),
            "control_overruns": self.control_overruns,
        }

    def latency_summary_ms(self) -> dict | None:
        """Frame (ready from the camera) to the velocity setpoint that used it, wall clock: median, p95, count."""
        lat = list(self.latency_s)
        if not lat:
            return None
        a = np.array(lat) * 1000.0
        return {"median": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2), "n": len(a)}

    def report(self) -> dict:
        """What happened so far: outcome, landing error (simulation), fault and FDI figures."""
        out: dict[str, Any] = {"mission_state": self.mission_state, "crash": self.crash,
                               "false_alarms": self.false_alarms, "frames": self.frames_read,
                               "frames_processed": self.frames_processed, "control_overruns": self.control_overruns}
        if self.injected:
            ev = self.injected[0]
            out["fault"] = {"rotor": ev.rotor, "t_s": ev.t_s, "kind": ev.kind.value, "factor": ev.factor}
        if self.bank is not None:
            d = self.bank.decision
            out["fdi"] = {"detected_t_s": d.detected_t_s, "identified_rotor": d.identified_rotor,
                          "handled_rotor": d.handled_rotor}
            if self.injected and d.detected_t_s is not None:
                out["fdi"]["detection_latency_s"] = d.detected_t_s - self.injected[0].t_s
        elif hasattr(self.link, "fc_fdi_status"):  # the flight computer's own FDI (MAVLink)
            f = self.link.fc_fdi_status()
            if f is not None:
                out["fdi"] = {"source": "flight computer", "detected": f.detected, "handled_rotor": f.handled_rotor}
        if self.world is not None:
            td = self.world.vehicle.touchdown()
            if td is not None:
                out["touchdown_t_s"] = td.t_s
                out["touchdown_speed_m_s"] = abs(td.vertical_speed_m_s)
                if self.pad_truth_ne_m is not None:
                    out["landing_error_m"] = float(math.hypot(td.pos_ne_m[0] - self.pad_truth_ne_m[0],
                                                              td.pos_ne_m[1] - self.pad_truth_ne_m[1]))
        if self.loop.started_t is not None:
            out["landing"] = self.loop.report(None)
        return out
