"""The simulated flight computer behind the :class:`onboard.links.FlightLink` interface."""

from __future__ import annotations

from onboard.flight.geometry import FailureState, N_ROTORS, rotor_index
from onboard.links import FdiSample
from onboard.msgs import FaultEvent, FaultKind, ImuSample, MotorCommands, VehicleState
from onboard.sim.vehicle import SimVehicle


class SimFlightLink:
    """Commands go straight to the simulated flight computer; faults to the simulated rotors."""

    def __init__(self, vehicle: SimVehicle):
        self.vehicle = vehicle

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

    def takeoff(self, altitude_m: float) -> None:
        self.vehicle.takeoff(altitude_m)

    def goto(self, pos_ned_m, speed_m_s: float | None = None) -> None:
        self.vehicle.goto(pos_ned_m, speed_m_s=speed_m_s)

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

    def inject_fault(self, rotor: int, kind: FaultKind, factor: float = 0.0) -> FaultEvent:
        """Total loss (``kind`` LOSS, factor 0) or partial loss of effectiveness (LOE, 0 < factor < 1)."""
        kind = FaultKind(kind)
        if kind == FaultKind.LOSS:
            factor = 0.0
        elif not 0.0 < factor < 1.0:
            raise ValueError(f"a loss of effectiveness needs a thrust factor strictly between 0 and 1, got {factor}")
        rotor_index(rotor)
        self.vehicle.set_rotor_factor(rotor, factor)
        return FaultEvent(self.vehicle.t_s, rotor, kind, factor)

    def clear_fault(self, rotor: int | None = None) -> FaultEvent:
        rotors = range(1, N_ROTORS + 1) if rotor is None else [rotor]
        for r in rotors:
            self.vehicle.set_rotor_factor(r, 1.0)
        return FaultEvent(self.vehicle.t_s, rotor, None, 1.0, cleared=True)
