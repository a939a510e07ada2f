#!/usr/bin/env python3
"""Precision-landing benchmark: landing error by wind, and recovery from rotor failures during the landing.

- `mission-land` over N seeds in each of wind 0, 3 and 6 m/s (30 % gusts), mild camera
  degradation: landing error (horizontal distance of the first touchdown from the pad
  centre), success (landed without a crash), touchdown speed;
- `fault-landing`: a total rotor loss when descending through 1, 2, 3, 4 and 6 m, M seeds
  per height, rotors 1..6 in turn, 3 m/s wind: recovery (landed on the pad, within half
  its size), crash rate, landing error; and the lowest height from which every run recovered.

Runs on a local process pool, prints progress on stderr and, as its last line, one JSON
object. Targets (issue 6): landing error median <= 2 cm and p95 <= 4 cm at 3 m/s, 100 %
success without faults, and every run with a failure from 3 m or higher lands on the pad.

    .venv/bin/python scripts/bench_landing.py [--seeds 20] [--fault-seeds 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

FAULT_HEIGHTS_M = (1.0, 2.0, 3.0, 4.0, 6.0)
WINDS_M_S = (0.0, 3.0, 6.0)
PAD_HALF_M = 0.4


def landing_flight(job: tuple[float, int]) -> dict:
    from onboard.sim.scenarios import run_scenario

    wind, seed = job
    r = run_scenario("mission-land", seed=seed, wind_m_s=wind)
    return {"wind": wind, "seed": seed, "outcome": r.outcome.value, "error_m": r.landing_error_m,
            "touchdown_m_s": r.touchdown_speed_m_s, "time_to_land_s": (r.landing or {}).get("time_to_land_s"),
            "vision_fraction": (r.landing or {}).get("vision_fraction")}


def fault_flight(job: tuple[float, int, int]) -> dict:
    from onboard.sim.scenarios import FaultPlan, run_scenario

    height, rotor, seed = job
    r = run_scenario("fault-landing", seed=seed, wind_m_s=3.0, faults=[FaultPlan(rotor=rotor, below_alt_m=height)])
    L = r.landing or {}
    return {"height": height, "rotor": rotor, "seed": seed, "outcome": r.outcome.value, "error_m": r.landing_error_m,
            "crash": r.outcome.value == "crashed", "identified": (r.fdi or {}).get("identified_rotor"),
            "aborts": L.get("aborts"), "restarts": L.get("restarts"), "crash_reason": r.crash_reason}


def _stats(x) -> dict:
    a = np.array([v for v in x if v is not None], dtype=float)
    if a.size == 0:
        return {"median": None, "p95": None, "max": None, "n": 0}
    return {"median": round(float(np.median(a)), 4), "p95": round(float(np.percentile(a, 95)), 4),
            "max": round(float(a.max()), 4), "n": int(a.size)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--fault-seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    t0 = time.perf_counter()
    jobs = [(w, 100 * int(w) + s) for w in WINDS_M_S for s in range(args.seeds)]
    fjobs = [(h, 1 + (s % 6), 7000 + 10 * int(h) + s) for h in FAULT_HEIGHTS_M for s in range(args.fault_seeds)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        land = []
        for i, r in enumerate(pool.map(landing_flight, jobs)):
            land.append(r)
            if (i + 1) % 10 == 0:
                print(f"landings {i + 1}/{len(jobs)}", file=sys.stderr)
        faults = []
        for i, r in enumerate(pool.map(fault_flight, fjobs)):
            faults.append(r)
            if (i + 1) % 10 == 0:
                print(f"fault landings {i + 1}/{len(fjobs)}", file=sys.stderr)
    by_wind = {}
    for w in WINDS_M_S:
        rs = [r for r in land if r["wind"] == w]
        ok = [r for r in rs if r["outcome"] == "landed"]
        by_wind[str(w)] = {"landing_error_m": _stats([r["error_m"] for r in ok]),
                           "success_rate": round(len(ok) / len(rs), 3),
                           "touchdown_speed_m_s": _stats([r["touchdown_m_s"] for r in ok]),
                           "time_to_land_s": _stats([r["time_to_land_s"] for r in ok]),
                           "vision_fraction": _stats([r["vision_fraction"] for r in ok])}
    by_height = {}
    all_recovered = []
    for h in FAULT_HEIGHTS_M:
        rs = [r for r in faults if r["height"] == h]
        rec = [r for r in rs if r["outcome"] == "landed" and r["error_m"] is not None and r["error_m"] <= PAD_HALF_M]
        by_height[str(h)] = {"runs": len(rs), "recovery_rate": round(len(rec) / len(rs), 3),
                             "crash_rate": round(sum(r["crash"] for r in rs) / len(rs), 3),
                             "landing_error_m": _stats([r["error_m"] for r in rec]),
                             "identified_rate": round(sum(r["identified"] == r["rotor"] for r in rs) / len(rs), 3),
                             "restarts": sum(r["restarts"] or 0 for r in rs),
                             "crash_reasons": sorted({r["crash_reason"] for r in rs if r["crash_reason"]})}
        if len(rec) == len(rs):
            all_recovered.append(h)
    lowest = None
    for h in sorted(FAULT_HEIGHTS_M):  # lowest height from which every run, at that height and above, recovered
        if all(by_height[str(g)]["recovery_rate"] == 1.0 for g in FAULT_HEIGHTS_M if g >= h):
            lowest = h
            break
    w3 = by_wind["3.0"]
    out = {
        "benchmark": "landing",
        "seeds_per_wind": args.seeds,
        "by_wind_m_s": by_wind,
        "fault_landing_by_height_m": by_height,
        "lowest_height_all_recovered_m": lowest,
        "targets": {"error_median_3ms_m": 0.02, "error_p95_3ms_m": 0.04, "success_no_fault": 1.0,
                    "recovery_from_3m": 1.0},
        "meets_targets": bool(w3["landing_error_m"]["median"] is not None and w3["landing_error_m"]["median"] <= 0.02
                              and w3["landing_error_m"]["p95"] <= 0.04
                              and all(v["success_rate"] == 1.0 for v in by_wind.values())
                              and all(by_height[str(h)]["recovery_rate"] == 1.0 for h in FAULT_HEIGHTS_M if h >= 3)),
        "workers": args.workers,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
