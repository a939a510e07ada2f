#!/usr/bin/env python3
"""Precision-landing benchmark: landing error by wind, and recovery from rotor failures during the landing.

Two campaign specs flown through the campaign path (the same flight and row as `ftground campaign run`,
the statistics of ``ftground.campaign.stats``), on a local process pool:

- ``campaigns/landing.yaml``: `mission-land` over N seeds (``--seeds``) in each of its winds (0, 3 and
  6 m/s, 30 % gusts), mild camera degradation: landing error (horizontal distance of the first touchdown
  from the pad centre), success (landed without a crash), touchdown speed. Each wind is flown as its own
  campaign of seed ``seed x wind`` (the benchmark's historical seeds 0.., 300.., 600..);
- ``campaigns/landing-faults.yaml``: `fault-landing`, a total rotor loss when descending through each of its
  heights (1, 2, 3, 4 and 6 m), M seeds per height (``--fault-seeds``), rotors 1..6 in turn, 3 m/s wind:
  recovery (landed on the pad, within half its size), crash rate, landing error; and the lowest height
  from which every run recovered. Each height is its own campaign of seed ``seed + 10 x height``.

Prints progress on stderr and, as its last line, one JSON object. Targets (issue 6): landing error median
<= 2 cm and p95 <= 4 cm at 3 m/s, 100 % success without faults, and every run with a failure from 3 m or
higher lands on the pad. ``--camera-mode model`` flies the measured camera model instead of rendering.

    .venv/bin/python scripts/bench_landing.py [--seeds 20] [--fault-seeds 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ftground.campaign import stats  # noqa: E402
from ftground.campaign.engine import fly_local  # noqa: E402
from ftground.campaign.spec import CAMERA_MODES, load_spec, parse_spec  # noqa: E402

LANDING_SPEC = ROOT / "campaigns" / "landing.yaml"
FAULT_SPEC = ROOT / "campaigns" / "landing-faults.yaml"


def _sub_spec(spec, axis: str, value, seed: int, repeats: int, camera_mode: str):
    """``spec`` with its grid axis ``axis`` fixed at ``value``, seeded ``seed``, ``repeats`` per grid point."""
    data = dict(spec.source)
    data["fixed"] = {**(data.get("fixed") or {}), axis: value}
    data["grid"] = {k: v for k, v in (data.get("grid") or {}).items() if k != axis}
    data.update(name=f"{spec.name}-{axis}-{value}", seed=seed, repeats=repeats, camera_mode=camera_mode)
    return parse_spec(data, spec.base_dir)


def _progress(what: str, total: int):
    def report(i: int, row: dict) -> None:
        if (i + 1) % 10 == 0 or i + 1 == total:
            print(f"{what} {i + 1}/{total}", file=sys.stderr)
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="landings per wind (default 20)")
    ap.add_argument("--fault-seeds", type=int, default=10, help="fault landings per failure height (default 10)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: the CPUs)")
    ap.add_argument("--camera-mode", choices=CAMERA_MODES, default="rendered",
                    help="rendered (every frame rendered and detected) or model (the measured camera model)")
    args = ap.parse_args()
    if args.seeds < 1 or args.fault_seeds < 1 or args.workers < 1:
        ap.error("--seeds, --fault-seeds and --workers must be at least 1")
    t0 = time.perf_counter()
    land_spec, fault_spec = load_spec(LANDING_SPEC), load_spec(FAULT_SPEC)
    winds = land_spec.grid["wind_m_s"]
    heights = fault_spec.grid["fault_below_m"]
    flights = []
    for w in winds:
        sub = _sub_spec(land_spec, "wind_m_s", w, land_spec.seed * int(w), args.seeds, args.camera_mode)
        flights += [sub.flight(i) for i in range(sub.n_flights)]
    fflights = []
    for h in heights:
        sub = _sub_spec(fault_spec, "fault_below_m", h, fault_spec.seed + 10 * int(h),
                        math.ceil(args.fault_seeds / len(fault_spec.grid["fault_rotor"])), args.camera_mode)
        fflights += [sub.flight(i) for i in range(args.fault_seeds)]  # rotor 1 + (i % 6)
    land = fly_local(flights, args.workers, _progress("landings", len(flights)))
    faults = fly_local(fflights, args.workers, _progress("fault landings", len(fflights)))
    errors = [r for r in land + faults if r["outcome"] == "error"]
    if errors:
        print(f"{len(errors)} flights raised; the first:\n{errors[0]['error']}", file=sys.stderr)
    by_wind = {}
    for w in winds:
        rs = [r for r in land if r["wind_m_s"] == w]
        ok = [r for r in rs if r["outcome"] == "landed"]
        by_wind[str(float(w))] = {"landing_error_m": stats.summary(r["landing_error_m"] for r in ok),
                                  "success_rate": round(len(ok) / len(rs), 3),
                                  "touchdown_speed_m_s": stats.summary(r["touchdown_speed_m_s"] for r in ok),
                                  "time_to_land_s": stats.summary(r["time_to_land_s"] for r in ok),
                                  "vision_fraction": stats.summary(r["vision_fraction"] for r in ok)}
    by_height = {}
    for h in heights:
        rs = [r for r in faults if r["fault_below_m"] == h]
        rec = [r for r in rs if r["on_pad"]]  # landed within half the pad's size of its centre
        by_height[str(float(h))] = {
            "runs": len(rs), "recovery_rate": round(len(rec) / len(rs), 3),
            "crash_rate": round(sum(bool(r["crashed"]) for r in rs) / len(rs), 3),
            "landing_error_m": stats.summary(r["landing_error_m"] for r in rec),
            "identified_rate": round(sum(r["identified_rotor"] == r["fault_rotor"] for r in rs) / len(rs), 3),
            "restarts": sum(r["restarts"] or 0 for r in rs),
            "crash_reasons": sorted({r["crash_reason"] for r in rs if r["crash_reason"]})}
    lowest = None
    for h in sorted(heights):  # lowest height from which every run, at that height and above, recovered
        if all(by_height[str(float(g))]["recovery_rate"] == 1.0 for g in heights if g >= h):
            lowest = float(h)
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
                              and all(by_height[str(float(h))]["recovery_rate"] == 1.0 for h in heights if h >= 3)),
        "workers": args.workers,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    if args.camera_mode != "rendered":
        out["camera_mode"] = args.camera_mode
    print(json.dumps(out))


if __name__ == "__main__":
    main()
