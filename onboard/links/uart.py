"""Both ends of the paper's UART link over pyserial (PROTOCOL.md is the specification).

- :class:`UartCompanionLink`: the companion computer's end, a
  :class:`onboard.links.FlightLink`: it keeps the newest telemetry, streams a
  heartbeat, and sends commands that the flight computer acknowledges.
- :class:`UartFlightComputer`: the flight computer's end in front of a simulated
  vehicle (:class:`onboard.sim.vehicle.SimVehicle`): it steps the vehicle paced by
  the wall clock (or one control period per :meth:`UartFlightComputer.step` in
  tests), sends telemetry at :class:`~onboard.links.uart_protocol.TelemetryRates`,
  applies the companion's commands, and runs the link-loss failsafe.
- :class:`PtyNullModem`: two pseudo-terminals joined back to back, so that both
  ends can run on one machine, each on its own serial device.

Each end has a reader thread that parses what arrives; times for link supervision
are ``time.monotonic()`` seconds, the times in messages are the sender's clock.
"""

from __future__ import annotations

import collections
import errno
import logging
import os
import select
import threading
import time
import tty
from typing import Any, Callable, NamedTuple, Self

import numpy as np
import serial

from onboard import params as params_mod
from onboard.flight.geometry import FailureState
from onboard.flight.reconfig import table_from_airframe
from onboard.links import FdiSample
from onboard.links.sim import SimFlightLink
from onboard.links.uart_protocol import (ACKED_TYPES, PROTOCOL_VERSION, AckResult, Attitude, Command, CommandAck,
                                         CommandKind, Decoded, Failsafe, FcStatus, FrameEncoder, FrameParser,
                                         Heartbeat, PositionNed, Reconfigure, TelemetryRates, VelocityNed, spec_of)
from onboard.msgs import (FaultEvent, FaultKind, FlightMode, ImuSample, MotorCommands, VehicleState,
                          VelocitySetpoint, to_dict)
from onboard.sim.vehicle import SimVehicle
from onboard.sim.wind import WindModel

log = logging.getLogger(__name__)

DEFAULT_BAUD = 921600
#: the flight-computer end's write timeout (s): a peer that stopped reading costs it at most this per tick
FC_WRITE_TIMEOUT_S = 0.002
#: how long a blocked read waits before the reader thread looks at its stop flag (s)
_READ_TIMEOUT_S = 0.1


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
        port = self.port
        while not self._stop.is_set():
            try:
                data = port.read(port.in_waiting or 1)
            except (serial.SerialException, OSError) as exc:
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
                worker.join()
        if self._reader.is_alive():
            self.port.cancel_read()
            self._reader.join()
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
    """

    name = "uart"
    simulated = False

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

    @classmethod
    def open(cls, device: str, baudrate: int = DEFAULT_BAUD, **kwargs: Any) -> "UartCompanionLink":
        """Open ``device`` (a serial device or pyserial URL) and start the link."""
        return cls(open_port(device, baudrate), **kwargs).start()

    def _now_s(self) -> float:
        """The companion's clock for the ``t_s`` of what it sends: seconds since the link was made."""
        return time.monotonic() - self._t0

    def _heartbeat_loop(self) -> None:
        while True:
            try:
                self._send(Heartbeat(self._now_s()))
            except (serial.SerialException, OSError) as exc:
                self.error = exc
                log.error("companion: heartbeat write failed, heartbeat stopped: %s", exc)
                return
            if self._stop.wait(self.heartbeat_period_s):
                return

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
            elif isinstance(msg, ImuSample):
                self._imu_unpaired = msg
            elif isinstance(msg, MotorCommands):  # sent right after the IMU sample of the same control tick
                imu, self._imu_unpaired = self._imu_unpaired, None
                status, pos = self._latest.get(FcStatus), self._latest.get(PositionNed)
                if imu is not None and status is not None and pos is not None:
                    if len(self._fdi_queue) == self._fdi_queue.maxlen:
                        self.fdi_samples_dropped += 1
                    self._fdi_queue.append(_fdi_of(imu, msg, status, pos))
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

    def wait_telemetry(self, timeout_s: float) -> bool:
        """Block until a new POSITION_NED (the runner's 50 Hz tick) has come; False on timeout."""
        got = self._fresh.wait(timeout_s)
        self._fresh.clear()
        return got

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

    def goto(self, pos_ned_m, speed_m_s: float | None = None) -> None:
        target = tuple(float(x) for x in pos_ned_m)
        self._command(Command(self._now_s(), CommandKind.GOTO, target, float(speed_m_s or 0.0)),
                      f"goto {target} m NED")

    def hold(self) -> None:
        self._command(Command(self._now_s(), CommandKind.HOLD), "hold")

    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None:
        """Stream a velocity setpoint (NED, m/s; yaw rate rad/s); the FC holds when they stop coming."""
        self._send(VelocitySetpoint(self._now_s(), tuple(float(v) for v in vel_ned_m_s), float(yaw_rate_rad_s)))

    def land(self, target_ne_m=None) -> None:
        target = (0.0, 0.0) if target_ne_m is None else tuple(float(x) for x in target_ne_m)
        self._command(Command(self._now_s(), CommandKind.LAND, (*target, 0.0), has_target=target_ne_m is not None),
                      "land" if target_ne_m is None else f"land at {target} m NE")

    def disarm(self, after_landing: bool = False) -> None:
        self._command(Command(self._now_s(), CommandKind.DISARM, after_landing=after_landing), "disarm")

    def reconfigure(self, state: FailureState) -> None:
        self._command(Reconfigure(self._now_s(), state), f"reconfigure to {state}")

    def inject_fault(self, rotor: int, kind: FaultKind, factor: float = 0.0) -> FaultEvent:
        """Simulated flight computers only (a real one answers UNSUPPORTED); see SimFlightLink.inject_fault."""
        kind = FaultKind(kind)
        factor = 0.0 if kind == FaultKind.LOSS else float(factor)
        ack = self._command(FaultEvent(self._now_s(), rotor, kind, factor),
                            f"inject a {kind.value} fault on rotor {rotor} (factor {factor:g})")
        return FaultEvent(ack.t_s, rotor, kind, factor)

    def clear_fault(self, rotor: int | None = None) -> FaultEvent:
        ack = self._command(FaultEvent(self._now_s(), rotor, None, 1.0, cleared=True),
                            "clear all faults" if rotor is None else f"clear the fault of rotor {rotor}")
        return FaultEvent(ack.t_s, rotor, None, 1.0, cleared=True)


# ---------------------------------------------------------------- flight-computer end


class FailsafeEvent(NamedTuple):
    """A failsafe transition at the FC end."""

    t_s: float  # sim time
    monotonic_s: float
    failsafe: Failsafe
    silence_s: float  # how long the companion had been silent


class UartFlightComputer(_LinkEnd):
    """The flight computer's end of the UART link, in front of a simulated vehicle.

    Link-loss failsafe (PROTOCOL.md): no frame from the companion for
    ``companion_timeout_s`` (s) while armed -> hold position (a landing in progress
    goes on); ``land_after_s`` (s) more of silence -> land. Velocity setpoints are
    then ignored until the companion sends an accepted COMMAND. A velocity setpoint
    older than ``setpoint_timeout_s`` (s) ends velocity mode in a hold.
    ``fault_injection`` False makes SIM_FAULT answer UNSUPPORTED, as a real FC does.
    """

    def __init__(self, port: serial.Serial, vehicle: SimVehicle, wind: WindModel | None = None, *,
                 rates: TelemetryRates = TelemetryRates(), companion_timeout_s: float = 0.5,
                 land_after_s: float = 3.0, setpoint_timeout_s: float = 0.3, fault_injection: bool = True):
        if companion_timeout_s <= 0.0 or land_after_s < 0.0 or setpoint_timeout_s <= 0.0:
            raise ValueError(f"companion_timeout_s ({companion_timeout_s} s) and setpoint_timeout_s "
                             f"({setpoint_timeout_s} s) must be > 0, land_after_s ({land_after_s} s) >= 0")
        ctrl_hz = vehicle.controller["control_rate_hz"]
        self._divs: dict[type, int] = {}
        for msg_type, rate in rates.by_type().items():
            if rate <= 0 or ctrl_hz % rate:
                raise ValueError(f"{spec_of(msg_type).name} rate {rate} Hz must divide control_rate_hz = "
                                 f"{ctrl_hz} Hz (the FC sends on control ticks)")
            self._divs[msg_type] = ctrl_hz // rate
        super().__init__(port, "fc")
        self.vehicle = vehicle
        self.link = SimFlightLink(vehicle)
        self.wind = wind
        self.rates = rates
        self.companion_timeout_s = companion_timeout_s
        self.land_after_s = land_after_s
        self.setpoint_timeout_s = setpoint_timeout_s
        self.fault_injection = fault_injection
        self.failsafe = Failsafe.NONE
        self.failsafe_log: list[FailsafeEvent] = []
        self.companion_lost = False
        self.setpoint_timeout = False
        self.companion_version: int | None = None
        self.ignored_setpoints = 0  # disarmed, in a failsafe, or from another protocol version
        self.overruns = 0  # control periods the real-time loop could not keep up with
        self._inbox: collections.deque[tuple[Decoded, float]] = collections.deque()
        self._last_setpoint_s = 0.0
        self._started_s = time.monotonic()
        self._last_status: tuple | None = None
        self.step_wall_s = time.monotonic()  # wall clock (time.monotonic) of the last control step
        self.crashed: str | None = None  # the simulated vehicle's rotors struck the ground

    @classmethod
    def simulated(cls, port: serial.Serial, seed: int = 0, wind_m_s: float | None = None,
                  **kwargs: Any) -> "UartFlightComputer":
        """The shipped vehicle (airframe, controller and sim files), its reconfiguration table and wind,
        seeded as a scenario is."""
        airframe, controller, sim = params_mod.load("airframe"), params_mod.load("controller"), params_mod.load("sim")
        if wind_m_s is not None:
            sim = sim.with_values(wind_speed_m_s=float(wind_m_s))
        seeds = np.random.SeedSequence(seed).spawn(2)
        vehicle = SimVehicle(airframe, controller, sim, np.random.default_rng(seeds[0]),
                             reconfiguration=table_from_airframe(airframe))
        wind = WindModel.from_params(sim, vehicle.block_steps * vehicle.dt_s, np.random.default_rng(seeds[1]))
        return cls(port, vehicle, wind, **kwargs)

    @classmethod
    def open(cls, device: str, baudrate: int = DEFAULT_BAUD, seed: int = 0, realtime: bool = True,
             **kwargs: Any) -> "UartFlightComputer":
        """A :meth:`simulated` flight computer on ``device`` (a serial device or pyserial URL), started."""
        return cls.simulated(open_port(device, baudrate, FC_WRITE_TIMEOUT_S), seed, **kwargs).start(realtime)

    # ------------------------------------------------------------------ running
    def start(self, realtime: bool = True) -> "UartFlightComputer":
        """Start the reader, and with ``realtime`` a thread that steps the vehicle paced by the wall clock
        (without it, the caller calls :meth:`step`)."""
        self._started_s = time.monotonic()
        if realtime:
            self._workers.append(threading.Thread(target=self._run, name="fc-step", daemon=True))
        return super().start()

    def _run(self) -> None:
        period_s = self.vehicle.ctrl_div * self.vehicle.dt_s
        next_s = time.monotonic()
        while not self._stop.is_set():
            try:
                self.step()
            except Exception as exc:  # the stepping thread must not die silently
                self.error = exc
                log.exception("fc: control step failed, the simulated flight computer stopped")
                return
            next_s += period_s
            delay = next_s - time.monotonic()
            if delay > 0.0:
                self._stop.wait(delay)
            elif delay < -period_s:  # more than a period late: start afresh rather than rush a backlog
                self.overruns += 1
                next_s = time.monotonic()

    def _on_frame(self, frame: Decoded, rx_s: float) -> None:
        self._inbox.append((frame, rx_s))  # applied by the stepping thread, which owns the vehicle

    def step(self) -> None:
        """One control period: apply what arrived, supervise the link, advance the vehicle, send telemetry."""
        now = time.monotonic()
        while self._inbox:
            frame, rx_s = self._inbox.popleft()
            self._apply(frame, rx_s)
        self._supervise(now)
        v = self.vehicle
        if self.wind is not None and v.step_count % v.block_steps == 0:
            v.wind_ned_m_s[:] = self.wind.step()
        v.advance(v.ctrl_div)
        if v.step_count % v.block_steps == 0:
            v.update_modes(v.block_steps * v.dt_s)
        self.step_wall_s = time.monotonic()
        if self.crashed is None and v.rotor_strike:
            self.crashed = "rotor strike"
        self._send_telemetry(v.step_count // v.ctrl_div)

    def report(self, pad_ne_m=None) -> dict:
        """What happened, from the simulated vehicle's truth: touchdown (and landing error from ``pad_ne_m``),
        the failure state it flew in, the failsafes taken, the error that stopped it (``onboard fc-sim --json``)."""
        v = self.vehicle
        out = {"t_s": v.t_s, "crash": self.crashed, "armed": v.mode != FlightMode.DISARMED,
               "pad_ne_m": None if pad_ne_m is None else list(pad_ne_m), "failure_state": to_dict(v.failure_state),
               "failsafes": [e.failsafe.name for e in self.failsafe_log],
               "error": None if self.error is None else str(self.error)}
        out.update(v.touchdown_report(pad_ne_m))
        return out

    def truth_snapshot_wall(self) -> tuple[float, np.ndarray, float]:
        """(vehicle time s, a copy of the true rigid-body state, the wall clock of that step): for a camera.

        Read without a lock from another thread: the simulator's kernels hold the GIL, so the copy is
        of one step's state."""
        v = self.vehicle
        return v.t_s, v.ws.rb.copy(), self.step_wall_s

    # ------------------------------------------------------------------ commands
    def _apply(self, frame: Decoded, rx_s: float) -> None:
        msg = frame.msg
        if isinstance(msg, Heartbeat):
            self.companion_version = msg.protocol_version
        elif isinstance(msg, VelocitySetpoint):
            if (self.companion_version == PROTOCOL_VERSION and self.failsafe == Failsafe.NONE
                    and self.vehicle.mode != FlightMode.DISARMED):
                self.link.set_velocity(msg.vel_ned_m_s, msg.yaw_rate_rad_s)
                self._last_setpoint_s = rx_s
                self.setpoint_timeout = False
            else:
                self.ignored_setpoints += 1
        elif isinstance(msg, ACKED_TYPES):
            result = self._execute(msg)
            if result == AckResult.ACCEPTED and isinstance(msg, Command):
                self.failsafe = Failsafe.NONE  # the companion has taken control back
                self.setpoint_timeout = False
            self._send_now([CommandAck(self.vehicle.t_s, frame.msg_id, frame.seq, result)])
        # telemetry types coming back (a loop-back) are not for the FC: ignored

    def _execute(self, msg: Any) -> AckResult:
        if self.companion_version != PROTOCOL_VERSION:
            return AckResult.VERSION_MISMATCH
        link = self.link
        try:
            if isinstance(msg, Reconfigure):
                link.reconfigure(msg.state)
            elif isinstance(msg, FaultEvent):
                if not self.fault_injection:
                    return AckResult.UNSUPPORTED
                if msg.cleared:
                    link.clear_fault(msg.rotor)
                else:
                    link.inject_fault(msg.rotor, msg.kind, msg.factor)
            elif msg.kind == CommandKind.TAKEOFF:
                link.takeoff(-msg.target_ned_m[2])
            elif msg.kind == CommandKind.GOTO:
                link.goto(msg.target_ned_m, msg.speed_m_s or None)
            elif msg.kind == CommandKind.HOLD:
                link.hold()
            elif msg.kind == CommandKind.LAND:
                link.land(msg.target_ned_m[:2] if msg.has_target else None)
            else:
                link.disarm(after_landing=msg.after_landing)
        except ValueError as exc:
            log.warning("fc: rejected %s: %s", msg, exc)
            return AckResult.REJECTED
        return AckResult.ACCEPTED

    # ------------------------------------------------------------------ failsafe
    def _supervise(self, now: float) -> None:
        last = self.last_rx_s if self.last_rx_s is not None else self._started_s
        silence = now - last
        self.companion_lost = silence > self.companion_timeout_s
        v = self.vehicle
        if self.failsafe == Failsafe.NONE and self.companion_lost and v.mode != FlightMode.DISARMED:
            if v.mode != FlightMode.LAND:
                self.link.hold()
            self._enter_failsafe(Failsafe.HOLD, now, silence)
        elif self.failsafe == Failsafe.HOLD and silence > self.companion_timeout_s + self.land_after_s:
            if v.mode not in (FlightMode.LAND, FlightMode.DISARMED):
                self.link.land()
            self._enter_failsafe(Failsafe.LAND, now, silence)
        if (self.failsafe == Failsafe.NONE and v.mode == FlightMode.VELOCITY
                and now - self._last_setpoint_s > self.setpoint_timeout_s):
            self.link.hold()
            self.setpoint_timeout = True
            log.warning("fc: velocity setpoint older than %.3f s, holding", self.setpoint_timeout_s)

    def _enter_failsafe(self, failsafe: Failsafe, now: float, silence_s: float) -> None:
        self.failsafe = failsafe
        self.failsafe_log.append(FailsafeEvent(self.vehicle.t_s, now, failsafe, silence_s))
        log.warning("fc: companion silent for %.3f s: failsafe %s", silence_s, failsafe.name)

    # ------------------------------------------------------------------ telemetry
    def status(self) -> FcStatus:
        """The FC_STATUS this end would send now."""
        v = self.vehicle
        return FcStatus(v.t_s, PROTOCOL_VERSION, v.mode, v.airborne, self.companion_lost, self.setpoint_timeout,
                        self.failsafe, v.failure_state)

    def _send_telemetry(self, tick: int) -> None:
        v, divs = self.vehicle, self._divs
        est = v.estimate()
        out: list[Any] = []
        if tick % divs[Attitude] == 0:
            out.append(Attitude(est.t_s, est.q_ned_frd, est.omega_frd_rad_s))
        if tick % divs[VelocityNed] == 0:
            out.append(VelocityNed(est.t_s, est.vel_ned_m_s))
        if tick % divs[ImuSample] == 0:
            out.append(v.imu_sample())
        if tick % divs[MotorCommands] == 0:
            out.append(v.motor_commands())
        if tick % divs[PositionNed] == 0:
            out.append(PositionNed(est.t_s, est.pos_ned_m))
        status = self.status()
        key = (status.mode, status.airborne, status.companion_lost, status.setpoint_timeout, status.failsafe,
               status.failure_state)
        if tick % divs[FcStatus] == 0 or key != self._last_status:
            out.append(status)
            self._last_status = key
        self._send_now(out)

    def _send_now(self, msgs: list[Any]) -> None:
        """Frame ``msgs`` and write them in one go (one system call per control tick).

        Only the stepping thread writes at this end, so no lock is taken.
        """
        frames = []
        for msg in msgs:
            try:
                frames.append(self._encoder.encode(msg)[1])
            except ValueError as exc:  # a non-finite estimate: drop that frame, keep flying
                log.error("fc: cannot encode %s: %s", type(msg).__name__, exc)
        self._write(b"".join(frames))


# ---------------------------------------------------------------- a cable in software


class PtyNullModem:
    """Two pseudo-terminals joined back to back: what is written to one device is read from the other.

    A null-modem cable in software (like ``socat pty,raw pty,raw``), to run the two
    ends of the link as separate programs or threads on one machine. It behaves like
    a wire rather than a pipe: when a receiver stops reading, its end of the cable
    holds ``stall_s`` (s) worth of waiting and then drops what arrives (counted in
    :attr:`dropped_bytes`), so a sender never blocks for long.
    """

    def __init__(self, stall_s: float = 0.05):
        self.stall_s = stall_s
        self._fds: list[int] = []
        masters, names = [], []
        for _ in range(2):
            master, slave = os.openpty()
            self._fds += [master, slave]  # the slave stays open here, so the master never sees a hang-up
            tty.setraw(slave)
            os.set_blocking(master, False)
            masters.append(master)
            names.append(os.ttyname(slave))
        self.port_names: tuple[str, str] = (names[0], names[1])
        self.forwarded_bytes = 0
        self.dropped_bytes = 0
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._relay, args=(a, b), name=f"null-modem-{i}", daemon=True)
                         for i, (a, b) in enumerate(((masters[0], masters[1]), (masters[1], masters[0])))]
        for t in self._threads:
            t.start()

    def _relay(self, src: int, dst: int) -> None:
        while not self._stop.is_set():
            if not select.select([src], [], [], _READ_TIMEOUT_S)[0]:
                continue
            try:
                data = os.read(src, 4096)
            except BlockingIOError:
                continue
            view = memoryview(data)
            while view:
                try:
                    n = os.write(dst, view)
                except BlockingIOError:
                    if not select.select([], [dst], [], self.stall_s)[1]:
                        self.dropped_bytes += len(view)
                        break
                    continue
                except OSError as exc:
                    if exc.errno != errno.EIO:
                        raise
                    self.dropped_bytes += len(view)
                    break
                self.forwarded_bytes += n
                view = view[n:]

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join()
        for fd in self._fds:
            os.close(fd)

    def __enter__(self) -> "PtyNullModem":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
