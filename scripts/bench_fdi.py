#!/usr/bin/env python3
"""FDI benchmark: latency, identification accuracy, recovery and false alarms (lockstep simulation).

- fault flights: `fault-hover` for every rotor 1..6 x N seeds, mean wind 3 m/s with
  30 % gusts, total loss at 15 s; detection and identification latency from the
  injection, altitude loss, horizontal drift and heading error after the fault;
- mission faults (reported, no target): the same loss at a random moment of the
  `waypoints` mission, in turns, climbs and at full speed;
- nominal flights: `hover` and `waypoints` alternately, mean wind 0..6 m/s with gusts,
  until at least an hour of simulated flight; every detection is a false alarm.

Runs on a local process pool, prints progress on stderr and, as its last line, one
JSON object. Targets (issue 3): detection + identification median <= 60 ms, max
<= 120 ms, 100 % correct identification, 0 false alarms, altitude loss <= 1.0 m,
horizontal drift <= 1.0 m, heading within 10 degrees.

    .venv/bin/python scripts/bench_fdi.py [--seeds 10] [--nominal-hours 1.0] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

WIND_FAULT_M_S = 3.0


def fault_flight(job: tuple[int, int]) -> dict:
    from onboard.sim.scenarios import FaultPlan, run_scenario

    rotor, seed = job
    r = run_scenario("fault-hover", seed=seed, wind_m_s=WIND_FAULT_M_S, faults=[FaultPlan(rotor=rotor, at_t_s=15.0)])
    a = r.extra["after_fault"]
    return {"rotor": rotor, "seed": seed, "outcome": r.outcome.value, **r.fdi,
            "altitude_loss_m": r.altitude_loss_m, "drift_m": a["max_horizontal_drift_m"],
            "heading_deg": a["max_heading_error_deg"], "sim_s": r.sim_duration_s}


def mission_fault_flight(job: tuple[int, int]) -> dict:
    """A rotor lost at a random moment of the waypoint mission (turns, climbs, full speed)."""
    from onboard.sim.scenarios import FaultPlan, run_scenario

    rotor, seed = job
    t_fault = float(np.random.default_rng(seed).uniform(10.0, 40.0))
    r = run_scenario("waypoints", seed=seed, wind_m_s=WIND_FAULT_M_S, faults=[FaultPlan(rotor=rotor, at_t_s=t_fault)])
    return {"rotor": rotor, "seed": seed, "t_fault_s": t_fault, "outcome": r.outcome.value, **r.fdi,
            "altitude_loss_m": r.altitude_loss_m, "path_error_m": r.max_position_error_after_fault_m,
            "waypoints_reached": r.waypoints_reached}


def nominal_flight(job: tuple[str, int, float]) -> dict:
    from onboard.sim.scenarios import run_scenario

    scenario, seed, wind = job
    r = run_scenario(scenario, seed=seed, wind_m_s=wind)
    return {"scenario": scenario, "seed": seed, "wind": wind, "outcome": r.outcome.value,
            "false_alarms": r.fdi["false_alarms"], "detected": r.fdi["detected_t_s"] is not None,
            "sim_s": r.sim_duration_s}


def _stats(x: list[float]) -> dict:
    a = np.array([v for v in x if v is not None], dtype=float)
    if a.size == 0:
        return {"median": None, "p95": None, "max": None, "n": 0}
    return {"median": round(float(np.median(a)), 4), "p95": round(float(np.percentile(a, 95)), 4),
            "max": round(float(a.max()), 4), "n": int(a.size)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds per rotor (default 10)")
    ap.add_argument("--nominal-hours", type=float, default=1.0, help="simulated hours of nominal flight")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    t0 = time.perf_counter()
    jobs = [(rotor, 1000 * rotor + s) for rotor in range(1, 7) for s in range(args.seeds)]
    # each nominal flight lasts about 28 s (hover) or 49 s (waypoints); plan enough for the hours asked
    n_nominal = int(np.ceil(args.nominal_hours * 3600.0 / 38.0)) + 2
    winds = [0.0, 2.0, 4.0, 6.0]
    nominal_jobs = [("hover" if i % 2 else "waypoints", 50000 + i, winds[i % len(winds)]) for i in range(n_nominal)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        faults = []
        for i, res in enumerate(pool.map(fault_flight, jobs, chunksize=2)):
            faults.append(res)
            if (i + 1) % 10 == 0:
                print(f"fault flights {i + 1}/{len(jobs)}", file=sys.stderr)
        mission_jobs = [(rotor, 2000 * rotor + s) for rotor in range(1, 7) for s in range(max(1, args.seeds // 2))]
        mission = list(pool.map(mission_fault_flight, mission_jobs, chunksize=2))
        print(f"mission fault flights {len(mission)}", file=sys.stderr)
        nominal = []
        for i, res in enumerate(pool.map(nominal_flight, nominal_jobs, chunksize=2)):
            nominal.append(res)
            if (i + 1) % 20 == 0:
                print(f"nominal flights {i + 1}/{len(nominal_jobs)}", file=sys.stderr)
    nominal_s = sum(r["sim_s"] for r in nominal)
    correct = sum(r["identified_rotor"] == r["rotor"] for r in faults)
    wrong = sum(r["identified_rotor"] not in (None, r["rotor"]) for r in faults)
    det = _stats([r["detection_latency_s"] for r in faults])
    ident = _stats([r["identification_latency_s"] for r in faults])
    alt = _stats([r["altitude_loss_m"] for r in faults])
    drift = _stats([r["drift_m"] for r in faults])
    heading = _stats([r["heading_deg"] for r in faults])
    false_alarms = sum(r["false_alarms"] for r in nominal + faults + mission)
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
        "mission_identification_latency_s": _stats([r["identification_latency_s"] for r in mission]),
        "mission_identification_accuracy": round(sum(r["identified_rotor"] == r["rotor"] for r in mission)
                                                 / len(mission), 4),
        "mission_altitude_loss_m": _stats([r["altitude_loss_m"] for r in mission]),
        "mission_path_error_after_fault_m": _stats([r["path_error_m"] for r in mission]),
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
