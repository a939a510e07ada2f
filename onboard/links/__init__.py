"""Flight links: how the onboard runner talks to a flight computer.

:class:`FlightLink` is the interface (DESIGN.md section 9); implementations are the
MAVLink flight computer (:mod:`onboard.links.mavsdk_link`), the paper's UART protocol
(:mod:`onboard.links.uart`) and, behind the same interface on the simulator's side, the
simulated flight computer (:mod:`onboard.sim.link`). Fault injection goes through the link too,
so that the API, the CLI and MAVLink (MAV_CMD_INJECT_FAILURE) share one path.
Rotor numbers are 1-based (CONVENTIONS.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple, Protocol

import numpy as np

from onboard.flight.geometry import FailureState
from onboard.commands import ClearFault, CommandError, InjectFault
from onboard.msgs import FaultEvent, FaultKind, FdiStatus, MotorCommands, VehicleState


class FdiSample(NamedTuple):
    """What the FDI bank needs each period: the newest gyro sample and the commands in force."""

    t_s: float
    gyro_frd_rad_s: np.ndarray
    thrust_cmd_n: np.ndarray
    tilt_cmd_rad: np.ndarray
    airborne: bool
    altitude_m: float  # above the take-off point, from the flight computer's estimate


@dataclass(frozen=True)
class LinkCapabilities:
    """What a flight link carries and can do, declared by the link (the runner never probes for methods).

    - ``simulated``: the far end is a simulated vehicle (fault injection always allowed, a truth exists);
    - ``fdi_samples``: the link streams the gyro and motor commands the companion's FDI bank needs
      (:meth:`FlightLink.fdi_samples`); without it the flight computer runs its own FDI;
    - ``fc_fdi``: the flight computer reports its own FDI (:meth:`FlightLink.fc_fdi_status`);
    - ``motor_commands``: the link carries the allocation's rotor commands;
    - ``fc_mission``: the flight computer can fly the waypoints in its own mission mode, with the mission's
      payload items between them (:meth:`FlightLink.fly_mission` returns the number of items uploaded);
    - ``fc_geofence``: the flight computer takes the mission's geofence and rally points
      (:meth:`FlightLink.upload_geofence`) and enforces the fence itself, besides the runner;
    - ``heading``: :meth:`FlightLink.goto` carries a heading (``yaw_rad``); a link without it ignores one;
    - ``telemetry_clock``: :meth:`FlightLink.wait_telemetry` blocks until new state arrives, and
      :meth:`FlightLink.on_arrival` says when a vehicle state or an FDI sample has come, so the control step
      runs on the flight computer's stream rather than on a timer (each FDI sample as it arrives);
    - ``calls_on_arrival``: the link may be called from inside its :meth:`FlightLink.on_arrival` callback (its
      thread holds nothing a call waits for), so the runner's bank takes each FDI sample right there; without it
      the callback only wakes the runner's control thread (the UART link's reader thread reads the acknowledgements
      that its commands wait for);
    - ``fault_kinds``: the fault kinds the link can inject.
    """

    simulated: bool = False
    fdi_samples: bool = False
    fc_fdi: bool = False
    motor_commands: bool = False
    fc_mission: bool = False
    fc_geofence: bool = False
    heading: bool = False
    telemetry_clock: bool = False
    calls_on_arrival: bool = False
    fault_kinds: frozenset = frozenset({FaultKind.LOSS, FaultKind.LOE})


class FlightLink(Protocol):
    """A flight computer, seen from the companion computer. Every method exists on every link;
    what a link cannot carry answers empty (``[]``, None) as its :class:`LinkCapabilities` say."""

    name: str
    capabilities: LinkCapabilities

    # what arrives
    def vehicle_state(self) -> VehicleState: ...
    def motor_commands(self) -> MotorCommands | None: ...
    def fdi_samples(self) -> list[FdiSample]: ...
    def fc_fdi_status(self) -> FdiStatus | None: ...
    def take_events(self) -> list[tuple[str, str]]: ...
    def wait_telemetry(self, timeout_s: float) -> bool: ...
    # callback(kind) from the link's own thread as something arrives: "fdi" (an FDI sample, at the FDI rate)
    # or "telemetry" (a new vehicle state); the runner's control thread wakes on it. Lockstep links never call it.
    def on_arrival(self, callback: Callable[[str], None]) -> None: ...
    def now(self) -> float: ...  # the vehicle clock (s) as of now: the time base of vehicle_state().t_s
    def telemetry_age_s(self) -> float: ...  # wall-clock seconds since telemetry last arrived (inf: never)
    def transport_error(self) -> str | None: ...  # why the port is down while the link reopens it (None: open)
    def mission_progress(self) -> tuple[int, int]: ...

    # what is sent
    def takeoff(self, altitude_m: float) -> None: ...
    def goto(self, pos_ned_m, speed_m_s: float | None = None, yaw_rad: float | None = None) -> None: ...
    def hold(self) -> None: ...
    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None: ...
    def land(self, target_ne_m=None) -> None: ...
    def disarm(self, after_landing: bool = False) -> None: ...
    def fly_mission(self, takeoff_alt_m: float, waypoints, payload=()) -> int: ...  # items uploaded; fc_mission
    def upload_geofence(self, geofence, rally) -> None: ...  # local (m), onboard.mission.fence; fc_geofence

    def reconfigure(self, state: FailureState) -> None: ...
    def inject_fault(self, cmd: InjectFault) -> FaultEvent: ...
    def clear_fault(self, cmd: ClearFault) -> FaultEvent: ...
    def close(self) -> None: ...


def refuse_fault_kind(link, cmd: InjectFault) -> None:
    """CommandError (409) when ``link`` cannot inject the kind of fault ``cmd`` asks for."""
    if cmd.kind not in link.capabilities.fault_kinds:
        kinds = " or ".join(sorted(k.value for k in link.capabilities.fault_kinds))
        raise CommandError(f"the {link.name} link can inject only {kinds} faults, not {cmd.kind.value}", 409)
