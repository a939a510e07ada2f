#!/usr/bin/env python3
"""Campaign engine benchmark: flights per hour, 1 -> 2 worker scaling, the engine's per-flight overhead, and the
resume check (kill -9 of `ftground campaign run` half way, run again, count).

- throughput: ``--flights`` flights of the campaign ``--spec`` (default ``campaigns/fault-landing-heights.yaml``:
  its scenario, fixed values and grid values, each flight's grid values drawn at random so that a few flights
  sample the whole grid; cut at ``--duration-s`` simulated seconds when given) in the fast camera mode
  (``camera_mode: model``) on a local Dask cluster of 1 and then 2 workers, and ``--rendered-flights`` of the same
  flights with every frame rendered (2 workers); flights per hour from the wall time of the flying (the cluster's
  start-up excluded, and reported), and the wall time the whole spec would take at the 2-worker rate;
- scaling efficiency: (flights/h with 2 workers) / (2 x flights/h with 1 worker);
- per-flight overhead: (workers x wall time - the flights' own wall time) / flights, with 1 worker;
- resume: `ftground campaign run` killed with -9 once half the flights are written, run again; flights lost
  (missing ids) and flown twice (ids written twice) must both be 0.

- profile (``--profile``): one fast-mode flight under cProfile, the functions that take the most time.

Prints progress on stderr and one JSON object as its last line. Targets (issue 15): >= 5,000 fault-landing
flights per hour on 2 cores in the fast camera mode, >= 85 % scaling from 1 to 2 workers, resume with 0 lost
and 0 duplicated.

    nice -n 5 .venv/bin/python scripts/bench_campaign.py [--spec campaigns/fault-landing-heights.yaml] [--flights 8]
        [--rendered-flights 2] [--duration-s S] [--profile] [--no-resume]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ftground.campaign import engine  # noqa: E402
from ftground.campaign.spec import SpecError, load_spec, parse_spec, replay_command  # noqa: E402
from ftground.campaign.store import Store  # noqa: E402


def _spec(args, name: str, mode: str = "model", flights: int | None = None):
    """The benchmark's campaign: the flights of ``--spec`` (its scenario, fixed values and camera mode), each grid
    axis drawn at random from the spec's own grid values (every cell equally likely, as the full campaign flies
    them), ``flights`` of them from seed 4242; ``mode`` replaces the spec's camera mode."""
    base = load_spec(args.spec).source
    fixed = dict(base.get("fixed") or {})
    if args.duration_s is not None:
        fixed["duration_s"] = args.duration_s
    rand = {k: {"choice": list(v)} for k, v in (base.get("grid") or {}).items()}
    rand.update(base.get("random") or {})
    data = {"name": name, "scenario": base["scenario"], "seed": 4242, "repeats": flights or args.flights,
            "fixed": fixed, "camera_mode": mode, "random": rand}
    return parse_spec(data), data


def _warm() -> None:
    """A worker's first flight pays for imports (the campaign row's modules, scipy among them), loading the compiled
    kernels and the camera model's tables: about a second once per worker, which a campaign of thousands of flights
    does not notice but 8 timed flights would. Pay it before timing, on the campaign's own path
    (:func:`ftground.campaign.flight.fly`): a short fast-mode flight of the fault-landing scenario with a fault
    identified, so that the fault handling and the landing loop have run too."""
    from ftground.campaign.flight import fly

    fly({"flight_id": -1, "scenario": "pad-descent-fault", "seed": 1, "duration_s": 6.0, "camera_mode": "model",
         "fault_rotor": 1, "fault_kind": "loss", "fault_at_s": 3.5})


def throughput(args, workers: int, tmp: Path, mode: str = "model", flights: int | None = None) -> dict:
    spec, _ = _spec(args, f"bench-{mode}-{workers}", mode, flights)
    store = Store(tmp / f"{mode}-w{workers}")
    store.create_or_check(spec, "bench", "bench")
    marks = {}

    def start(prog, client) -> None:
        # warm every worker (imports, compiled kernels loaded) so the timing is of flying, not of starting
        client.run(_warm)
        marks["t0"] = time.perf_counter()

    t_start = time.perf_counter()
    prog = engine.run(spec, store, workers=workers, batch_rows=10 ** 6, batch_s=1e9, on_start=start,
                      on_row=lambda r, p: print(f"{mode}, {workers} workers: {p.done}/{p.total}", file=sys.stderr))
    wall = time.perf_counter() - marks["t0"]
    rows = store.rows()
    flight_wall = sum(r["wall_s"] for r in rows)
    return {"camera_mode": mode, "workers": workers, "flights": len(rows), "wall_s": round(wall, 2),
            "cluster_start_s": round(marks["t0"] - t_start, 2),
            "flights_per_hour": round(3600.0 * len(rows) / wall, 1),
            "flight_wall_s_mean": round(flight_wall / len(rows), 3),
            "sim_s_mean": round(sum(r["sim_duration_s"] or 0.0 for r in rows) / len(rows), 1),
            "overhead_s_per_flight": round((workers * wall - flight_wall) / len(rows), 3),
            "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in {r["outcome"] for r in rows}}}


def resume_check(args, tmp: Path) -> dict:
    spec, data = _spec(args, "bench-resume")
    spec_path = tmp / "resume.yaml"
    spec_path.write_text(json.dumps(data))  # JSON is YAML
    out = tmp / "resume"
    cmd = [str(Path(sys.executable).parent / "ftground"), "campaign", "run", str(spec_path), "--out", str(out),
           "--workers", "2", "--batch-rows", "1", "--quiet", "--json"]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    half = spec.n_flights // 2
    t_end = time.monotonic() + 3600
    while time.monotonic() < t_end and first.poll() is None:
        if (out / "rows").is_dir() and len(Store(out).done_ids()) >= half:
            break
        time.sleep(0.2)
    killed_at = len(Store(out).done_ids()) if (out / "rows").is_dir() else 0
    if first.poll() is None:
        os.kill(first.pid, signal.SIGKILL)
    first.wait()
    try:
        os.killpg(first.pid, signal.SIGKILL)  # its orphaned local workers
    except ProcessLookupError:
        pass
    second = subprocess.run(cmd, capture_output=True, text=True)
    ids = Store(out).table(["flight_id"]).column("flight_id").to_pylist()
    return {"flights": spec.n_flights, "written_when_killed": killed_at, "second_run_rc": second.returncode,
            "lost": len(set(range(spec.n_flights)) - set(ids)), "duplicated": len(ids) - len(set(ids))}


def profile(args) -> dict:
    """One fast-mode flight of the benchmark's campaign under cProfile: where its time goes."""
    import cProfile
    import pstats

    from ftground.campaign.flight import run_kwargs
    from onboard.sim.scenarios import run_scenario

    _warm()
    spec, _ = _spec(args, "bench-profile", "model", 1)
    kw = run_kwargs(spec.flight(0))
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    report = run_scenario(**kw)
    prof.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(prof)
    total = sum(v[2] for v in st.stats.values())  # own time of every function

    def top(key: int, n: int = 15) -> list:
        items = sorted(st.stats.items(), key=lambda kv: kv[1][key], reverse=True)[:n]
        return [{"function": f"{Path(f).name}:{line}({name})", "own_s": round(v[2], 3), "cumulative_s": round(v[3], 3),
                 "calls": v[1]} for (f, line, name), v in items]

    return {"flight": replay_command(spec.flight(0)),
            "sim_s": report.sim_duration_s, "outcome": report.outcome.value, "wall_s": round(wall, 2),
            "profiled_own_s": round(total, 2), "by_own_time": top(2), "by_cumulative_time": top(3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "campaigns" / "fault-landing-heights.yaml"),
                    help="the campaign whose flights are timed (default: the 2016-flight fault-landing campaign)")
    ap.add_argument("--flights", type=int, default=8, help="fast-mode flights per measurement (default 8)")
    ap.add_argument("--rendered-flights", type=int, default=2,
                    help="flights with every frame rendered, on 2 workers (default 2; 0: skip)")
    ap.add_argument("--profile", action="store_true", help="profile one fast-mode flight (cProfile)")
    ap.add_argument("--duration-s", type=float, default=None, help="cut each flight at this sim time (s)")
    ap.add_argument("--no-resume", action="store_true", help="skip the kill -9 resume check")
    args = ap.parse_args()
    load = os.getloadavg()
    try:
        full = load_spec(args.spec)
        spec_scenario, spec_flights = full.source["scenario"], full.n_flights
    except (SpecError, OSError, KeyError) as exc:
        ap.exit(2, f"bench_campaign: {exc}\n")
    with tempfile.TemporaryDirectory(prefix="bench_campaign.") as d:
        tmp = Path(d)
        one = throughput(args, 1, tmp)
        two = throughput(args, 2, tmp)
        rendered = throughput(args, 2, tmp, "rendered", args.rendered_flights) if args.rendered_flights else None
        resume = None if args.no_resume else resume_check(args, tmp)
    prof = profile(args) if args.profile else None
    eff = two["flights_per_hour"] / (2.0 * one["flights_per_hour"])
    out = {
        "benchmark": "campaign",
        "spec": os.path.relpath(args.spec, ROOT),
        "scenario": spec_scenario,
        "command": " ".join(["scripts/bench_campaign.py"] + sys.argv[1:]),
        "duration_s": args.duration_s,
        "camera_mode": "model (one_worker, two_workers, resume); rendered (rendered_two_workers)",
        "cpu_count": os.cpu_count(),
        "load_average_at_start": [round(x, 2) for x in load],
        "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
        "one_worker": one,
        "two_workers": two,
        "rendered_two_workers": rendered,
        "fast_mode_flights_per_hour_2_workers": two["flights_per_hour"],
        "scaling_efficiency_1_to_2": round(eff, 3),
        "per_flight_overhead_s": one["overhead_s_per_flight"],
        "spec_flights": spec_flights,
        "spec_wall_h_estimate_2_workers": round(spec_flights / two["flights_per_hour"], 2),
        "resume": resume,
        "targets": {"fast_mode_flights_per_hour_2_cores": 5000, "scaling_efficiency": 0.85, "lost": 0,
                    "duplicated": 0},
        "meets_targets": None if resume is None else bool(two["flights_per_hour"] >= 5000 and eff >= 0.85
                                                          and resume["lost"] == 0 and resume["duplicated"] == 0),
        "profile": prof,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
