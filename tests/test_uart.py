"""The UART protocol (PROTOCOL.md) and both of its ends, over real pseudo-terminals.

Bounds stated here: every field comes back within half a count of its scaling;
a stream of over 100 000 random and mutated frames loses no intact frame and
accepts no other; the flight computer holds within companion_timeout_s + 50 ms
of the companion's last frame and lands within companion_timeout_s +
land_after_s + 50 ms; a stale velocity setpoint ends in a hold within
setpoint_timeout_s + 50 ms; the companion reports the link lost within
fc_timeout_s + 50 ms of the flight computer's last frame.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import random
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from onboard.commands import ClearFault, CommandError, InjectFault
from onboard.flight.geometry import FailureState
from onboard.links.uart import CommandRejected, LinkError, UartCompanionLink, open_port
from onboard.links.uart_protocol import (CRC_LEN, HEADER_LEN, MAX_FRAME_LEN, PROTOCOL_VERSION, SPECS, SPECS_BY_TYPE, SYNC, AckResult,
                                         Attitude, Command, CommandAck, CommandKind, Failsafe, FcStatus,
                                         FrameEncoder, FrameParser, Heartbeat, PositionNed, Reconfigure,
                                         TelemetryRates, VelocityNed, crc16_ccitt_false, decode_payload,
                                         encode_frame, encode_payload)
from onboard.msgs import (FaultEvent, FaultKind, FlightMode, ImuSample, MotorCommands, VehicleState,
                          VelocitySetpoint)
from onboard.sim.uart_fc import PtyNullModem, UartFlightComputer

ROOT = Path(__file__).resolve().parents[1]
MARGIN_S = 0.05  # scheduling slack on top of every timeout (the supervision itself runs every 4 ms)

#: the resolution (one count) of each field, from PROTOCOL.md "Field types and scaling"
RESOLUTION = {"t_s": 1e-3, "q_ned_frd": 1.0 / 32767.0, "omega_frd_rad_s": 1e-3, "vel_ned_m_s": 1e-3,
              "pos_ned_m": 1e-3, "gyro_frd_rad_s": 1e-3, "accel_frd_m_s2": 1e-2, "thrust_cmd_n": 1e-3,
              "tilt_cmd_rad": 1e-4, "tilt_rad": 1e-4, "yaw_rate_rad_s": 1e-3, "target_ned_m": 1e-3,
              "speed_m_s": 1e-3, "factor": 1e-4}


# --------------------------------------------------------------------------- strategies


def _num(limit: float, low: float | None = None) -> st.SearchStrategy[float]:
    return st.floats(-limit if low is None else low, limit, allow_nan=False)


def _vec(n: int, limit: float, low: float | None = None) -> st.SearchStrategy[tuple]:
    return st.tuples(*[_num(limit, low)] * n)


_t = st.floats(0.0, 4.0e6, allow_nan=False)  # 4e9 ms, below the uint32 wrap
_quat = (_vec(4, 1.0).filter(lambda q: math.hypot(*q) > 0.1)
         .map(lambda q: tuple(c / math.hypot(*q) for c in q)))
_rotor = st.one_of(st.none(), st.integers(1, 6))
_u8 = st.integers(0, 255)


@st.composite
def _failure_state(draw) -> FailureState:
    failed = draw(_rotor)
    tilted = draw(_rotor.filter(lambda r: r is None or r != failed))
    return FailureState(failed, tilted, 0.0 if tilted is None else draw(_num(3.2)))


MESSAGES: dict[str, st.SearchStrategy] = {
    "ATTITUDE": st.builds(Attitude, _t, _quat, _vec(3, 32.7)),
    "VELOCITY_NED": st.builds(VelocityNed, _t, _vec(3, 32.7)),
    "POSITION_NED": st.builds(PositionNed, _t, _vec(3, 2.0e6)),
    "IMU": st.builds(ImuSample, _t, _vec(3, 32.7), _vec(3, 327.0)),
    "MOTORS": st.builds(MotorCommands, _t, _vec(6, 65.5, low=0.0), _vec(6, 3.27)),
    "FC_STATUS": st.builds(FcStatus, _t, _u8, st.sampled_from(FlightMode), st.booleans(), st.booleans(),
                           st.booleans(), st.sampled_from(Failsafe), _failure_state()),
    "COMMAND_ACK": st.builds(CommandAck, _t, _u8, _u8, st.sampled_from(AckResult)),
    "HEARTBEAT": st.builds(Heartbeat, _t, _u8),
    "VELOCITY_CMD": st.builds(VelocitySetpoint, _t, _vec(3, 32.7), _num(32.7)),
    "RECONFIGURE": st.builds(Reconfigure, _t, _failure_state()),
    "COMMAND": st.builds(Command, _t, st.sampled_from(CommandKind), _vec(3, 2.0e6), _num(65.5, low=0.0),
                         st.booleans(), st.booleans()),
    "SIM_FAULT": st.builds(FaultEvent, _t, _rotor, st.sampled_from([None, FaultKind.LOSS, FaultKind.LOE]),
                           _num(1.0, low=0.0), st.booleans()),
}
ANY_MESSAGE = st.one_of(*MESSAGES.values())


def _assert_close(sent, got, path: str = "") -> None:
    """``got`` equals ``sent`` field by field, numbers within half a count of their field's resolution."""
    assert type(got) is type(sent), f"{path}: {type(got).__name__} != {type(sent).__name__}"
    for f in dataclasses.fields(sent):
        a, b = getattr(sent, f.name), getattr(got, f.name)
        where = f"{path}{type(sent).__name__}.{f.name}"
        if dataclasses.is_dataclass(a):
            _assert_close(a, b, f"{where}.")
        elif f.name in RESOLUTION:
            # the quaternion is renormalised after rounding: up to about two counts per component
            tol = RESOLUTION[f.name] * (2.5 if f.name == "q_ned_frd" else 0.5) + 1e-9
            pairs = zip(a, b) if isinstance(a, tuple) else [(a, b)]
            for x, y in pairs:
                assert abs(x - y) <= tol, f"{where}: sent {a}, got {b}"
        else:
            assert a == b, f"{where}: sent {a!r}, got {b!r}"


# --------------------------------------------------------------------------- fixtures and helpers


@pytest.fixture
def cable():
    with PtyNullModem() as c:
        yield c


@pytest.fixture(scope="module")
def raw_ports():
    """Two pyserial ports joined by a null-modem cable of pseudo-terminals (shared by the property tests)."""
    with PtyNullModem() as c:
        a, b = open_port(c.port_names[0]), open_port(c.port_names[1])
        yield c, a, b
        a.close()
        b.close()


def _read_exactly(port, n: int, timeout_s: float = 5.0) -> bytes:
    data = bytearray()
    deadline = time.monotonic() + timeout_s
    while len(data) < n:
        assert time.monotonic() < deadline, f"only {len(data)} of {n} bytes arrived within {timeout_s} s"
        data += port.read(n - len(data))
    return bytes(data)


def _wait_until(predicate, timeout_s: float, what: str, poll_s: float = 0.002) -> float:
    """Monotonic time at which ``predicate()`` first held; fails naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        now = time.monotonic()
        if predicate():
            return now
        assert now < deadline, f"{what}: not within {timeout_s} s"
        time.sleep(poll_s)


def _flying_pair(cable, **fc_kwargs) -> tuple[UartFlightComputer, UartCompanionLink]:
    fc = UartFlightComputer.open(cable.port_names[0], **fc_kwargs)
    # acks wait 0.5 s, not the default 0.1 s: on a loaded CI machine the in-process FC's loop answered later
    companion = UartCompanionLink.open(cable.port_names[1], ack_timeout_s=0.5)
    companion.wait_for_telemetry(20.0)  # the first control step may compile the simulator
    return fc, companion


def _altitude_m(companion: UartCompanionLink) -> float:
    return -companion.vehicle_state().pos_ned_m[2]


# --------------------------------------------------------------------------- CRC and the specification


def _crc_bitwise(data: bytes) -> int:
    """The textbook shift-register definition of CRC-16/CCITT-FALSE, to check the fast one against."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
    return crc


@given(st.binary(max_size=80))
def test_crc_is_ccitt_false(data: bytes) -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1  # the catalogue's check value
    assert crc16_ccitt_false(data) == _crc_bitwise(data)


def test_frame_layout_on_the_wire() -> None:
    frame = encode_frame(Heartbeat(1.5, 1), seq=7)
    body = bytes([5, 0x20, 7]) + (1500).to_bytes(4, "little") + bytes([1])
    assert frame == SYNC + body + _crc_bitwise(body).to_bytes(2, "little")


def _table(section: str) -> list[list[str]]:
    text = (ROOT / "PROTOCOL.md").read_text()
    block = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    return [[c.strip().strip("*") for c in line.strip("|").split("|")]
            for line in block.splitlines() if line.startswith("| ") and not line.startswith("| message")
            and not line.startswith("| direction")]


def test_protocol_md_frame_sizes_match_the_code() -> None:
    rows = {r[0]: r for r in _table("Frame sizes")}
    assert set(rows) == {s.name for s in SPECS}
    for s in SPECS:
        name, msg_id, direction, payload, frame = rows[s.name]
        assert (int(msg_id, 16), direction.startswith("companion"), int(payload), int(frame)) == \
            (s.msg_id, s.to_fc, s.payload_len, s.frame_len), s.name


def test_protocol_md_bandwidth_matches_the_code() -> None:
    by_name = {s.name: s for s in SPECS}
    rates = {SPECS_BY_TYPE[t].name: hz for t, hz in TelemetryRates().by_type().items()}
    total = 0
    for direction, name, rate, bytes_s in _table("Bandwidth at the paper's rates"):
        if direction.startswith("FC") and name != "total":
            assert int(rate) == rates[name], name
            assert int(bytes_s) == by_name[name].frame_len * rates[name], name
            total += int(bytes_s)
        elif direction.startswith("FC"):
            assert bytes_s.startswith(f"{total} ({100 * total / 92160:.1f} %"), bytes_s


# --------------------------------------------------------------------------- round trip over the pty


@pytest.mark.parametrize("name", sorted(MESSAGES))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_message_round_trips_over_the_pty(raw_ports, name: str, data) -> None:
    _, a, b = raw_ports
    msg = data.draw(MESSAGES[name])
    frame = encode_frame(msg, seq=data.draw(_u8))
    assert len(frame) == SPECS_BY_TYPE[type(msg)].frame_len
    a.write(frame)
    parser = FrameParser()
    decoded = parser.feed(_read_exactly(b, len(frame)))
    assert len(decoded) == 1, parser.stats
    assert decoded[0].msg_id == SPECS_BY_TYPE[type(msg)].msg_id
    _assert_close(msg, decoded[0].msg)


def test_telemetry_saturates_and_commands_out_of_range_are_refused() -> None:
    parser = FrameParser()
    fast = VelocityNed(1.0, (50.0, -50.0, 1.0))
    (got,) = parser.feed(encode_frame(fast, 0))
    assert got.msg.vel_ned_m_s == (32.767, -32.768, 1.0)
    with pytest.raises(ValueError, match=r"VelocitySetpoint\.vel_ned_m_s = 50 m/s is outside the wire range "
                                         r"\[-32.768, 32.767\] m/s"):
        encode_payload(VelocitySetpoint(1.0, (50.0, 0.0, 0.0), 0.0))
    with pytest.raises(ValueError, match=r"VelocitySetpoint\.vel_ned_m_s must be finite, got nan"):
        encode_payload(VelocitySetpoint(1.0, (math.nan, 0.0, 0.0), 0.0))
    with pytest.raises(ValueError, match=r"FaultEvent\.rotor must be a rotor number 1\.\.6 or None, got 7"):
        encode_payload(FaultEvent(1.0, 7, FaultKind.LOSS, 0.0))
    with pytest.raises(ValueError, match=r"Heartbeat\.t_s must be a finite time >= 0 s, got -1"):
        encode_payload(Heartbeat(-1.0))
    with pytest.raises(ValueError, match=r"VehicleState is not a UART protocol message"):
        encode_payload(VehicleState(0.0, (0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), False,
                                    FlightMode.DISARMED, True))


# --------------------------------------------------------------------------- parser: exact cases


def _frames(*msgs) -> list[bytes]:
    enc = FrameEncoder()
    return [enc.encode(m)[1] for m in msgs]


def _hb(t: float) -> Heartbeat:
    return Heartbeat(t)


def _with_crc(length: int, msg_id: int, seq: int, payload: bytes) -> bytes:
    body = bytes([length, msg_id, seq]) + payload
    return SYNC + body + crc16_ccitt_false(body).to_bytes(2, "little")


def test_a_frame_split_at_any_byte_is_decoded_once() -> None:
    (frame,) = _frames(Attitude(2.0, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3)))
    for cut in range(len(frame) + 1):
        parser = FrameParser()
        out = parser.feed(frame[:cut]) + parser.feed(frame[cut:])
        assert [d.msg.t_s for d in out] == [2.0], cut
        assert parser.stats.discarded_bytes == 0


def test_valid_crc_but_unknown_id_or_wrong_length_or_bad_value_is_skipped() -> None:
    after = _frames(_hb(9.0))[0]
    cases = {
        "unknown_id": _with_crc(5, 0x7E, 0, bytes(5)),
        # a HEARTBEAT id with a 6-byte payload: the CRC is right, the layout is not
        "bad_length": _with_crc(6, 0x20, 0, bytes(6)),
        "bad_value": _with_crc(8, 0x22, 0, bytes(4) + bytes([9, 0]) + bytes(2)),  # RECONFIGURE of rotor 9
    }
    for counter, bad in cases.items():
        parser = FrameParser()
        out = parser.feed(bad + after)
        assert [d.msg for d in out] == [_hb(9.0)], counter
        assert getattr(parser.stats, counter) == 1, (counter, parser.stats)
    for name, payload in {"mode 9": bytes(4) + bytes([1, 9, 0, 0, 0, 0]) + bytes(2),
                          "undefined flag bit": bytes(4) + bytes([1, 0, 0x80, 0, 0, 0]) + bytes(2),
                          "failed and tilted rotor 2": bytes(4) + bytes([1, 0, 0, 0, 2, 2]) + bytes(2)}.items():
        parser = FrameParser()
        assert parser.feed(_with_crc(12, 0x06, 0, payload)) == [], name
        assert parser.stats.bad_value == 1, name
    parser = FrameParser()
    assert parser.feed(SYNC + bytes([65, 0x20, 0]) + bytes(80)) == []
    assert parser.stats.bad_length == 1  # above MAX_PAYLOAD_LEN, rejected without waiting for 65 bytes


def test_a_valid_frame_inside_a_corrupted_one_is_found() -> None:
    inner, after = _frames(_hb(1.0), _hb(2.0))
    # a MOTORS header (28-byte payload) whose payload is really the next frames
    fake = SYNC + bytes([28, 0x05, 0])
    parser = FrameParser()
    out = parser.feed(fake + inner + after + bytes(MAX_FRAME_LEN))
    assert [d.msg for d in out] == [_hb(1.0), _hb(2.0)]
    assert parser.stats.bad_crc == 1 and parser.stats.resyncs >= 1


def test_sequence_gaps_count_lost_frames_across_the_wrap() -> None:
    enc = FrameEncoder()
    enc.seq = 250
    frames = [enc.encode(_hb(float(i)))[1] for i in range(12)]  # seq 250..255, 0..5
    kept = frames[:3] + frames[5:8] + frames[9:]  # drop seq 253, 254 and 0
    parser = FrameParser()
    out = parser.feed(b"".join(kept))
    assert len(out) == 9
    assert parser.stats.seq_lost == 3


def test_a_first_sync_byte_at_the_end_of_a_chunk_is_kept() -> None:
    (frame,) = _frames(_hb(3.0))
    parser = FrameParser()
    assert parser.feed(b"\x00\x11" + frame[:1]) == []
    assert [d.msg for d in parser.feed(frame[1:])] == [_hb(3.0)]


# --------------------------------------------------------------------------- parser: fuzz


class _Stream:
    """A mutated stream and what an honest parser must make of it."""

    def __init__(self, pool: list, n_frames: int, rng: random.Random, corrupt_p: float, garbage_p: float):
        enc = FrameEncoder()
        parts: list[bytes] = []
        #: every frame in the order sent: (seq, the message as quantised by its layout, sent intact, its bytes)
        self.sent: list[tuple[int, object, bool, bytes]] = []
        at: list[int] = []  # the part that carried each frame
        for i in range(n_frames):
            msg = rng.choice(pool)
            seq, frame = enc.encode(msg)
            if rng.random() < garbage_p:
                parts.append(self._garbage(rng))
            # the first and last frames stay intact, so that every lost frame shows as a sequence gap
            intact = not (0 < i < n_frames - 1 and rng.random() < corrupt_p)
            parts.append(frame if intact else self._mutate(frame, rng))
            at.append(len(parts) - 1)
            self.sent.append((seq, decode_payload(SPECS_BY_TYPE[type(msg)], frame[HEADER_LEN:-CRC_LEN]), intact, frame))
        parts.append(bytes(MAX_FRAME_LEN))  # flush a corrupted header that announced a long payload
        self.data = b"".join(parts)
        ends = list(itertools.accumulate(len(p) for p in parts))
        #: the stream around each frame: the bytes that carried it, with a frame's length either side
        self.around = [self.data[max(0, ends[k] - len(parts[k]) - len(f)):ends[k] + len(f)]
                       for k, (_, _, _, f) in zip(at, self.sent)]
        self.not_delivered = sum(not ok for _, _, ok, _ in self.sent)

    def check(self, delivered: list[tuple[int, object]]) -> int:
        """Assert what an honest parser delivers: the frames in the order sent, every intact one, and of the
        spoilt ones only those whose whole frame is still where it was sent (a copy of a sync byte inserted
        beside it, a replaced sync byte that the byte before it makes good again: no parser can tell those
        from frames sent intact). Returns how many spoilt frames were delivered so."""
        j, restored = 0, 0
        for got in delivered:
            while j < len(self.sent) and self.sent[j][:2] != got:
                assert not self.sent[j][2], f"intact frame {j} (seq {self.sent[j][0]}) lost"
                j += 1
            assert j < len(self.sent), f"{got} delivered but not sent there"
            if not self.sent[j][2]:
                assert self.sent[j][3] in self.around[j], f"spoilt frame {j} (seq {got[0]}) delivered"
                restored += 1
            j += 1
        assert all(not ok for _, _, ok, _ in self.sent[j:]), "intact frames lost at the end"
        return restored

    @staticmethod
    def _mutate(frame: bytes, rng: random.Random) -> bytes:
        b = bytearray(frame)
        how = rng.randrange(6)
        if how == 0:  # one bit flipped: CRC-16 always detects it
            bit = rng.randrange(8 * len(b))
            b[bit // 8] ^= 1 << bit % 8
        elif how == 1:  # one byte replaced (sync, length, id, payload or CRC): always detected
            i = rng.randrange(len(b))
            b[i] = (b[i] + rng.randrange(1, 256)) & 0xFF
        elif how == 2:  # two or three bits flipped: always detected (CRC-16/CCITT: Hamming distance 4)
            for bit in rng.sample(range(8 * len(b)), rng.choice((2, 3))):
                b[bit // 8] ^= 1 << bit % 8
        elif how == 3:  # truncated: the next frame's bytes complete the candidate
            del b[rng.randrange(1, len(b)):]
        elif how == 4:  # a byte inserted
            b.insert(rng.randrange(1, len(b)), rng.randrange(256))
        else:  # lost entirely
            b.clear()
        return bytes(b)

    @staticmethod
    def _garbage(rng: random.Random) -> bytes:
        junk = bytearray(rng.randbytes(rng.randrange(1, 80)))
        if rng.random() < 0.05:  # a header that looks real, announcing a layout's length
            spec = rng.choice(SPECS)
            junk[0:0] = SYNC + bytes([spec.payload_len, spec.msg_id, rng.randrange(256)])
        if rng.random() < 0.2:
            junk += SYNC[:1]  # a dangling start byte just before a real frame
        return bytes(junk)


def test_fuzz_over_100000_random_and_mutated_frames(raw_ports) -> None:
    """No exception, no frame accepted that was not sent intact, no intact frame lost, and the
    sequence gaps count exactly the frames that did not arrive; also over the pty.

    Single-byte and up to three-bit errors are always caught by the CRC. Truncations,
    insertions and look-alike headers in garbage leave a candidate whose CRC bytes are
    arbitrary: CRC-16 lets one in 65 536 of those through. There are about 10 000 such
    candidates in a run, so the run is derandomised, to be reproducible.
    """
    cable, a, b = raw_ports
    totals = {"frames": 0, "corrupted": 0}
    frames_per_example = 520

    @settings(max_examples=200, deadline=None, derandomize=True, database=None)
    @given(pool=st.lists(ANY_MESSAGE, min_size=1, max_size=24), seed=st.integers(0, 2**32 - 1),
           corrupt_p=st.floats(0.0, 0.3), garbage_p=st.floats(0.0, 0.2), over_pty=st.integers(0, 9))
    def run(pool, seed, corrupt_p, garbage_p, over_pty):
        rng = random.Random(seed)
        s = _Stream(pool, frames_per_example, rng, corrupt_p, garbage_p)
        parser = FrameParser()
        out = []
        if over_pty == 0:  # a tenth of the streams go through pyserial and the pseudo-terminals
            dropped = cable.dropped_bytes
            writer = threading.Thread(target=a.write, args=(s.data,))
            writer.start()
            got = 0
            while got < len(s.data):
                chunk = _read_exactly(b, min(4096, len(s.data) - got))
                got += len(chunk)
                out += parser.feed(chunk)
            writer.join()
            assert cable.dropped_bytes == dropped
        else:
            i = 0
            while i < len(s.data):
                n = rng.choice((1, 2, 3, 7, 64, 500, 4096))
                out += parser.feed(s.data[i:i + n])
                i += n
        restored = s.check([(d.seq, d.msg) for d in out])
        assert restored <= 3, f"{restored} spoilt frames whose bytes survived: more than chance gives"
        assert parser.stats.seq_lost == s.not_delivered - restored
        assert parser.stats.frames == len(s.sent) - s.not_delivered + restored
        totals["frames"] += frames_per_example
        totals["corrupted"] += s.not_delivered

    run()
    assert totals["frames"] >= 100_000
    assert totals["corrupted"] >= totals["frames"] // 20  # at least 5 % of the frames were spoilt


# --------------------------------------------------------------------------- the two ends


def test_step_mode_sends_telemetry_at_the_configured_rates(cable) -> None:
    rates = TelemetryRates()
    fc = UartFlightComputer.simulated(open_port(cable.port_names[0]), seed=1).start(realtime=False)
    rx = open_port(cable.port_names[1])
    try:
        parser = FrameParser()
        out = []
        for _ in range(250):  # one second of sim time, read as it comes (an unread pty fills up)
            fc.step()
            out += parser.feed(rx.read(rx.in_waiting))
        assert fc.vehicle.t_s == pytest.approx(1.0)
        deadline = time.monotonic() + 5.0
        while sum(isinstance(d.msg, Attitude) for d in out) < 250 and time.monotonic() < deadline:
            out += parser.feed(rx.read(rx.in_waiting or 1))
        counts = {spec.cls: sum(isinstance(d.msg, spec.cls) for d in out) for spec in SPECS}
        for msg_type, hz in rates.by_type().items():
            if msg_type is FcStatus:  # periodic, plus one on each change (checked below)
                statuses = [d.msg for d in out if isinstance(d.msg, FcStatus)]
                on_tick = [s for s in statuses if abs(s.t_s * hz - round(s.t_s * hz)) < 1e-6]
                assert len(on_tick) == hz, [s.t_s for s in statuses]
                # the others each report a change: the first status, and the companion found silent once
                # 0.5 s of wall clock have passed (which a loaded machine may reach within the 250 steps)
                ticked = {id(s) for s in on_tick}
                for prev, s in zip([None] + statuses, statuses):
                    if id(s) not in ticked:
                        assert prev is None or dataclasses.replace(s, t_s=0.0) != dataclasses.replace(prev, t_s=0.0), (prev, s)
                assert len(statuses) - hz <= 2, statuses
            else:
                assert counts[msg_type] == hz, (msg_type.__name__, counts)
        assert parser.stats.seq_lost == 0 and parser.stats.discarded_bytes == 0
        assert fc.tx_dropped_bytes == 0 and cable.dropped_bytes == 0
    finally:
        fc.close()
        rx.close()


def test_companion_hands_the_fdi_bank_every_control_tick(cable) -> None:
    """fdi_samples(): one sample per 250 Hz tick (its IMU sample and commands), 4 ms apart, none lost."""
    fc, companion = _flying_pair(cable)
    try:
        companion.fdi_samples()
        got = []
        _wait_until(lambda: got.extend(companion.fdi_samples()) or len(got) > 100, 10.0, "100 FDI samples")
        # every tick the FC stepped in that time (fewer than 250 when a loaded machine slows its loop), none lost
        assert len(got) > 50 and np.allclose(np.diff([s.t_s for s in got]), 0.004), [s.t_s for s in got[:5]]
        last = got[-1]
        assert last.thrust_cmd_n.shape == (6,) and last.tilt_cmd_rad.shape == (6,) and not last.airborne
        assert companion.fdi_samples_dropped == 0
        assert companion.wait_telemetry(0.5) and abs(companion.now() - companion.vehicle_state().t_s) < 0.1
    finally:
        companion.close()
        fc.close()


def test_end_to_end_flight_over_the_pty(cable) -> None:
    fc, companion = _flying_pair(cable)
    try:
        state = companion.vehicle_state()
        assert state.mode == FlightMode.DISARMED and state.on_ground
        companion.takeoff(1.5)
        _wait_until(lambda: companion.vehicle_state().mode == FlightMode.POSITION, 10.0, "take-off done")
        assert _altitude_m(companion) == pytest.approx(1.5, abs=0.35)
        sample = companion.fdi_sample()
        assert sample.airborne and sample.thrust_cmd_n.shape == (6,) and sample.altitude_m > 1.0

        # 1 m/s north for 1.5 s, streamed at the vision rate (25 Hz)
        start = companion.vehicle_state().pos_ned_m
        for _ in range(38):
            companion.set_velocity((1.0, 0.0, 0.0))
            t_last = time.monotonic()
            time.sleep(0.04)
        state = companion.vehicle_state()
        assert state.mode == FlightMode.VELOCITY
        assert state.vel_ned_m_s[0] == pytest.approx(1.0, abs=0.25)
        assert state.pos_ned_m[0] - start[0] > 0.9
        assert abs(state.pos_ned_m[1] - start[1]) < 0.2 and abs(state.pos_ned_m[2] - start[2]) < 0.3

        # the setpoints stop while the heartbeat goes on: a hold, not a link failsafe
        t_hold = _wait_until(lambda: companion.latest(FcStatus).setpoint_timeout, 2.0, "setpoint timeout")
        assert fc.setpoint_timeout_s < t_hold - t_last <= fc.setpoint_timeout_s + MARGIN_S
        status = companion.latest(FcStatus)
        assert status.mode == FlightMode.POSITION and status.failsafe == Failsafe.NONE
        companion.set_velocity((0.0, 0.5, 0.0))  # a new setpoint resumes velocity mode
        _wait_until(lambda: companion.latest(FcStatus).mode == FlightMode.VELOCITY, 1.0, "velocity resumed")

        companion.land()
        _wait_until(lambda: companion.latest(FcStatus).mode == FlightMode.LAND, 1.0, "landing")
        alt, t0 = _altitude_m(companion), companion.vehicle_state().t_s
        # one second of the FC's time (on a loaded machine its real-time loop may run behind the wall clock)
        _wait_until(lambda: companion.vehicle_state().t_s >= t0 + 1.0, 10.0, "1 s of descent")
        assert _altitude_m(companion) < alt - 0.2
        assert companion.parser.stats.seq_lost == 0 and fc.parser.stats.seq_lost == 0
        assert companion.link_ok and fc.failsafe_log == []
    finally:
        companion.close()
        fc.close()
    assert fc.error is None and companion.error is None


def test_companion_silence_holds_then_lands_within_the_stated_bounds(cable) -> None:
    fc, companion = _flying_pair(cable)  # companion_timeout_s 0.5 s, land_after_s 3.0 s
    try:
        companion.takeoff(3.0)
        _wait_until(lambda: _altitude_m(companion) > 1.0, 10.0, "climbing")
        companion.close()  # the companion's process goes away mid-climb
        t_closed = time.monotonic()
        last_rx = fc.last_rx_s
        _wait_until(lambda: fc.failsafe == Failsafe.HOLD, 2.0, "failsafe hold")
        assert fc.vehicle.mode == FlightMode.POSITION
        alt_hold = -fc.vehicle.fs.pos_est[2]
        _wait_until(lambda: fc.failsafe == Failsafe.LAND, 5.0, "failsafe land")
        assert fc.vehicle.mode == FlightMode.LAND
        hold, land = fc.failsafe_log
        timeout, land_after = fc.companion_timeout_s, fc.land_after_s
        assert timeout < hold.monotonic_s - last_rx <= timeout + MARGIN_S
        assert hold.monotonic_s - t_closed <= timeout + MARGIN_S
        assert timeout + land_after < land.monotonic_s - last_rx <= timeout + land_after + MARGIN_S
        # it held where it was instead of climbing on to 3 m
        assert abs(-fc.vehicle.fs.pos_est[2] - alt_hold) < 0.4 and alt_hold < 2.6
    finally:
        fc.close()


def test_companion_reports_link_lost_when_telemetry_stops(cable) -> None:
    fc, companion = _flying_pair(cable)
    try:
        assert companion.link_ok
        fc.close()
        t_stop = time.monotonic()
        t_lost = _wait_until(lambda: not companion.link_ok, 2.0, "link lost")
        assert companion.fc_timeout_s - 0.01 <= t_lost - t_stop <= companion.fc_timeout_s + MARGIN_S
        t0 = time.monotonic()
        with pytest.raises(LinkError, match="no acknowledgement of hold from the flight computer \\(3 tries"):
            companion.hold()
        # three tries (the message says so), each waiting its full ack timeout; the upper bound only catches a
        # hang (a loaded machine adds to the 0.3 s: 0.37 s once in CI)
        assert 3 * companion.ack_timeout_s - 0.01 <= time.monotonic() - t0 <= 3 * companion.ack_timeout_s + 0.5
        assert companion.vehicle_state().mode == FlightMode.DISARMED  # the newest values stay readable
    finally:
        companion.close()


def test_commands_are_acknowledged_rejected_or_unsupported(cable) -> None:
    fc, companion = _flying_pair(cable)
    try:
        with pytest.raises(CommandRejected, match="refused take-off to -1 m: rejected"):
            companion.takeoff(-1.0)
        with pytest.raises(CommandError, match="strictly between 0 and 1"):  # the one rule, before sending
            companion.inject_fault(InjectFault(2, FaultKind.LOE, 1.0))
        # the FC applies the same rule to what arrives on the wire
        with pytest.raises(CommandRejected, match="refused a bad fault: rejected"):
            companion._command(FaultEvent(0.0, 2, FaultKind.LOE, 1.0), "a bad fault")
        ev = companion.inject_fault(InjectFault(2))
        assert (ev.rotor, ev.kind, ev.factor) == (2, FaultKind.LOSS, 0.0)
        assert fc.vehicle.ws.thrust_factor[1] == 0.0
        state = fc.vehicle.reconfiguration[2]
        companion.reconfigure(state)
        _assert_close(state, fc.vehicle.failure_state)  # as quantised on the wire
        _wait_until(lambda: companion.latest(FcStatus).failure_state.failed_rotor == 2, 1.0, "failure state reported")
        _assert_close(state, companion.latest(FcStatus).failure_state)
        cleared = companion.clear_fault(ClearFault())
        assert cleared.cleared and cleared.rotor is None
        assert list(fc.vehicle.ws.thrust_factor) == [1.0] * 6
    finally:
        companion.close()
        fc.close()


def test_a_real_flight_computer_refuses_fault_injection(cable) -> None:
    fc, companion = _flying_pair(cable, fault_injection=False)
    try:
        with pytest.raises(CommandRejected, match="unsupported"):
            companion.inject_fault(InjectFault(1))
        assert fc.vehicle.ws.thrust_factor[0] == 1.0
    finally:
        companion.close()
        fc.close()


def test_protocol_versions_must_match(cable) -> None:
    # a companion of another version: commands answered VERSION_MISMATCH, setpoints ignored
    fc = UartFlightComputer.open(cable.port_names[0])
    raw = open_port(cable.port_names[1])
    try:
        enc = FrameEncoder()
        raw.write(enc.encode(Heartbeat(0.0, PROTOCOL_VERSION + 1))[1])
        _, cmd = enc.encode(Command(0.1, CommandKind.TAKEOFF, (0.0, 0.0, -2.0)))
        raw.write(cmd + enc.encode(VelocitySetpoint(0.2, (1.0, 0.0, 0.0), 0.0))[1])
        parser = FrameParser()
        acks: list = []
        _wait_until(lambda: acks.extend(d.msg for d in parser.feed(raw.read(raw.in_waiting or 1))
                                        if isinstance(d.msg, CommandAck)) or acks, 20.0, "an ack")
        assert acks[0].result == AckResult.VERSION_MISMATCH and acks[0].seq == 1
        _wait_until(lambda: fc.ignored_setpoints == 1, 1.0, "setpoint ignored")
        assert fc.vehicle.mode == FlightMode.DISARMED
    finally:
        raw.close()
        fc.close()

    # a flight computer of another version: the companion will not command it
    raw = open_port(cable.port_names[0])
    companion = UartCompanionLink.open(cable.port_names[1])
    try:
        status = FcStatus(1.0, PROTOCOL_VERSION + 8, FlightMode.DISARMED, False, False, False, Failsafe.NONE,
                          FailureState())
        raw.write(encode_frame(status, 0))
        _wait_until(lambda: companion.version_error is not None, 2.0, "version noticed")
        assert not companion.link_ok
        with pytest.raises(LinkError, match=f"speaks UART protocol version {PROTOCOL_VERSION + 8}, "
                                            f"this companion speaks {PROTOCOL_VERSION}"):
            companion.takeoff(2.0)
    finally:
        companion.close()
        raw.close()
