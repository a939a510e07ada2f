"""The message schema: frozen dataclasses shared by every part of the system.

The simulator's truth and the flight computer's estimate are the same types,
published on different topics. The logger, the API and the dashboard serialise
these and nothing else (``to_dict`` / ``from_dict``). Frames and units are in the
field names; see CONVENTIONS.md. Rotor numbers in messages are 1-based; "none"
is ``None``. Vectors are tuples of floats so that messages are immutable.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Optional

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Rotors6 = tuple[float, float, float, float, float, float]
Flags6 = tuple[bool, bool, bool, bool, bool, bool]
Wrench4 = tuple[float, float, float, float]


class FlightMode(str, enum.Enum):
    """What the flight computer is doing (its own mode, not the landing controller's phase)."""

    DISARMED = "disarmed"
    TAKEOFF = "takeoff"
    POSITION = "position"  # hold or go to a position target
    VELOCITY = "velocity"  # follow velocity setpoints (offboard, from the companion computer)
    LAND = "land"  # plain descent until the land detector fires


class FlightOutcome(str, enum.Enum):
    LANDED = "landed"
    CRASHED = "crashed"
    TIMEOUT = "timeout"
    ABORTED = "aborted"


class LandingPhase(str, enum.Enum):
    IDLE = "idle"
    APPROACH = "approach"
    ALIGN = "align"
    DESCEND = "descend"
    HANDOVER = "handover"  # from the outer to the inner marker
    FINAL = "final"
    TOUCHDOWN = "touchdown"
    DISARM = "disarm"
    HOLD = "hold"
    REACQUIRE = "reacquire"
    ABORT = "abort"


class FaultKind(str, enum.Enum):
    LOSS = "loss"  # total loss of a rotor
    LOE = "loe"  # partial loss of effectiveness (thrust factor)


def _check_len(msg: object, name: str, n: int) -> None:
    value = getattr(msg, name)
    if len(value) != n:
        raise ValueError(f"{type(msg).__name__}.{name} needs {n} values, got {len(value)}")


class _Sized:
    """Checks the length of the vector fields named in ``_lengths`` when a message is built."""

    __slots__ = ()
    _lengths: typing.ClassVar[dict[str, int]] = {}

    def __post_init__(self) -> None:
        for name, n in self._lengths.items():
            if getattr(self, name) is not None:
                _check_len(self, name, n)


@dataclass(frozen=True, slots=True)
class VehicleState(_Sized):
    """Pose and motion of the vehicle (truth on ``truth/vehicle_state``, FC estimate on ``fc/vehicle_state``)."""

    t_s: float
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_ned_frd: Quat
    omega_frd_rad_s: Vec3
    armed: bool
    mode: FlightMode
    on_ground: bool
    _lengths: typing.ClassVar = {"pos_ned_m": 3, "vel_ned_m_s": 3, "q_ned_frd": 4, "omega_frd_rad_s": 3}


@dataclass(frozen=True, slots=True)
class ImuSample(_Sized):
    t_s: float
    gyro_frd_rad_s: Vec3
    accel_frd_m_s2: Vec3  # specific force
    _lengths: typing.ClassVar = {"gyro_frd_rad_s": 3, "accel_frd_m_s2": 3}


@dataclass(frozen=True, slots=True)
class GnssFix(_Sized):
    t_s: float
    pos_ned_m: Vec3
    _lengths: typing.ClassVar = {"pos_ned_m": 3}


@dataclass(frozen=True, slots=True)
class MotorCommands(_Sized):
    """What the flight computer commands: thrust per rotor and tilt per servo (rotors 1..6 in order)."""

    t_s: float
    thrust_cmd_n: Rotors6
    tilt_cmd_rad: Rotors6
    _lengths: typing.ClassVar = {"thrust_cmd_n": 6, "tilt_cmd_rad": 6}


@dataclass(frozen=True, slots=True)
class MotorThrusts(_Sized):
    """What the rotors actually produce (truth): thrust and servo angle per rotor."""

    t_s: float
    thrust_n: Rotors6
    tilt_rad: Rotors6
    _lengths: typing.ClassVar = {"thrust_n": 6, "tilt_rad": 6}


@dataclass(frozen=True, slots=True)
class AllocationStatus(_Sized):
    """Result of the control allocation; wrench rows are ``[tau_x, tau_y, tau_z (N m), f_z (N)]`` in FRD."""

    t_s: float
    failed_rotor: Optional[int]
    tilted_rotor: Optional[int]
    tilt_rad: float
    wrench_cmd: Wrench4
    unallocated_wrench: Wrench4
    saturated: Flags6
    _lengths: typing.ClassVar = {"wrench_cmd": 4, "unallocated_wrench": 4, "saturated": 6}


@dataclass(frozen=True, slots=True)
class PositionSetpoint(_Sized):
    t_s: float
    pos_ned_m: Vec3
    yaw_rad: float
    _lengths: typing.ClassVar = {"pos_ned_m": 3}


@dataclass(frozen=True, slots=True)
class VelocitySetpoint(_Sized):
    """What a companion computer sends during a landing: NED velocity and yaw rate."""

    t_s: float
    vel_ned_m_s: Vec3
    yaw_rate_rad_s: float
    _lengths: typing.ClassVar = {"vel_ned_m_s": 3}


@dataclass(frozen=True, slots=True)
class Wind(_Sized):
    t_s: float
    wind_ned_m_s: Vec3
    _lengths: typing.ClassVar = {"wind_ned_m_s": 3}


@dataclass(frozen=True, slots=True)
class FaultEvent:
    """A fault injected into (or cleared from) the vehicle; ``factor`` is the thrust factor left (0 = loss)."""

    t_s: float
    rotor: Optional[int]  # None when clearing all faults
    kind: Optional[FaultKind]
    factor: float
    cleared: bool = False


def fault_text(ev: FaultEvent) -> str:
    """The one sentence for an injected or cleared fault (events, notifications)."""
    if ev.cleared:
        return "faults cleared" if ev.rotor is None else f"rotor {ev.rotor}: fault cleared"
    what = "total loss" if ev.kind == FaultKind.LOSS else f"loss of effectiveness, factor {ev.factor:g}"
    return f"rotor {ev.rotor}: {what} injected"


@dataclass(frozen=True, slots=True)
class FdiStatus(_Sized):
    """Fault detection and identification at the FDI rate.

    ``residuals[0]`` belongs to the nominal hypothesis, ``residuals[i]`` to "rotor i
    failed" (rad/s). ``thresholds[0]`` is the detection threshold at this instant (it
    adapts to the manoeuvre); identification is relative between hypotheses, so
    ``thresholds[1:]`` are 0. ``detected`` with no
    ``detected_rotor`` means inconsistent with the nominal vehicle, not yet explained.
    """

    t_s: float
    detected: bool
    detected_rotor: Optional[int]  # identified, not yet reconfigured
    handled_rotor: Optional[int]  # the allocation has switched to this failure state
    residuals: tuple[float, ...]
    thresholds: tuple[float, ...]
    _lengths: typing.ClassVar = {"residuals": 7, "thresholds": 7}


@dataclass(frozen=True, slots=True)
class MarkerObservation(_Sized):
    """One detected marker: its id, corners (px, image order) and pose in the camera frame."""

    t_s: float
    marker_id: int
    size_m: float
    corners_px: tuple[tuple[float, float], ...]
    t_cam_marker_m: Vec3
    q_cam_marker: Quat
    reprojection_error_px: float
    _lengths: typing.ClassVar = {"corners_px": 4, "t_cam_marker_m": 3, "q_cam_marker": 4}


@dataclass(frozen=True, slots=True)
class PadObservation(_Sized):
    """The whole pad seen in one image: its origin and orientation in the camera frame.

    ``t_s`` is the image's timestamp (not the time of processing). ``marker_ids`` are
    the markers the pose was computed from; ``mode`` is how the frame was searched
    ("search": full frame, "track": a predicted region).
    """

    t_s: float
    t_cam_pad_m: Vec3
    q_cam_pad: Quat
    marker_ids: tuple[int, ...]
    range_m: float
    reprojection_error_px: float
    mode: str
    _lengths: typing.ClassVar = {"t_cam_pad_m": 3, "q_cam_pad": 4}


@dataclass(frozen=True, slots=True)
class PadTruth(_Sized):
    """Where the simulator put the pad (truth, for plots and reports; the vehicle never sees it)."""

    t_s: float
    pos_ned_m: Vec3
    yaw_rad: float
    size_m: float
    _lengths: typing.ClassVar = {"pos_ned_m": 3}


@dataclass(frozen=True, slots=True)
class LandingStatus(_Sized):
    """The landing controller's phase and its estimate: ``pad_pos_ned_m`` is the pad relative to the
    vehicle (pad minus vehicle, NED, m, from vision), ``horizontal_error_m`` its horizontal length."""

    t_s: float
    phase: LandingPhase
    pad_pos_ned_m: Optional[Vec3]
    horizontal_error_m: Optional[float]
    retries: int = 0
    _lengths: typing.ClassVar = {"pad_pos_ned_m": 3}


@dataclass(frozen=True, slots=True)
class MissionWaypoints:
    """The waypoints of the uploaded mission (NED, m, from the take-off point) and where it lands (north, east, m)."""

    t_s: float
    waypoints_ned_m: tuple[Vec3, ...]
    land_ne_m: tuple[float, float]


@dataclass(frozen=True, slots=True)
class FrameMarker:
    """A marker outlined in a camera frame: its id and its four corners (px, in the full-size image)."""

    id: int
    corners_px: tuple[tuple[float, float], ...]


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """A reduced copy of a camera frame for a person to look at (JPEG, base64), with the markers found in it.

    ``width`` and ``height`` are the full-size image's (px); the JPEG may be smaller. The flight log keeps
    it only as Foxglove images (``/camera/image``, ``/camera/markers``, about 2 Hz: onboard.log_foxglove),
    not under its own topic.
    """

    t_s: float
    width: int
    height: int
    jpeg_b64: str
    markers: tuple[FrameMarker, ...] = ()


@dataclass(frozen=True, slots=True)
class Event:
    """Something a person should know happened (mode change, touchdown, crash, fault)."""

    t_s: float
    kind: str
    text: str


@dataclass(frozen=True, slots=True)
class FlightReport:
    """Summary of one simulated flight: the last line of ``ftground sim run --json``.

    Not a timed message: it has no ``t_s`` (``sim_duration_s`` says when the flight ended).
    """

    scenario: str
    seed: int
    outcome: FlightOutcome
    landing_error_m: Optional[float]
    touchdown_speed_m_s: Optional[float]
    max_tilt_deg: float
    max_position_error_m: float
    sim_duration_s: float
    wall_s: float
    realtime_factor: float
    wind_m_s: float
    waypoints_reached: int = 0
    waypoints_total: int = 0
    crash_reason: Optional[str] = None
    fault: Optional[dict] = None  # the first injected fault: rotor, t_s, kind, factor
    fdi: Optional[dict] = None  # what the observer bank concluded, and when (None: FDI off)
    altitude_loss_m: Optional[float] = None  # largest drop below the altitude at the fault
    max_position_error_after_fault_m: Optional[float] = None  # from the planned path, fault to landing
    landing: Optional[dict] = None  # precision landing: phases, aborts, restarts, time_to_land_s, vision_fraction
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------- serialisation


_field_names: dict[type, tuple[str, ...]] = {}


#: types that are JSON-ready as they are (exact types: a numpy scalar or an enum that subclasses one is converted)
_AS_IS = frozenset({float, int, str, bool, type(None)})


def _plain(v: Any) -> Any:
    t = type(v)
    if t in _AS_IS:  # most values: checked first (the log and the API's stream convert every message)
        return v
    if t is tuple or t is list:
        return [x if type(x) in _AS_IS else _plain(x) for x in v]
    if isinstance(v, enum.Enum):
        return v.value
    if dataclasses.is_dataclass(v) and not isinstance(v, type):  # a message inside a message (CameraFrame)
        return to_dict(v)
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if getattr(v, "ndim", 0) > 0:  # a numpy array slipped into a message
        return [_plain(x) for x in v.tolist()]
    if hasattr(v, "item") and callable(v.item):  # numpy scalar
        return v.item()
    return v


def to_dict(msg: Any) -> dict:
    """Plain JSON-ready dict of a message (enums by value, tuples and arrays as lists)."""
    cls = type(msg)
    names = _field_names.get(cls)
    if names is None:
        names = _field_names[cls] = tuple(f.name for f in dataclasses.fields(cls))
    return {name: _plain(getattr(msg, name)) for name in names}


_hints_cache: dict[type, dict[str, Any]] = {}


def _convert(tp: Any, v: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if v is None:
            return None
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(inner[0], v)
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], x) for x in v)
        if len(v) != len(args):
            raise ValueError(f"expected {len(args)} values, got {len(v)}")
        return tuple(_convert(a, x) for a, x in zip(args, v))
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return tp(v)
    if dataclasses.is_dataclass(tp):  # a message inside a message (CameraFrame's markers)
        if not isinstance(v, dict):
            raise ValueError(f"{tp.__name__}: expected an object, got {type(v).__name__}")
        return from_dict(tp, v)
    if tp is float:
        return float(v)
    return v


def from_dict(cls: type, data: dict) -> Any:
    """Inverse of :func:`to_dict`; unknown keys are an error naming the key."""
    if cls not in _hints_cache:
        _hints_cache[cls] = typing.get_type_hints(cls)
    hints = _hints_cache[cls]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(fields)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown field(s) {sorted(unknown)}")
    missing = [n for n, f in fields.items() if n not in data and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ValueError(f"{cls.__name__}: missing field(s) {missing}")
    try:
        return cls(**{k: _convert(hints[k], v) for k, v in data.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{cls.__name__}: {exc}") from None


#: every message type by name, for logs and the API
MESSAGE_TYPES: dict[str, type] = {
    cls.__name__: cls
    for cls in (VehicleState, ImuSample, GnssFix, MotorCommands, MotorThrusts, AllocationStatus,
                PositionSetpoint, VelocitySetpoint, Wind, FaultEvent, FdiStatus, MarkerObservation,
                PadObservation, PadTruth, LandingStatus, Event, FlightReport, MissionWaypoints)
}
