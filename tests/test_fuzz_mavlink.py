"""`onboard sitl`'s MAVLink handlers, fuzzed: every message type it handles, with hostile field values.

A real pymavlink peer sends well-formed MAVLink 2 frames of each type the autopilot has a handler for
(COMMAND_LONG/INT with known and unknown commands, the mission protocol of every mission type, parameters,
modes, set-points, time), with values as a broken or hostile ground station would send them: NaN, ±inf,
1e38, the ends of every integer range, strings of junk, counts of 65535, indices past any list. The
property: no handler raises (the SITL counts every exception as an error and says so at exit), the
autopilot keeps answering, and it exits cleanly. The draws are from a fixed seed and bounded in number.
"""

from __future__ import annotations

import math
import os
import random
import struct
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from test_mavlink_sitl import gcs, recv, running_sitl  # noqa: E402

M = mavutil.mavlink
#: the message types the SITL's handlers take (onboard/sim/autopilot: ``_on_<name>``)
HANDLED = ["COMMAND_LONG", "COMMAND_INT", "HEARTBEAT", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_COUNT",
           "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST",
           "MISSION_SET_CURRENT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "PING", "SET_MODE",
           "SET_POSITION_TARGET_LOCAL_NED", "TIMESYNC"]
MESSAGES = 1200
KNOWN_COMMANDS = [v for k, v in vars(M).items() if k.startswith("MAV_CMD_") and isinstance(v, int)]
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2**15, 2**15 - 1), "uint16_t": (0, 2**16 - 1),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}
FLOATS = [math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, -0.0, 1e-45]


def _number(rng: random.Random, ftype: str, name: str):
    if ftype in ("float", "double"):
        return rng.choice(FLOATS) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6)
    lo, hi = INT_RANGES[ftype]
    if name == "command" and rng.random() < 0.8:
        return rng.choice(KNOWN_COMMANDS) & hi
    if name in ("target_system", "target_component") and rng.random() < 0.85:
        return rng.choice([0, 1])
    if name == "mission_type" and rng.random() < 0.8:
        return rng.choice([0, 1, 2, 255])
    if name in ("seq", "count", "param_index") and rng.random() < 0.5:
        return rng.choice([0, 1, 2, 3, hi, hi - 1])
    return rng.choice([lo, hi, 0, 1, rng.randint(lo, hi)])


def _value(rng: random.Random, ftype: str, length: int, name: str):
    if ftype == "char":
        alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789é\x00\x7f"
        text = rng.choice(["FDI_RES_RATE", "GF_ACTION", "MIS_DONE_ACT", "SYS_AUTOSTART", "NO_SUCH_PARAM", ""]) \
            if rng.random() < 0.5 else "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 20)))
        return text.encode("utf-8", "replace")[:length]
    if length:
        return [_number(rng, ftype, name) for _ in range(length)]
    return _number(rng, ftype, name)


def _message(rng: random.Random, mtype: str):
    cls = getattr(M, f"MAVLink_{mtype.lower()}_message")
    args = [_value(rng, t, n, f) for f, t, n in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths)]
    return cls(*args)


@pytest.fixture
def sitl():
    with running_sitl("--no-camera") as node:  # it asserts that no handler raised (", 0 errors" at exit)
        yield node


def test_hostile_mavlink_messages_raise_nothing_and_the_autopilot_keeps_answering(sitl) -> None:
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", timeout=20.0)  # the SITL knows this peer now
    rng = random.Random(20261217)
    raised: list[str] = []  # the SITL's STATUSTEXT for each exception in a handler ("MESSAGE: Error: text")
    for i in range(MESSAGES):
        msg = _message(rng, rng.choice(HANDLED))
        try:
            conn.mav.send(msg)
        except (struct.error, ValueError, OverflowError):
            continue  # a value pymavlink itself cannot pack is not a frame anyone can send
        if i % 100 == 99:  # let the autopilot read its socket; bounded: a few ms per hundred
            _drain(conn, raised)
    t_end = time.monotonic() + 20.0
    while True:  # still answering: a parameter read by name
        conn.mav.param_request_read_send(1, 1, b"FDI_RES_RATE", -1)
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == "FDI_RES_RATE":
            break
        assert time.monotonic() < t_end, "the autopilot stopped answering after the fuzzed messages"
    _drain(conn, raised, 1.0)
    conn.close()
    assert not raised, "\n".join(raised)


def _drain(conn, raised: list[str], seconds: float = 0.01) -> None:
    t_end = time.monotonic() + seconds
    while (msg := conn.recv_match(blocking=True, timeout=max(0.001, t_end - time.monotonic()))) is not None:
        if msg.get_type() == "STATUSTEXT" and msg.severity <= M.MAV_SEVERITY_ERROR and "Error" in msg.text:
            raised.append(msg.text)
        if time.monotonic() > t_end:
            break
