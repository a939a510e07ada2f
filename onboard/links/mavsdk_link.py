"""A :class:`~onboard.links.FlightLink` over MAVLink, through MAVSDK 4.x (the native binding, ``mavsdk``).

:class:`MavsdkLink` connects by a MAVSDK connection URL (``udpin://127.0.0.1:14540`` for PX4 SITL or
``onboard sitl``, ``serial:///dev/ttyTHS2:921600`` for a flight computer on a UART, ``tcpout://...``)
and runs MAVSDK on its own asyncio event loop in a daemon thread; the runner's threads call the link's
plain methods, which hand coroutines to that loop.

Telemetry
---------
Subscriptions keep the newest position/velocity NED (LOCAL_POSITION_NED), attitude quaternion and body
rates (ATTITUDE_QUATERNION / ATTITUDE), IMU (HIGHRES_IMU), armed state and flight mode (HEARTBEAT) and
landed state (EXTENDED_SYS_STATE). :meth:`MavsdkLink.vehicle_state` returns them as a
:class:`~onboard.msgs.VehicleState` stamped with the link's own clock (:meth:`MavsdkLink.now`:
seconds since the link was made, at the arrival of the newest position sample), so ``t_s`` grows with
every new sample; :meth:`MavsdkLink.wait_telemetry` returns when a new position sample arrives.

PX4 modes map onto :class:`~onboard.msgs.FlightMode` as: disarmed -> DISARMED; TAKEOFF -> TAKEOFF;
LAND (and a LANDING landed state) -> LAND; OFFBOARD -> VELOCITY while the link streams velocity
setpoints, POSITION while it streams a position; HOLD, MISSION, RETURN_TO_LAUNCH, POSCTL, ALTCTL,
READY and any other armed mode -> POSITION. Right after a command the mode the command asked for is
reported until the flight computer's HEARTBEAT shows it (at most :data:`MODE_GRACE_S`), so that the
runner never sees the stale mode of the previous HEARTBEAT (e.g. HOLD right after a take-off command,
which it would take for "take-off finished").

Commands
--------
- ``takeoff(alt)``: ``MIS_TAKEOFF_ALT`` (action.set_takeoff_altitude), arm, take-off. Blocks until acked.
- ``set_velocity(v, yaw_rate)``: offboard velocity (NED). ``goto(pos, speed)``: offboard *position*
  setpoint in the same local NED frame as the telemetry (chosen over action.goto_location: no home or
  geodetic conversion, the frame is the one the runner plans in, and one setpoint stream serves both).
  With a speed, the position setpoint is a carrot moving toward the target at that speed; without, it
  is the target (the flight computer's own speed limits apply). Both are non-blocking: they replace the
  latest setpoint, which the loop thread streams at :data:`SETPOINT_RATE_HZ` (PX4 needs >= 2 Hz and leaves
  offboard when the stream is ~0.5 s old); a new velocity goes out at once, not at the stream's next
  tick (the landing's setpoint on a new observation; MAVSDK's ``set_velocity_ned`` sends as it is called),
  and the stream goes on a period after it; offboard is started on the first setpoint (after one is sent,
  as MAVSDK requires). The yaw is held at the heading of the first setpoint and turned by ``yaw_rate``.
- ``hold()``: offboard stop (PX4: Hold) when offboard, else action.hold. ``land(target_ne_m)``:
  action.land, where the vehicle is (the target is not used: fly there first). ``disarm(after_landing)``:
  action.disarm (nothing when already disarmed after a landing; refused at a touchdown the flight
  computer has not detected yet: action.land, whose land detector disarms). These block until acked and raise
  :class:`MavsdkCommandError` (a ValueError) when the flight computer refuses.
- ``inject_fault(rotor, LOSS)``: MAVSDK failure plugin, SYSTEM_MOTOR / OFF / motor number (PX4 needs
  ``SYS_FAILURE_EN`` 1); a loss of effectiveness cannot be injected over MAVLink (ValueError).
  ``clear_fault(rotor)``: failure type OK (motor 0: all).
- ``fly_mission(takeoff_alt, waypoints, payload)``: the mission_raw plugin uploads the waypoints (placed on
  the globe from the FC's home) with the mission's payload items (camera, gimbal, gripper, servo, relay) between
  them, in order, and starts AUTO.MISSION; ``mission_progress()`` follows it. The runner uses it with
  ``--fc-mission`` and takes over (offboard) for the precision landing.
- ``upload_geofence(geofence, rally)``: the mission_raw plugin uploads the mission's fence and rally points
  (MAVLink mission types FENCE and RALLY), placed on the globe from the FC's home; the FC enforces the fence
  (PX4: ``GF_ACTION``) besides the runner.
- ``reconfigure(state)``: COMMAND_LONG :data:`MAV_CMD_RECONFIGURE` (31010, MAV_CMD_USER_1) with p1 the
  failed rotor, p2 the tilted rotor (0: none for both), p3 the tilt angle in radians; sent with the
  MAVLink-direct plugin's ``send_command``. ``onboard sitl`` accepts it (idempotent: a state already in
  force is acked and changes nothing); PX4 and ArduPilot do not know it (UNSUPPORTED, logged).
- ``send_landing_target(...)``: LANDING_TARGET (#149) through the MAVLink-direct plugin, so that a
  PX4/ArduPilot flight computer can run its own precision landing on our vision.

FDI in this mode
----------------
The link cannot feed the onboard FDI bank: a flight computer does not stream the commanded rotor
thrusts and servo angles at the FDI rate, so :meth:`MavsdkLink.fdi_samples` returns ``[]``. The
flight computer runs its own FDI (``onboard sitl`` runs the same observer bank and reconfigures
itself), so the runner with a MAVSDK link runs with its bank disabled and takes the vehicle's
reports: :meth:`MavsdkLink.fc_fdi_status` builds an :class:`~onboard.msgs.FdiStatus` from the
STATUSTEXT reports ("failure detected", "rotor N identified as failed", "allocation switched to
rotor N failed", "detection withdrawn") and the NAMED_VALUE_FLOAT residuals ``FDI_R0`` .. ``FDI_R6``
and ``FDI_THR``; :meth:`MavsdkLink.take_events` hands over every STATUSTEXT as an event.

Link loss, reconnecting, closing
--------------------------------
MAVSDK keeps listening on its connection while the flight computer is silent, and takes up a restarted one
on the same port by itself (the same system id: its heartbeats and the subscribed telemetry come again).
When the telemetry has been silent for :data:`SETPOINT_STALE_S` the link drops its offboard setpoint (the
flight computer has left offboard for its failsafe; a stale stream must not take the vehicle back when it
returns), the mode awaited from a command and the FC's home (a restarted FC sends its own): after a
recovery nothing is flown until the runner commands it again. MAVSDK's blocking calls run on daemon
threads (:class:`_DaemonExecutor`): a call waiting for a dead flight computer's answer never returns once
the link is closed, and must not hold up the process's exit. :meth:`MavsdkLink.close` returns within
:data:`CLOSE_TIMEOUT_S`, even on a dead link. (A serial MAVLink adapter that disappears is not reopened:
MAVSDK does not reopen a serial port by itself.)
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import logging
import math
import queue
import re
import threading
import time
from typing import Any

import numpy as np

from onboard.commands import ClearFault, InjectFault
from onboard.flight.geometry import FailureState, N_ROTORS
from onboard.links import FdiSample, LinkCapabilities, refuse_fault_kind
from onboard.msgs import FaultEvent, FaultKind, FdiStatus, FlightMode, ImuSample, VehicleState

log = logging.getLogger(__name__)

#: the COMMAND_LONG that switches the flight computer's allocation (MAV_CMD_USER_1; see the module docstring)
MAV_CMD_RECONFIGURE = 31010
#: how often the loop thread sends the latest offboard setpoint (PX4 needs >= 2 Hz; we keep >= 20 Hz)
SETPOINT_RATE_HZ = 25.0
#: a commanded mode is reported at most this long before the HEARTBEAT shows it
MODE_GRACE_S = 4.0
COMMAND_TIMEOUT_S = 8.0
#: close() returns within this (s), even on a dead link
CLOSE_TIMEOUT_S = 2.0
#: the offboard setpoint is dropped when the telemetry has been silent this long (s): the runner's LINK_LOST_S
SETPOINT_STALE_S = 1.0
#: how long fly_mission waits for the first HOME_POSITION (the origin it places waypoints from)
HOME_WAIT_S = 5.0
MAV_RESULT_ACCEPTED = 0

_DETECTED = re.compile(r"failure detected")
_IDENTIFIED = re.compile(r"rotor (\d) identified as failed")
_HANDLED = re.compile(r"allocation switched to rotor (\d) failed")
_WITHDRAWN = re.compile(r"detection withdrawn")


class MavsdkCommandError(ValueError):
    """The flight computer refused a command, or did not answer it."""


class _DaemonExecutor(concurrent.futures.ThreadPoolExecutor):
    """The link's loop's executor (MAVSDK's asyncio wrappers run every blocking call in the loop's default
    executor): daemon threads that the interpreter does not wait for at exit, one more whenever every thread
    is busy. A call into MAVSDK waiting for a dead flight computer's answer never returns once MAVSDK is
    destroyed; in the standard pool, whose threads are joined at exit, the process would then never exit.
    (asyncio takes only a ThreadPoolExecutor as the default executor: this one replaces all of its workings.)"""

    def __init__(self, max_workers: int = 32):  # noqa: the base's threads are not used
        self._work: queue.SimpleQueue = queue.SimpleQueue()
        self._pool_lock = threading.Lock()
        self._max, self._threads_n, self._idle, self._queued = max_workers, 0, 0, 0
        self._closed = False

    def submit(self, fn, /, *args, **kwargs) -> concurrent.futures.Future:
        fut: concurrent.futures.Future = concurrent.futures.Future()
        with self._pool_lock:
            if self._closed:
                raise RuntimeError("cannot schedule new calls after shutdown")
            self._queued += 1
            self._work.put((fut, fn, args, kwargs))
            if self._queued > self._idle and self._threads_n < self._max:
                self._threads_n += 1
                threading.Thread(target=self._worker, name=f"mavsdk-call-{self._threads_n}", daemon=True).start()
        return fut

    def _worker(self) -> None:
        while True:
            with self._pool_lock:
                self._idle += 1
            item = self._work.get()
            with self._pool_lock:
                self._idle -= 1
                self._queued -= item is not None
            if item is None:
                return
            fut, fn, args, kwargs = item
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args, **kwargs))
            except BaseException as exc:  # handed to the caller
                fut.set_exception(exc)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Idle threads end; busy ones end after their call (never waited for)."""
        with self._pool_lock:
            self._closed = True
            n = self._threads_n
        for _ in range(n):
            self._work.put(None)


def mavsdk_url(link: str) -> str:
    """``mavlink://udpin:127.0.0.1:14540`` (or ``mavlink://udpin://...``) -> ``udpin://127.0.0.1:14540``."""
    rest = link[len("mavlink://"):] if link.startswith("mavlink://") else link
    if "://" not in rest:
        scheme, sep, addr = rest.partition(":")
        if not sep:
            raise ValueError(f"not a MAVSDK connection URL: {link!r} (e.g. mavlink://udpin:127.0.0.1:14540)")
        rest = f"{scheme}://{addr}"
    scheme = rest.split("://", 1)[0]
    if scheme not in ("udpin", "udpout", "udp", "tcpin", "tcpout", "tcp", "serial", "serial_flowcontrol"):
        raise ValueError(f"unknown MAVSDK connection scheme {scheme!r} in {link!r}")
    return rest


class MavsdkLink:
    """A flight computer reached through MAVSDK (module docstring). Call :meth:`connect` first, :meth:`close` last."""

    name = "mavsdk"
    capabilities = LinkCapabilities(fc_fdi=True, fc_mission=True, fc_geofence=True, telemetry_clock=True,
                                    heading=True, fault_kinds=frozenset({FaultKind.LOSS}))

    def __init__(self, url: str, *, connect_timeout_s: float = 30.0):
        self.url = mavsdk_url(url)
        self.connect_timeout_s = connect_timeout_s
        self._t0 = time.monotonic()
        self._lock = threading.Lock()
        self._fresh = threading.Event()
        self._listeners: list = []  # on_arrival()
        self._loop = asyncio.new_event_loop()
        self._loop.set_default_executor(_DaemonExecutor())
        self._closed = False
        self._thread = threading.Thread(target=self._loop.run_forever, name="mavsdk-loop", daemon=True)
        self._tasks: list[asyncio.Task] = []
        self._cmd_lock: asyncio.Lock | None = None
        self._sp_new: asyncio.Event | None = None  # set (on the loop) by set_velocity: send the new setpoint now
        self._mavsdk = None
        self.system = None
        # newest telemetry
        self._t_s = 0.0
        self._pos = (0.0, 0.0, 0.0)
        self._vel = (0.0, 0.0, 0.0)
        self._q = (1.0, 0.0, 0.0, 0.0)
        self._omega = (0.0, 0.0, 0.0)
        self._imu: ImuSample | None = None
        self._armed = False
        self._fc_mode = "UNKNOWN"  # MAVSDK's FlightMode name
        self._landed = "UNKNOWN"
        self._in_air = False
        self.samples = 0
        # commanded mode not yet shown by the HEARTBEAT: (FlightMode, MAVSDK mode names that end it, deadline)
        self._pending: tuple[FlightMode, tuple[str, ...], float] | None = None
        # offboard setpoint: ("vel", ned, yaw rate) | ("pos", target, speed); carrot and yaw for the stream
        self._sp: tuple[str, np.ndarray, float | None] | None = None
        self._carrot: np.ndarray | None = None
        self._yaw_deg: float | None = None
        self._offboard = False  # started by us and not stopped since
        self._silent = False  # no telemetry for SETPOINT_STALE_S (module docstring)
        self._offboard_retry_t = 0.0
        self.setpoints_sent = 0
        # the flight computer's FDI and its texts
        self.status_texts: list[tuple[float, str, str]] = []  # (t_s, severity, text)
        self._events: list[tuple[str, str]] = []
        self._fdi = {"detected": False, "identified": None, "handled": None, "t_s": 0.0,
                     "residuals": [0.0] * (N_ROTORS + 1), "threshold": 0.0, "seen": False}
        self.errors: list[str] = []
        self._home = None  # the FC's home (MAVSDK Position), the origin the local NED frame is taken from
        self._progress = (0, 0)  # the FC's mission progress: items reached (current), items

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> "MavsdkLink":
        """Start the loop thread, connect, wait for the autopilot and start the subscriptions (RuntimeError)."""
        self._thread.start()
        try:
            self._call(self._connect(), self.connect_timeout_s + 10.0)
        except BaseException:
            self.close()
            raise
        return self

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """Stop the subscriptions, MAVSDK and the loop thread, within ``timeout_s`` (s) even on a dead link: what
        has not ended by then is left to daemon threads. Commands after it fail at once."""
        if not self._thread.is_alive() or self._closed:
            return
        t_end = time.monotonic() + timeout_s
        self._stop_setpoints()
        try:
            self._call(self._shutdown(), 0.75 * timeout_s)
        except Exception as exc:  # closing anyway
            log.warning("mavsdk link: %s while closing", exc)
        self._closed = True
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=max(0.0, t_end - time.monotonic()))

    def now(self) -> float:
        """The link's clock (s since it was made): the time base of ``vehicle_state().t_s``."""
        return time.monotonic() - self._t0

    def _call(self, coro, timeout_s: float = COMMAND_TIMEOUT_S) -> Any:
        if self._closed:
            coro.close()
            raise MavsdkCommandError("the link to the flight computer is closed")
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)
        try:
            return fut.result(timeout_s)
        except TimeoutError:
            fut.cancel()
            raise MavsdkCommandError(f"no answer from the flight computer within {timeout_s:g} s") from None

    async def _connect(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.failure import FailureAsync
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.asyncio.plugins.mission import MissionAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self._cmd_lock = asyncio.Lock()
        config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        self._mavsdk = Mavsdk(config)
        await self._mavsdk.add_any_connection(self.url)
        system = await self._mavsdk.first_autopilot(timeout_s=self.connect_timeout_s)
        if system is None:
            raise RuntimeError(f"no autopilot on {self.url} within {self.connect_timeout_s:g} s")
        self.system = system
        self.action, self.offboard, self.failure = ActionAsync(system), OffboardAsync(system), FailureAsync(system)
        self.telemetry, self.direct = TelemetryAsync(system), MavlinkDirectAsync(system)
        self.mission = MissionAsync(system)
        self.mission_raw = MissionRawAsync(system)
        t = self.telemetry
        for name, gen, fn in (
                ("pvn", t.subscribe_position_velocity_ned(), self._on_pvn),
                ("quat", t.subscribe_attitude_quaternion(), self._on_quat),
                ("rates", t.subscribe_attitude_angular_velocity_body(), self._on_rates),
                ("imu", t.subscribe_imu(), self._on_imu),
                ("armed", t.subscribe_armed(), self._on_armed),
                ("mode", t.subscribe_flight_mode(), self._on_mode),
                ("landed", t.subscribe_landed_state(), self._on_landed),
                ("in_air", t.subscribe_in_air(), self._on_in_air),
                ("text", t.subscribe_status_text(), self._on_text),
                ("nvf", self.direct.subscribe_message("NAMED_VALUE_FLOAT"), self._on_named_value),
                ("home", t.subscribe_home(), self._on_home),
                ("progress", self.mission_raw.subscribe_mission_progress(), self._on_progress)):
            self._tasks.append(asyncio.create_task(self._consume(name, gen, fn)))
        self._sp_new = asyncio.Event()
        self._tasks.append(asyncio.create_task(self._stream_setpoints()))

    async def _shutdown(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._mavsdk is not None:
            self._mavsdk.destroy()

    async def _consume(self, name: str, gen, fn) -> None:
        try:
            async for x in gen:
                fn(x)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # a subscription that dies must be heard of
            self.errors.append(f"{name}: {exc.__class__.__name__}: {exc}")
            log.exception("mavsdk link: subscription %s ended", name)

    # ------------------------------------------------------------------ telemetry callbacks (loop thread)
    def _on_pvn(self, x) -> None:
        with self._lock:
            p, v = x.position, x.velocity
            self._pos = (float(p.north_m), float(p.east_m), float(p.down_m))
            self._vel = (float(v.north_m_s), float(v.east_m_s), float(v.down_m_s))
            self._t_s = self.now()
            self.samples += 1
        self._fresh.set()
        for cb in self._listeners:
            cb("telemetry")

    def _on_quat(self, q) -> None:
        with self._lock:
            self._q = (float(q.w), float(q.x), float(q.y), float(q.z))

    def _on_rates(self, w) -> None:
        with self._lock:
            self._omega = (float(w.roll_rad_s), float(w.pitch_rad_s), float(w.yaw_rad_s))

    def _on_imu(self, m) -> None:
        a, g = m.acceleration_frd, m.angular_velocity_frd
        self._imu = ImuSample(self.now(), (float(g.forward_rad_s), float(g.right_rad_s), float(g.down_rad_s)),
                              (float(a.forward_m_s2), float(a.right_m_s2), float(a.down_m_s2)))

    def _on_armed(self, armed) -> None:
        self._armed = bool(armed)

    def _on_mode(self, mode) -> None:
        with self._lock:
            self._fc_mode = mode.name
            if self._pending is not None and mode.name in self._pending[1]:
                self._pending = None

    def _on_landed(self, state) -> None:
        self._landed = state.name

    def _on_in_air(self, in_air) -> None:
        self._in_air = bool(in_air)

    def _on_text(self, st) -> None:
        text = st.text
        t = self.now()
        with self._lock:
            self.status_texts.append((t, st.type.name, text))
            if len(self.status_texts) > 1000:
                del self.status_texts[:500]
            fdi = self._fdi
            kind = "fc"
            if _DETECTED.search(text):
                fdi["detected"], fdi["seen"], kind = True, True, "fdi"
            elif _WITHDRAWN.search(text):
                fdi["detected"], fdi["identified"], kind = False, None, "fdi"
            elif m := _IDENTIFIED.search(text):
                fdi["detected"], fdi["identified"], fdi["seen"], kind = True, int(m.group(1)), True, "fdi"
            elif m := _HANDLED.search(text):
                fdi["handled"], fdi["seen"], kind = int(m.group(1)), True, "reconfigure"
            self._events.append((kind, f"flight computer: {text}"))
            if len(self._events) > 1000:
                del self._events[:500]

    def _on_home(self, pos) -> None:
        self._home = pos

    def _on_progress(self, p) -> None:
        self._progress = (int(p.current), int(p.total))

    def _on_named_value(self, msg) -> None:
        try:
            f = json.loads(msg.fields_json)
        except ValueError:
            return
        name = str(f.get("name", "")).rstrip("\x00")
        value = f.get("value")
        if not isinstance(value, (int, float)):
            return
        with self._lock:
            fdi = self._fdi
            if name == "FDI_THR":
                fdi["threshold"] = float(value)
                fdi["seen"] = True
                fdi["t_s"] = self.now()
            elif name.startswith("FDI_R") and name[5:].isdigit() and int(name[5:]) <= N_ROTORS:
                fdi["residuals"][int(name[5:])] = float(value)
                fdi["seen"] = True

    # ------------------------------------------------------------------ what the runner reads
    def telemetry_age_s(self) -> float:
        """Seconds since the last position/velocity message (inf before the first): a silent autopilot shows here."""
        with self._lock:
            return math.inf if self.samples == 0 else self.now() - self._t_s

    def transport_error(self) -> str | None:
        """None: MAVSDK keeps its connection open and takes up a returning flight computer itself."""
        return None

    def wait_telemetry(self, timeout_s: float) -> bool:
        """Block until a new position sample has arrived; False on timeout."""
        got = self._fresh.wait(timeout_s)
        self._fresh.clear()
        return got

    def on_arrival(self, callback) -> None:
        """``callback("telemetry")`` with each position sample, in the link's loop thread (no FDI samples come)."""
        self._listeners.append(callback)

    def _mode(self) -> FlightMode:
        if self._pending is not None:
            if time.monotonic() < self._pending[2]:
                return self._pending[0]
            self._pending = None
        if not self._armed:
            return FlightMode.DISARMED
        m = self._fc_mode
        if m == "TAKEOFF":
            return FlightMode.TAKEOFF
        if m == "LAND" or self._landed == "LANDING":
            return FlightMode.LAND
        if m == "OFFBOARD":
            sp = self._sp
            return FlightMode.VELOCITY if sp is not None and sp[0] == "vel" else FlightMode.POSITION
        return FlightMode.POSITION

    def vehicle_state(self) -> VehicleState:
        with self._lock:
            on_ground = self._landed == "ON_GROUND" or (self._landed == "UNKNOWN" and not self._in_air)
            return VehicleState(self._t_s, self._pos, self._vel, self._q, self._omega, self._armed, self._mode(),
                                on_ground)

    def imu(self) -> ImuSample:
        return self._imu if self._imu is not None else ImuSample(self.now(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def motor_commands(self):
        """None: a flight computer does not stream its rotor commands over MAVLink."""
        return None

    def fdi_samples(self) -> list[FdiSample]:
        """Always ``[]``: the flight computer runs its own FDI (module docstring)."""
        return []

    def fc_fdi_status(self) -> FdiStatus | None:
        """The flight computer's FDI as it reports it (STATUSTEXT and NAMED_VALUE_FLOAT); None before any report."""
        with self._lock:
            f = self._fdi
            if not f["seen"]:
                return None
            return FdiStatus(self._t_s, bool(f["detected"]), f["identified"] if f["handled"] is None else None,
                             f["handled"], tuple(f["residuals"]), (f["threshold"],) + (0.0,) * N_ROTORS)

    def take_events(self) -> list[tuple[str, str]]:
        """The flight computer's STATUSTEXTs since the last call, as (kind, text): kind fdi, reconfigure or fc."""
        with self._lock:
            out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------ commands
    def _expect(self, mode: FlightMode, *fc_modes: str) -> None:
        with self._lock:
            self._pending = (mode, fc_modes, time.monotonic() + MODE_GRACE_S)

    async def _serial(self, coro_fn):
        async with self._cmd_lock:
            return await coro_fn()

    def _run(self, what: str, coro_fn) -> Any:
        """Run ``coro_fn()`` on the loop, after the commands before it; MavsdkCommandError on failure."""
        try:
            return self._call(self._serial(coro_fn))
        except MavsdkCommandError:
            raise
        except Exception as exc:
            raise MavsdkCommandError(f"{what}: {exc.__class__.__name__}: {exc}") from exc

    def _stop_setpoints(self) -> bool:
        """Stop streaming; True when offboard was on."""
        with self._lock:
            self._sp = None
            was, self._offboard = self._offboard, False
        return was

    def takeoff(self, altitude_m: float) -> None:
        self._stop_setpoints()

        async def go():
            await self.action.set_takeoff_altitude(float(altitude_m))
            if not self._armed:
                await self.action.arm()
            await self.action.takeoff()
        self._run("take-off", go)
        self._expect(FlightMode.TAKEOFF, "TAKEOFF")

    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None:
        v = np.array(vel_ned_m_s, dtype=float).reshape(3)
        with self._lock:
            first = self._sp is None or self._sp[0] != "vel"
            self._sp = ("vel", v, float(yaw_rate_rad_s))
        if self._sp_new is not None and not self._closed:  # sent now by the loop thread, not at its next tick
            try:
                self._loop.call_soon_threadsafe(self._sp_new.set)
            except RuntimeError:  # the loop is closing
                pass
        if first and self._fc_mode != "OFFBOARD":
            self._expect(FlightMode.VELOCITY, "OFFBOARD")

    def goto(self, pos_ned_m, speed_m_s: float | None = None, yaw_rad: float | None = None) -> None:
        """Stream position setpoints toward ``pos_ned_m`` (at ``speed_m_s``), with heading ``yaw_rad`` if given
        (else the heading held)."""
        target = np.array(pos_ned_m, dtype=float).reshape(3)
        with self._lock:
            if self._carrot is None or self._sp is None or self._sp[0] != "pos":
                self._carrot = np.array(self._pos, dtype=float)
            self._sp = ("pos", target, None if speed_m_s is None or not speed_m_s > 0 else float(speed_m_s))
            if yaw_rad is not None:
                self._yaw_deg = (math.degrees(float(yaw_rad)) + 180.0) % 360.0 - 180.0
        if self._fc_mode != "OFFBOARD":
            self._expect(FlightMode.POSITION, "OFFBOARD")

    def hold(self) -> None:
        offboard = self._stop_setpoints()
        if offboard or self._fc_mode == "OFFBOARD":
            self._run("hold", self.offboard.stop)
        else:
            self._run("hold", self.action.hold)
        self._expect(FlightMode.POSITION, "HOLD")

    def land(self, target_ne_m=None) -> None:
        """Land where the vehicle is (``target_ne_m`` is not used over MAVLink: fly there first)."""
        self._stop_setpoints()
        self._run("land", self.action.land)
        self._expect(FlightMode.LAND, "LAND")

    def disarm(self, after_landing: bool = False) -> None:
        """Disarm. ``after_landing`` (the companion saw the touchdown): where the flight computer refuses
        because its own land detector has not yet seen it (PX4 denies a disarm it thinks is in the air),
        switch to LAND, whose land detector disarms in a second or two."""
        self._stop_setpoints()
        if after_landing and not self._armed:
            return
        try:
            self._run("disarm", self.action.disarm)
        except MavsdkCommandError as exc:
            if not after_landing:
                raise
            log.info("mavsdk link: %s; landing instead, the flight computer disarms on touchdown", exc)
            with self._lock:
                self._events.append(("mode", "flight computer refused the disarm at touchdown: LAND, its land "
                                             "detector disarms"))
            self._run("land", self.action.land)
            self._expect(FlightMode.LAND, "LAND")

    # ------------------------------------------------------------------ missions flown by the flight computer
    def fly_mission(self, takeoff_alt_m: float, waypoints, payload=()) -> int:
        """Upload ``waypoints`` with the ``payload`` items between them and fly them in the flight computer's own
        mission mode (AUTO.MISSION); returns the number of MAVLink mission items uploaded.

        ``waypoints``: (pos_ned_m, speed_m_s or None, acceptance_radius_m, hold_s) in the local NED
        frame of the telemetry, placed on the globe from the FC's home (the local origin of PX4 SITL
        and ``onboard sitl``; on a real PX4 the EKF origin may differ from home by metres). ``payload``:
        (waypoints flown before it, MAVLink command, frame, 7 params), as
        :attr:`onboard.core.plan.FlightPlan.payload` gives them: uploaded as the mission file has them, in
        order. MAVSDK's mission_raw plugin uploads the list: a DO_CHANGE_SPEED (178, p2 m/s) where a
        waypoint's speed differs from the one before, NAV_WAYPOINT (16, frame 3: p1 hold s, p2 acceptance
        radius m, p4 NaN: keep the heading; a hold until the operator: NAV_LOITER_UNLIM, 17), the payload
        items (for ArduPilot after a home item 0, as MAVSDK's Mission plugin uploads; not tried here: no ArduPilot
        SITL). From the ground the FC takes off to ``takeoff_alt_m`` (``MIS_TAKEOFF_ALT``) first. Progress:
        :meth:`mission_progress` (mission_raw's, in these items); the FC holds at the last item.
        """
        from mavsdk.plugins.mission_raw import MissionItem as RawItem

        from onboard.mission import local_to_global

        origin = self._home_origin()
        nan = float("nan")
        rows: list[tuple[int, int, tuple[float, ...], int, int, float]] = []  # frame, command, p1-4, x, y, z
        payload = list(payload)

        def add_payload(flown: float) -> None:
            while payload and payload[0][0] <= flown:
                _, cmd, frame, ps = payload.pop(0)
                rows.append((int(frame), int(cmd), tuple(float(x) for x in ps[:4]), *_raw_xy(frame, ps[4], ps[5]),
                             float(ps[6])))

        speed = None
        add_payload(0)
        for k, (pos, wp_speed, radius, hold) in enumerate(waypoints, 1):
            if wp_speed and wp_speed != speed:
                rows.append((2, 178, (1.0, float(wp_speed), -1.0, 0.0), 0, 0, 0.0))  # DO_CHANGE_SPEED, ground
                speed = wp_speed
            lat, lon = local_to_global(float(pos[0]), float(pos[1]), origin)
            cmd, p1 = (16, float(hold)) if math.isfinite(hold) else (17, 0.0)
            rows.append((3, cmd, (p1, float(radius), 0.0, nan), round(lat * 1e7), round(lon * 1e7), -float(pos[2])))
            add_payload(k)
        add_payload(math.inf)  # any left: at the end
        self._stop_setpoints()

        async def go():
            from mavsdk.asyncio import Autopilot

            if await self.system.autopilot_type() == Autopilot.ARDUPILOT:  # its item 0 is home (MAVSDK's Mission
                rows.insert(0, (0, 16, (0.0, 0.0, 0.0, 0.0), round(origin.lat_deg * 1e7),  # plugin does the same)
                                round(origin.lon_deg * 1e7), origin.alt_amsl_m))
            items = [RawItem(seq=k, frame=f, command=c, current=int(k == 0), autocontinue=1, param1=p[0],
                             param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z, mission_type=0)
                     for k, (f, c, p, x, y, z) in enumerate(rows)]
            with self._lock:
                self._progress = (0, len(items))
            await self.mission_raw.upload_mission(items)
            await self.action.set_takeoff_altitude(float(takeoff_alt_m))
            if not self._armed:
                await self.action.arm()
            await self.mission_raw.start_mission()
        self._run("mission", go)
        self._expect(FlightMode.POSITION, "MISSION")
        return len(rows)

    def _home_origin(self):
        """The FC's home (onboard.mission.Home), the origin local positions are placed on the globe from."""
        from onboard.mission import Home

        t_end = time.monotonic() + HOME_WAIT_S  # HOME_POSITION comes at 0.5 Hz from PX4 and the SITL
        while self._home is None and time.monotonic() < t_end:
            time.sleep(0.05)
        home = self._home
        if home is None:
            raise MavsdkCommandError(f"the flight computer has not sent its home position within {HOME_WAIT_S:g} s")
        return Home(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)

    def upload_geofence(self, geofence, rally) -> None:
        """Upload a geofence and rally points (local, m from the FC's home: placed on the globe from it as
        :meth:`fly_mission` places waypoints) with MAVSDK's mission_raw plugin, as MAVLink mission lists of
        types FENCE and RALLY (:func:`onboard.mission.fence.fence_to_mavlink`); empty ones clear the FC's.
        Blocks until both are acked; MavsdkCommandError when the FC refuses."""
        from mavsdk.plugins.mission_raw import MissionItem as RawItem

        from onboard.mission.fence import convert_rally, fence_to_mavlink, rally_to_mavlink

        origin = self._home_origin()
        lists = {}
        for mtype, fitems in ((1, fence_to_mavlink(geofence.in_frame("global", origin))),
                              (2, rally_to_mavlink(convert_rally(rally, "global", origin)))):
            lists[mtype] = [RawItem(seq=k, frame=f.frame, command=f.command, current=0, autocontinue=1,
                                    param1=f.param1, param2=f.param2, param3=f.param3, param4=f.param4,
                                    x=round(f.lat_deg * 1e7), y=round(f.lon_deg * 1e7), z=f.alt_m, mission_type=mtype)
                            for k, f in enumerate(fitems)]

        async def clear(mtype: int) -> None:  # MAVSDK refuses to upload an empty list: MISSION_CLEAR_ALL of the type
            acks = self.direct.subscribe_message("MISSION_ACK")
            first = asyncio.ensure_future(acks.__anext__())
            await asyncio.sleep(0)  # subscribed before the request goes out
            try:
                await self.direct.send_message(self._message("MISSION_CLEAR_ALL", {
                    "target_system": self.system_id, "target_component": 1, "mission_type": mtype}))
                ack = await asyncio.wait_for(first, COMMAND_TIMEOUT_S)
                while json.loads(ack.fields_json).get("mission_type") != mtype:
                    ack = await asyncio.wait_for(acks.__anext__(), COMMAND_TIMEOUT_S)
            finally:
                first.cancel()
                await acks.aclose()
            result = json.loads(ack.fields_json).get("type")
            if result != 0:
                raise MavsdkCommandError(f"clearing mission type {mtype}: the flight computer answered "
                                         f"MAV_MISSION_RESULT {result}")

        async def go():
            if lists[1]:
                await self.mission_raw.upload_geofence(lists[1])
            else:
                await clear(1)
            if lists[2]:
                await self.mission_raw.upload_rally_points(lists[2])
            else:
                await clear(2)
        self._run("geofence upload", go)

    def mission_progress(self) -> tuple[int, int]:
        """(items reached, items) of the mission the flight computer flies (MISSION_CURRENT / ITEM_REACHED)."""
        return self._progress

    def inject_fault(self, cmd: InjectFault) -> FaultEvent:
        """Total loss of ``cmd.rotor`` (MAV_CMD_INJECT_FAILURE, motor off); partial losses cannot be sent
        (the capabilities say so, CommandError)."""
        from mavsdk.plugins.failure import FailureType, FailureUnit

        refuse_fault_kind(self, cmd)
        self._run("inject failure", lambda: self.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, cmd.rotor))
        return FaultEvent(self.now(), cmd.rotor, cmd.kind, 0.0)

    def clear_fault(self, cmd: ClearFault) -> FaultEvent:
        from mavsdk.plugins.failure import FailureType, FailureUnit

        self._run("clear failure", lambda: self.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK,
                                                                int(cmd.rotor or 0)))
        return FaultEvent(self.now(), cmd.rotor, None, 1.0, cleared=True)

    def reconfigure(self, state: FailureState) -> None:
        """COMMAND_LONG MAV_CMD_RECONFIGURE: p1 failed rotor, p2 tilted rotor (0: none), p3 tilt (rad)."""
        fields = {"target_system": self.system_id, "target_component": 1, "command": MAV_CMD_RECONFIGURE,
                  "confirmation": 0, "param1": float(state.failed_rotor or 0), "param2": float(state.tilted_rotor or 0),
                  "param3": float(state.tilt_rad or 0.0), "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0}
        ack = self._run("reconfigure", lambda: self.direct.send_command(self._message("COMMAND_LONG", fields)))
        result = json.loads(ack.fields_json).get("result") if ack is not None and ack.fields_json else None
        if result != MAV_RESULT_ACCEPTED:
            raise MavsdkCommandError(f"reconfigure: the flight computer answered MAV_RESULT {result}")

    def send_landing_target(self, angle_x_rad: float, angle_y_rad: float, distance_m: float, *,
                            pos_ned_m=None, frame: int = 12, target_num: int = 0, size_rad=(0.0, 0.0),
                            t_usec: int | None = None) -> None:
        """LANDING_TARGET (#149), type vision fiducial.

        Angles (rad) and distance (m) of the pad as the camera sees it; ``frame`` 12 (MAV_FRAME_BODY_FRD) by
        default (ArduPilot, PLND_TYPE 1). With ``pos_ned_m`` (the pad's position in the local NED frame) the
        message carries it with ``position_valid`` 1 and MAV_FRAME_LOCAL_NED (1), as PX4's landing-target
        estimator wants. Fire and forget (no ack in MAVLink).
        """
        valid = pos_ned_m is not None
        x, y, z = (float(v) for v in pos_ned_m) if valid else (0.0, 0.0, 0.0)
        fields = {"time_usec": int(t_usec if t_usec is not None else time.time() * 1e6), "target_num": int(target_num),
                  "frame": 1 if valid else int(frame), "angle_x": float(angle_x_rad), "angle_y": float(angle_y_rad),
                  "distance": float(distance_m), "size_x": float(size_rad[0]), "size_y": float(size_rad[1]),
                  "x": x, "y": y, "z": z, "q": [1.0, 0.0, 0.0, 0.0], "type": 2, "position_valid": int(valid)}
        msg = self._message("LANDING_TARGET", fields)
        asyncio.run_coroutine_threadsafe(self.direct.send_message(msg), self._loop)

    @property
    def system_id(self) -> int:
        return 1

    def _message(self, name: str, fields: dict):
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        return MavlinkMessage(name, 0, 0, self.system_id, 1, json.dumps(fields))

    # ------------------------------------------------------------------ the setpoint stream (loop thread)
    async def _stream_setpoints(self) -> None:
        from mavsdk.plugins.offboard import PositionNedYaw, VelocityNedYaw

        period = 1.0 / SETPOINT_RATE_HZ
        new = self._sp_new
        last = time.monotonic()
        while True:
            try:  # the stream's period, or a new velocity to send at once
                await asyncio.wait_for(new.wait(), period)
            except TimeoutError:
                pass
            new.clear()
            now = time.monotonic()
            dt, last = min(now - last, 2.0 * period), now  # the yaw turns by the time since the last setpoint
            with self._lock:
                silent = self.samples > 0 and self.now() - self._t_s > SETPOINT_STALE_S
                if silent and not self._silent:
                    # the FC fell silent: it leaves offboard for its failsafe; nothing resumes when it returns
                    self._sp, self._offboard, self._pending, self._home = None, False, None, None
                    log.warning("mavsdk link: no telemetry for %.1f s: offboard setpoint dropped", SETPOINT_STALE_S)
                self._silent = silent
                sp = self._sp
                if sp is None:
                    self._yaw_deg = None
                    continue
                if self._yaw_deg is None:
                    w, x, y, z = self._q
                    self._yaw_deg = math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
                if sp[0] == "vel":
                    self._yaw_deg = (self._yaw_deg + math.degrees(sp[2]) * dt + 180.0) % 360.0 - 180.0
                    v = sp[1]
                    setpoint = VelocityNedYaw(float(v[0]), float(v[1]), float(v[2]), self._yaw_deg)
                else:
                    target, speed = sp[1], sp[2]
                    if speed is None or self._carrot is None:
                        self._carrot = target.copy()
                    else:
                        d = target - self._carrot
                        n = float(np.linalg.norm(d))
                        step = speed * period
                        self._carrot = target.copy() if n <= step else self._carrot + d * (step / n)
                    c = self._carrot
                    setpoint = PositionNedYaw(float(c[0]), float(c[1]), float(c[2]), self._yaw_deg)
                start = not self._offboard and time.monotonic() >= self._offboard_retry_t
            try:
                if sp[0] == "vel":
                    await self.offboard.set_velocity_ned(setpoint)
                else:
                    await self.offboard.set_position_ned(setpoint)
                self.setpoints_sent += 1
                if start:
                    async with self._cmd_lock:
                        if self._sp is not None:  # not stopped meanwhile
                            await self.offboard.start()
                            with self._lock:
                                self._offboard = self._sp is not None
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._offboard_retry_t = time.monotonic() + 1.0
                self.errors.append(f"offboard: {exc.__class__.__name__}: {exc}")
                del self.errors[:-100]
                log.warning("mavsdk link: offboard: %s", exc)


def _raw_xy(frame: int, x: float, y: float) -> tuple[int, int]:
    """MISSION_ITEM_INT x, y of a mission item's params 5, 6: degrees * 1e7 in the global frames, m * 1e4 in local
    NED, the value itself in MAV_FRAME_MISSION (as QGroundControl sends them); unset (NaN) is 0."""
    scale = 1e7 if frame in (0, 3, 5, 6, 10, 11) else 1e4 if frame == 1 else 1.0
    return tuple(round(v * scale) if math.isfinite(v) else 0 for v in (x, y))  # type: ignore[return-value]
