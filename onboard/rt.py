"""The real-time onboard runner: threads and a wall clock around the flight core.

As the paper describes and DESIGN.md section 9 asks:

- the acquisition thread reads frames as fast as the camera delivers them and
  keeps only the newest (a slow detector never makes the camera wait, and never
  works on an old frame while a newer one is there);
- the vision thread detects the pad in the newest frame and hands the pad
  observation to the landing loop (stamped with the frame's exposure time);
- the control thread wakes on whatever arrives (where the link's capabilities say it has a
  telemetry clock: :meth:`~onboard.links.FlightLink.on_arrival`, else at the runner rate): it hands
  each new vehicle state to the flight core (:class:`onboard.core.FlightCore`: FDI handling and
  reconfiguration, mission, landing loop, events); the core sends through the link;
- each FDI sample goes through the bank as it comes (250 Hz, not batched to the telemetry): on the
  link's own thread where the link may be called from there (``calls_on_arrival``: the simulated
  world), so that no thread is woken 250 times a second, else on the control thread, woken for it;
- each pad observation is stepped on at once (:meth:`FlightCore.landing_step`: the setpoint that
  uses it is sent without waiting for the next telemetry), on the vision thread as soon as the core is
  free (it waits up to :data:`OBSERVATION_LOCK_WAIT_S` for the thread that holds it), else on the
  control thread. One lock keeps the core to one thread at a time. The status says how far behind the vehicle clock the samples were taken and how long
  each stage from a frame's exposure to the setpoint took (API.md);
- operator commands (typed, :mod:`onboard.commands`, from the API in other threads) are
  queued and carried out by the control thread, under the same lock.

The lockstep simulation (:mod:`onboard.sim.scenarios`) steps the same core; nothing of the
flight logic is here.

Every topic goes to the bus, and from there to the log and the API's stream.
:meth:`Runner.stop` (Ctrl-C, SIGTERM) commands a landing where the vehicle is,
waits for it on a simulated vehicle (a real flight computer lands by itself),
closes the log and returns the flight report.

Link loss is a state (API.md, ``link_state``): no telemetry for :data:`LINK_LOST_S` and the link
is *lost*: an event says so, every operator command is refused (503), and what the runner was
flying (take-off, waypoints, a landing by vision) is interrupted: the flight computer flies its
own failsafe (``onboard sitl``: hold for COM_FAIL_ACT_T, then land; ``onboard fc-sim``: hold,
then land 3 s later) and the mission state becomes ``holding``. The links keep reconnecting by
themselves (MAVSDK listens on its port; the UART link reopens a failed port, ``transport_error``).
When telemetry comes again, an event says "link recovered after X s" with what the vehicle is
doing, and commands are taken again. Nothing resumes on its own: no mission, no offboard stream,
no re-arming; a vehicle that comes back flying is where its failsafe has put it (holding or
landing) until the operator commands it. A restarted flight computer's clock starts again, and
the runner follows it.
"""

from __future__ import annotations

import base64
import collections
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
#: Runner.stop: how long the landing command may take, and the threads to end (s); the whole stop stays
#: within the 5 s of a SIGTERM (a simulated vehicle is flown down first)
STOP_COMMAND_TIMEOUT_S = 2.0
STOP_JOIN_TIMEOUT_S = 1.5

#: the vision thread waits this long (s) for the flight core to step on an observation itself; a core held longer
#: (the control thread blocked in the link) gets the observation from the control thread once it lets go. Handing it
#: over at once whenever the core was busy cost a whole control tick more (the p95 of the ``estimate`` stage)
OBSERVATION_LOCK_WAIT_S = 0.02

#: the API's camera/frame topic: at most this many frames a second, reduced to this width
CAMERA_TOPIC_HZ = 5.0
CAMERA_TOPIC_WIDTH_PX = 480

__all__ = ["Runner", "CommandError", "MISSION_STATES", "WorldTruth"]


def _bounded(fn: Callable[[], Any], timeout_s: float, what: str) -> Any:
    """``fn()`` in a daemon thread, waited for ``timeout_s`` (s): its result, its exception, or CommandError (503)
    when it has not returned by then (it is left behind)."""
    box: list = []

    def run() -> None:
        try:
            box.append((True, fn()))
        except BaseException as exc:  # handed to the caller
            box.append((False, exc))
    th = threading.Thread(target=run, name="onboard-bounded", daemon=True)
    th.start()
    th.join(timeout_s)
    if not box:
        raise CommandError(f"{what} did not return within {timeout_s:g} s", 503)
    ok, value = box[0]
    if not ok:
        raise value
    return value


def _dist(a: np.ndarray) -> dict:
    """Median, p95 and count of ``a`` (ms), rounded to 0.01."""
    return {"median": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2), "n": int(len(a))}


class _Wake:
    """A wake-up call for one waiting thread (the control thread): :meth:`set` from any thread, :meth:`wait` returns
    at once when it has been set since the last wait (and consumes it), else at the first set or the timeout.

    One lock used as a binary semaphore: a set is one release, a wait one acquire. It is set up to 300 times a second
    (each FDI sample, each state, each observation); a ``threading.Event`` takes its condition's lock, notifies and
    builds a fresh lock for every wait."""

    __slots__ = ("_lock",)

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._lock.acquire()

    def set(self) -> None:
        try:
            self._lock.release()
        except RuntimeError:  # already set, not yet consumed
            pass

    def wait(self, timeout_s: float) -> bool:
        """True when woken, False on the timeout (s)."""
        return self._lock.acquire(timeout=max(0.0, timeout_s))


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
        #: what the camera file says of its calibration ({"file", "verdict", "rms_px", "accepted"}), for status
        self.camera_calibration: dict | None = None
        self.latency_s: list[float] = []  # frame ready -> the setpoint that used it (wall-clock, s)
        #: per frame whose observation a setpoint used: the stages (wall clock, s), see latency_stages_ms()
        self.stages_s: collections.deque[tuple[float, float, float, float]] = collections.deque(maxlen=10_000)
        self._stamps: dict[float, tuple[float | None, float, float]] = {}  # frame t_s -> exposure, ready, detected
        self._stamp_lock = threading.Lock()
        self._last_camera_pub = -math.inf
        self._last_t = 0.0
        # the control thread wakes on what arrives (the link's samples and states, observations, commands)
        self._wake = _Wake()
        #: the flight core is stepped by one thread at a time: the control thread, or the link's thread that brings an
        #: FDI sample (the bank takes each sample there, as it arrives: no wake of the control thread per sample)
        self._core_lock = threading.Lock()
        self._fdi_pending = False  # a sample has come that the bank may not have taken yet
        self._fdi_inline = False  # set by start(): samples are taken on the link's thread from then on
        self._telemetry_seq = 0  # states the link said have come (written by the link's thread only)
        self._obs_seq = 0  # observations handed to the core (written by the vision thread only)
        self._obs_done = 0  # ... of which the landing loop has stepped on (whichever thread holds the core)
        #: FDI samples: how far behind the vehicle clock each was when the bank took it (s)
        self.fdi_lag_s: collections.deque[float] = collections.deque(maxlen=100_000)
        self.fdi_taken = 0  # FDI samples through the bank ...
        self.fdi_taken_between_ticks = 0  # ... of which on a wake of their own, between two telemetry ticks
        self._fdi_known: dict[str, tuple[float, float]] = {}  # detection/identification -> (bank's t, vehicle now)
        link.on_arrival(self._arrived)
        self.link_lost = False  # no telemetry for LINK_LOST_S: commands are refused until it comes back
        self.link_outages = 0  # times the link was lost
        self.last_outage_s: float | None = None  # how long the last outage lasted (s), once recovered
        self._silent_since: float | None = None  # monotonic time of the last telemetry before the link was lost
        self._transport_error: str | None = None  # what the link last said about its port (events on a change)
        self._interrupted = False  # the link loss interrupted a flight, and no command has been carried out since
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
        caps = self.link.capabilities
        self._fdi_inline = caps.telemetry_clock and caps.calls_on_arrival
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
        """Land where the vehicle is (hold first), wait for it on a simulated vehicle, stop every thread.

        Bounded on a real vehicle (a few seconds in every link state): nothing is sent over a lost link (the
        flight computer flies its failsafe), the landing command gets :data:`STOP_COMMAND_TIMEOUT_S`, the
        threads :data:`STOP_JOIN_TIMEOUT_S` (they are daemons: one blocked in the link is left behind)."""
        core = self.core

        def land() -> bool:
            return not self._link_down() and core.land_where_it_is(self.link.vehicle_state(), "runner stopping")
        landing = False
        if not self._link_down():
            try:  # on the control thread, like every command (the core has one thread)
                if self._control_alive():
                    landing = self._on_control_thread(land, STOP_COMMAND_TIMEOUT_S)
                else:  # the control thread is gone: the flight logic is still the core's
                    landing = _bounded(land, STOP_COMMAND_TIMEOUT_S, "the landing command")
            except (CommandError, ValueError, RuntimeError, OSError) as exc:
                core.event("mode", f"runner stopping: no landing commanded ({exc})")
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
        t_end = time.monotonic() + STOP_JOIN_TIMEOUT_S
        for th in self._threads:
            th.join(timeout=max(0.0, t_end - time.monotonic()))

    @property
    def running(self) -> bool:
        return any(th.is_alive() for th in self._threads) and not self._stop.is_set()

    # ------------------------------------------------------------------ operator commands (any thread)
    def command(self, cmd: Command) -> Any:
        """Carry out an operator command on the control thread; returns its result or raises CommandError."""
        return self._on_control_thread(cmd)

    def _control_alive(self) -> bool:
        return any(th.name == "onboard-control" and th.is_alive() for th in self._threads)

    def _on_control_thread(self, cmd: Command | Callable[[], Any], timeout_s: float = 5.0) -> Any:
        """``core.handle(cmd)`` (or ``cmd()``, for the runner's own calls) on the control thread."""
        if self._stop.is_set():
            raise CommandError("the runner is stopping", 409)
        if not self._control_alive():
            raise CommandError("the runner's control loop is not running", 503)
        reply: queue.Queue = queue.Queue(maxsize=1)
        self._commands.put((cmd, reply))
        self._wake.set()
        try:
            ok, value = reply.get(timeout=timeout_s)
        except queue.Empty:
            raise CommandError(f"the control loop did not answer within {timeout_s:g} s", 503) from None
        if not ok:
            raise value
        return value

    # ------------------------------------------------------------------ threads
    def _guard(self, fn) -> None:
        try:
            fn()
        except BaseException as exc:  # a dead thread must not go unnoticed: stop everything, keep the cause
            self._failed(exc)
            raise

    def _failed(self, exc: BaseException) -> None:
        self.error = exc
        self.core.event("error", f"{threading.current_thread().name}: {exc.__class__.__name__}: {exc}")
        self._stop.set()

    def _acquisition_thread(self) -> None:
        def run() -> None:
            while not self._stop.is_set():
                frame = self.source.read()
                if frame is None:
                    if self._stop.is_set():
                        return
                    self.core.event("camera", "the camera source ended")
                    return
                ready = time.monotonic()
                with self._frame_lock:
                    if self._newest is not None:
                        self.frames_skipped += 1
                    self._newest = (frame, ready)
                    self.frames_read += 1
                    self._frame_lock.notify()
        self._guard(run)

    def _vision_thread(self) -> None:
        def run() -> None:
            while not self._stop.is_set():
                with self._frame_lock:
                    while self._newest is None and not self._stop.is_set():
                        self._frame_lock.wait(0.5)
                    newest, self._newest = self._newest, None
                if newest is None:
                    return
                frame, ready = newest
                det = self.vision.detect(frame.image, frame.t_s, self.link.vehicle_state().q_ned_frd)
                detected = time.monotonic()
                self.frames_processed += 1
                if det.pad is not None:
                    with self._stamp_lock:
                        self._stamps[frame.t_s] = (frame.exposure_wall_s, ready, detected)
                        while len(self._stamps) > 64:
                            del self._stamps[next(iter(self._stamps))]
                # the observation reaches the estimator now (the real processing time is the latency), and the
                # landing loop steps on it at once: here as soon as the core is free (whoever holds it lets it go
                # within a step: the world's thread after an FDI sample, the control thread after its tick, which
                # steps on the observation itself before it lets go), else on the control thread (woken for it)
                self.core.observe(self.link.vehicle_state().t_s, det.pad)
                if det.pad is not None:
                    self._obs_seq += 1
                    if self._core_lock.acquire(timeout=OBSERVATION_LOCK_WAIT_S):
                        try:
                            self._observation_step()
                        finally:
                            self._core_lock.release()
                        self._drain_fdi()
                    else:
                        self._wake.set()
                self._publish_frame(frame, det)
        self._guard(run)

    def _control_thread(self) -> None:
        clocked = self.link.capabilities.telemetry_clock

        def run() -> None:
            next_wall = time.monotonic()
            seen = self._telemetry_seq
            last_tick = -math.inf
            lock = self._core_lock
            while not self._stop.is_set():
                if clocked:  # run as things arrive, as a flight computer's stream drives it
                    self._wake.wait(self.period_s)
                    now = time.monotonic()
                    tele = self._telemetry_seq
                    with lock:
                        if tele != seen or now - last_tick >= self.period_s:  # a new state (or a silent link)
                            seen, last_tick = tele, now
                            self._control_tick()
                        else:  # an FDI sample, an observation or a command: at once, not at the next state
                            self._take_commands()
                            self._consume_fdi(between_ticks=True)
                        self._observation_step()
                    self._drain_fdi()  # a sample that came while the core was busy here
                    continue
                with lock:
                    self._control_tick()
                    self._observation_step()
                next_wall += self.period_s
                delay = next_wall - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    self.control_overruns += 1
                    next_wall = time.monotonic()
        self._guard(run)

    def _link_check(self) -> None:
        """A silent flight computer is a state (module docstring): events when it goes quiet, when its port
        fails and is reopened, and when it comes back ("link recovered after X s")."""
        link, core = self.link, self.core
        age = link.telemetry_age_s()  # inf: nothing heard yet (waiting, not lost)
        err = link.transport_error()
        if err != self._transport_error:
            if err is not None and self._transport_error is None:
                core.event("link", f"link to the flight computer: {err}")
            elif err is None:
                core.event("link", "link to the flight computer: its port is open again")
            self._transport_error = err
        if not self.link_lost and LINK_LOST_S < age < math.inf:
            self.link_lost = True
            self.link_outages += 1
            self._silent_since = time.monotonic() - age
            core.event("link", f"link to the flight computer lost: no telemetry for {age:.2f} s"
                               + ("" if err is None else f" ({err})"))
            self._interrupt_flight()
        elif self.link_lost and age <= LINK_LOST_S:
            self.link_lost = False
            self.last_outage_s = time.monotonic() - age - self._silent_since
            self._last_t = 0.0  # a restarted flight computer's clock starts again
            st = link.vehicle_state()
            doing = (f"mode {st.mode.value}, {'armed' if st.armed else 'disarmed'}, "
                     f"{'on the ground' if st.on_ground else 'in the air'}")
            core.event("link", f"link recovered after {self.last_outage_s:.1f} s: telemetry again ({doing}); "
                               "commands are taken again, nothing was resumed")

    def _interrupt_flight(self) -> None:
        """The link is lost: what the runner flies (take-off, waypoints, a landing by vision, whose setpoints no
        longer arrive) ends; the flight computer flies its own failsafe (module docstring). A landing the flight
        computer flies itself (a plain one) goes on, and its touchdown is still seen once the link is back.
        A simulated world that stalls (a loaded machine) stalls its vehicle with it: nothing is interrupted."""
        core = self.core
        if core.simulated:
            return
        if core.state in ("takeoff", "waypoint") or (core.state == "landing" and core.loop.active):
            was = core.state
            core.loop.active = False
            core.loop_armed = False
            core.state = "holding"
            self._interrupted = True
            core.event("mode", f"mission interrupted ({was}) by the link loss: the flight computer flies its "
                               "failsafe; nothing resumes when the link returns")

    def _after_interruption(self, st) -> None:
        """An interrupted flight that the flight computer's failsafe has put down is ``landed`` (the core's own
        rule sees only its own landings); any state other than ``holding`` is the operator's again."""
        core = self.core
        if core.state != "holding":
            self._interrupted = False
        elif not st.armed and st.on_ground:
            self._interrupted = False
            core.state = "landed"
            core.event("landed", "landed by the flight computer's failsafe, disarmed")

    def _link_down(self) -> bool:
        """The link is lost or its port is down (checked now, not only at the control thread's last tick)."""
        age = self.link.telemetry_age_s()
        return self.link_lost or age > LINK_LOST_S or self.link.transport_error() is not None

    def _went_down(self) -> bool:
        """After a link call failed: did the flight computer fall silent? (waits up to LINK_LOST_S + 0.5 s to see)"""
        t_end = time.monotonic() + LINK_LOST_S + 0.5
        while not self._link_down():
            if time.monotonic() >= t_end or self._stop.is_set():
                return False
            time.sleep(0.05)
        return True

    def link_status(self) -> dict:
        """The API's ``link_state`` (API.md): state, telemetry age, the port's trouble, outages."""
        age = self.link.telemetry_age_s()
        state = "lost" if self.link_lost else ("waiting" if math.isinf(age) else "up")
        return {"state": state, "age_s": None if math.isinf(age) else round(age, 3),
                "transport_error": self.link.transport_error(), "outages": self.link_outages,
                "last_outage_s": None if self.last_outage_s is None else round(self.last_outage_s, 3)}

    def _arrived(self, kind: str) -> None:
        """The link's ``on_arrival``, on the link's thread: a new state wakes the control thread; an FDI sample goes
        through the bank here and now where the link may be called from here (``calls_on_arrival``:
        :meth:`_drain_fdi`, no wake of the control thread 250 times a second), else it wakes the control thread.
        No wake for a sample when no bank runs (it would carry no work)."""
        if kind == "telemetry":
            self._telemetry_seq += 1
            self._wake.set()
        elif self.core.bank is not None:
            if self._fdi_inline:
                self._fdi_pending = True
                self._drain_fdi()
            else:
                self._wake.set()

    def _drain_fdi(self) -> None:
        """The FDI samples that have come, through the bank on this thread if the core is free; else the thread that
        holds it takes them as it lets the core go (it calls this again). Whoever sets ``_fdi_pending`` then tries,
        so no sample waits past the step that held the core. A failure here (the link's thread) stops the runner as
        a dead thread would."""
        lock = self._core_lock
        while self._fdi_pending and not self._stop.is_set() and lock.acquire(blocking=False):
            try:
                self._fdi_pending = False
                self._consume_fdi(between_ticks=True)
            except Exception as exc:  # noqa: BLE001 (kept as the runner's error; the link's thread goes on)
                self._failed(exc)
            finally:
                lock.release()

    def _consume_fdi(self, between_ticks: bool = False) -> None:
        """Every FDI sample that has come, through the bank, oldest first; notes how far behind the vehicle clock
        each was taken, how many were taken between two telemetry ticks (on a wake of their own), and the vehicle
        clock when the bank concluded a detection and an identification."""
        core = self.core
        if core.bank is None:
            return
        samples = self.link.fdi_samples()
        if not samples:
            return
        self.fdi_taken += len(samples)
        if between_ticks:
            self.fdi_taken_between_ticks += len(samples)
        link, d, known = self.link, core.bank.decision, self._fdi_known
        now = link.now()
        for s in samples:
            self.fdi_lag_s.append(max(0.0, now - s.t_s))
            core.fdi(s)
            for what, t in (("detection", d.detected_t_s), ("identification", d.identified_t_s)):
                if t is not None and known.get(what, (None,))[0] != t:
                    known[what] = (t, max(link.now(), t))

    def _observation_step(self) -> None:
        """An observation has come since the landing loop last stepped on one: step it now on the newest state (no
        newer state yet: again at the next wake, an FDI period later on a 250 Hz link)."""
        seq = self._obs_seq
        core = self.core
        if seq == self._obs_done or self.link_lost:
            return
        if not core.loop_armed:
            self._obs_done = seq
            return
        was_active = core.loop.active and not core.loop.done
        last_obs = core.loop.last_obs_t
        picked = time.monotonic()
        if core.landing_step(self.link.vehicle_state()):
            self._obs_done = seq
            self._note_command(was_active, last_obs, picked)

    def _note_command(self, was_active: bool, last_obs: float | None, picked: float) -> None:
        """After a landing-loop step begun at ``picked`` (wall clock): when it applied a new observation and flew on
        it, the stages of that observation's frame (latency_stages_ms)."""
        loop = self.core.loop
        t_obs = loop.last_obs_t
        if not was_active or t_obs is None or t_obs == last_obs:
            return
        sent = time.monotonic()
        with self._stamp_lock:
            stamp = self._stamps.pop(t_obs, None)
        if stamp is None:
            return
        exposure, ready, detected = stamp
        self.latency_s.append(sent - ready)
        if len(self.latency_s) > 10_000:
            del self.latency_s[:5000]
        self.stages_s.append((math.nan if exposure is None else ready - exposure, detected - ready,
                              picked - detected, sent - picked))

    def _take_commands(self) -> None:
        """The operator commands queued, carried out now (refused while the link is lost)."""
        core = self.core
        while not self._commands.empty():  # checked first: most wakes bring no command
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
            except Exception as exc:  # the link failed under the command: the link loss, if the FC fell silent
                down = self._went_down()
                reply.put((False, CommandError(f"the link to the flight computer failed: {exc}", 503)))
                if not down:
                    raise

    def _control_tick(self) -> None:
        """On a new vehicle state (or a silent link): the link's state, commands, FDI samples, the core's step."""
        core = self.core
        self._link_check()
        self._take_commands()
        self._consume_fdi()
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
        last_obs = core.loop.last_obs_t
        picked = time.monotonic()
        try:
            core.step(st, fc_fdi)
        except Exception as exc:  # a setpoint or command the core sent as the flight computer fell silent
            if not self._went_down():
                raise
            core.event("link", f"the link to the flight computer failed under a command: {exc}")
            return
        if self._interrupted:
            self._after_interruption(st)
        self._note_command(was_active, last_obs, picked)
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
            "frame_stages_ms": self.latency_stages_ms(),
            "fdi_sample_lag_ms": self.fdi_lag_summary_ms(),
            "control_overruns": self.control_overruns,
            "camera_calibration": self.camera_calibration,
        }

    def latency_summary_ms(self) -> dict | None:
        """Frame (ready from the camera) to the velocity setpoint that used it, wall clock: median, p95, count."""
        lat = list(self.latency_s)
        if not lat:
            return None
        a = np.array(lat) * 1000.0
        return {"median": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2), "n": len(a)}

    def latency_stages_ms(self) -> dict | None:
        """The frames whose observations setpoints flew on, stage by stage (wall clock, ms; median, p95, count):
        ``exposure_to_ready`` (the camera: rendering, or encoding, the stream and decoding), ``detection`` (ready
        to the pad found, the wait for the vision thread included), ``estimate`` (found to the landing loop
        taking it to the estimator: the wait for the flight core), ``command`` (the estimator update, the controller step and the setpoint
        written to the link), and ``total`` (exposure to the setpoint sent)."""
        rows = list(self.stages_s)
        if not rows:
            return None
        a = np.array(rows) * 1000.0
        out = {}
        for i, name in enumerate(("exposure_to_ready", "detection", "estimate", "command")):
            col = a[:, i][np.isfinite(a[:, i])]
            out[name] = None if not len(col) else _dist(col)
        total = a.sum(axis=1)
        total = total[np.isfinite(total)]
        out["total"] = None if not len(total) else _dist(total)
        out["n"] = len(a)
        return out

    def fdi_lag_summary_ms(self) -> dict | None:
        """How far behind the vehicle clock the FDI samples were when the bank took them (ms; median, p95, max,
        count): a sample is taken as it arrives, one that waits for the next telemetry is up to a period late."""
        lag = list(self.fdi_lag_s)
        if not lag:
            return None
        a = np.array(lag) * 1000.0
        return {**_dist(a), "max": round(float(a.max()), 2)}

    def fdi_realtime(self) -> dict:
        """The runner's FDI against the first injected fault on the vehicle clock, as the bank *took* the samples:
        ``detection_latency_s`` and ``identification_latency_s`` from the fault to the vehicle's time when the
        bank concluded (the bank's own figures, on the samples' times, are in fdi_summary), the samples' lag, and how
        many samples the bank took (``samples``), ``samples_between_ticks`` of them on a wake of their own between two
        telemetry ticks (none when the samples wait for the telemetry)."""
        core = self.core
        t_f = core.injected[0].t_s if core.injected else None
        d = core.bank.decision
        out: dict[str, Any] = {}
        for what, t in (("detection", d.detected_t_s), ("identification", d.identified_t_s)):
            k = self._fdi_known.get(what)
            out[f"{what}_latency_s"] = (round(k[1] - t_f, 6) if (t_f is not None and t is not None and k is not None
                                                                 and k[0] == t) else None)
        out["sample_lag_ms"] = self.fdi_lag_summary_ms()
        out["samples"] = self.fdi_taken
        out["samples_between_ticks"] = self.fdi_taken_between_ticks
        return out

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
            out["fdi"] = fdi if core.bank is None else {**fdi, "handled_rotor": core.bank.decision.handled_rotor,
                                                        "realtime": self.fdi_realtime()}
        if self.truth is not None:
            out.update(self.truth.touchdown_summary())
        if core.loop.started_t is not None:
            out["landing"] = core.loop.report(None)
        return out
