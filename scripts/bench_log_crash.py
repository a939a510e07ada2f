"""What a flight log loses when its writer is killed with SIGKILL (issue 14, item 8; target <= 1 s of flight).

Two kinds of writer, each killed at a random moment (a random phase of its open chunk) a few times:

writer
    a process logging in real time with onboard.log.FlightLogWriter at the rates of `onboard run` (six state and
    command topics at 100 Hz, fdi/status at 250 Hz, and the Foxglove views the writer makes from them); after each
    write it puts its message count and the stamp into a shared page, which the kernel keeps after the kill, so
    the messages and the seconds of flight lost are exact.
runner
    `onboard run --sim --log` flying a take-off; its vehicle clock (t_s of GET /api/status) is read just before
    the kill, so the seconds lost are a lower bound by the few ms between the two; the messages lost are
    estimated from the log's own message rate.

Each killed log is then repaired (onboard.log.repair_log) and opened with the mcap library's indexed reader.
Prints one line per repetition and a JSON object as the last line.

    .venv/bin/python scripts/bench_log_crash.py [--reps 5] [--runner-reps 2] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import mmap
import os
import random
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from mcap.reader import make_reader  # noqa: E402

from cliproc import wait_for  # noqa: E402
from onboard.log import IncompleteLogWarning, log_summary, repair_log  # noqa: E402
from test_log_crash import flushed_until  # noqa: E402  (seconds of log time a file holds so far)

TARGET_S = 1.0

WRITER = textwrap.dedent(
    """
    import mmap, os, sys, time
    from onboard.log import FlightLogWriter
    from onboard.msgs import (AllocationStatus, FdiStatus, FlightMode, MotorCommands, MotorThrusts, VehicleState,
                              Wind)
    fd = os.open(sys.argv[2], os.O_RDWR)
    shared = mmap.mmap(fd, 16)
    w = FlightLogWriter(sys.argv[1], {"scenario": "bench kill -9"})
    t0 = time.monotonic()
    k = 0
    while True:
        t = k * 0.004  # 250 Hz ticks, logged in real time
        while time.monotonic() - t0 < t:
            time.sleep(0.0005)
        if k % 5 == 0 or k % 5 == 2:  # 100 Hz
            s = VehicleState(t, (0.1 * t, 0.0, -2.0), (0.1, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True,
                             FlightMode.POSITION, False)
            w.write("fc/vehicle_state", s)
            w.write("truth/vehicle_state", s)
            w.write("fc/motor_commands", MotorCommands(t, (5.0,) * 6, (0.0,) * 6))
            w.write("truth/motor_thrusts", MotorThrusts(t, (5.0,) * 6, (0.0,) * 6))
            w.write("fc/allocation_status", AllocationStatus(t, None, None, 0.0, (0.0, 0.0, 0.0, -30.0), (0.0,) * 4,
                                                             (False,) * 6))
            w.write("truth/wind", Wind(t, (0.0, 0.0, 0.0)))
        w.write("fdi/status", FdiStatus(t, False, None, None, (0.01,) * 7, (1.0,) * 7))
        shared[0:16] = w.message_count.to_bytes(8, "little") + round(t * 1e9).to_bytes(8, "little")
        k += 1
    """
)

MISSION = "frame: local\nitems:\n  - takeoff: {alt_m: 3}\n  - waypoint: {north_m: 2, east_m: 0, alt_m: 3, hold_s: 30}\n" \
          "  - land: {north_m: 2, east_m: 0}\n"


def check_repaired(log: Path, folder: Path) -> tuple[dict, bool]:
    """Summary of the cut log, and whether its repaired copy opens in mcap's indexed reader with the same count."""
    s = log_summary(log)
    out = folder / (log.stem + ".repaired.mcap")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteLogWarning)
        repair_log(log, out)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        n = sum(1 for _ in reader.iter_messages())
    return s, summary is not None and n == s["message_count"] == summary.statistics.message_count


def writer_rep(folder: Path, rng: random.Random) -> dict:
    log, shared = folder / "writer.mcap", folder / "writer.shared"
    shared.write_bytes(bytes(16))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(log), str(shared)], env=env, cwd=REPO)
    try:
        wait_for(lambda: proc.poll() is not None or flushed_until(log) >= 2.0, 120.0, "the writer's log to hold 2 s",
                 0.05)
        time.sleep(rng.uniform(0.0, 1.5))  # a random phase of the open chunk
    finally:
        proc.kill()
        proc.wait(timeout=30)
    if proc.returncode != -signal.SIGKILL:
        raise SystemExit(f"error: the writer exited with {proc.returncode} before it was killed")
    with open(shared, "rb") as f, mmap.mmap(f.fileno(), 16, access=mmap.ACCESS_READ) as m:
        written, last_ns = int.from_bytes(m[0:8], "little"), int.from_bytes(m[8:16], "little")
    s, indexed = check_repaired(log, folder)
    lost_s = last_ns / 1e9 - s["last_t_s"]
    return {"written": written, "recovered": s["message_count"], "lost_messages": written - s["message_count"],
            "flight_s": round(last_ns / 1e9, 3), "lost_s": round(lost_s, 3), "repaired_indexed": indexed}


def runner_rep(folder: Path, rng: random.Random) -> dict:
    import httpx

    sys.path.insert(0, str(REPO / "tests"))
    from cliproc import free_port

    log, state = folder / "runner.mcap", folder / "state"
    (folder / "mission.yaml").write_text(MISSION)
    port = free_port()
    onboard = str(Path(sys.executable).parent / "onboard")
    proc = subprocess.Popen([onboard, "run", "--sim", "--api", f"127.0.0.1:{port}", "--state-dir", str(state),
                             "--log", str(log), "--mission", str(folder / "mission.yaml"), "--start"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=folder)
    try:
        wait_for(lambda: proc.poll() is not None or flushed_until(log) >= 3.0, 180.0, "the runner's log to hold 3 s",
                 0.05)
        token = (state / "api_token").read_text().strip()
        time.sleep(rng.uniform(0.0, 1.5))
        st = httpx.get(f"http://127.0.0.1:{port}/api/status", headers={"Authorization": f"Bearer {token}"},
                       timeout=5.0).json()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    s, indexed = check_repaired(log, folder)
    lost_s = st["t_s"] - s["last_t_s"]
    rate = s["message_count"] / max(s["last_t_s"] - (s["first_t_s"] or 0.0), 1e-9)
    return {"recovered": s["message_count"], "flight_s": round(st["t_s"], 3), "lost_s": round(lost_s, 3),
            "lost_messages_est": round(rate * max(lost_s, 0.0)), "repaired_indexed": indexed}


def stats(reps: list[dict], key: str) -> dict:
    values = [r[key] for r in reps]
    return {"max": max(values), "mean": round(sum(values) / len(values), 3)} if values else {"max": None, "mean": None}


def measure(reps: int, runner_reps: int, seed: int) -> dict:
    """``reps`` kills of the real-time writer and ``runner_reps`` of `onboard run --sim`: what each lost."""
    rng = random.Random(seed)
    writer, runner = [], []
    with tempfile.TemporaryDirectory(prefix="bench_log_crash.") as tmp:
        for i in range(reps):
            (folder := Path(tmp) / f"writer{i}").mkdir()
            r = writer_rep(folder, rng)
            writer.append(r)
            print(f"writer {i + 1}: killed at {r['flight_s']} s, lost {r['lost_messages']} of {r['written']} "
                  f"messages, {r['lost_s']} s of flight; repaired log indexed: {r['repaired_indexed']}", flush=True)
        for i in range(runner_reps):
            (folder := Path(tmp) / f"runner{i}").mkdir()
            r = runner_rep(folder, rng)
            runner.append(r)
            print(f"onboard run {i + 1}: killed at {r['flight_s']} s, lost {r['lost_s']} s of flight (about "
                  f"{r['lost_messages_est']} messages); repaired log indexed: {r['repaired_indexed']}", flush=True)
    lost = [r["lost_s"] for r in writer + runner]
    result = {
        "bench": "log_crash",
        "target_lost_s": TARGET_S,
        "chunk_duration_s": 1.0,
        "writer": {"reps": len(writer), "lost_s": stats(writer, "lost_s"),
                   "lost_messages": stats(writer, "lost_messages"),
                   "messages_per_s": round(sum(r["written"] for r in writer) / max(sum(r["flight_s"] for r in writer),
                                                                                  1e-9), 1) if writer else None,
                   "runs": writer},
        "runner": {"reps": len(runner), "lost_s": stats(runner, "lost_s"),
                   "lost_messages_est": stats(runner, "lost_messages_est"), "runs": runner},
        "lost_s_max": max(lost),
        "repaired_indexed": all(r["repaired_indexed"] for r in writer + runner),
        "ok": max(lost) <= TARGET_S and all(r["repaired_indexed"] for r in writer + runner),
    }
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5, help="kills of the real-time writer (default 5)")
    ap.add_argument("--runner-reps", type=int, default=2, help="kills of `onboard run --sim` (default 2; 0: none)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the random kill moments")
    args = ap.parse_args()
    if args.reps < 0 or args.runner_reps < 0 or args.reps + args.runner_reps == 0:
        raise SystemExit("error: --reps and --runner-reps must be >= 0, and not both 0")
    print(json.dumps(measure(args.reps, args.runner_reps, args.seed)))


if __name__ == "__main__":
    main()
