"""Benchmark: the observer bank on simulated PX4 ULogs (issue 16), quad X and hexa X, at several log rates.

For each airframe: one nominal 40 s flight, fitted at each rate (`ftground.airframefit`), and FAILURES flights
with a motor failure (a random rotor at a random time 14..20 s, PX4's failure-injection command in the log),
each written as a ULog with PWM outputs at 250, 100 and 50 Hz (and 25, 10 Hz: what the bank can still do).
Every log is replayed with the fitted airframe file and with the layout file (geometry); reported per rate:
detection and identification latency (median, max, s), identification rate, false alarms per hour of nominal
airborne log (the stretch before each failure and the nominal flight), and the fit's error per quantity.

    nice -n 5 .venv/bin/python scripts/bench_fdi_replay.py [--failures 30] [--rates 250,100,50,25,10]

JSON on the last line.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fdi_replay_sim import simulate, true_effect_rad_s2, true_hover_output, write_sim_ulog  # noqa: E402

from ftground.airframefit import fit_airframe, write_fitted  # noqa: E402
from ftground.fdireplay import read_flight, replay  # noqa: E402
from onboard import params  # noqa: E402
from onboard.flight.airframe import load_multirotor  # noqa: E402


def _stats(values: list[float]) -> dict:
    v = [x for x in values if x is not None]
    if not v:
        return {"median_s": None, "max_s": None, "n": 0}
    return {"median_s": round(float(np.median(v)), 4), "max_s": round(float(np.max(v)), 4), "n": len(v)}


def fit_errors(fit, af) -> dict:
    true_e = true_effect_rad_s2(af)
    scale_rp = np.abs(true_e[:, :2]).max()
    scale_y = np.abs(true_e[:, 2]).max()
    return {"effect_roll_pitch_max_err_rel": round(float(np.abs(fit.effect_rad_s2[:, :2] - true_e[:, :2]).max()
                                                         / scale_rp), 4),
            "effect_yaw_max_err_rel": round(float(np.abs(fit.effect_rad_s2[:, 2] - true_e[:, 2]).max() / scale_y), 4),
            "time_constant_s": round(fit.tau_s, 5), "time_constant_true_s": af["motor_time_constant_s"],
            "time_constant_err_rel": round(fit.tau_s / af["motor_time_constant_s"] - 1.0, 4),
            "hover_output": None if fit.hover_output is None else round(fit.hover_output, 4),
            "hover_output_true": round(true_hover_output(af), 4),
            "hover_output_err": None if fit.hover_output is None else round(fit.hover_output - true_hover_output(af), 4),
            "warnings": fit.warnings}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--failures", type=int, default=30)
    ap.add_argument("--rates", default="250,100,50,25,10")
    ap.add_argument("--airframes", default="quad_x,hexa_x")
    args = ap.parse_args()
    rates = [int(r) for r in args.rates.split(",")]
    fdi = params.load("fdi")
    out: dict = {"failures_per_airframe": args.failures, "rates_hz": rates, "airframes": {}}
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in args.airframes.split(","):
            af = load_multirotor(ROOT / "onboard" / "params" / "airframes" / f"{name}.yaml")
            n = len(af["rotor_azimuth_deg"])
            nominal = simulate(af, seed=1000, duration_s=40.0)
            flights = []
            rng = np.random.default_rng(7)
            for i in range(args.failures):
                ft, fr = float(rng.uniform(14.0, 20.0)), int(rng.integers(1, n + 1))
                flights.append(simulate(af, seed=i, duration_s=ft + 1.5, fault_t_s=ft, fault_rotor=fr))
            per_rate = {}
            for rate in rates:
                nom_log = write_sim_ulog(tmp / f"{name}_nominal_{rate}.ulg", af, nominal, rate)
                nom_data = read_flight(nom_log, af)
                fit = fit_airframe(nom_data, af)
                fitted = load_multirotor(write_fitted(af, fit, tmp / f"{name}_fit_{rate}.yaml",
                                                      log_name=nom_log.name, pwm_range_us=(1000.0, 2000.0)))
                row: dict = {"fit": fit_errors(fit, af)}
                for model, frame in (("fitted", fitted), ("geometry", af)):
                    det, ide, correct, false_alarms, nominal_s = [], [], 0, 0, 0.0
                    r = replay(read_flight(nom_log, frame), frame, fdi)
                    false_alarms += r.summary()["false_alarms"]
                    nominal_s += r.airborne_s
                    for k, fl in enumerate(flights):
                        log = write_sim_ulog(tmp / f"{name}_{k}_{rate}.ulg", af, fl, rate)
                        res = replay(read_flight(log, frame), frame, fdi)
                        s = res.summary()
                        false_alarms += s["false_alarms"]
                        nominal_s += float(np.sum(res.t_s[np.isfinite(res.residuals[:, 0])] < fl.fault_t_s + 12.0)) \
                            / res.rate_hz  # airborne, bank running, before the failure (log clock = sim + 12 s)
                        det.append(s["detection_latency_s"])
                        ide.append(s["identification_latency_s"])
                        correct += bool(s["identified_correctly"])
                    row[model] = {"detection": _stats(det), "identification": _stats(ide),
                                  "identification_rate": round(correct / len(flights), 4),
                                  "detected_rate": round(sum(d is not None for d in det) / len(flights), 4),
                                  "false_alarms": false_alarms, "nominal_airborne_h": round(nominal_s / 3600, 4),
                                  "false_alarms_per_h": round(false_alarms / max(nominal_s / 3600, 1e-9), 2)}
                per_rate[str(rate)] = row
                print(f"{name} {rate} Hz: {json.dumps(row)}", flush=True)
            out["airframes"][name] = per_rate
    out["wall_s"] = round(time.perf_counter() - wall0, 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
