"""The paper's compact UART protocol between flight computer (FC) and companion computer: pure code.

Framing, fixed-point payload layouts, encoding and a streaming parser; no I/O and
no threads (those live in :mod:`onboard.links.uart`, the companion's end, and in
:mod:`onboard.sim.uart_fc`, the simulated FC's end). PROTOCOL.md at the root of
the repository is the specification; this module is its one implementation, and
``tests/test_uart.py`` checks that the two agree.

A frame is ``A5 5A | len | id | seq | payload (len bytes) | crc16``, all
multi-byte fields little-endian. The CRC is CRC-16/CCITT-FALSE (polynomial
0x1021, initial value 0xFFFF, no reflection, no final XOR) over ``len, id, seq,
payload``. Every payload layout has a fixed length; a frame whose length does not
match its id is rejected before its CRC is even looked at.

Decoded messages are the schema's types where one fits exactly
(:class:`~onboard.msgs.ImuSample`, :class:`~onboard.msgs.MotorCommands`,
:class:`~onboard.msgs.VelocitySetpoint`, :class:`~onboard.msgs.FaultEvent`) and the
wire-level dataclasses below otherwise. Frames and units follow CONVENTIONS.md;
rotor numbers are 1..6 and "no rotor" is ``None`` (0 on the wire).
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

from onboard.flight.geometry import N_ROTORS, FailureState
from onboard.msgs import (FaultEvent, FaultKind, FlightMode, ImuSample, MotorCommands, Quat, Vec3,
                          VelocitySetpoint)

PROTOCOL_VERSION = 1
SYNC = b"\xa5\x5a"
HEADER_LEN = len(SYNC) + 3  # sync, len, id, seq
CRC_LEN = 2
OVERHEAD_LEN = HEADER_LEN + CRC_LEN
#: the largest payload any frame may announce (a bound for ids this version does not know)
MAX_PAYLOAD_LEN = 64
MAX_FRAME_LEN = OVERHEAD_LEN + MAX_PAYLOAD_LEN
#: the wire time of one byte is 10 bits (start, 8 data, stop): 8N1
BITS_PER_BYTE = 10


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (poly 0x1021, init 0xFFFF, not reflected, no final XOR; check 0x29B1)."""
    return binascii.crc_hqx(data, 0xFFFF)


# ---------------------------------------------------------------- wire-level messages


class Failsafe(enum.IntEnum):
    """What the FC does because the companion went silent (PROTOCOL.md, "Link loss")."""

    NONE = 0
    HOLD = 1  # silent for companion_timeout_s: hold position
    LAND = 2  # silent for companion_timeout_s + land_after_s: land


class CommandKind(enum.IntEnum):
    TAKEOFF = 1  # arm and climb to -target_ned_m[2] above the take-off point
    GOTO = 2  # fly to target_ned_m at up to speed_m_s (0: the FC's limit)
    HOLD = 3  # hold the current position
    LAND = 4  # plain landing, at target_ned_m[:2] when has_target, else here
    DISARM = 5  # motors off; after_landing: the companion declares touchdown


class AckResult(enum.IntEnum):
    ACCEPTED = 0
    REJECTED = 1  # an argument the FC refuses (a take-off to 0 m, a factor of 1.5, ...)
    UNSUPPORTED = 2  # this FC does not implement the message (fault injection on real hardware)
    VERSION_MISMATCH = 3  # no heartbeat with this FC's protocol version yet


@dataclass(frozen=True, slots=True)
class Attitude:
    """FC estimate: attitude ``q_ned_frd`` (w, x, y, z) and filtered body rates (rad/s, FRD)."""

    t_s: float
    q_ned_frd: Quat
    omega_frd_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class VelocityNed:
    """FC estimate: linear velocity (NED, m/s)."""

    t_s: float
    vel_ned_m_s: Vec3


@dataclass(frozen=True, slots=True)
class PositionNed:
    """FC estimate: position (NED, m, from the take-off point)."""

    t_s: float
    pos_ned_m: Vec3


@dataclass(frozen=True, slots=True)
class FcStatus:
    """The FC's mode, link failsafe and failure state; its periodic heartbeat, also sent on every change.

    ``companion_lost``: no frame from the companion for ``companion_timeout_s``.
    ``setpoint_timeout``: the FC left velocity mode for a hold because the last
    velocity setpoint went stale.
    """

    t_s: float
    protocol_version: int
    mode: FlightMode
    airborne: bool
    companion_lost: bool
    setpoint_timeout: bool
    failsafe: Failsafe
    failure_state: FailureState

    @property
    def armed(self) -> bool:
        return self.mode != FlightMode.DISARMED


@dataclass(frozen=True, slots=True)
class CommandAck:
    """The FC's answer to the command frame ``(msg_id, seq)``."""

    t_s: float
    msg_id: int
    seq: int
    result: AckResult


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """The companion is alive and speaks ``protocol_version``."""

    t_s: float
    protocol_version: int = PROTOCOL_VERSION


@dataclass(frozen=True, slots=True)
class Reconfigure:
    """Switch the allocation to a failure state (the FDI's decision)."""

    t_s: float
    state: FailureState


@dataclass(frozen=True, slots=True)
class Command:
    """A flight command (:class:`CommandKind` says which fields it reads)."""

    t_s: float
    kind: CommandKind
    target_ned_m: Vec3 = (0.0, 0.0, 0.0)
    speed_m_s: float = 0.0
    has_target: bool = False
    after_landing: bool = False


# ---------------------------------------------------------------- field codecs


class PayloadError(ValueError):
    """A payload whose CRC is valid but whose values are outside their field's domain."""


_INT_RANGE = {"B": (0, 0xFF), "H": (0, 0xFFFF), "h": (-0x8000, 0x7FFF), "I": (0, 0xFFFFFFFF),
              "i": (-0x80000000, 0x7FFFFFFF)}


class _Time:
    """``t_s`` as uint32 milliseconds, wrapping after 2^32 ms (49.7 days)."""

    fmt = "I"
    attr = "t_s"

    def pack(self, msg: Any, out: list) -> None:
        t = msg.t_s
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"{type(msg).__name__}.t_s must be a finite time >= 0 s, got {t}")
        out.append(round(t * 1000.0) & 0xFFFFFFFF)

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        kwargs["t_s"] = vals[0] / 1000.0


class _Fixed:
    """A number (or a tuple of ``count`` numbers) as integers, ``per_unit`` counts per SI unit.

    Out-of-range values saturate (telemetry: the FC must keep talking whatever the
    vehicle does) or raise naming the field (commands: the sender made a mistake).
    ``max_si`` narrows the type's range (a thrust factor of at most 1).
    """

    def __init__(self, attr: str, code: str, per_unit: float, unit: str, count: int | None = None,
                 saturate: bool = False, max_si: float | None = None):
        self.attr, self.per_unit, self.unit, self.count, self.saturate = attr, per_unit, unit, count, saturate
        self.fmt = code * (count or 1)
        self.lo, self.hi = _INT_RANGE[code]
        self.narrowed = max_si is not None
        if max_si is not None:
            self.hi = round(max_si * per_unit)

    def pack(self, msg: Any, out: list) -> None:
        name = f"{type(msg).__name__}.{self.attr}"
        value = getattr(msg, self.attr)
        values = (value,) if self.count is None else tuple(value)
        if len(values) != (self.count or 1):
            raise ValueError(f"{name} needs {self.count} values, got {len(values)}")
        for v in values:
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")
            n = round(v * self.per_unit)
            if not self.lo <= n <= self.hi:
                if not self.saturate:
                    raise ValueError(f"{name} = {v:g} {self.unit} is outside the wire range "
                                     f"[{self.lo / self.per_unit:g}, {self.hi / self.per_unit:g}] {self.unit}")
                n = min(max(n, self.lo), self.hi)
            out.append(n)

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        if self.narrowed and max(vals) > self.hi:
            raise PayloadError(f"{self.attr}: {max(vals) / self.per_unit:g} {self.unit} is above "
                               f"{self.hi / self.per_unit:g} {self.unit}")
        per_unit = self.per_unit
        kwargs[self.attr] = tuple(n / per_unit for n in vals) if self.count is not None else vals[0] / per_unit


class _UnitQuat(_Fixed):
    """A unit quaternion as four int16 of 1/32767; the receiver renormalises it."""

    def __init__(self, attr: str):
        super().__init__(attr, "h", 32767.0, "1", count=4, saturate=True)

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        w, x, y, z = vals
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if norm < 16384.0:  # |q| < 0.5: not a quantised unit quaternion
            raise PayloadError(f"{self.attr}: norm {norm / 32767.0:.3f} is not that of a unit quaternion")
        kwargs[self.attr] = (w / norm, x / norm, y / norm, z / norm)


class _Rotor:
    """A rotor number 1..6 as uint8, ``None`` as 0."""

    fmt = "B"

    def __init__(self, attr: str):
        self.attr = attr

    def pack(self, msg: Any, out: list) -> None:
        rotor = getattr(msg, self.attr)
        if rotor is None:
            out.append(0)
        elif isinstance(rotor, int) and not isinstance(rotor, bool) and 1 <= rotor <= N_ROTORS:
            out.append(rotor)
        else:
            raise ValueError(f"{type(msg).__name__}.{self.attr} must be a rotor number 1..{N_ROTORS} or None, "
                             f"got {rotor!r}")

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        n = vals[0]
        if n > N_ROTORS:
            raise PayloadError(f"{self.attr}: rotor {n} does not exist (1..{N_ROTORS}, 0 for none)")
        kwargs[self.attr] = n or None


class _Enum:
    """An enum member (or ``None``) as a uint8 code from ``codes``."""

    fmt = "B"

    def __init__(self, attr: str, codes: dict):
        self.attr, self.codes = attr, codes
        self.members = {code: member for member, code in codes.items()}

    def pack(self, msg: Any, out: list) -> None:
        value = getattr(msg, self.attr)
        if value not in self.codes:
            raise ValueError(f"{type(msg).__name__}.{self.attr} must be one of "
                             f"{[getattr(m, 'name', m) for m in self.codes]}, got {value!r}")
        out.append(self.codes[value])

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        code = vals[0]
        if code not in self.members:
            raise PayloadError(f"{self.attr}: unknown code {code}")
        kwargs[self.attr] = self.members[code]


def _int_enum(cls: type[enum.IntEnum]) -> dict:
    return {member: member.value for member in cls}


class _U8:
    """A plain integer 0..255 (a protocol version, a message id, a sequence number)."""

    fmt = "B"

    def __init__(self, attr: str):
        self.attr = attr

    def pack(self, msg: Any, out: list) -> None:
        v = getattr(msg, self.attr)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFF:
            raise ValueError(f"{type(msg).__name__}.{self.attr} must be an integer 0..255, got {v!r}")
        out.append(v)

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        kwargs[self.attr] = vals[0]


class _Flags:
    """Booleans as the bits of one uint8, ``attrs[0]`` in bit 0; undefined bits must be 0."""

    fmt = "B"

    def __init__(self, *attrs: str):
        self.attrs = attrs

    def pack(self, msg: Any, out: list) -> None:
        out.append(sum(1 << i for i, a in enumerate(self.attrs) if getattr(msg, a)))

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        bits = vals[0]
        if bits >> len(self.attrs):
            raise PayloadError(f"flags 0x{bits:02x}: bits above bit {len(self.attrs) - 1} are not defined")
        for i, a in enumerate(self.attrs):
            kwargs[a] = bool(bits >> i & 1)


def _slices(codecs: tuple) -> tuple[tuple[Any, int, int], ...]:
    """Each codec with the range of the unpacked values it reads (one value per struct code)."""
    out, start = [], 0
    for c in codecs:
        out.append((c, start, start + len(c.fmt)))
        start += len(c.fmt)
    return tuple(out)


def _unpack_into(slices: tuple, vals: tuple, kwargs: dict) -> None:
    for codec, a, b in slices:
        codec.unpack(vals[a:b], kwargs)


class _Nested:
    """A value object (a :class:`FailureState`) laid out inline by its own codecs."""

    def __init__(self, attr: str, cls: type, *codecs: Any):
        self.attr, self.cls, self.codecs = attr, cls, codecs
        self.fmt = "".join(c.fmt for c in codecs)
        self.slices = _slices(codecs)

    def pack(self, msg: Any, out: list) -> None:
        inner = getattr(msg, self.attr)
        for c in self.codecs:
            c.pack(inner, out)

    def unpack(self, vals: tuple, kwargs: dict) -> None:
        inner: dict = {}
        _unpack_into(self.slices, vals, inner)
        try:
            kwargs[self.attr] = self.cls(**inner)
        except ValueError as exc:
            raise PayloadError(f"{self.attr}: {exc}") from None


# ---------------------------------------------------------------- layouts


@dataclass(frozen=True)
class MessageSpec:
    """One message: its id, name, direction and payload layout."""

    msg_id: int
    name: str
    cls: type
    to_fc: bool  # companion -> FC
    codecs: tuple
    struct: struct.Struct
    slices: tuple

    @property
    def payload_len(self) -> int:
        return self.struct.size

    @property
    def frame_len(self) -> int:
        return OVERHEAD_LEN + self.struct.size


def _spec(msg_id: int, name: str, cls: type, to_fc: bool, *codecs: Any) -> MessageSpec:
    layout = struct.Struct("<" + "".join(c.fmt for c in codecs))
    if layout.size > MAX_PAYLOAD_LEN:
        raise ValueError(f"{name}: payload of {layout.size} bytes exceeds MAX_PAYLOAD_LEN")
    return MessageSpec(msg_id, name, cls, to_fc, codecs, layout, _slices(codecs))


_T = _Time()
_MRAD_S = 1000.0  # rates: 1 mrad/s per count, +-32.767 rad/s in int16
_MM = 1000.0  # positions and velocities: 1 mm (mm/s) per count
_TILT = 10000.0  # tilt angles: 0.1 mrad per count, +-3.2767 rad in int16
_FLIGHT_MODES = {FlightMode.DISARMED: 0, FlightMode.TAKEOFF: 1, FlightMode.POSITION: 2, FlightMode.VELOCITY: 3,
                 FlightMode.LAND: 4}
_FAULT_KINDS = {None: 0, FaultKind.LOSS: 1, FaultKind.LOE: 2}


def _failure_state(attr: str) -> _Nested:
    return _Nested(attr, FailureState, _Rotor("failed_rotor"), _Rotor("tilted_rotor"),
                   _Fixed("tilt_rad", "h", _TILT, "rad"))


SPECS: tuple[MessageSpec, ...] = (
    # flight computer -> companion
    _spec(0x01, "ATTITUDE", Attitude, False, _T, _UnitQuat("q_ned_frd"),
          _Fixed("omega_frd_rad_s", "h", _MRAD_S, "rad/s", 3, saturate=True)),
    _spec(0x02, "VELOCITY_NED", VelocityNed, False, _T, _Fixed("vel_ned_m_s", "h", _MM, "m/s", 3, saturate=True)),
    _spec(0x03, "POSITION_NED", PositionNed, False, _T, _Fixed("pos_ned_m", "i", _MM, "m", 3, saturate=True)),
    _spec(0x04, "IMU", ImuSample, False, _T, _Fixed("gyro_frd_rad_s", "h", _MRAD_S, "rad/s", 3, saturate=True),
          _Fixed("accel_frd_m_s2", "h", 100.0, "m/s^2", 3, saturate=True)),
    _spec(0x05, "MOTORS", MotorCommands, False, _T,
          _Fixed("thrust_cmd_n", "H", 1000.0, "N", N_ROTORS, saturate=True),
          _Fixed("tilt_cmd_rad", "h", _TILT, "rad", N_ROTORS, saturate=True)),
    _spec(0x06, "FC_STATUS", FcStatus, False, _T, _U8("protocol_version"), _Enum("mode", _FLIGHT_MODES),
          _Flags("airborne", "companion_lost", "setpoint_timeout"), _Enum("failsafe", _int_enum(Failsafe)),
          _failure_state("failure_state")),
    _spec(0x07, "COMMAND_ACK", CommandAck, False, _T, _U8("msg_id"), _U8("seq"),
          _Enum("result", _int_enum(AckResult))),
    # companion -> flight computer
    _spec(0x20, "HEARTBEAT", Heartbeat, True, _T, _U8("protocol_version")),
    _spec(0x21, "VELOCITY_CMD", VelocitySetpoint, True, _T, _Fixed("vel_ned_m_s", "h", _MM, "m/s", 3),
          _Fixed("yaw_rate_rad_s", "h", _MRAD_S, "rad/s")),
    _spec(0x22, "RECONFIGURE", Reconfigure, True, _T, _failure_state("state")),
    _spec(0x23, "COMMAND", Command, True, _T, _Enum("kind", _int_enum(CommandKind)),
          _Flags("has_target", "after_landing"), _Fixed("target_ned_m", "i", _MM, "m", 3),
          _Fixed("speed_m_s", "H", _MM, "m/s")),
    _spec(0x30, "SIM_FAULT", FaultEvent, True, _T, _Rotor("rotor"), _Enum("kind", _FAULT_KINDS),
          _Fixed("factor", "H", 10000.0, "1", max_si=1.0), _Flags("cleared")),
)
SPECS_BY_ID: dict[int, MessageSpec] = {s.msg_id: s for s in SPECS}
SPECS_BY_TYPE: dict[type, MessageSpec] = {s.cls: s for s in SPECS}
#: the messages the companion sends that the FC answers with a COMMAND_ACK
ACKED_TYPES = (Reconfigure, Command, FaultEvent)


def spec_of(msg_type: type) -> MessageSpec:
    try:
        return SPECS_BY_TYPE[msg_type]
    except KeyError:
        raise ValueError(f"{msg_type.__name__} is not a UART protocol message "
                         f"(known: {', '.join(s.cls.__name__ for s in SPECS)})") from None


def encode_payload(msg: Any) -> bytes:
    """The payload bytes of ``msg``; ``ValueError`` names the field that does not fit its layout."""
    spec = spec_of(type(msg))
    values: list = []
    for c in spec.codecs:
        c.pack(msg, values)
    return spec.struct.pack(*values)


def decode_payload(spec: MessageSpec, payload: bytes) -> Any:
    """The message of ``payload`` (exactly ``spec.payload_len`` bytes); ``PayloadError`` for a value
    outside its field's domain."""
    if len(payload) != spec.payload_len:
        raise PayloadError(f"{spec.name}: payload of {len(payload)} bytes, the layout has {spec.payload_len}")
    kwargs: dict = {}
    _unpack_into(spec.slices, spec.struct.unpack(payload), kwargs)
    try:
        return spec.cls(**kwargs)
    except ValueError as exc:  # the schema's own checks
        raise PayloadError(f"{spec.name}: {exc}") from None


def encode_frame(msg: Any, seq: int) -> bytes:
    """One complete frame (sync to CRC) carrying ``msg`` with sequence number ``seq`` (0..255)."""
    if not 0 <= seq <= 0xFF:
        raise ValueError(f"sequence number must be 0..255, got {seq}")
    spec = spec_of(type(msg))
    body = bytes((spec.payload_len, spec.msg_id, seq)) + encode_payload(msg)
    return SYNC + body + crc16_ccitt_false(body).to_bytes(CRC_LEN, "little")


class FrameEncoder:
    """Frames with consecutive sequence numbers (one encoder per direction; not thread-safe)."""

    def __init__(self) -> None:
        self.seq = 0

    def encode(self, msg: Any) -> tuple[int, bytes]:
        """``(seq, frame)``; the sequence number advances only when ``msg`` could be encoded."""
        seq = self.seq
        frame = encode_frame(msg, seq)
        self.seq = (seq + 1) & 0xFF
        return seq, frame


# ---------------------------------------------------------------- parser


class Decoded(NamedTuple):
    msg_id: int
    seq: int
    msg: Any


@dataclass
class ParserStats:
    """What the parser saw. ``seq_lost`` counts frames missing between two accepted frames (modulo 256)."""

    frames: int = 0  # accepted and decoded
    bytes_fed: int = 0
    bad_crc: int = 0
    bad_length: int = 0  # above MAX_PAYLOAD_LEN, or not the layout of a known id
    unknown_id: int = 0  # valid CRC, id this version does not know: skipped whole
    bad_value: int = 0  # valid CRC, a value outside its field's domain
    resyncs: int = 0  # runs of discarded bytes (each run once)
    discarded_bytes: int = 0
    seq_lost: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class FrameParser:
    """Streaming parser: :meth:`feed` it byte chunks of any size, get the decoded messages.

    It never raises on input. A candidate frame that fails any check (length bound,
    length of the id's layout, CRC) gives up only its first sync byte and the search
    restarts right after it, so a valid frame starting inside a corrupted one is not
    lost. A frame with a valid CRC but an unknown id or an invalid value is skipped
    whole. A frame is held back at most ``MAX_FRAME_LEN`` bytes behind a corrupted
    header that announces a long payload.
    """

    def __init__(self) -> None:
        self.stats = ParserStats()
        self._buf = bytearray()
        self._last_seq: int | None = None
        self._in_sync = True

    def feed(self, data: bytes) -> list[Decoded]:
        """Decoded messages completed by ``data``, in order."""
        self.stats.bytes_fed += len(data)
        buf = self._buf
        buf += data
        out: list[Decoded] = []
        i = 0
        n = len(buf)
        while True:
            start = buf.find(SYNC, i)
            if start < 0:
                # keep a trailing first sync byte: its partner may be in the next chunk
                keep = n - 1 if n > i and buf[n - 1] == SYNC[0] else n
                self._discard(keep - i)
                i = keep
                break
            self._discard(start - i)
            i = start
            if n - i < HEADER_LEN:
                break
            length, msg_id = buf[i + 2], buf[i + 3]
            spec = SPECS_BY_ID.get(msg_id)
            if length > MAX_PAYLOAD_LEN or (spec is not None and length != spec.payload_len):
                self.stats.bad_length += 1
                self._discard(1)
                i += 1
                continue
            end = i + HEADER_LEN + length + CRC_LEN
            if n < end:
                break
            body = bytes(buf[i + 2:end - CRC_LEN])
            if crc16_ccitt_false(body) != int.from_bytes(buf[end - CRC_LEN:end], "little"):
                self.stats.bad_crc += 1
                self._discard(1)
                i += 1
                continue
            self._count_seq(body[2])
            self._in_sync = True
            i = end
            if spec is None:
                self.stats.unknown_id += 1
                continue
            try:
                msg = decode_payload(spec, body[3:])
            except ValueError:
                self.stats.bad_value += 1
                continue
            self.stats.frames += 1
            out.append(Decoded(msg_id, body[2], msg))
        del buf[:i]
        return out

    def _discard(self, count: int) -> None:
        if count <= 0:
            return
        if self._in_sync:
            self.stats.resyncs += 1
            self._in_sync = False
        self.stats.discarded_bytes += count

    def _count_seq(self, seq: int) -> None:
        if self._last_seq is not None:
            self.stats.seq_lost += (seq - self._last_seq - 1) & 0xFF
        self._last_seq = seq


# ---------------------------------------------------------------- rates


@dataclass(frozen=True)
class TelemetryRates:
    """How often the FC sends each telemetry message (Hz); each must divide the control rate.

    The defaults are the paper's: attitude, velocity and the FDI's inputs (gyro and
    motor commands) at the control rate of ``controller.yaml`` (250 Hz), position for
    logging at 50 Hz, the status at 10 Hz (and on every change).
    """

    attitude_rate_hz: int = 250
    velocity_rate_hz: int = 250
    imu_rate_hz: int = 250
    motors_rate_hz: int = 250
    position_rate_hz: int = 50
    status_rate_hz: int = 10

    def by_type(self) -> dict[type, int]:
        """Message type -> rate (Hz)."""
        return {Attitude: self.attitude_rate_hz, VelocityNed: self.velocity_rate_hz, ImuSample: self.imu_rate_hz,
                MotorCommands: self.motors_rate_hz, PositionNed: self.position_rate_hz,
                FcStatus: self.status_rate_hz}
