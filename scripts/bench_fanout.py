#!/usr/bin/env python3
"""Fan-out of the telemetry stream: 10 WebSocket clients in their own processes (issue 18, item 6).

Starts `onboard run --sim` (the simulated world paced by the wall clock, the API on 127.0.0.1; by
default without the camera, ``--camera none``, so that the runner's CPU is the world, the core and the
stream), then ``--clients`` processes, each one WebSocket client of `/api/telemetry` asking every topic
(as the dashboard does) at ``--rate-hz`` (Hz) per periodic topic. Over ``--seconds`` (s) of wall time
each client counts the frames of every topic, and the runner's CPU (user + system, from
/proc/PID/stat) is read at both ends of the window; the same window is measured first with no client.
``--slow-clients`` more clients connect and never read (their socket buffers fill up): the others must
keep their rate, and each slow one is disconnected once its backlog passes the API's bound.

Figures: the rate of ``fc/vehicle_state`` (published at the runner rate, 50 Hz) each client received:
median and slowest (target: slowest >= 48 Hz with 10 clients at 50 Hz); ``fdi/status`` (published at
250 Hz, limited to the asked rate) likewise; the runner's CPU in % of one core with no client and with the
clients (target <= 40 % with 10); and how fast the runner's vehicle clock went against the wall clock
(1.0: the simulated world kept real time; less on a machine too loaded for it, and every rate drops with it).
The last stdout line is one JSON object; progress goes to stderr.

    nice -n 5 .venv/bin/python scripts/bench_fanout.py [--clients 10] [--rate-hz 50] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from cliproc import free_port, interrupt  # noqa: E402  (the tests' helpers: one copy)

ONBOARD = str(Path(sys.executable).parent / "onboard")
TARGET_SLOWEST_HZ = 48.0
TARGET_CPU_PCT = 40.0
#: the topic at the head of each frame (the API writes ``{"topic": ...`` first); a frame that does not start so
#: is parsed whole
_TOPIC = re.compile(r'^\{"topic": ?"([^"]+)"')


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def client_main(url: str, token: str, start_at: float, end_at: float, slow: bool) -> None:
    """One client process: count each topic's frames between ``start_at`` and ``end_at`` (time.time(), s)."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    counts: dict[str, int] = {}
    closed = None
    with connect(url, max_size=2 ** 23, additional_headers={"Authorization": f"Bearer {token}"},
                 open_timeout=30) as ws:
        print("connected", flush=True)
        if slow:  # read nothing: the server's frames pile up in the socket buffers
            time.sleep(max(0.0, end_at - time.time()))
            print(json.dumps({"counts": {}, "closed": None}), flush=True)
            return
        while True:
            now = time.time()
            if now >= end_at:
                break
            try:
                text = ws.recv(timeout=max(0.01, end_at - now))
            except TimeoutError:
                break
            except ConnectionClosed as exc:
                closed = repr(exc)
                break
            if time.time() < start_at:
                continue
            m = _TOPIC.match(text)
            topic = m.group(1) if m else json.loads(text)["topic"]
            counts[topic] = counts.get(topic, 0) + 1
    print(json.dumps({"counts": counts, "closed": closed}), flush=True)


def start_runner(tmp: Path, camera: str) -> tuple[subprocess.Popen, str, str]:
    port = free_port()
    proc = subprocess.Popen([ONBOARD, "run", "--sim", "--camera", camera, "--api", f"127.0.0.1:{port}",
                             "--state-dir", str(tmp), "--json"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import httpx

    url = f"http://127.0.0.1:{port}"
    t_end = time.monotonic() + 120
    while True:
        try:
            token = (tmp / "api_token").read_text().strip()
            if httpx.get(url + "/api/status", headers={"Authorization": f"Bearer {token}"},
                         timeout=1.0).status_code == 200:
                return proc, url, token
        except (httpx.TransportError, FileNotFoundError):
            pass
        if proc.poll() is not None or time.monotonic() > t_end:
            raise SystemExit("the runner did not start")
        time.sleep(0.2)


def vehicle_t_s(url: str, token: str) -> float:
    """The runner's vehicle clock now (s), from its status."""
    import httpx

    resp = httpx.get(url + "/api/status", headers={"Authorization": f"Bearer {token}"}, timeout=10.0)
    return float(resp.json()["t_s"])


def measure(runner: subprocess.Popen, url: str, token: str, n: int, n_slow: int, rate_hz: float,
            seconds: float) -> dict:
    """``n`` reading and ``n_slow`` silent clients for ``seconds``: their rates and the runner's CPU."""
    ws_url = url.replace("http://", "ws://") + f"/api/telemetry?rate_hz={rate_hz:g}"
    settle_s = 3.0 + 0.3 * (n + n_slow)  # connect and let the first frames (the latest of each topic) pass
    start_at = time.time() + settle_s
    end_at = start_at + seconds
    procs = [subprocess.Popen([sys.executable, __file__, "--client", ws_url, token, repr(start_at), repr(end_at)]
                              + (["--slow"] if i >= n else []), stdout=subprocess.PIPE, text=True)
             for i in range(n + n_slow)]
    time.sleep(max(0.0, start_at - time.time()))
    c0, w0, v0 = cpu_s(runner.pid), time.monotonic(), vehicle_t_s(url, token)
    time.sleep(max(0.0, end_at - time.time()))
    c1, w1, v1 = cpu_s(runner.pid), time.monotonic(), vehicle_t_s(url, token)
    results = []
    for p in procs:
        out, _ = p.communicate(timeout=60)
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        results.append(json.loads(lines[-1]) if lines else {"counts": {}, "closed": "no result"})
    readers = results[:n]
    for r in readers:
        if r["closed"] is not None:
            print(f"  a reader's stream ended early: {r['closed']}", file=sys.stderr)
    rates = {topic: sorted(r["counts"].get(topic, 0) / seconds for r in readers)
             for topic in ("fc/vehicle_state", "fdi/status")}
    out = {"clients": n, "slow_clients": n_slow, "runner_cpu_pct": round(100.0 * (c1 - c0) / (w1 - w0), 1),
           # the simulated world is paced by the wall clock: below 1 it fell behind (a loaded machine)
           "vehicle_clock_ratio": round((v1 - v0) / (w1 - w0), 3)}
    if n:
        out.update({
            "vehicle_state_hz": {"median": round(statistics.median(rates["fc/vehicle_state"]), 2),
                                 "slowest": round(rates["fc/vehicle_state"][0], 2)},
            "fdi_status_hz": {"median": round(statistics.median(rates["fdi/status"]), 2),
                              "slowest": round(rates["fdi/status"][0], 2)},
            "frames_per_client_s": round(statistics.median(sum(r["counts"].values()) for r in readers) / seconds, 1),
            "readers_disconnected": sum(r["closed"] is not None for r in readers),
        })
    return out


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        client_main(sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]), "--slow" in sys.argv[6:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=10, help="reading WebSocket clients, one process each (default 10)")
    ap.add_argument("--slow-clients", type=int, default=0,
                    help="clients that connect and never read, besides those (default 0)")
    ap.add_argument("--rate-hz", type=float, default=50.0, help="rate asked per periodic topic, Hz (default 50)")
    ap.add_argument("--seconds", type=float, default=10.0, help="measuring window, s of wall time (default 10)")
    ap.add_argument("--camera", default="none", choices=("none", "sim"), help="the runner's camera (default none)")
    args = ap.parse_args()
    if args.clients < 0 or args.slow_clients < 0 or not 0 < args.rate_hz <= 100 or not args.seconds > 0:
        ap.error("--clients and --slow-clients must be >= 0, --rate-hz in (0, 100] Hz, --seconds > 0 s")
    with tempfile.TemporaryDirectory(prefix="bench_fanout_") as tmp:
        runner, url, token = start_runner(Path(tmp), args.camera)
        try:
            print("runner up; no client ...", file=sys.stderr)
            idle = measure(runner, url, token, 0, 0, args.rate_hz, args.seconds)
            print(f"  runner CPU {idle['runner_cpu_pct']} %", file=sys.stderr)
            print(f"{args.clients} clients at {args.rate_hz:g} Hz, {args.slow_clients} slow ...", file=sys.stderr)
            busy = measure(runner, url, token, args.clients, args.slow_clients, args.rate_hz, args.seconds)
            print(f"  {busy}", file=sys.stderr)
        finally:
            interrupt(runner, 60.0)
    load = os.getloadavg()
    slowest = busy.get("vehicle_state_hz", {}).get("slowest", 0.0)
    print(json.dumps({
        "benchmark": "telemetry_fanout",
        "clients": args.clients, "slow_clients": args.slow_clients, "asked_rate_hz": args.rate_hz,
        "seconds": args.seconds, "camera": args.camera,
        "vehicle_state_hz": busy.get("vehicle_state_hz"), "fdi_status_hz": busy.get("fdi_status_hz"),
        "frames_per_client_s": busy.get("frames_per_client_s"),
        "readers_disconnected": busy.get("readers_disconnected"),
        "runner_cpu_pct_idle": idle["runner_cpu_pct"], "runner_cpu_pct": busy["runner_cpu_pct"],
        "vehicle_clock_ratio_idle": idle["vehicle_clock_ratio"], "vehicle_clock_ratio": busy["vehicle_clock_ratio"],
        "target_slowest_hz": TARGET_SLOWEST_HZ, "target_cpu_pct": TARGET_CPU_PCT,
        "meets_target": slowest >= TARGET_SLOWEST_HZ and busy["runner_cpu_pct"] <= TARGET_CPU_PCT,
        "loadavg_1min": round(load[0], 2), "cpus": os.cpu_count(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(), "python": platform.python_version(),
    }))


if __name__ == "__main__":
    main()
