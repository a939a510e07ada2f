"""The simulated flight computer behind the :class:`onboard.links.FlightLink` interface.

In lockstep the flight core talks to it directly; in real time :class:`onboard.sim.realtime.RealtimeSimLink`
wraps it with the world's lock and the stream of FDI samples.
"""

from __future__ import annotations

from onboard.commands import ClearFault, InjectFault
from onboard.fdi.bank import FdiSampleBlock
from onboard.flight.geometry import FailureState, N_ROTORS
from onboard.links import FdiSample, LinkCapabilities
from onboard.msgs import FaultEvent, FdiStatus, ImuSample, MotorCommands, VehicleState
from onboard.sim.vehicle import SimVehicle


class SimFlightLink:
    """Commands go straight to the simulated flight computer; faults to the simulated rotors."""

    name = "sim"
    capabilities = LinkCapabilities(simulated=True, fdi_samples=True, motor_commands=True, heading=True)

    def __init__(self, vehicle: SimVehicle):
        self.vehicle = vehicle
        self._n = vehicle.geometry.n

    def vehicle_state(self) -> VehicleState:
        return self.vehicle.estimate()

    def imu(self) -> ImuSample:
        return self.vehicle.imu_sample()

    def motor_commands(self) -> MotorCommands:
        return self.vehicle.motor_commands()

    def fdi_sample(self) -> FdiSample:
        v = self.vehicle
        # copies: a sample must not change when the vehicle advances
        return FdiSample(v.imu_t_s, v.imu[:3].copy(), v.fs.thrust_cmd.copy(), v.fs.tilt_cmd.copy(), v.airborne,
                         float(-v.fs.pos_est[2]))

    def fdi_sample_block(self, rec, every: int) -> FdiSampleBlock:
        """The samples :meth:`fdi_sample` gave after each row of ``rec``, the record the vehicle's last advance just
        made (:meth:`SimVehicle.advance_recorded` with a row every ``every`` physics steps), as one block: views of
        the record, which is fresh and never written again, so the samples do not change when the vehicle advances."""
        v = self.vehicle
        n = self._n
        dt, rows = v.dt_s, rec.shape[0]
        step = v.step_count - (rows - 1) * every - v.ctrl_div  # the newest IMU sample's step after the first row
        return FdiSampleBlock([(step + j * every) * dt for j in range(rows)], rec, n, v.airborne,
                              (-rec[:, 3 + 2 * n]).tolist())

    def fdi_samples(self) -> list[FdiSample]:
        """In lockstep the world hands each sample to the core itself (:meth:`fdi_sample`): none queued here."""
        return []

    def fc_fdi_status(self) -> FdiStatus | None:
        return None  # the companion's bank runs the FDI

    def take_events(self) -> list[tuple[str, str]]:
        return []

    def wait_telemetry(self, timeout_s: float) -> bool:
        return True  # lockstep: the state is always new when asked

    def on_arrival(self, callback) -> None:
        """Lockstep: nothing arrives on its own (the world hands the core each sample and state): never called."""

    def now(self) -> float:
        """The vehicle clock (s) now."""
        return self.vehicle.t_s

    def telemetry_age_s(self) -> float:
        return 0.0  # lockstep: in the same process, never silent

    def transport_error(self) -> str | None:
        return None  # in the same process: nothing to reopen

    def mission_progress(self) -> tuple[int, int]:
        return (0, 0)

    def fly_mission(self, takeoff_alt_m: float, waypoints, payload=()) -> int:
        raise NotImplementedError("the simulated flight computer has no mission mode (capabilities.fc_mission)")

    def upload_geofence(self, geofence, rally) -> None:
        raise NotImplementedError("the simulated flight computer takes no geofence (capabilities.fc_geofence): "
                                  "the runner enforces it")

    def close(self) -> None:
        pass

    def takeoff(self, altitude_m: float) -> None:
        self.vehicle.takeoff(altitude_m)

    def goto(self, pos_ned_m, speed_m_s: float | None = None, yaw_rad: float | None = None) -> None:
        self.vehicle.goto(pos_ned_m, speed_m_s=speed_m_s, yaw_rad=yaw_rad)

    def hold(self) -> None:
        self.vehicle.hold()

    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None:
        self.vehicle.set_velocity(vel_ned_m_s, yaw_rate_rad_s)

    def land(self, target_ne_m=None) -> None:
        self.vehicle.land(target_ne_m)

    def disarm(self, after_landing: bool = False) -> None:
        self.vehicle.disarm(landed=after_landing)

    def reconfigure(self, state: FailureState) -> None:
        self.vehicle.set_failure_state(state)

    def inject_fault(self, cmd: InjectFault) -> FaultEvent:
        """Total loss (factor 0) or partial loss of effectiveness (0 < factor < 1), as ``cmd`` says."""
        self.vehicle.set_rotor_factor(cmd.rotor, cmd.factor)
        return FaultEvent(self.vehicle.t_s, cmd.rotor, cmd.kind, cmd.factor)

    def clear_fault(self, cmd: ClearFault) -> FaultEvent:
        rotors = range(1, N_ROTORS + 1) if cmd.rotor is None else [cmd.rotor]
        for r in rotors:
            self.vehicle.set_rotor_factor(r, 1.0)
        return FaultEvent(self.vehicle.t_s, cmd.rotor, None, 1.0, cleared=True)
