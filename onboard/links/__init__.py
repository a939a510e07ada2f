"""Flight links: how the onboard runner talks to a flight computer.

:class:`FlightLink` is the interface (DESIGN.md section 9); implementations are the
simulated flight computer (:mod:`onboard.links.sim`) and, in later releases, MAVLink
(MAVSDK) and the paper's UART protocol. Fault injection goes through the link too,
so that the API, the CLI and MAVLink (MAV_CMD_INJECT_FAILURE) share one path.
Rotor numbers are 1-based (CONVENTIONS.md).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from onboard.flight.geometry import FailureState
from onboard.msgs import FaultEvent, FaultKind, ImuSample, MotorCommands, VehicleState


class FdiSample(NamedTuple):
    """What the FDI bank needs each period: the newest gyro sample and the commands in force."""

    t_s: float
    gyro_frd_rad_s: np.ndarray
    thrust_cmd_n: np.ndarray
    tilt_cmd_rad: np.ndarray
    airborne: bool
    altitude_m: float  # above the take-off point, from the flight computer's estimate


class FlightLink(Protocol):
    """A flight computer, seen from the companion computer."""

    def vehicle_state(self) -> VehicleState: ...
    def imu(self) -> ImuSample: ...
    def motor_commands(self) -> MotorCommands: ...
    def fdi_sample(self) -> FdiSample: ...

    def takeoff(self, altitude_m: float) -> None: ...
    def goto(self, pos_ned_m, speed_m_s: float | None = None) -> None: ...
    def hold(self) -> None: ...
    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None: ...
    def land(self, target_ne_m=None) -> None: ...
    def disarm(self, after_landing: bool = False) -> None: ...

    def reconfigure(self, state: FailureState) -> None: ...
    def inject_fault(self, rotor: int, kind: FaultKind, factor: float = 0.0) -> FaultEvent: ...
    def clear_fault(self, rotor: int | None = None) -> FaultEvent: ...
