#!/usr/bin/env python3
"""Do the two camera modes give the same landings? The same fault-landing flights flown rendered and modelled.

``--flights`` flights of `fault-landing` (a total loss of a random rotor when descending through 1-6 m, mean
wind 0-6 m/s, mild camera degradation; inputs drawn from the spec seed), each flown twice through the
campaign path: with every frame rendered and detected (``camera_mode: rendered``, the fidelity reference),
and with the measured camera model (``camera_mode: model``). Then, with ``ftground.campaign.stats``:

- landing error of the flights that landed: two-sample Kolmogorov-Smirnov and Mann-Whitney U tests
  (two-sided), and the difference of the medians against ``--tolerance-m`` (default 0.01 m);
- success (landed on the pad) and crash rates: Fisher's exact test, and McNemar's exact test on the pairs.

The modes agree when no test rejects at ``--alpha`` and the median difference is within the tolerance. With
few flights the tests have little power: say N with the verdict. Progress on stderr; one JSON object last.

    .venv/bin/python scripts/compare_camera_modes.py [--flights 12] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ftground.campaign import stats  # noqa: E402
from ftground.campaign.engine import fly_local  # noqa: E402
from ftground.campaign.spec import parse_spec  # noqa: E402


def spec(flights: int, mode: str, seed: int):
    return parse_spec({"name": f"compare-{mode}", "scenario": "fault-landing", "seed": seed, "repeats": flights,
                       "camera_mode": mode, "fixed": {"fault_kind": "loss", "camera_degradation": "mild"},
                       "random": {"fault_rotor": {"integers": [1, 6]}, "fault_below_m": {"uniform": [1.0, 6.0]},
                                  "wind_m_s": {"uniform": [0.0, 6.0]}}})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=12, help="paired flights (default 12)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: the CPUs)")
    ap.add_argument("--seed", type=int, default=880000, help="the spec seed of the flights' inputs")
    ap.add_argument("--tolerance-m", type=float, default=0.01,
                    help="largest difference of the median landing errors still called the same (m, default 0.01)")
    ap.add_argument("--alpha", type=float, default=0.05, help="significance level of the tests (default 0.05)")
    args = ap.parse_args()
    if args.flights < 2 or args.workers < 1 or not args.tolerance_m >= 0 or not 0 < args.alpha < 1:
        ap.error("--flights >= 2, --workers >= 1, --tolerance-m >= 0 and 0 < --alpha < 1")
    load = os.getloadavg()
    t0 = time.perf_counter()
    # both modes of a flight side by side in one pool: both fly the same code even while the tree changes
    sp = {mode: spec(args.flights, mode, args.seed) for mode in ("model", "rendered")}
    flights = [sp[mode].flight(i) for i in range(args.flights) for mode in ("model", "rendered")]
    done = fly_local(flights, args.workers, lambda i, r: print(f"{r['camera_mode']} {r['flight_id']}: "
                                                                f"{r['outcome']}", file=sys.stderr))
    rows = {mode: [r for r in done if r["camera_mode"] == mode] for mode in ("model", "rendered")}
    ren, mod = rows["rendered"], rows["model"]
    errors = [r for r in ren + mod if r["outcome"] == "error"]
    if errors:
        print(f"{len(errors)} flights raised; the first:\n{errors[0]['error']}", file=sys.stderr)
    err = stats.compare_samples([r["landing_error_m"] for r in ren if r["outcome"] == "landed"],
                                [r["landing_error_m"] for r in mod if r["outcome"] == "landed"],
                                args.tolerance_m, args.alpha)
    on_pad = stats.compare_rates([bool(r["on_pad"]) for r in ren], [bool(r["on_pad"]) for r in mod], paired=True,
                                 alpha=args.alpha)
    crash = stats.compare_rates([bool(r["crashed"]) for r in ren], [bool(r["crashed"]) for r in mod], paired=True,
                                alpha=args.alpha)
    out = {
        "benchmark": "camera_modes",
        "scenario": "fault-landing",
        "flights": args.flights,
        "pairs": [{"seed": a["seed"], "rotor": a["fault_rotor"], "below_m": round(a["fault_below_m"], 2),
                   "wind_m_s": round(a["wind_m_s"], 2), "rendered": [a["outcome"], a["landing_error_m"]],
                   "model": [b["outcome"], b["landing_error_m"]]} for a, b in zip(ren, mod)],
        "landing_error_m": err,
        "on_pad": on_pad,
        "crashed": crash,
        "same": bool(err["same"] is not False and on_pad["same"] and crash["same"]),
        "flight_wall_s_mean": {m: round(sum(r["wall_s"] for r in rows[m]) / args.flights, 2) for m in rows},
        "workers": args.workers,
        "load_average_at_start": [round(x, 2) for x in load],
        "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
        "total_wall_s": round(time.perf_counter() - t0, 1),
        "note": "landing errors (m) of the landed flights, first rendered then model; median_difference is model - "
                "rendered; 'same': no test rejects at alpha and the medians are within the tolerance",
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
