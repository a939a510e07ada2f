"""The simulated flight computer's end of the paper's UART link (``onboard fc-sim``; PROTOCOL.md).

- :class:`UartFlightComputer`: the flight computer's end in front of a simulated
  vehicle (:class:`onboard.sim.vehicle.SimVehicle`): it steps the vehicle paced by
  the wall clock (or one control period per :meth:`UartFlightComputer.step` in
  tests), sends telemetry at :class:`~onboard.links.uart_protocol.TelemetryRates`,
  applies the companion's commands, and runs the link-loss failsafe.
- :class:`PtyNullModem`: two pseudo-terminals joined back to back, so that both
  ends can run on one machine, each on its own serial device.

The companion computer's end, and what both ends share (the port, the reader thread, the framed
writes), are :mod:`onboard.links.uart`'s.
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
from typing import Any, NamedTuple

import numpy as np
import serial

from onboard.commands import ClearFault, InjectFault
from onboard import params as params_mod
from onboard.flight.reconfig import table_from_airframe
from onboard.links.uart import _READ_TIMEOUT_S, DEFAULT_BAUD, _LinkEnd, open_port
from onboard.links.uart_protocol import (ACKED_TYPES, PROTOCOL_VERSION, AckResult, Attitude, Command, CommandAck,
                                         CommandKind, Decoded, Failsafe, FcStatus, Heartbeat, PositionNed,
                                         Reconfigure, TelemetryRates, VelocityNed, spec_of)
from onboard.msgs import FaultEvent, FlightMode, ImuSample, MotorCommands, VelocitySetpoint, to_dict
from onboard.sim.link import SimFlightLink
from onboard.sim.vehicle import SimVehicle
from onboard.sim.wind import WindModel

log = logging.getLogger(__name__)

#: the flight-computer end's write timeout (s): a peer that stopped reading costs it at most this per tick
FC_WRITE_TIMEOUT_S = 0.002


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
                if msg.cleared:  # the wire's values through the one rule (onboard.commands): REJECTED if bad
                    link.clear_fault(ClearFault(msg.rotor))
                else:
                    link.inject_fault(InjectFault(msg.rotor, msg.kind, msg.factor))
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
