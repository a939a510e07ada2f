#!/usr/bin/env python3
"""FDI benchmark: latency, identification accuracy, recovery and false alarms (lockstep simulation).

Flown through the campaign path (the same flight and row as `ftground campaign run`, the statistics of
``ftground.campaign.stats``) on a local process pool:

- fault flights, ``campaigns/fdi.yaml``: `fault-hover` for every rotor 1..6 x N seeds, mean wind 3 m/s
  with 30 % gusts, total loss at 15 s (each rotor its own campaign of seed ``seed x rotor``, the
  benchmark's historical seeds); detection and identification latency from the injection, altitude loss,
  horizontal drift and heading error after the fault;
- mission faults (reported, no target): the same loss at a random moment of the `waypoints` mission, in
  turns, climbs and at full speed;
- nominal flights: `hover` and `waypoints` alternately, mean wind 0..6 m/s with gusts, until at least an
  hour of simulated flight; every detection is a false alarm.

Prints progress on stderr and, as its last line, one JSON object. Targets (issue 3): detection +
identification median <= 60 ms, max <= 120 ms, 100 % correct identification, 0 false alarms, altitude
loss <= 1.0 m, horizontal drift <= 1.0 m, heading within 10 degrees.

    .venv/bin/python scripts/bench_fdi.py [--seeds 10] [--nominal-hours 1.0] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ftground.campaign import stats  # noqa: E402
from ftground.campaign.engine import fly_local  # noqa: E402
from ftground.campaign.spec import load_spec, parse_spec, resolve  # noqa: E402

FDI_SPEC = ROOT / "campaigns" / "fdi.yaml"
WIND_FAULT_M_S = 3.0


def _rotor_spec(spec, rotor: int, repeats: int):
    data = dict(spec.source)
    data["fixed"] = {**(data.get("fixed") or {}), "fault_rotor": rotor}
    data["grid"] = {k: v for k, v in (data.get("grid") or {}).items() if k != "fault_rotor"}
    data.update(name=f"{spec.name}-rotor-{rotor}", seed=spec.seed * rotor, repeats=repeats)
    return parse_spec(data, spec.base_dir)


def _mission_flight(rotor: int, seed: int) -> dict:
    """A rotor lost at a random moment of the waypoint mission (turns, climbs, full speed)."""
    t_fault = float(np.random.default_rng(seed).uniform(10.0, 40.0))
    return resolve({"scenario": "waypoints", "seed": seed, "wind_m_s": WIND_FAULT_M_S, "fault_rotor": rotor,
                    "fault_at_s": t_fault})


def _progress(what: str, total: int, every: int):
    def report(i: int, row: dict) -> None:
        if (i + 1) % every == 0 or i + 1 == total:
            print(f"{what} {i + 1}/{total}", file=sys.stderr)
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds per rotor (default 10)")
    ap.add_argument("--nominal-hours", type=float, default=1.0, help="simulated hours of nominal flight")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    if args.seeds < 1 or args.workers < 1 or not args.nominal_hours >= 0:
        ap.error("--seeds and --workers must be at least 1 and --nominal-hours >= 0")
    t0 = time.perf_counter()
    spec = load_spec(FDI_SPEC)
    jobs = []
    for rotor in spec.grid["fault_rotor"]:
        sub = _rotor_spec(spec, rotor, args.seeds)
        jobs += [sub.flight(i) for i in range(sub.n_flights)]
    mission_jobs = [_mission_flight(rotor, 2000 * rotor + s) for rotor in range(1, 7)
                    for s in range(max(1, args.seeds // 2))]
    # each nominal flight lasts about 28 s (hover) or 49 s (waypoints); plan enough for the hours asked
    n_nominal = int(np.ceil(args.nominal_hours * 3600.0 / 38.0)) + 2
    winds = [0.0, 2.0, 4.0, 6.0]
    nominal_jobs = [resolve({"scenario": "hover" if i % 2 else "waypoints", "seed": 50000 + i,
                             "wind_m_s": winds[i % len(winds)]}) for i in range(n_nominal)]
    faults = fly_local(jobs, args.workers, _progress("fault flights", len(jobs), 10))
    mission = fly_local(mission_jobs, args.workers, _progress("mission fault flights", len(mission_jobs), 10))
    nominal = fly_local(nominal_jobs, args.workers, _progress("nominal flights", len(nominal_jobs), 20))
    errors = [r for r in faults + mission + nominal if r["outcome"] == "error"]
    if errors:
        print(f"{len(errors)} flights raised; the first:\n{errors[0]['error']}", file=sys.stderr)
    nominal_s = sum(r["sim_duration_s"] or 0.0 for r in nominal)
    correct = sum(r["identified_rotor"] == r["fault_rotor"] for r in faults)
    wrong = sum(r["identified_rotor"] not in (None, r["fault_rotor"]) for r in faults)
    det = stats.summary(r["detection_latency_s"] for r in faults)
    ident = stats.summary(r["identification_latency_s"] for r in faults)
    alt = stats.summary(r["altitude_loss_m"] for r in faults)
    drift = stats.summary(r["drift_m"] for r in faults)
    heading = stats.summary(r["heading_error_deg"] for r in faults)
    false_alarms = sum(r["false_alarms"] or 0 for r in nominal + faults + mission)
    out = {
        "benchmark": "fdi",
        "fault_flights": len(faults),
        "fault_wind_m_s": WIND_FAULT_M_S,
        "detection_latency_s": det,
        "identification_latency_s": ident,
        "identification_accuracy": round(correct / len(faults), 4),
        "misidentified": wrong,
        "unidentified": len(faults) - correct - wrong,
        "altitude_loss_m": alt,
        "horizontal_drift_m": drift,
        "heading_error_deg": heading,
        "fault_flights_landed": sum(r["outcome"] == "landed" for r in faults),
        "mission_fault_flights": len(mission),
        "mission_identification_latency_s": stats.summary(r["identification_latency_s"] for r in mission),
        "mission_identification_accuracy": round(sum(r["identified_rotor"] == r["fault_rotor"] for r in mission)
                                                 / len(mission), 4),
        "mission_altitude_loss_m": stats.summary(r["altitude_loss_m"] for r in mission),
        "mission_path_error_after_fault_m": stats.summary(r["max_position_error_after_fault_m"] for r in mission),
        "mission_landed": sum(r["outcome"] == "landed" for r in mission),
        "nominal_flights": len(nominal),
        "nominal_sim_hours": round(nominal_s / 3600.0, 3),
        "nominal_landed": sum(r["outcome"] == "landed" for r in nominal),
        "false_alarms": false_alarms,
        "targets": {"identification_median_s": 0.060, "identification_max_s": 0.120, "accuracy": 1.0,
                    "false_alarms": 0, "altitude_loss_max_m": 1.0, "drift_max_m": 1.0, "heading_max_deg": 10.0},
        "meets_targets": bool(ident["median"] is not None and ident["median"] <= 0.060 and ident["max"] <= 0.120
                              and correct == len(faults) and false_alarms == 0 and alt["max"] <= 1.0
                              and drift["max"] <= 1.0 and heading["max"] <= 10.0),
        "workers": args.workers,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
