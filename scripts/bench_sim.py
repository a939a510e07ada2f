#!/usr/bin/env python3
"""Real-time factor of physics plus flight-controller model on one core (no camera, no logging).

Flies the `waypoints` scenario (take-off to 10 m, a 20 m square at 5 m/s, landing),
with the hold after take-off stretched so that the flight lasts about 60 s of sim
time, several times with different seeds after one warm-up flight each way (which loads or
compiles the numba kernels): without the FDI bank (physics plus flight controller; target
at least 250 times real time, issue 18) and with the bank at 250 Hz, as campaigns fly
(target at least 120 times). ``--profile`` also profiles one flight each way (cProfile) and
reports where the time went: the compiled simulator kernel (with the bank: the compiled call that
also hands the bank each sample while nothing is detected, its observers' arithmetic included),
the FDI bank's own Python and calls, the flight core, the lockstep loop and the rest, as shares
of the profiled time (the profiler inflates the Python parts against the compiled ones). Prints
progress on stderr and, as its last line, one JSON object.

Why the figures come in two modes on a loaded machine (measured): the bench pins itself to one CPU,
so another busy process on that CPU takes a share of the wall clock (``cpu_share_of_wall``: the flight's thread
CPU time over its wall time, 0.3-0.8 then, 1.0 alone); and the machine itself runs slower at times, seen in the
thread CPU time of a fixed pure-Python loop timed before every flight (``probe_ms``: 62-68 ms in the fast mode,
up to 135 ms in the slow one, with the flights' CPU-time factors following it). Garbage collection is not it
(``gc_collections``: about one young collection per flight, under 2 ms), nor numba's dispatcher (the kernels are
called through their resolved overloads). Compare figures whose ``probe_ms`` and ``cpu_share_of_wall`` agree.

    nice -n 5 .venv/bin/python scripts/bench_sim.py [--runs 5] [--profile]
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import platform
import statistics
import sys
import time

TARGET = 250.0
TARGET_FDI = 120.0


def _probe_ms() -> float:
    """Thread CPU time (ms) of a fixed pure-Python loop: how fast the machine runs Python just now."""
    c0 = time.thread_time()
    x = 0
    for i in range(1_000_000):
        x += i
    return (time.thread_time() - c0) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed flights each way (default 5)")
    ap.add_argument("--profile", action="store_true", help="also profile one flight each way (cProfile)")
    args = ap.parse_args()
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    t0 = time.perf_counter()
    from onboard.sim.scenarios import SCENARIOS, run_scenario

    scn = dataclasses.replace(SCENARIOS["waypoints"], hold_after_takeoff_s=12.0)
    warm = run_scenario(scn, seed=0, fdi_enabled=False)
    run_scenario(scn, seed=0)  # and the FDI kernels
    warm_s = time.perf_counter() - t0
    print(f"warm-up (import, kernel load/compile, one flight): {warm_s:.1f} s", file=sys.stderr)
    rtf, sim_s, wall_s, rtf_fdi, cpu_rtf, cpu_rtf_fdi = [], [], [], [], [], []
    probes, shares, gcs = [], [], []
    for seed in range(1, args.runs + 1):
        probes.append(_probe_ms())
        g0 = sum(st["collections"] for st in gc.get_stats())
        c0 = time.thread_time()
        r = run_scenario(scn, seed=seed)
        cpu_rtf_fdi.append(r.sim_duration_s / (time.thread_time() - c0))
        shares.append((time.thread_time() - c0) / r.wall_s)
        gcs.append(sum(st["collections"] for st in gc.get_stats()) - g0)
        rtf_fdi.append(r.realtime_factor)
        print(f"seed {seed} with the bank: {r.sim_duration_s:.1f} s sim in {r.wall_s * 1e3:.0f} ms = "
              f"{r.realtime_factor:.0f}x", file=sys.stderr)
        probes.append(_probe_ms())
        c0 = time.thread_time()
        r = run_scenario(scn, seed=seed, fdi_enabled=False)
        cpu_rtf.append(r.sim_duration_s / (time.thread_time() - c0))
        shares.append((time.thread_time() - c0) / r.wall_s)
        if r.outcome.value != "landed":
            raise SystemExit(f"benchmark flight with seed {seed} did not land: {r.outcome.value}")
        rtf.append(r.realtime_factor)
        sim_s.append(r.sim_duration_s)
        wall_s.append(r.wall_s)
        print(f"seed {seed}: {r.sim_duration_s:.1f} s sim in {r.wall_s * 1e3:.0f} ms = {r.realtime_factor:.0f}x",
              file=sys.stderr)
    median = statistics.median(rtf)
    median_fdi = statistics.median(rtf_fdi)
    profile = {"without_bank": _profile(run_scenario, scn, False), "with_bank": _profile(run_scenario, scn, True)} \
        if args.profile else None
    print(json.dumps({
        "benchmark": "sim_realtime_factor",
        "scenario": "waypoints (hold after take-off 12 s)",
        "runs": args.runs,
        "sim_duration_s_mean": round(statistics.fmean(sim_s), 2),
        "wall_s_mean": round(statistics.fmean(wall_s), 4),
        "realtime_factor_median": round(median, 1),
        "realtime_factor_min": round(min(rtf), 1),
        "realtime_factor_max": round(max(rtf), 1),
        "target": TARGET,
        "meets_target": median >= TARGET,
        "with_fdi_realtime_factor_median": round(median_fdi, 1),
        "with_fdi_realtime_factor_min": round(min(rtf_fdi), 1),
        "with_fdi_realtime_factor_max": round(max(rtf_fdi), 1),
        "with_fdi_target": TARGET_FDI,
        "with_fdi_meets_target": median_fdi >= TARGET_FDI,
        # sim time per CPU second of the flight (this thread's CPU time): steadier than the wall clock on a
        # machine that other work loads
        "cpu_realtime_factor_median": round(statistics.median(cpu_rtf), 1),
        "with_fdi_cpu_realtime_factor_median": round(statistics.median(cpu_rtf_fdi), 1),
        "profile_shares": profile,
        # the two modes (module docstring): the machine's speed before each flight, and the CPU's share of the wall
        "probe_ms_min": round(min(probes), 1),
        "probe_ms_max": round(max(probes), 1),
        "cpu_share_of_wall_min": round(min(shares), 3),
        "gc_collections_max": max(gcs),
        "loadavg_1min": round(os.getloadavg()[0], 2),
        "physics_rate_hz": warm.extra["physics_rate_hz"],
        "control_rate_hz": warm.extra["control_rate_hz"],
        "warmup_s": round(warm_s, 2),
        "one_core": hasattr(os, "sched_setaffinity"),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "python": platform.python_version(),
    }))


#: where a profiled function's time goes: the first group whose test its file and name pass (the compiled call that
#: hands the bank its samples, ``advance_fdi_kernel``, holds the observers' arithmetic too: the profiler cannot
#: split it)
_GROUPS = (
    ("sim_kernel", lambda f, n: "advance_kernel" in n),
    ("sim_kernel_with_bank", lambda f, n: "advance_fdi_kernel" in n),
    ("fdi_bank", lambda f, n: "/onboard/fdi/" in f or "onboard.fdi." in n),  # its Python, its compiled calls
    ("flight_core", lambda f, n: "/onboard/core/" in f or "/onboard/landing/" in f),
    ("lockstep_loop", lambda f, n: "/onboard/sim/" in f),
)


def _profile(run_scenario, scn, fdi: bool) -> dict:
    """Shares (fractions of the profiled time) of one flight's own time by group (_GROUPS, else "other")."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    prof.enable()
    run_scenario(scn, seed=1, fdi_enabled=fdi)
    prof.disable()
    shares: dict[str, float] = {}
    total = 0.0
    for (filename, _line, name), (_cc, _nc, tottime, _ct, _callers) in pstats.Stats(prof).stats.items():
        group = next((g for g, test in _GROUPS if test(filename, name)), "other")
        shares[group] = shares.get(group, 0.0) + tottime
        total += tottime
    return {g: round(t / total, 3) for g, t in sorted(shares.items(), key=lambda kv: -kv[1])}


if __name__ == "__main__":
    main()
