"""Benchmark of the UART protocol (PROTOCOL.md): bandwidth, latency, parser throughput.

- bandwidth at the paper's rates, from real encoded frames, against a 921600-baud
  line (10 bits per byte), and measured over a pseudo-terminal with the simulated
  flight computer running in real time and the companion streaming velocity
  commands at the vision rate;
- frame-to-command latency over the pseudo-terminals: the FC side sends an
  ATTITUDE frame, the companion link answers with a VELOCITY_CMD as soon as it has
  decoded it, the FC side times the round trip (median, p95). A pty has no baud
  rate, so the wire time of the two frames at 921600 baud is added for the estimate
  on a real line;
- parser throughput (frames/s) on a stream of telemetry frames.

Usage: ``python scripts/bench_uart.py [--seconds 3] [--round-trips 1000]``. The last
line of the output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from onboard.links.uart import DEFAULT_BAUD, UartCompanionLink, open_port
from onboard.links.uart_protocol import (BITS_PER_BYTE, Attitude, FrameEncoder, FrameParser, Heartbeat,
                                         PositionNed, TelemetryRates, VelocityNed, VelocitySetpoint, encode_frame)
from onboard.sim.uart_fc import PtyNullModem, UartFlightComputer

LINE_BYTES_S = DEFAULT_BAUD / BITS_PER_BYTE
VISION_RATES_HZ = (25, 60)
HEARTBEAT_RATE_HZ = 10


def telemetry_samples(fc: UartFlightComputer) -> list:
    """One message of each telemetry type, as the FC end builds them from its vehicle now."""
    v = fc.vehicle
    est = v.estimate()
    return [Attitude(est.t_s, est.q_ned_frd, est.omega_frd_rad_s), VelocityNed(est.t_s, est.vel_ned_m_s),
            v.imu_sample(), v.motor_commands(), PositionNed(est.t_s, est.pos_ned_m), fc.status()]


def computed_bandwidth(samples: list) -> dict:
    """Bytes/s at the paper's rates from real telemetry frames, and the companion's."""
    rates = TelemetryRates().by_type()
    fc_bytes_s = sum(len(encode_frame(m, 0)) * rates[type(m)] for m in samples)
    cmd = len(encode_frame(VelocitySetpoint(0.0, (0.5, 0.0, 0.2), 0.0), 0))
    hb = len(encode_frame(Heartbeat(0.0), 0))
    companion = {f"{hz}_hz": cmd * hz + hb * HEARTBEAT_RATE_HZ for hz in VISION_RATES_HZ}
    return {"fc_to_companion_bytes_s": fc_bytes_s,
            "fc_to_companion_line_pct": round(100.0 * fc_bytes_s / LINE_BYTES_S, 2),
            "companion_to_fc_bytes_s": companion,
            "companion_to_fc_line_pct": {k: round(100.0 * b / LINE_BYTES_S, 2) for k, b in companion.items()}}


def measured_bandwidth(cable: PtyNullModem, seconds: float) -> tuple[list, dict]:
    """Run the simulated FC in real time, hovering under velocity commands at 60 Hz; count the bytes."""
    fc = UartFlightComputer.open(cable.port_names[0])
    companion = UartCompanionLink.open(cable.port_names[1], heartbeat_rate_hz=HEARTBEAT_RATE_HZ)
    try:
        companion.wait_for_telemetry(30.0)
        companion.takeoff(2.0)
        time.sleep(1.0)
        samples = telemetry_samples(fc)
        rx0, tx0, t0 = companion.parser.stats.bytes_fed, fc.parser.stats.bytes_fed, time.monotonic()
        overruns0 = fc.overruns
        period = 1.0 / VISION_RATES_HZ[1]
        next_t = t0
        while time.monotonic() - t0 < seconds:
            companion.set_velocity((0.0, 0.0, 0.0))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        dt = time.monotonic() - t0
        rx = (companion.parser.stats.bytes_fed - rx0) / dt
        tx = (fc.parser.stats.bytes_fed - tx0) / dt
        measured = {"seconds": round(dt, 2), "fc_to_companion_bytes_s": round(rx),
                    "fc_to_companion_line_pct": round(100.0 * rx / LINE_BYTES_S, 2),
                    "companion_to_fc_60_hz_bytes_s": round(tx),
                    "companion_to_fc_line_pct": round(100.0 * tx / LINE_BYTES_S, 2),
                    "fc_realtime_overruns": fc.overruns - overruns0,
                    "seq_lost": companion.parser.stats.seq_lost + fc.parser.stats.seq_lost}
    finally:
        companion.close()
        fc.close()
    return samples, measured


def round_trip_latency(cable: PtyNullModem, n: int) -> dict:
    """ATTITUDE out of the FC side -> VELOCITY_CMD back from the companion link, ``n`` times."""
    fc_port = open_port(cable.port_names[0])
    companion = UartCompanionLink.open(cable.port_names[1])
    companion.subscribe(lambda msg: isinstance(msg, Attitude) and companion.set_velocity((0.1, 0.0, 0.0)))
    enc, parser = FrameEncoder(), FrameParser()
    samples_s = []
    try:
        for i in range(n + 20):  # the first 20 warm up
            _, frame = enc.encode(Attitude(i * 0.004, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
            t0 = time.perf_counter()
            fc_port.write(frame)
            while not any(isinstance(d.msg, VelocitySetpoint) for d in parser.feed(fc_port.read(1))):
                pass
            if i >= 20:
                samples_s.append(time.perf_counter() - t0)
            time.sleep(0.002)
    finally:
        companion.close()
        fc_port.close()
    samples_s.sort()
    wire_s = (len(frame) + len(encode_frame(VelocitySetpoint(0.0, (0.1, 0.0, 0.0), 0.0), 0))) \
        * BITS_PER_BYTE / DEFAULT_BAUD
    median = statistics.median(samples_s)
    p95 = samples_s[int(0.95 * (len(samples_s) - 1))]
    return {"round_trips": len(samples_s), "pty_median_ms": round(1e3 * median, 3), "pty_p95_ms": round(1e3 * p95, 3),
            "wire_time_921600_ms": round(1e3 * wire_s, 3),
            "estimate_921600_median_ms": round(1e3 * (median + wire_s), 3),
            "estimate_921600_p95_ms": round(1e3 * (p95 + wire_s), 3)}


def parser_throughput(msgs: list, n_frames: int = 60_000) -> dict:
    """Frames/s through :class:`FrameParser` (4096-byte chunks) and through the encoder, on ``msgs`` in turn."""
    enc = FrameEncoder()
    t0 = time.perf_counter()
    data = b"".join(enc.encode(msgs[i % len(msgs)])[1] for i in range(n_frames))
    t_enc = time.perf_counter() - t0
    parser = FrameParser()
    t0 = time.perf_counter()
    decoded = sum(len(parser.feed(data[i:i + 4096])) for i in range(0, len(data), 4096))
    t_dec = time.perf_counter() - t0
    if decoded != n_frames:
        raise RuntimeError(f"parser decoded {decoded} of {n_frames} frames: {parser.stats}")
    return {"frames": n_frames, "parse_frames_s": round(n_frames / t_dec), "parse_mb_s": round(len(data) / t_dec / 1e6, 2),
            "encode_frames_s": round(n_frames / t_enc),
            "fc_frames_s_at_paper_rates": sum(TelemetryRates().by_type().values())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="length of the bandwidth measurement (s)")
    ap.add_argument("--round-trips", type=int, default=1000, help="latency samples")
    args = ap.parse_args()
    with PtyNullModem() as cable:
        samples, measured = measured_bandwidth(cable, args.seconds)
        computed = computed_bandwidth(samples)
        print(f"computed: {computed}")
        print(f"measured over the pty: {measured}")
        latency = round_trip_latency(cable, args.round_trips)
        print(f"latency: {latency}")
        throughput = parser_throughput(samples)
        print(f"parser: {throughput}")
        dropped = cable.dropped_bytes
    print(json.dumps({"bench": "uart", "line_bytes_s": LINE_BYTES_S, "computed": computed,
                      "measured_pty": measured, "latency": latency, "parser": throughput,
                      "cable_dropped_bytes": dropped}))


if __name__ == "__main__":
    main()
