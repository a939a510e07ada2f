"""The real-time onboard runner: threads and a wall clock around the flight core.

As the paper describes and DESIGN.md section 9 asks:

- the acquisition thread reads frames as fast as the camera delivers them and
  keeps only the newest (a slow detector never makes the camera wait, and never
  works on an old frame while a newer one is there);
- the vision thread detects the pad in the newest frame and hands the pad
  observation to the landing loop (stamped with the frame's exposure time);
- the control thread, at the runner rate (on each telemetry update where the link's
  capabilities say it has a telemetry clock), hands every FDI sample and every new vehicle
  state of the link to the flight core (:class:`onboard.core.FlightCore`: FDI handling and
  reconfiguration, mission, landing loop, events), which sends through the link;
- operator commands (typed, :mod:`onboard.commands`, from the API in other threads) are
  queued and carried out by the control thread, so the flight logic has one thread.

The lockstep simulation (:mod:`onboard.sim.scenarios`) steps the same core; nothing of the
flight logic is here.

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
from typing import Any, Callable, Protocol

import cv2
import numpy as np

from onboard.bus import Bus
from onboard.commands import Command, CommandError
from onboard.core.flight import MISSION_STATES, FlightCore
from onboard.core.plan import FlightPlan
from onboard.core.vision import PadVision
from onboard.msgs import CameraFrame, FrameMarker, to_dict
from onboard.params import ParamSet
from onboard.sources import CameraSource, Frame
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout

#: no telemetry for this long (wall clock, s): the link to the flight computer is lost
LINK_LOST_S = 1.0

#: the API's camera/frame topic: at most this many frames a second, reduced to this width
CAMERA_TOPIC_HZ = 5.0
CAMERA_TOPIC_WIDTH_PX = 480

__all__ = ["Runner", "CommandError", "MISSION_STATES", "WorldTruth"]


class WorldTruth(Protocol):
    """What a simulated world behind the link knows and a real vehicle does not (None with hardware):
    the truth topics, a crash, the touchdown and the landing error, where the pad lies."""

    def publish(self, bus: Bus) -> None: ...
    def crashed(self) -> str | None: ...
    def touchdown_summary(self) -> dict: ...
    def publish_pad(self, bus: Bus) -> None: ...
    def on_plan(self, plan: FlightPlan, bus: Bus) -> None: ...


class Runner:
    """The onboard software around one flight link and one camera source (see the module docstring).

    ``truth`` is the simulated world's (for the truth topics and the report), None with real
    hardware. ``allow_faults`` permits fault injection on a real vehicle (always permitted when the
    link is simulated). ``fc_mission``: the flight computer flies the waypoints in its own mission mode.
    """

    def __init__(self, link, camera: CameraModel, source: CameraSource | None, bus: Bus, *,
                 airframe: ParamSet, controller: ParamSet, fdi: ParamSet, landing: ParamSet,
                 pad: PadLayout | None = None, truth: WorldTruth | None = None, allow_faults: bool = False,
                 fdi_enabled: bool = True, rate_hz: float = 50.0, fc_mission: bool = False):
        self.link, self.camera, self.source, self.bus = link, camera, source, bus
        bus.retain = True  # the status reads the latest of each topic
        self.truth = truth
        caps = link.capabilities
        self.core = FlightCore(link, camera, bus, airframe=airframe, controller=controller, fdi=fdi, landing=landing,
                               pad=pad, fdi_enabled=fdi_enabled and caps.fdi_samples, has_camera=source is not None,
                               allow_faults=allow_faults, fc_mission=fc_mission)
        if truth is not None:
            self.core.on_plan = lambda plan: truth.on_plan(plan, bus)
        self.vision = PadVision(self.core.pad, camera)
        self.period_s = 1.0 / rate_hz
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
        self._last_t = 0.0
        self.link_lost = False  # no telemetry for LINK_LOST_S: commands are refused until it comes back
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ what the core holds
    @property
    def mission(self):
        return self.core.mission

    @property
    def mission_state(self) -> str:
        return self.core.state

    @property
    def landing_params(self) -> ParamSet:
        return self.core.landing_params

    @property
    def simulated(self) -> bool:
        return self.core.simulated

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        for name, target in (("control", self._control_thread), ("vision", self._vision_thread),
                             ("acquisition", self._acquisition_thread)):
            if name != "control" and self.source is None:
                continue
            th = threading.Thread(target=target, name=f"onboard-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        if self.truth is not None:
            self.truth.publish_pad(self.bus)

    def stop(self, land_timeout_s: float = 60.0) -> None:
        """Land where the vehicle is (hold first), wait for it on a simulated vehicle, stop every thread."""
        core = self.core
        try:  # on the control thread, like every command (the core has one thread)
            landing = self._on_control_thread(lambda: not self.link_lost and core.land_where_it_is(
                self.link.vehicle_state(), "runner stopping"))
        except CommandError:  # the control thread is gone: the flight logic is still the core's
            landing = not self.link_lost and core.land_where_it_is(self.link.vehicle_state(), "runner stopping")
        if landing:
            if self.simulated:
                t_end = time.monotonic() + land_timeout_s
                while time.monotonic() < t_end and core.crash is None and core.state != "landed":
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
    def command(self, cmd: Command) -> Any:
        """Carry out an operator command on the control thread; returns its result or raises CommandError."""
        return self._on_control_thread(cmd)

    def _on_control_thread(self, cmd: Command | Callable[[], Any]) -> Any:
        """``core.handle(cmd)`` (or ``cmd()``, for the runner's own calls) on the control thread."""
        if self._stop.is_set():
            raise CommandError("the runner is stopping", 409)
        if not any(th.name == "onboard-control" and th.is_alive() for th in self._threads):
            raise CommandError("the runner's control loop is not running", 503)
        reply: queue.Queue = queue.Queue(maxsize=1)
        self._commands.put((cmd, reply))
        try:
            ok, value = reply.get(timeout=5.0)
        except queue.Empty:
            raise CommandError("the control loop did not answer within 5 s", 503) from None
        if not ok:
            raise value
        return value

    # ------------------------------------------------------------------ threads
    def _guard(self, fn) -> None:
        try:
            fn()
        except BaseException as exc:  # a dead thread must not go unnoticed: stop everything, keep the cause
            self.error = exc
            self.core.event("error", f"{threading.current_thread().name}: {exc.__class__.__name__}: {exc}")
            self._stop.set()
            raise

    def _acquisition_thread(self) -> None:
        def run() -> None:
            while not self._stop.is_set():
                frame = self.source.read()
                if frame is None:
                    if self._stop.is_set():
                        return
                    self.core.event("camera", "the camera source ended")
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
                det = self.vision.detect(frame.image, frame.t_s, self.link.vehicle_state().q_ned_frd)
                self.frames_processed += 1
                # the observation reaches the estimator now: the real processing time is the latency
                self.core.observe(self.link.vehicle_state().t_s, det.pad)
                if det.pad is not None:
                    self._last_obs_wall = self._frame_wall.get(frame.t_s)
                self._frame_wall.pop(frame.t_s, None)
                if len(self._frame_wall) > 100:
                    self._frame_wall.clear()
                self._publish_frame(frame, det)
        self._guard(run)

    def _control_thread(self) -> None:
        clocked = self.link.capabilities.telemetry_clock

        def run() -> None:
            next_wall = time.monotonic()
            while not self._stop.is_set():
                if clocked:  # run as the telemetry arrives, as a flight computer's stream drives it
                    self.link.wait_telemetry(2.0 * self.period_s)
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

    def _link_check(self) -> None:
        """A silent flight computer is a state: an event when it goes quiet and when it comes back."""
        age = self.link.telemetry_age_s()  # inf: nothing heard yet (waiting, not lost)
        if not self.link_lost and LINK_LOST_S < age < math.inf:
            self.link_lost = True
            self.core.event("link", f"link to the flight computer lost: no telemetry for {age:.1f} s")
        elif self.link_lost and age <= LINK_LOST_S:
            self.link_lost = False
            self.core.event("link", "link to the flight computer back: telemetry again")

    def link_status(self) -> dict:
        age = self.link.telemetry_age_s()
        state = "lost" if self.link_lost else ("waiting" if math.isinf(age) else "up")
        return {"state": state, "age_s": None if math.isinf(age) else round(age, 3)}

    def _control_tick(self) -> None:
        core = self.core
        self._link_check()
        while True:
            try:
                cmd, reply = self._commands.get_nowait()
            except queue.Empty:
                break
            if self.link_lost and not callable(cmd):
                reply.put((False, CommandError(f"the link to the flight computer is lost (no telemetry for "
                                               f"{self.link.telemetry_age_s():.1f} s): nothing can be sent", 503)))
                continue
            try:
                reply.put((True, cmd() if callable(cmd) else core.handle(cmd)))
            except (CommandError, ValueError) as exc:
                reply.put((False, exc if isinstance(exc, CommandError) else CommandError(str(exc), 400)))
        if core.bank is not None:
            for s in self.link.fdi_samples():
                core.fdi(s)
        for kind, text in self.link.take_events():  # the flight computer's own reports
            core.event(kind, text)
        fc_fdi = self.link.fc_fdi_status() if core.bank is None else None
        if fc_fdi is not None:
            self.bus.publish("fdi/status", fc_fdi)
        st = self.link.vehicle_state()
        if st.t_s <= self._last_t and self._last_t > 0.0:
            return  # no new telemetry since the last tick (the flight computer's clock has not moved)
        self._last_t = st.t_s
        was_active = core.loop.active and not core.loop.done
        obs_wall = self._last_obs_wall
        core.step(st, fc_fdi)
        if was_active and obs_wall is not None and core.loop.last_obs_t is not None:
            self.latency_s.append(time.monotonic() - obs_wall)
            self._last_obs_wall = None
            if len(self.latency_s) > 10_000:
                del self.latency_s[:5000]
        if self.truth is not None:
            crash = self.truth.crashed()
            if crash is not None:
                core.crashed(crash)
            self.truth.publish(self.bus)

    # ------------------------------------------------------------------ publishing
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
        markers = tuple(FrameMarker(m.marker_id, tuple((float(x), float(y)) for x, y in m.corners_px))
                        for m in det.markers)
        self.bus.publish("camera/frame", CameraFrame(frame.t_s, w, h, base64.b64encode(buf.tobytes()).decode(),
                                                     markers))

    # ------------------------------------------------------------------ status and report
    def status(self) -> dict:
        st = self.link.vehicle_state()
        latest = self.bus.latest
        fdi = latest("fdi/status")
        landing = latest("landing/status")
        pad = latest("truth/pad")
        core = self.core
        return {
            "t_s": st.t_s, "simulated": self.simulated, "faults_allowed": core.allow_faults,
            "link": self.link.name, "link_state": self.link_status(),
            "vehicle": to_dict(st), "mode": st.mode.value, "armed": st.armed,
            "mission": core.mission_summary(),
            "landing": None if landing is None else to_dict(landing),
            "fdi": None if fdi is None else to_dict(fdi),
            "pad_truth": None if pad is None else to_dict(pad),
            "crash": core.crash,
            "report": self.report() if core.state in ("landed", "crashed") else None,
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
        """What happened so far: the core's figures (fault, FDI, landing), and the truth's in simulation."""
        core = self.core
        out: dict[str, Any] = {"mission_state": core.state, "crash": core.crash,
                               "false_alarms": core.false_alarms, "frames": self.frames_read,
                               "frames_processed": self.frames_processed, "control_overruns": self.control_overruns}
        fault = core.fault_summary()
        if fault is not None:
            out["fault"] = fault
        fdi = core.fdi_summary()
        if fdi is not None:
            out["fdi"] = fdi if core.bank is None else {**fdi, "handled_rotor": core.bank.decision.handled_rotor}
        if self.truth is not None:
            out.update(self.truth.touchdown_summary())
        if core.loop.started_t is not None:
            out["landing"] = core.loop.report(None)
        return out
