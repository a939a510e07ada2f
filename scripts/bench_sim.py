#!/usr/bin/env python3
"""Real-time factor of physics plus flight-controller model on one core (no camera, no logging).

The figure the target applies to is without the FDI bank (issue 2: physics plus
flight controller); the same flights with the bank at 250 Hz are reported beside it.

Flies the `waypoints` scenario (take-off to 10 m, a 20 m square at 5 m/s, landing),
with the hold after take-off stretched so that the flight lasts about 60 s of sim
time, several times with different seeds after one warm-up flight (which loads or
compiles the numba kernels). Prints progress on stderr and, as its last line, one
JSON object. Target (issue 2): at least 200 times real time.

    .venv/bin/python scripts/bench_sim.py [--runs 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time

TARGET = 200.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed flights (default 5)")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    t0 = time.perf_counter()
    from onboard.sim.scenarios import SCENARIOS, run_scenario

    scn = dataclasses.replace(SCENARIOS["waypoints"], hold_after_takeoff_s=12.0)
    warm = run_scenario(scn, seed=0, fdi_enabled=False)
    run_scenario(scn, seed=0)  # and the FDI kernels
    warm_s = time.perf_counter() - t0
    print(f"warm-up (import, kernel load/compile, one flight): {warm_s:.1f} s", file=sys.stderr)
    rtf, sim_s, wall_s, rtf_fdi = [], [], [], []
    for seed in range(1, args.runs + 1):
        rtf_fdi.append(run_scenario(scn, seed=seed).realtime_factor)
        r = run_scenario(scn, seed=seed, fdi_enabled=False)
        if r.outcome.value != "landed":
            raise SystemExit(f"benchmark flight with seed {seed} did not land: {r.outcome.value}")
        rtf.append(r.realtime_factor)
        sim_s.append(r.sim_duration_s)
        wall_s.append(r.wall_s)
        print(f"seed {seed}: {r.sim_duration_s:.1f} s sim in {r.wall_s * 1e3:.0f} ms = {r.realtime_factor:.0f}x",
              file=sys.stderr)
    median = statistics.median(rtf)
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
        "with_fdi_realtime_factor_median": round(statistics.median(rtf_fdi), 1),
        "meets_target": median >= TARGET,
        "physics_rate_hz": warm.extra["physics_rate_hz"],
        "control_rate_hz": warm.extra["control_rate_hz"],
        "warmup_s": round(warm_s, 2),
        "one_core": hasattr(os, "sched_setaffinity"),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "python": platform.python_version(),
    }))


if __name__ == "__main__":
    main()
