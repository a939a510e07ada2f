"""Reliability figures of issue 14 ("Measure"), one function per measurement, each result under its own key.

Measurements (``--only NAME``, repeatable; default: all):

- ``link_loss``: `onboard run` over MAVLink (`onboard sitl`) and UART (`onboard fc-sim` on a null-modem cable
  of pseudo-terminals owned here), the flight computer killed ``--repeats`` times (median, max; target
  <= 1.5 s): ``detection_by_runner``, the telemetry's age when the runner declared the link lost (its event
  says "no telemetry for X s"; the last telemetry came at most one period, 4-20 ms, before the kill), and
  ``detection_seen_by_client``, from the kill until the API's status says ``lost`` (polled every 20 ms over
  HTTP: on a loaded machine this adds the API's own delay); ``reconnect``, from the restarted flight
  computer's "ready" line until the status is ``up`` again. One runner per link lives through all
  repetitions (it reconnects).
- ``sigterm_exit``: seconds from SIGTERM until `onboard run` has exited, in each link state (target <= 5 s):
  ``up`` (on the ground), ``flying`` (up, taken off: hold and land are commanded first), ``lost`` (the
  flight computer killed), and for UART ``reconnecting`` (the serial device gone, being reopened; MAVSDK
  keeps its UDP port open, so MAVLink has no such state). Each case also reports the exit status and
  whether the log is finalised (read through its index by the project's reader and by the mcap library's
  indexed reader).

- ``loader_fuzz``: ``--fuzz-inputs`` damaged files per loader (mission .plan/WPL/YAML, camera YAML/XML, pad,
  board, airframe and landing parameters; tests/test_fuzz_loaders.py's mutations of real files): inputs
  tried, failures (target 0) and the slowest input's time.
- ``kill9_log_loss``: seconds of flight and messages lost from a log whose writer was killed with SIGKILL
  (scripts/bench_log_crash.py; target <= 1 s).

- ``api_latency_under_upload``: `onboard run --sim` with 10 telemetry clients streaming while 10 MB mission
  bodies are sent over and over (each refused with 413 past 1 MiB): the latency of other calls (p50, p99,
  max; target p99 <= 100 ms) and the vehicle clock's rate against the wall clock (1.0: unslowed).

The far ends and the runner are run as the tests run them (tests/test_link_loss.py: ``FarEnd``,
``RunnerProcess``, ``check_log``). The load average is recorded: on a loaded machine the figures grow.

Usage: ``python scripts/bench_reliability.py [--only NAME ...] [--repeats 5] [--fuzz-inputs 300]``. The last line
of the output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "scripts"))

from cliproc import wait_for  # noqa: E402
from test_link_loss import FarEnd, RunnerProcess, check_log  # noqa: E402

LINKS = ("mavlink", "uart")
POLL_S = 0.02
LOST_RE = re.compile(r"link to the flight computer lost: no telemetry for ([0-9.]+) s")
DETECTION_TARGET_S, EXIT_TARGET_S = 1.5, 5.0
HOVER_YAML = """frame: local
items:
  - takeoff: {alt_m: 3}
  - waypoint: {north_m: 1, east_m: 0, alt_m: 3, speed_m_s: 1.0, acceptance_m: 0.5, hold_s: 120}
  - land: {north_m: 1, east_m: 0}
"""


def _link_state(runner: RunnerProcess) -> dict:
    s = runner.status()
    return {} if s is None else s["link_state"]


def _summary(xs: list[float], target: float | None = None) -> dict:
    out = {"median_s": round(statistics.median(xs), 3), "max_s": round(max(xs), 3), "n": len(xs),
           "samples_s": [round(x, 3) for x in xs]}
    if target is not None:
        out["target_s"] = target
        out["met"] = max(xs) <= target
    return out


# ------------------------------------------------------------------------------------------- measurements


def link_loss(args, work: Path) -> dict:
    """Kill -> status ``lost`` and restart -> status ``up``, per link (module docstring)."""
    out = {}
    for kind in LINKS:
        tmp = work / f"link_loss-{kind}"
        tmp.mkdir()
        fc = FarEnd(kind)
        runner = RunnerProcess(fc.link, tmp)
        detect, reconnect = [], []
        try:
            wait_for(lambda: _link_state(runner).get("state") == "up", 90.0, "the link up", 0.2)
            for i in range(args.repeats):
                t0 = time.monotonic()
                fc.kill()
                wait_for(lambda: _link_state(runner).get("state") == "lost", 30.0, "the link lost", POLL_S)
                detect.append(time.monotonic() - t0)
                fc.start()
                t1 = time.monotonic()
                wait_for(lambda: _link_state(runner).get("state") == "up", 60.0, "the link recovered", POLL_S)
                reconnect.append(time.monotonic() - t1)
            rc = runner.signal(signal.SIGTERM)
            texts = [ev.text for topic, ev in check_log(runner.log) if topic == "events" and ev.kind == "link"]
            # the runner's own figure: the telemetry's age when it declared the link lost ("no telemetry for X s")
            ages = [float(m.group(1)) for t in texts if (m := LOST_RE.match(t))]
            out[kind] = {"detection_by_runner": _summary(ages, DETECTION_TARGET_S),
                         "detection_seen_by_client": _summary(detect, DETECTION_TARGET_S),
                         "reconnect": _summary(reconnect),
                         "recoveries_logged": sum(t.startswith("link recovered after") for t in texts),
                         "exit_status": rc}
        except Exception as exc:  # one link's failure is its result; the other is still measured
            out[kind] = {"error": f"{exc.__class__.__name__}: {exc}", "detection": detect, "reconnect": reconnect,
                         "runner_output_tail": runner.text()[-2000:]}
        finally:
            runner.close()
            fc.close()
    return out


def _to_state(kind: str, state: str, fc: FarEnd, runner: RunnerProcess) -> None:
    wait_for(lambda: _link_state(runner).get("state") == "up", 90.0, "the link up", 0.2)
    if state == "flying":
        with runner.client() as c:
            c.upload_mission(HOVER_YAML, "yaml")
            c.start_mission()
        wait_for(lambda: (s := runner.status())["armed"] and -s["vehicle"]["pos_ned_m"][2] > 1.0, 90.0,
                 "the vehicle in the air", 0.2)
    elif state == "lost":
        fc.kill()
        wait_for(lambda: _link_state(runner).get("state") == "lost", 30.0, "the link lost", POLL_S)
    elif state == "reconnecting":
        fc.kill()
        fc.unplug()
        wait_for(lambda: _link_state(runner).get("transport_error"), 30.0, "the port's failure", POLL_S)


def sigterm_exit(args, work: Path) -> dict:
    """SIGTERM -> exit of `onboard run` per link and link state (module docstring)."""
    out: dict = {}
    cases = [(k, s) for k in LINKS for s in ("up", "flying", "lost", "reconnecting")
             if not (k == "mavlink" and s == "reconnecting")]
    for kind, state in cases:
        tmp = work / f"sigterm-{kind}-{state}"
        tmp.mkdir()
        fc = FarEnd(kind, device=tmp / "ttyFC") if kind == "uart" else FarEnd(kind)
        runner = RunnerProcess(fc.link, tmp)
        try:
            _to_state(kind, state, fc, runner)
            rc = runner.signal(signal.SIGTERM)
            try:
                finalised, n = True, len(check_log(runner.log))
            except (AssertionError, Warning, Exception) as exc:  # what is wrong with it is the result
                finalised, n = f"{exc.__class__.__name__}: {exc}", None
            out.setdefault(kind, {})[state] = {"exit_s": round(runner.exit_s, 3), "exit_status": rc,
                                               "log_finalised": finalised, "log_messages": n}
        except Exception as exc:
            out.setdefault(kind, {})[state] = {"error": f"{exc.__class__.__name__}: {exc}",
                                               "runner_output_tail": runner.text()[-2000:]}
        finally:
            runner.close()
            fc.close()
    exits = [c["exit_s"] for k in out.values() for c in k.values() if "exit_s" in c]
    out["all"] = {"max_exit_s": max(exits) if exits else None, "target_s": EXIT_TARGET_S,
                  "met": bool(exits) and max(exits) <= EXIT_TARGET_S
                  and all(c.get("exit_status") == 0 and c.get("log_finalised") is True
                          for k in out.values() if isinstance(k, dict) for c in k.values() if isinstance(c, dict)
                          and "exit_s" in c)}
    if "mavlink" in out:
        out["mavlink"]["reconnecting"] = "no such state: MAVSDK keeps its UDP port open (a silent FC is 'lost')"
    return out


def loader_fuzz(args, work: Path) -> dict:
    """Damaged files (tests/test_fuzz_loaders.py's ``mutate`` on its real seed files) through every loader:
    inputs tried, failures (another exception, or an error of several lines; target 0), and the slowest input."""
    import random
    import warnings

    from test_fuzz_loaders import LOADERS, check_input, mutate

    out = {}
    rng = random.Random(args.seed)
    for name, (_, _, seeds) in LOADERS.items():
        if not seeds:
            continue
        times, failures = [], []
        for _ in range(args.fuzz_inputs):
            data = mutate(rng.choice(seeds), rng)
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem = check_input(name, data, work)
            times.append(time.perf_counter() - t0)
            if problem is not None:
                failures.append(problem[:300])
        out[name] = {"inputs": len(times), "failures": len(failures), "examples": failures[:3],
                     "max_s": round(max(times), 4), "median_s": round(statistics.median(times), 5)}
    out["all"] = {"inputs": sum(v["inputs"] for v in out.values()),
                  "failures": sum(v["failures"] for v in out.values()), "target_failures": 0,
                  "max_s": max(v["max_s"] for v in out.values())}
    return out


def api_latency_under_upload(args, work: Path) -> dict:
    """`onboard run --sim` with 10 telemetry clients streaming at 20 Hz while one client sends 10 MB mission bodies
    over and over (each refused with 413 once 1 MiB has passed): the latency of other calls (GET /api/status,
    p50/p99/max; target p99 <= 100 ms) and how fast the vehicle clock ran against the wall clock meanwhile."""
    import asyncio
    import threading

    import httpx
    import websockets

    from apiproc import RunnerProcess as ApiRunner

    runner = ApiRunner(work, camera="none")
    stop = threading.Event()
    uploads, refused = [0], [0]
    body = b"# " + b"x" * (10 * 1024 * 1024) + b"\n"

    def upload() -> None:
        with httpx.Client(timeout=30.0) as c:
            while not stop.is_set():
                try:
                    r = c.put(runner.url + "/api/mission?format=yaml", content=body, headers=runner.auth)
                    refused[0] += r.status_code == 413
                except httpx.HTTPError:
                    refused[0] += 1  # the server closes the connection once it has refused the body
                uploads[0] += 1

    async def clients(n: int) -> int:
        ws_url = runner.url.replace("http", "ws") + "/api/telemetry?rate_hz=20"
        frames = [0]

        async def one() -> None:
            async with websockets.connect(ws_url, additional_headers=runner.auth, max_size=None) as ws:
                while not stop.is_set():
                    await asyncio.wait_for(ws.recv(), 5.0)
                    frames[0] += 1

        tasks = [asyncio.create_task(one()) for _ in range(n)]
        while not stop.is_set():
            await asyncio.sleep(0.1)
        await asyncio.gather(*tasks, return_exceptions=True)
        return frames[0]

    streamed: list[int] = []
    threads = [threading.Thread(target=upload, daemon=True),
               threading.Thread(target=lambda: streamed.append(asyncio.run(clients(10))), daemon=True)]
    lat = []
    try:
        with httpx.Client(timeout=10.0, headers=runner.auth) as c:
            t0_vehicle, t0_wall = c.get(runner.url + "/api/status").json()["t_s"], time.monotonic()
            for th in threads:
                th.start()
            time.sleep(1.0)  # the uploads and streams under way
            for _ in range(args.latency_calls):
                t = time.perf_counter()
                c.get(runner.url + "/api/status").raise_for_status()
                lat.append(time.perf_counter() - t)
                time.sleep(0.02)
            t1_vehicle, t1_wall = c.get(runner.url + "/api/status").json()["t_s"], time.monotonic()
    finally:
        stop.set()
        for th in threads:
            th.join(10.0)
        runner.stop(timeout_s=30.0)
    ms = sorted(x * 1000.0 for x in lat)
    p99 = ms[min(len(ms) - 1, int(round(0.99 * (len(ms) - 1))))]
    return {"calls": len(ms), "p50_ms": round(statistics.median(ms), 2), "p99_ms": round(p99, 2),
            "max_ms": round(ms[-1], 2), "target_p99_ms": 100.0, "met": p99 <= 100.0,
            "uploads_10mb": uploads[0], "uploads_refused": refused[0], "stream_frames": sum(streamed),
            "vehicle_clock_rate": round((t1_vehicle - t0_vehicle) / (t1_wall - t0_wall), 3)}


def kill9_log_loss(args, work: Path) -> dict:
    """Flight lost from a log whose writer was killed with SIGKILL (scripts/bench_log_crash.py; target <= 1 s)."""
    from bench_log_crash import measure

    return measure(args.log_reps, 1, args.seed)


#: every measurement, by the name ``--only`` takes
MEASUREMENTS = {
    "link_loss": link_loss,
    "sigterm_exit": sigterm_exit,
    "loader_fuzz": loader_fuzz,
    "kill9_log_loss": kill9_log_loss,
    "api_latency_under_upload": api_latency_under_upload,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", action="append", choices=sorted(MEASUREMENTS), help="run only this measurement "
                    "(repeatable); default: all")
    ap.add_argument("--repeats", type=int, default=5, help="link_loss: kills per link (default 5)")
    ap.add_argument("--fuzz-inputs", type=int, default=300, help="loader_fuzz: damaged files per loader "
                    "(default 300)")
    ap.add_argument("--log-reps", type=int, default=3, help="kill9_log_loss: kills of the log writer (default 3; "
                    "plus one of `onboard run --sim`)")
    ap.add_argument("--latency-calls", type=int, default=300, help="api_latency_under_upload: status calls timed "
                    "(default 300)")
    ap.add_argument("--seed", type=int, default=1, help="loader_fuzz, kill9_log_loss: seed of the draws")
    args = ap.parse_args()
    for opt in ("repeats", "fuzz_inputs", "log_reps", "latency_calls"):
        if getattr(args, opt) < 1:
            ap.error(f"--{opt.replace('_', '-')} must be at least 1, got {getattr(args, opt)}")
    result: dict = {"load_avg_1_5_15": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory(prefix="bench_reliability-") as d:
        for name in args.only or list(MEASUREMENTS):
            t0 = time.monotonic()
            try:
                result[name] = MEASUREMENTS[name](args, Path(d))
            except Exception as exc:
                traceback.print_exc()
                result[name] = {"error": f"{exc.__class__.__name__}: {exc}"}
            print(f"{name}: done in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    result["load_avg_after"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
