"""Benchmark of the flight links: MAVLink through ``onboard sitl`` over loopback (and the UART figures).

MAVLink (``onboard sitl`` as its own process, as a user runs it; a pymavlink ground station on the GCS port):

- telemetry: messages per second of each type and bytes per second that reach the ground
  station over ``--seconds`` (the SITL's ground-station profile, sized for a 57600-baud radio: PROTOCOL.md);
- command round trip: COMMAND_LONG (GET_MESSAGE_INTERVAL) -> COMMAND_ACK, wall clock (median, p95);
- setpoint round trip: the vehicle flies offboard; each SET_POSITION_TARGET_LOCAL_NED carries a new
  velocity, timed until the first POSITION_TARGET_LOCAL_NED (streamed at 50 Hz, set by
  SET_MESSAGE_INTERVAL) that shows it: transport, the SITL's receive thread and up to one stream
  period (20 ms).

Frame stream (the SITL's simulated camera, JPEG over UDP, PROTOCOL.md), received as the runner receives it
for ``--seconds``: frames per second against the SITL's 30, bytes per second, and the frame's age when it
left the SITL (rendering and encoding since the vehicle clock read its exposure time) and when it was
decoded here (median, p95).

UART (``--no-uart`` leaves it out; scripts/bench_uart.py has more): the bytes per second at the paper's
rates from real frames against a 921600-baud line, the same measured over a pseudo-terminal with the
simulated FC in real time, and the frame-to-command latency over the pseudo-terminal.

Usage: ``python scripts/bench_links.py [--seconds 3] [--round-trips 200] [--no-uart]``. The last line
of the output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

M = mavutil.mavlink
VEL_ONLY = 0b110111000111


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def summary_ms(samples_s: list[float]) -> dict:
    a = sorted(x * 1000.0 for x in samples_s)
    return {"median_ms": round(statistics.median(a), 3), "p95_ms": round(a[int(0.95 * (len(a) - 1))], 3),
            "max_ms": round(a[-1], 3), "n": len(a)}


def wait(conn, types, timeout: float, cond=lambda m: True):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        m = conn.recv_match(type=types, blocking=True, timeout=max(0.001, t_end - time.monotonic()))
        if m is not None and cond(m):
            return m
    raise RuntimeError(f"no {types} within {timeout} s")


def telemetry_rates(conn, seconds: float) -> dict:
    counts: dict[str, int] = {}
    n_bytes = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        n_bytes += len(m.get_msgbuf())
    dt = time.monotonic() - t0
    return {"per_s": {k: round(v / dt, 1) for k, v in sorted(counts.items())},
            "messages_s": round(sum(counts.values()) / dt, 1), "bytes_s": round(n_bytes / dt)}


def command_round_trip(conn, n: int) -> dict:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        conn.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE,
                                   *[math.nan] * 6)
        wait(conn, "COMMAND_ACK", 2.0, lambda m: m.command == M.MAV_CMD_GET_MESSAGE_INTERVAL)
        out.append(time.perf_counter() - t0)
    return summary_ms(out)


def setpoint_round_trip(conn, n: int) -> dict:
    def send(vn: float) -> None:
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 0, 0, 0, vn, 0.0, 0.0,
                                                    0, 0, 0, 0, 0)

    def command(cmd: int, *p: float) -> int:
        conn.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [math.nan] * (7 - len(p))))
        return wait(conn, "COMMAND_ACK", 3.0, lambda m: m.command == cmd).result

    assert command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 20_000) == 0
    assert command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(M.MAV_CMD_NAV_TAKEOFF) == 0
    for sub in (2, 3):  # AUTO.TAKEOFF, then AUTO.LOITER once at the take-off altitude
        wait(conn, "HEARTBEAT", 20.0, lambda m, s=sub: m.get_srcComponent() == 1 and (m.custom_mode >> 24) & 0xFF == s)
    send(0.0)
    assert command(M.MAV_CMD_DO_SET_MODE, 1, 6) == 0
    out = []
    for k in range(n):
        vn = 0.2 + 0.01 * (k % 20)  # a new value each time, slow enough to stay in the air
        t0 = time.perf_counter()
        send(vn)
        wait(conn, "POSITION_TARGET_LOCAL_NED", 2.0, lambda m, v=vn: abs(m.vx - v) < 1e-4)
        out.append(time.perf_counter() - t0)
        if k % 10 == 9:
            send(-vn)  # fly back and forth (the same value twice would not be a new target)
            time.sleep(0.02)
    return summary_ms(out)


def frame_stream(url: str, seconds: float) -> dict:
    from onboard.sources.stream import FrameStreamSource, parse_stream_url

    src = FrameStreamSource(*parse_stream_url(url), clock=time.monotonic)
    ages_sent, ages_decoded = [], []
    try:
        first = src.read()
        t0, n0, b0 = time.monotonic(), src.stats.frames, src.stats.bytes
        while time.monotonic() - t0 < seconds:
            f = src.read()
            ages_decoded.append(time.monotonic() - f.t_s)
            ages_sent.append(src.last_age_s)
        dt = time.monotonic() - t0
        st = src.stats
    finally:
        src.close()
    return {"fps": round((st.frames - n0) / dt, 1), "bytes_s": round((st.bytes - b0) / dt),
            "age_sent": summary_ms(ages_sent), "age_decoded": summary_ms(ages_decoded),
            "incomplete": st.incomplete, "bad": st.bad_datagrams + st.bad_frames, "size": list(first.image.shape[::-1])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="length of the telemetry measurement (s)")
    ap.add_argument("--round-trips", type=int, default=200, help="latency samples of each kind")
    ap.add_argument("--no-uart", action="store_true", help="leave out the UART figures (bench_uart.py's bandwidth "
                    "at the paper's rates against 921600 baud, and the latency over a pseudo-terminal)")
    args = ap.parse_args()
    gcs_port = free_udp_port()
    node = subprocess.Popen([sys.executable, "-m", "onboard.cli", "sitl", "--mavlink-port", "0", "--gcs-port",
                             str(gcs_port), "--seed", "1", "--camera-port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
    head = []
    try:
        for line in node.stdout:  # the camera line comes before the autopilot's
            head.append(line)
            if line.startswith("sitl: MAVLink autopilot"):
                break
        stream_url = next(w for line in head for w in line.split() if w.startswith("udp://"))
        wait(conn, "HEARTBEAT", 90.0)
        telemetry = telemetry_rates(conn, args.seconds)
        print(f"telemetry: {telemetry}")
        commands = command_round_trip(conn, args.round_trips)
        print(f"command round trip: {commands}")
        setpoints = setpoint_round_trip(conn, args.round_trips)
        print(f"setpoint round trip: {setpoints}")
        frames = frame_stream(stream_url, args.seconds)  # last: the GCS socket is not read meanwhile
        print(f"frame stream: {frames}")
    finally:
        conn.close()
        os.kill(node.pid, signal.SIGINT)
        out, _ = node.communicate(timeout=30)
    stopped = [line for line in out.splitlines() if line.startswith("sitl: stopped")]
    result = {"bench": "links", "mavlink": {"telemetry": telemetry, "command_round_trip": commands,
                                            "setpoint_round_trip": setpoints,
                                            "sitl": stopped[0] if stopped else out[-500:]},
              "frame_stream": frames}
    if not args.no_uart:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_uart import PtyNullModem, computed_bandwidth, measured_bandwidth, round_trip_latency

        with PtyNullModem() as cable:
            samples, measured = measured_bandwidth(cable, args.seconds)
        with PtyNullModem() as cable:
            latency = round_trip_latency(cable, args.round_trips)
        result["uart"] = {"bandwidth_at_paper_rates": computed_bandwidth(samples), "measured_over_pty": measured,
                          "latency": latency}
        print(f"uart: {result['uart']}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
