"""Benchmark of the real-time runner and its API (issue 7). The last stdout line is one JSON object.

Two parts, on 127.0.0.1:

1. Stream: the simulated runner and its API in this process (built as `onboard run --sim` builds
   them, without a camera), and ten WebSocket clients in threads of this process subscribed to
   `fdi/status` and `fc/vehicle_state` at 50 Hz each for ``--stream-s`` seconds: the rate each
   client receives (target: 50 Hz held by all ten). Then fault inject / clear pairs through the API
   make `faults` messages; a bus subscriber notes when each is published and each client when it
   arrives, on one clock: the event-to-client latency (target p95 <= 50 ms). The clients share the
   interpreter with the runner, so this is a pessimistic figure.
2. Landing, against a real `onboard run --sim` process: a mission that ends in a precision landing, with the simulated camera at 60 FPS; the
   runner's own frame-to-command latency (a frame ready from the camera to the velocity setpoint that
   used its observation; target median <= 20 ms) and the CPU the runner process used (from /proc).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from onboard.client import VehicleClient  # noqa: E402

ONBOARD = str(Path(sys.executable).parent / "onboard")
LAND_MISSION = """frame: local
items:
  - takeoff: {alt_m: 6}
  - waypoint: {north_m: 0, east_m: 0, alt_m: 6, speed_m_s: 2, acceptance_m: 0.5, hold_s: 1}
  - land: {north_m: 0, east_m: 0, precision: true}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_runner(tmp: Path, *extra: str) -> tuple[subprocess.Popen, VehicleClient]:
    port = free_port()
    proc = subprocess.Popen([ONBOARD, "run", "--sim", "--api", f"127.0.0.1:{port}", "--state-dir", str(tmp),
                             "--json", *extra], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    t_end = time.monotonic() + 60
    while True:
        try:
            auth = {"Authorization": f"Bearer {(tmp / 'api_token').read_text().strip()}"}  # reads need it too
            if httpx.get(url + "/api/status", headers=auth, timeout=1.0).status_code == 200:
                break
        except (httpx.TransportError, FileNotFoundError):
            pass
        if proc.poll() is not None or time.monotonic() > t_end:
            raise SystemExit("the runner did not start")
        time.sleep(0.2)
    return proc, VehicleClient(url, (tmp / "api_token").read_text().strip())


def stop_runner(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(120)
    except subprocess.TimeoutExpired:
        proc.kill()


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def stream_part(n_clients: int, seconds: float, n_events: int) -> dict:
    from websockets.sync.client import connect

    from onboard.api import ApiServer, create_app
    from onboard.bus import Bus
    from onboard.sim.realtime import build_sim_runner

    bus = Bus()
    published: dict[tuple, float] = {}
    bus.subscribe("faults", lambda topic, ev: published.__setitem__((ev.t_s, ev.cleared), time.monotonic()))
    world, runner = build_sim_runner(bus, camera_source="none")
    world.start()
    runner.start()
    server = ApiServer(create_app(runner, "bench-token-0123456789"), "127.0.0.1", 0)
    port = server.start()
    client = VehicleClient(f"http://127.0.0.1:{port}", "bench-token-0123456789")
    try:
        return _stream(client, connect, published, n_clients, seconds, n_events)
    finally:
        client.close()
        runner.stop()
        world.stop()
        server.stop()


def _stream(client, connect, published, n_clients: int, seconds: float, n_events: int) -> dict:
    url = client.telemetry_url(["fdi/status", "fc/vehicle_state", "faults"], 50)
    counts = [{"fdi/status": 0, "fc/vehicle_state": 0} for _ in range(n_clients)]
    arrivals: list[dict[tuple, float]] = [{} for _ in range(n_clients)]
    counting = threading.Event()
    done = threading.Event()
    ready = threading.Barrier(n_clients + 1)

    def reader(i: int) -> None:
        with connect(url, max_size=2 ** 23, additional_headers={"Authorization": f"Bearer {client.token}"}) as ws:
            ready.wait()
            while not done.is_set():
                try:
                    text = ws.recv(timeout=1.0)
                except TimeoutError:
                    continue
                now = time.monotonic()
                m = json.loads(text)
                if m["topic"] == "faults":
                    arrivals[i][(m["msg"]["t_s"], m["msg"]["cleared"])] = now
                elif counting.is_set():
                    counts[i][m["topic"]] += 1

    threads = [threading.Thread(target=reader, args=(i,), daemon=True) for i in range(n_clients)]
    for th in threads:
        th.start()
    ready.wait()
    time.sleep(1.0)
    counting.set()
    t0 = time.monotonic()
    time.sleep(seconds)
    counting.clear()
    span = time.monotonic() - t0
    # events: inject and clear on the ground (a simulated vehicle takes faults any time)
    for k in range(n_events):
        client.inject_fault(1 + k % 6, "loss")
        client.clear_fault()
        time.sleep(0.05)
    time.sleep(1.0)
    done.set()
    for th in threads:
        th.join(timeout=5)
    lat = []
    lost = 0
    for arr in arrivals:
        for key, t_pub in published.items():
            if key in arr:
                lat.append((arr[key] - t_pub) * 1000.0)
            else:
                lost += 1
    rates = {topic: [c[topic] / span for c in counts] for topic in ("fdi/status", "fc/vehicle_state")}
    return {
        "clients": n_clients,
        "asked_rate_hz": 50,
        "fdi_status_rate_hz": {"min": round(min(rates["fdi/status"]), 2),
                               "median": round(statistics.median(rates["fdi/status"]), 2)},
        "vehicle_state_rate_hz": {"min": round(min(rates["fc/vehicle_state"]), 2),
                                  "median": round(statistics.median(rates["fc/vehicle_state"]), 2)},
        "event_to_client_ms": {"median": round(statistics.median(lat), 2), "p95": round(pct(lat, 95), 2),
                               "max": round(max(lat), 2), "n": len(lat), "lost": lost},
    }


def landing_part(tmp: Path, fps: float, seconds: float) -> dict:
    proc, client = start_runner(tmp, "--camera-fps", f"{fps:g}", "--pad-ne-m", "0,0")
    try:
        client.upload_mission(LAND_MISSION, "yaml")
        client.start_mission()
        t_end = time.monotonic() + 90
        while client.status()["mission"]["state"] != "landing":
            if time.monotonic() > t_end:
                raise SystemExit("the landing did not start within 90 s")
            time.sleep(0.5)
        c0, w0 = cpu_s(proc.pid), time.monotonic()
        f0 = client.status()["frames"]
        time.sleep(seconds)
        c1, w1 = cpu_s(proc.pid), time.monotonic()
        s = client.status()
        f1 = s["frames"]
        lat = s["frame_to_command_ms"]
        result = {
            "camera_fps_asked": fps,
            "frames_read_per_s": round((f1["read"] - f0["read"]) / (w1 - w0), 1),
            "frames_processed_per_s": round((f1["processed"] - f0["processed"]) / (w1 - w0), 1),
            "frames_skipped": f1["skipped"] - f0["skipped"],
            "runner_cpu_percent_of_one_core": round(100.0 * (c1 - c0) / (w1 - w0), 1),
            "frame_to_command_ms": lat,
            "control_overruns": s["control_overruns"],
            "landing_phase": (s.get("landing") or {}).get("phase"),
        }
    finally:
        stop_runner(proc)
        client.close()
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stream-s", type=float, default=10.0, help="seconds of counting the stream rate")
    ap.add_argument("--events", type=int, default=50, help="fault inject/clear pairs for the event latency")
    ap.add_argument("--landing-s", type=float, default=15.0, help="seconds of landing measured")
    ap.add_argument("--fps", type=float, default=60.0, help="simulated camera frame rate")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        stream = stream_part(10, args.stream_s, args.events)
        print(f"stream: {json.dumps(stream)}", file=sys.stderr)
        landing = landing_part(Path(d) / "landing", args.fps, args.landing_s)
        print(f"landing: {json.dumps(landing)}", file=sys.stderr)
    out = {
        "event_to_client_ms": stream["event_to_client_ms"],
        "stream_10_clients": {k: stream[k] for k in ("clients", "asked_rate_hz", "fdi_status_rate_hz",
                                                     "vehicle_state_rate_hz")},
        "frame_to_command_ms": landing["frame_to_command_ms"],
        "runner_at_60fps": landing,
        "cpu_count": os.cpu_count(),
        "targets": {"event_to_client_p95_ms": 50, "stream_rate_hz_each_of_10": 50, "frame_to_command_median_ms": 20},
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
