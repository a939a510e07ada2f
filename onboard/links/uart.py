"""The companion computer's end of the paper's UART link over pyserial (PROTOCOL.md is the specification).

- :class:`UartCompanionLink`: the companion computer's end, a
  :class:`onboard.links.FlightLink`: it keeps the newest telemetry, streams a
  heartbeat, and sends commands that the flight computer acknowledges.
- :func:`open_port` and ``_LinkEnd``, what both ends share (the port, a reader thread feeding a
  parser, the framed writes). The simulated flight computer's end,
  :class:`onboard.sim.uart_fc.UartFlightComputer`, and the software null-modem cable,
  :class:`onboard.sim.uart_fc.PtyNullModem`, build on them.

Each end has a reader thread that parses what arrives; times for link supervision
are ``time.monotonic()`` seconds, the times in messages are the sender's clock.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from typing import Any, Callable, Self

import numpy as np
import serial

from onboard.flight.geometry import FailureState
from onboard.commands import ClearFault, InjectFault
from onboard.links import FdiSample, LinkCapabilities
from onboard.links.uart_protocol import (PROTOCOL_VERSION, AckResult, Attitude, Command, CommandAck, CommandKind,
                                         Decoded, FcStatus, FrameEncoder, FrameParser, Heartbeat, PositionNed,
                                         Reconfigure, VelocityNed, spec_of)
from onboard.msgs import FaultEvent, FdiStatus, ImuSample, MotorCommands, VehicleState, VelocitySetpoint

log = logging.getLogger(__name__)

DEFAULT_BAUD = 921600
#: how long a blocked read waits before the reader thread looks at its stop flag (s)
_READ_TIMEOUT_S = 0.1
#: the companion tries to reopen a serial device that failed (unplugged, the far end's pseudo-terminal gone) this often (s)
REOPEN_PERIOD_S = 0.5
#: the companion's writes give up after this long (s): a stuck line drops what it cannot take, it never blocks the runner
COMPANION_WRITE_TIMEOUT_S = 0.2


class LinkError(RuntimeError):
    """The flight computer cannot be reached, or has not sent what was asked for."""


class CommandRejected(LinkError):
    """The flight computer answered a command with something other than ACCEPTED."""


def open_port(device: str, baudrate: int = DEFAULT_BAUD, write_timeout_s: float | None = None) -> serial.Serial:
    """Open a serial device or pyserial URL raw, 8N1, no flow control, for a link end.

    ``write_timeout_s`` bounds a blocked write (None: wait); the flight-computer end
    passes a short one so that a peer that stopped reading cannot stall its loop.
    """
    return serial.serial_for_url(device, baudrate=baudrate, bytesize=serial.EIGHTBITS, parity=serial.PARITY_NONE,
                                 stopbits=serial.STOPBITS_ONE, timeout=_READ_TIMEOUT_S,
                                 write_timeout=write_timeout_s)


class _LinkEnd:
    """What both ends share: the port, a reader thread feeding a parser, the framed writes."""

    def __init__(self, port: serial.Serial, name: str):
        self.port = port
        self.parser = FrameParser()
        self._encoder = FrameEncoder()
        self._tx_lock = threading.Lock()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name=f"{name}-rx", daemon=True)
        self._workers: list[threading.Thread] = []  # this end's other threads, stopped by close()
        #: monotonic time (s) of the newest valid frame, None before the first
        self.last_rx_s: float | None = None
        #: why the reader stopped early (the port failed), else None
        self.error: Exception | None = None
        self.tx_bytes = 0
        self.tx_dropped_bytes = 0  # bytes the port would not take within its write timeout

    def start(self) -> Self:
        """Start the reader and this end's other threads."""
        self._reader.start()
        for worker in self._workers:
            worker.start()
        return self

    def _read_loop(self) -> None:
        while not self._stop.is_set():
            port = self.port
            try:
                data = port.read(port.in_waiting or 1)
                if len(data) == 1:  # the first byte of a burst woke the read: what came with it, in the same feed
                    more = port.in_waiting
                    if more:
                        data += port.read(more)
            except (serial.SerialException, OSError) as exc:
                if self._stop.is_set():
                    return
                if self._port_failed(exc):
                    continue  # a new port is open
                if not self._stop.is_set():
                    self.error = exc
                    log.error("%s: serial read failed, reader stopped: %s", self._reader.name, exc)
                return
            if not data:
                continue
            now = time.monotonic()
            for frame in self.parser.feed(data):
                self.last_rx_s = now
                self._on_frame(frame, now)

    def _on_frame(self, frame: Decoded, rx_s: float) -> None:
        raise NotImplementedError

    def _port_failed(self, exc: Exception) -> bool:
        """The port failed under the reader: True once a new one is open (reading goes on), False to stop reading."""
        return False

    def _write(self, data: bytes) -> None:
        """Write whole frames; what the port does not take in time is dropped and counted, as on a UART."""
        try:
            written = self.port.write(data)
        except serial.SerialTimeoutException:
            written = 0
        self.tx_bytes += written
        self.tx_dropped_bytes += len(data) - written

    def _send(self, msg: Any) -> int:
        """Frame and write ``msg``; returns its sequence number."""
        with self._tx_lock:
            seq, frame = self._encoder.encode(msg)
            self._write(frame)
        return seq

    def close(self) -> None:
        """Stop this end's threads and close its port (closing the companion's end puts the FC, after
        ``companion_timeout_s``, in its link-loss failsafe)."""
        self._stop.set()
        for worker in self._workers:
            if worker.is_alive():
                worker.join(timeout=2.0)  # each wakes on the stop flag; a write is bounded by the port's timeout
        if self._reader.is_alive():
            try:
                self.port.cancel_read()
            except (serial.SerialException, OSError, AttributeError, TypeError):  # a failed port is closed already
                pass
            self._reader.join(timeout=2.0)
        with self._tx_lock:
            self.port.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------- companion end


def _fdi_of(imu: ImuSample, motors: MotorCommands, status: FcStatus, pos: PositionNed) -> FdiSample:
    return FdiSample(imu.t_s, np.array(imu.gyro_frd_rad_s), np.array(motors.thrust_cmd_n),
                     np.array(motors.tilt_cmd_rad), status.airborne, -pos.pos_ned_m[2])


class UartCompanionLink(_LinkEnd):
    """The companion computer's end of the UART link: a :class:`onboard.links.FlightLink`.

    The onboard runner flies it with ``onboard run --link uart://DEVICE[:BAUD]``: it runs the FDI
    bank on the FC's 250 Hz IMU and motor-command stream (:meth:`fdi_samples`) and sends
    RECONFIGURE when it identifies a rotor, as the paper's companion does.

    Telemetry getters return the newest values received (each with the FC's
    ``t_s``); they raise :class:`LinkError` before the first one arrived. Commands
    other than velocity setpoints wait for the FC's acknowledgement, up to
    ``ack_timeout_s`` (s) per try and ``retries`` more tries with a new frame (the
    commands are idempotent, so a repeat after a lost ack is harmless); velocity
    setpoints are streamed without one.

    ``fc_timeout_s`` (s): :attr:`link_ok` turns false when no frame came from the
    FC for that long. ``heartbeat_rate_hz``: the companion's heartbeat, which keeps
    the FC out of its link-loss failsafe; the first goes out as soon as :meth:`start`
    is called.

    Reconnecting: a silent FC needs nothing (the port stays open; a restarted FC's frames are simply
    read again). When the port itself fails (a USB adapter unplugged, the far end's pseudo-terminal
    gone), the reader closes it and reopens ``device`` (a link made by :meth:`open`) every
    :data:`REOPEN_PERIOD_S` until it opens or the link is closed; :meth:`transport_error` says why it
    is down meanwhile, and the heartbeat goes out again on the new port.
    """

    name = "uart"
    capabilities = LinkCapabilities(fdi_samples=True, motor_commands=True, telemetry_clock=True)

    def __init__(self, port: serial.Serial, *, fc_timeout_s: float = 0.5, heartbeat_rate_hz: float = 10.0,
                 ack_timeout_s: float = 0.1, retries: int = 2):
        if fc_timeout_s <= 0.0 or heartbeat_rate_hz <= 0.0 or ack_timeout_s <= 0.0 or retries < 0:
            raise ValueError(f"fc_timeout_s ({fc_timeout_s} s), heartbeat_rate_hz ({heartbeat_rate_hz} Hz) and "
                             f"ack_timeout_s ({ack_timeout_s} s) must be positive, retries ({retries}) >= 0")
        super().__init__(port, "companion")
        self.fc_timeout_s = fc_timeout_s
        self.heartbeat_period_s = 1.0 / heartbeat_rate_hz
        self.ack_timeout_s = ack_timeout_s
        self.retries = retries
        self._t0 = time.monotonic()
        self._latest: dict[type, Any] = {}
        self._acks: dict[tuple[int, int], CommandAck] = {}
        self._ack_cond = threading.Condition()
        self._subscribers: list[Callable[[Any], None]] = []
        self._workers.append(threading.Thread(target=self._heartbeat_loop, name="companion-heartbeat", daemon=True))
        self.callback_errors = 0
        self._fdi_queue: collections.deque[FdiSample] = collections.deque(maxlen=5000)
        self.fdi_samples_dropped = 0  # not taken by fdi_samples() before the queue was full
        self._att_rx_s: float | None = None  # monotonic arrival of the newest ATTITUDE
        self._imu_unpaired: ImuSample | None = None  # the IMU sample of the tick whose MOTOR_COMMANDS come next
        self._fresh = threading.Event()
        self._listeners: list[Callable[[str], None]] = []  # on_arrival()
        self._device: tuple[str, int] | None = None  # what to reopen when the port fails (a link made by open())
        self._transport_error: str | None = None  # why the port is down while it is being reopened
        self.reopens = 0  # the port reopened after a failure
        self.send_failures = 0  # frames that could not be written (the port down)

    @classmethod
    def open(cls, device: str, baudrate: int = DEFAULT_BAUD, **kwargs: Any) -> "UartCompanionLink":
        """Open ``device`` (a serial device or pyserial URL) and start the link; ``device`` is reopened when the
        port fails (class docstring)."""
        link = cls(open_port(device, baudrate, COMPANION_WRITE_TIMEOUT_S), **kwargs)
        link._device = (device, baudrate)
        return link.start()

    def transport_error(self) -> str | None:
        """Why the serial port is down while it is being reopened (None: it is open)."""
        return self._transport_error

    def _port_failed(self, exc: Exception) -> bool:
        """Close the failed port and reopen the device every REOPEN_PERIOD_S (class docstring); False when the
        link was not made by :meth:`open` (nothing to reopen) or is closed meanwhile."""
        if self._device is None:
            return False
        device, baud = self._device
        self._transport_error = f"serial port {device} failed ({exc}); reopening it every {REOPEN_PERIOD_S:g} s"
        log.warning("companion: %s", self._transport_error)
        with self._tx_lock:
            try:
                self.port.close()
            except (serial.SerialException, OSError):
                pass
        while not self._stop.wait(REOPEN_PERIOD_S):
            try:
                port = open_port(device, baud, COMPANION_WRITE_TIMEOUT_S)
            except (serial.SerialException, OSError, ValueError) as err:  # not there (yet)
                self._transport_error = (f"serial port {device} failed ({exc}); reopening it every "
                                         f"{REOPEN_PERIOD_S:g} s: {err}")
                continue
            with self._tx_lock:
                self.port = port
            if self._stop.is_set():
                return False
            self.reopens += 1
            self._transport_error = None
            log.warning("companion: serial port %s reopened", device)
            return True
        return False

    def _now_s(self) -> float:
        """The companion's clock for the ``t_s`` of what it sends: seconds since the link was made."""
        return time.monotonic() - self._t0

    def _heartbeat_loop(self) -> None:
        while True:
            try:
                self._send(Heartbeat(self._now_s()))
            except LinkError as exc:  # the port is down: the reader reopens it, the heartbeat goes on there
                if self._device is None:
                    self.error = exc
                    log.error("companion: heartbeat write failed, heartbeat stopped: %s", exc)
                    return
            if self._stop.wait(self.heartbeat_period_s):
                return

    def _send(self, msg: Any) -> int:
        """Frame and write ``msg``; :class:`LinkError` when the port is down (failed, being reopened)."""
        try:
            return super()._send(msg)
        except (serial.SerialException, OSError) as exc:
            self.send_failures += 1
            raise LinkError(f"cannot write to the flight computer's port: {exc}") from exc

    def _on_frame(self, frame: Decoded, rx_s: float) -> None:
        msg = frame.msg
        if isinstance(msg, CommandAck):
            with self._ack_cond:
                key = (msg.msg_id, msg.seq)
                if key in self._acks:  # an answer somebody waits for; late ones are dropped
                    self._acks[key] = msg
                    self._ack_cond.notify_all()
        else:
            self._latest[type(msg)] = msg
            if isinstance(msg, Attitude):
                self._att_rx_s = rx_s
            elif isinstance(msg, PositionNed):
                self._fresh.set()
                for cb in self._listeners:
                    cb("telemetry")
            elif isinstance(msg, ImuSample):
                self._imu_unpaired = msg
            elif isinstance(msg, MotorCommands):  # sent right after the IMU sample of the same control tick
                imu, self._imu_unpaired = self._imu_unpaired, None
                status, pos = self._latest.get(FcStatus), self._latest.get(PositionNed)
                if imu is not None and status is not None and pos is not None:
                    if len(self._fdi_queue) == self._fdi_queue.maxlen:
                        self.fdi_samples_dropped += 1
                    self._fdi_queue.append(_fdi_of(imu, msg, status, pos))
                    for cb in self._listeners:
                        cb("fdi")
        for callback in self._subscribers:
            try:
                callback(msg)
            except Exception:  # a subscriber's bug must not stop the reader
                self.callback_errors += 1
                log.exception("companion: subscriber %r failed on %s", callback, type(msg).__name__)

    def subscribe(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for every decoded message, in the reader thread, as it arrives."""
        self._subscribers.append(callback)

    # ------------------------------------------------------------------ link state
    @property
    def version_error(self) -> str | None:
        """Why the FC cannot be used (it speaks another protocol version), else None."""
        status = self._latest.get(FcStatus)
        if status is not None and status.protocol_version != PROTOCOL_VERSION:
            return (f"the flight computer speaks UART protocol version {status.protocol_version}, "
                    f"this companion speaks {PROTOCOL_VERSION}")
        return None

    @property
    def link_ok(self) -> bool:
        """A frame came from the FC within ``fc_timeout_s``, and it speaks this protocol version."""
        last = self.last_rx_s
        return last is not None and time.monotonic() - last <= self.fc_timeout_s and self.version_error is None

    def wait_for_telemetry(self, timeout_s: float) -> None:
        """Block until a full vehicle state has arrived; :class:`LinkError` after ``timeout_s`` (s)."""
        deadline = time.monotonic() + timeout_s
        needed = (Attitude, VelocityNed, PositionNed, FcStatus, ImuSample, MotorCommands)
        while not all(t in self._latest for t in needed):
            if time.monotonic() > deadline:
                missing = [spec_of(t).name for t in needed if t not in self._latest]
                raise LinkError(f"no {', '.join(missing)} from the flight computer within {timeout_s} s")
            time.sleep(0.005)
        if self.version_error:
            raise LinkError(self.version_error)

    def latest(self, msg_type: type) -> Any:
        """The newest message of ``msg_type`` from the FC; :class:`LinkError` if none came yet."""
        try:
            return self._latest[msg_type]
        except KeyError:
            raise LinkError(f"no {spec_of(msg_type).name} from the flight computer yet") from None

    # ------------------------------------------------------------------ telemetry (FlightLink)
    def now(self) -> float:
        """The flight computer's clock (s) as of now: the newest ATTITUDE's time plus the time since it came
        (the time base of :meth:`vehicle_state`, for stamping camera frames); 0 before any."""
        att = self._latest.get(Attitude)
        if att is None or self._att_rx_s is None:
            return 0.0
        return att.t_s + (time.monotonic() - self._att_rx_s)

    def telemetry_age_s(self) -> float:
        """Seconds since the newest ATTITUDE frame arrived (inf before the first): a silent FC shows here."""
        rx = self._att_rx_s
        return math.inf if rx is None else time.monotonic() - rx

    def wait_telemetry(self, timeout_s: float) -> bool:
        """Block until a new POSITION_NED (the runner's 50 Hz tick) has come; False on timeout."""
        got = self._fresh.wait(timeout_s)
        self._fresh.clear()
        return got

    def on_arrival(self, callback: Callable[[str], None]) -> None:
        """``callback("fdi")`` as each FDI sample is complete (its MOTOR_COMMANDS came, at 250 Hz),
        ``callback("telemetry")`` with each POSITION_NED, in the reader thread."""
        self._listeners.append(callback)

    def fdi_samples(self) -> list[FdiSample]:
        """The FDI bank's inputs since the last call, oldest first: one per control tick whose IMU_SAMPLE
        and MOTOR_COMMANDS both came (the FC sends them in this order in each tick's write; a tick that
        lost either is missing, as a real line loses it). The IMU sample is the one the tick's
        controller used, stamped with its own (earlier) time, as in :meth:`fdi_sample`."""
        out = []
        q = self._fdi_queue
        while q:
            out.append(q.popleft())
        return out

    def vehicle_state(self) -> VehicleState:
        att, vel, pos, status = (self.latest(Attitude), self.latest(VelocityNed), self.latest(PositionNed),
                                 self.latest(FcStatus))
        return VehicleState(att.t_s, pos.pos_ned_m, vel.vel_ned_m_s, att.q_ned_frd, att.omega_frd_rad_s,
                            status.armed, status.mode, not status.airborne)

    def imu(self) -> ImuSample:
        return self.latest(ImuSample)

    def motor_commands(self) -> MotorCommands:
        return self.latest(MotorCommands)

    def fdi_sample(self) -> FdiSample:
        """The FDI bank's input: gyro and commands of the same control tick; the altitude from the
        newest position (sent at a lower rate)."""
        return _fdi_of(self.latest(ImuSample), self.latest(MotorCommands), self.latest(FcStatus),
                       self.latest(PositionNed))

    # ------------------------------------------------------------------ commands (FlightLink)
    def _command(self, msg: Any, what: str) -> CommandAck:
        if self.version_error:
            raise LinkError(f"{what}: {self.version_error}")
        msg_id = spec_of(type(msg)).msg_id
        keys: list[tuple[int, int]] = []
        try:
            for _ in range(1 + self.retries):
                with self._ack_cond:
                    key = (msg_id, self._send(msg))
                    keys.append(key)
                    self._acks[key] = None
                    self._ack_cond.wait_for(lambda: any(self._acks[k] is not None for k in keys),
                                            self.ack_timeout_s)
                    ack = next((self._acks[k] for k in keys if self._acks[k] is not None), None)
                if ack is not None:
                    if ack.result != AckResult.ACCEPTED:
                        raise CommandRejected(f"the flight computer refused {what}: {ack.result.name.lower()}")
                    return ack
        finally:
            with self._ack_cond:
                for k in keys:
                    self._acks.pop(k, None)
        raise LinkError(f"no acknowledgement of {what} from the flight computer "
                        f"({1 + self.retries} tries, {self.ack_timeout_s} s each)")

    def takeoff(self, altitude_m: float) -> None:
        self._command(Command(self._now_s(), CommandKind.TAKEOFF, (0.0, 0.0, -float(altitude_m))),
                      f"take-off to {altitude_m:g} m")

    def goto(self, pos_ned_m, speed_m_s: float | None = None, yaw_rad: float | None = None) -> None:
        """Fly to a position; the protocol's GOTO carries no heading (``capabilities.heading`` is false)."""
        target = tuple(float(x) for x in pos_ned_m)
        self._command(Command(self._now_s(), CommandKind.GOTO, target, float(speed_m_s or 0.0)),
                      f"goto {target} m NED")

    def hold(self) -> None:
        self._command(Command(self._now_s(), CommandKind.HOLD), "hold")

    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None:
        """Stream a velocity setpoint (NED, m/s; yaw rate rad/s); the FC holds when they stop coming. Fire and
        forget, as on a wire: one that cannot be written (the port down) is dropped and counted."""
        try:
            self._send(VelocitySetpoint(self._now_s(), tuple(float(v) for v in vel_ned_m_s), float(yaw_rate_rad_s)))
        except LinkError:
            pass  # counted in send_failures

    def land(self, target_ne_m=None) -> None:
        target = (0.0, 0.0) if target_ne_m is None else tuple(float(x) for x in target_ne_m)
        self._command(Command(self._now_s(), CommandKind.LAND, (*target, 0.0), has_target=target_ne_m is not None),
                      "land" if target_ne_m is None else f"land at {target} m NE")

    def disarm(self, after_landing: bool = False) -> None:
        self._command(Command(self._now_s(), CommandKind.DISARM, after_landing=after_landing), "disarm")

    def reconfigure(self, state: FailureState) -> None:
        self._command(Reconfigure(self._now_s(), state), f"reconfigure to {state}")

    def inject_fault(self, cmd: InjectFault) -> FaultEvent:
        """Simulated flight computers only (a real one answers UNSUPPORTED)."""
        ack = self._command(FaultEvent(self._now_s(), cmd.rotor, cmd.kind, cmd.factor),
                            f"inject a {cmd.kind.value} fault on rotor {cmd.rotor} (factor {cmd.factor:g})")
        return FaultEvent(ack.t_s, cmd.rotor, cmd.kind, cmd.factor)

    def clear_fault(self, cmd: ClearFault) -> FaultEvent:
        rotor = cmd.rotor
        ack = self._command(FaultEvent(self._now_s(), rotor, None, 1.0, cleared=True),
                            "clear all faults" if rotor is None else f"clear the fault of rotor {rotor}")
        return FaultEvent(ack.t_s, rotor, None, 1.0, cleared=True)

    # ------------------------------------------------------------------ what this link does not carry
    def fc_fdi_status(self) -> FdiStatus | None:
        return None  # the companion's bank runs the FDI on the FC's stream

    def take_events(self) -> list[tuple[str, str]]:
        return []

    def mission_progress(self) -> tuple[int, int]:
        return (0, 0)

    def fly_mission(self, takeoff_alt_m: float, waypoints, payload=()) -> int:
        raise NotImplementedError("the UART flight computer has no mission mode (capabilities.fc_mission)")

    def upload_geofence(self, geofence, rally) -> None:
        raise NotImplementedError("the UART flight computer takes no geofence (capabilities.fc_geofence): "
                                  "the runner enforces it")
