"""Campaigns (issue 15): the spec file and its checks, the flight rows, the Parquet store and its resume, real Dask
clusters (a local one, and a `dask scheduler` with two `dask worker` processes, one of them killed mid-campaign),
kill -9 of `ftground campaign run` and going on, and the report's statistics."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cliproc import FTGROUND, free_port, ftground, last_json, wait_for
from ftground.campaign.spec import SpecError, load_spec, parse_spec, replay_command
from ftground.campaign.store import Store, StoreError

DASK = str(Path(sys.executable).parent / "dask")

#: the cheapest real flights: hover, cut at 2 s (a timeout row), so a campaign costs seconds
SHORT = """\
name: short-hover
scenario: hover
seed: 500
repeats: {repeats}
fixed:
  duration_s: 2.0
grid:
  wind_m_s: [0, 3]
random:
  gust_intensity: {{uniform: [0.0, 0.5]}}
"""


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


# ---------------------------------------------------------------------------------------------- the spec

def test_a_spec_expands_to_its_flights_in_a_stated_order(tmp_path):
    spec = load_spec(write(tmp_path / "s.yaml", """\
        name: heights
        scenario: fault-landing
        seed: 1000
        repeats: 3
        fixed: {camera_degradation: clean}
        grid:
          fault_rotor: [1, 2, 3, 4, 5, 6]
          fault_below_m: [0.5, 1, 2, 4, 8]
          wind_m_s: [0, 3, 6]
        random:
          pad_offset_n_m: {normal: [0.0, 0.1]}
          fault_kind: {choice: [loss]}
        """))
    assert spec.n_flights == 6 * 5 * 3 * 3 and spec.grid_points == 90
    f0, f1, f3, f90 = spec.flight(0), spec.flight(1), spec.flight(3), spec.flight(90)
    assert (f0["fault_rotor"], f0["fault_below_m"], f0["wind_m_s"]) == (1, 0.5, 0.0)
    assert f1["wind_m_s"] == 3.0 and f3["fault_below_m"] == 1.0  # the last axis varies fastest
    assert (f90["fault_rotor"], f90["fault_below_m"], f90["wind_m_s"]) == (1, 0.5, 0.0)  # repeat 1 of point 0
    seeds = [spec.flight(i)["seed"] for i in range(spec.n_flights)]
    assert seeds == list(range(1000, 1000 + spec.n_flights))
    # draws: per flight, the same every time, different between flights
    again = load_spec(tmp_path / "s.yaml")
    assert [spec.flight(i)["pad_offset_n_m"] for i in range(5)] == [again.flight(i)["pad_offset_n_m"] for i in range(5)]
    assert len({spec.flight(i)["pad_offset_n_m"] for i in range(20)}) == 20
    # the scenario's own fault, made explicit: a loss, on the way down
    assert f0["fault_kind"] == "loss" and f0["fault_at_s"] is None and f0["camera_degradation"] == "clean"


def test_the_scenario_default_fault_is_made_explicit_in_the_replay_command():
    spec = parse_spec({"name": "d", "scenario": "fault-hover", "seed": 3})
    f = spec.flight(0)
    assert (f["fault_rotor"], f["fault_at_s"], f["fault_below_m"]) == (1, 15.0, None)
    cmd = replay_command(f)
    assert cmd.startswith("ftground sim run fault-hover --seed 3 ") and "--fault-rotor 1" in cmd
    assert "--fault-at-s 15.0" in cmd and cmd.endswith("--log flight-000000.mcap")


BAD_SPECS = [
    ("name: x\nscenario: nope\n", "scenario 'nope' is not one of"),
    ("name: x\nscenario: hover\ngrid: {wind_m_s: [0, 40]}\n", "flight 1 (wind_m_s=40)"),
    ("name: x\nscenario: fault-hover\ngrid: {fault_rotor: [1, 7]}\n", "fault_rotor"),
    ("name: x\nscenario: hover\nfixed: {wnd_m_s: 3}\n", "fixed.wnd_m_s: unknown parameter"),
    ("name: x\nscenario: hover\nfixed: {wind_m_s: 3}\ngrid: {wind_m_s: [1, 2]}\n", "wind_m_s is given in both"),
    ("name: x\nscenario: fault-hover\nfixed: {fault_kind: loe}\n", "needs a thrust factor"),
    ("name: x\nscenario: fault-hover\nfixed: {fault_at_s: 3, fault_below_m: 2}\n", "not both"),
    ("name: x\nscenario: hover\nfixed: {fault_below_m: 2}\n", "has no fault of its own"),
    ("name: x\nscenario: hover\nrandom: {wind_m_s: {uniform: [5, 1]}}\n", "above the high end"),
    ("name: x\nscenario: hover\nrepeats: 50\nrandom: {wind_m_s: {normal: [0, 3]}}\n", ": wind_m_s: "),  # < 0 m/s
    ("name: x\nscenario: hover\nrepeats: 0\n", "repeats must be"),
    ("name: x\nscenario: hover\ncamera_mode: fast\n", "camera_mode must be one of rendered, model"),
    ("name: x y\nscenario: hover\n", "name must be"),
    ("name: x\nscenario: hover\nfixed: {airframe: missing.yaml}\n", "airframe missing.yaml"),
    ("name: x\nscenario: hover\nfoo: 1\n", "unknown key 'foo'"),
    ("- a list\n", "a campaign spec is a mapping"),
    ("name: x\nscenario: [unclosed\n", "not valid YAML"),
]


@pytest.mark.parametrize("text,words", BAD_SPECS)
def test_a_bad_spec_is_one_line_naming_what_is_wrong(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SpecError) as exc:
        load_spec(path)
    assert words in str(exc.value) and "\n" not in str(exc.value) and str(path) in str(exc.value)


def test_validate_says_how_many_flights_and_refuses_a_bad_spec_with_exit_2(tmp_path):
    from typer.testing import CliRunner

    from ftground.cli.main import app

    good = write(tmp_path / "good.yaml", SHORT.format(repeats=3))
    runner = CliRunner()
    res = runner.invoke(app, ["campaign", "validate", str(good), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["flights"] == 6 and out["grid"] == {"wind_m_s": 2}
    assert out["first_replay"].startswith("ftground sim run hover --seed 500 --duration-s 2.0 --wind-m-s 0.0")
    bad = write(tmp_path / "bad.yaml", "name: x\nscenario: hover\ngrid: {wind_m_s: [0, 40]}\n")
    for args, words in ((["validate", str(bad)], "wind_m_s=40"),
                        (["run", str(bad), "--out", str(tmp_path / "o")], "wind_m_s=40"),
                        (["run", str(good), "--out", str(tmp_path / "o"), "--scheduler", "localhost:8786"],
                         "tcp://HOST:PORT"),
                        (["validate", str(tmp_path / "absent.yaml")], "absent.yaml"),
                        (["status", str(tmp_path)], "not a campaign folder"),
                        (["report", str(tmp_path)], "not a campaign folder")):
        res = runner.invoke(app, ["campaign", *args])
        assert res.exit_code == 2, (args, res.output)
        lines = [line for line in res.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], (args, res.stderr)
    assert not (tmp_path / "o" / "campaign.json").exists()


# ---------------------------------------------------------------------------------------------- one flight, its row

@pytest.mark.slow  # 20-40 s on the shared machine: a flight in-process, then `ftground sim run` as a process
def test_a_campaign_flight_is_the_flight_its_replay_command_flies(tmp_path):
    """The row of a flight and `ftground sim run` with its replay command give the same report."""
    from ftground.campaign.flight import fly

    spec = parse_spec({"name": "r", "scenario": "fault-hover", "seed": 77,
                       "fixed": {"duration_s": 2.5, "wind_m_s": 2.5, "fault_kind": "loe", "fault_factor": 0.3,
                                 "fault_at_s": 2.0},
                       "random": {"gust_intensity": {"uniform": [0.1, 0.6]}, "fault_rotor": {"integers": [1, 6]}}})
    f = spec.flight(0)
    row = fly(f)
    assert row["outcome"] == "timeout" and row["error"] is None and row["fault_t_s"] == pytest.approx(2.0)
    args = row["replay"].split()[1:]
    log_at = args.index("--log")
    args[log_at + 1] = str(tmp_path / "replay.mcap")
    proc = ftground(*args, "--json", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr  # not landed (cut at 2.5 s)
    rep = last_json(proc)
    assert (tmp_path / "replay.mcap").stat().st_size > 0
    assert rep["seed"] == 77 and rep["outcome"] == "timeout" and rep["fault"]["rotor"] == f["fault_rotor"]
    assert rep["fault"]["factor"] == pytest.approx(0.3)
    assert rep["max_tilt_deg"] == row["max_tilt_deg"] and rep["sim_duration_s"] == row["sim_duration_s"]
    assert rep["fdi"]["detection_latency_s"] == row["detection_latency_s"]
    assert rep["fdi"]["identified_rotor"] == row["identified_rotor"]


def test_a_flight_that_raises_is_an_error_row_with_its_traceback(tmp_path):
    from ftground.campaign.flight import fly

    import shutil

    from onboard.params import PARAMS_DIR

    af = tmp_path / "airframe.yaml"
    shutil.copy(PARAMS_DIR / "f550_hex.yaml", af)  # the shipped airframe, checked with the spec ...
    spec = parse_spec({"name": "e", "scenario": "hover", "fixed": {"airframe": str(af), "duration_s": 1.0}})
    f = spec.flight(0)
    af.write_text("params: [not, an, airframe]\n")  # ... and broken before the flight
    row = fly(f)
    assert row["outcome"] == "error" and "Traceback" in row["error"] and "airframe" in row["error"]
    assert row["replay"].startswith("ftground sim run hover")
    store = Store(tmp_path / "c")
    store.rows_dir.mkdir(parents=True)
    store.append([row])
    assert store.rows()[0]["error"] == row["error"]


# ---------------------------------------------------------------------------------------------- the store

def test_part_files_hold_the_rows_and_a_folder_refuses_another_spec(tmp_path):
    spec = parse_spec(json.loads(json.dumps({"name": "s", "scenario": "hover", "grid": {"wind_m_s": [0, 1, 2]}})))
    store = Store(tmp_path / "c")
    store.create_or_check(spec, "x", "0")
    rows = [dict(spec.flight(i), outcome="timeout", safe=False) for i in range(3)]
    store.append(rows[:2])
    store.append(rows[2:])
    assert [p.name for p in store.parts()] == ["part-000000.parquet", "part-000001.parquet"]
    assert store.done_ids() == {0, 1, 2}
    st = store.status()
    assert (st["done"], st["left"], st["duplicates"], st["complete"]) == (3, 0, 0, True)
    (store.rows_dir / ".part-000002.parquet.abc.tmp").write_bytes(b"half a file")  # a write cut by kill -9
    assert store.done_ids() == {0, 1, 2}
    other = parse_spec({"name": "s", "scenario": "hover", "grid": {"wind_m_s": [0, 1, 5]}})
    with pytest.raises(StoreError, match="another spec"):
        Store(tmp_path / "c").create_or_check(other, "x", "0")
    store.lock()
    try:
        with pytest.raises(StoreError, match="another `ftground campaign run`"):
            Store(tmp_path / "c").lock()
    finally:
        store.unlock()


# ---------------------------------------------------------------------------------------------- real Dask

def _rows(out: Path) -> list[dict]:
    return Store(out).rows()


@pytest.mark.slow  # about 40 s on the shared 2-core machine (a local cluster of 2 processes starting)
def test_a_campaign_on_a_local_cluster_writes_one_row_per_flight(tmp_path):
    spec = write(tmp_path / "s.yaml", SHORT.format(repeats=2))
    out = tmp_path / "out"
    proc = ftground("campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--json", cwd=tmp_path,
                    timeout=300)
    assert proc.returncode == 0, proc.stderr
    st = last_json(proc)
    assert (st["done"], st["left"], st["duplicates"]) == (4, 0, 0)
    rows = _rows(out)
    assert sorted(r["flight_id"] for r in rows) == [0, 1, 2, 3]
    assert {r["outcome"] for r in rows} == {"timeout"} and all(r["error"] is None for r in rows)
    assert len({r["worker"] for r in rows}) == 2  # both workers flew
    assert all(r["version"] and r["git"] is not None and r["replay"].startswith("ftground sim run hover") for r in rows)
    again = ftground("campaign", "run", str(spec), "--out", str(out), "--workers", "1", "--json", cwd=tmp_path)
    assert again.returncode == 0 and last_json(again)["done"] == 4 and len(Store(out).parts()) == 1  # nothing to fly


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


@pytest.mark.slow  # about 60 s: a scheduler, two workers, a dozen short flights
def test_a_campaign_through_a_scheduler_loses_no_flight_when_a_worker_is_killed(tmp_path):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_start([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                    tmp_path / "scheduler.log")]
    try:
        client = wait_for(lambda: _try_client(address), 60, "the scheduler")
        workers = [_start([DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                           "--name", f"w{k}"], tmp_path / f"worker{k}.log") for k in range(2)]
        procs += workers
        wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, 60, "two workers")
        by_name = {w["name"]: addr for addr, w in client.scheduler_info()["workers"].items()}
        spec = write(tmp_path / "s.yaml", SHORT.format(repeats=6))
        out = tmp_path / "out"
        camp = _start([FTGROUND, "campaign", "run", str(spec), "--out", str(out), "--scheduler", address, "--json",
                       "--batch-rows", "1"], tmp_path / "campaign.log")
        procs.append(camp)
        victim = by_name["w0"]
        # kill w0 while it flies a flight (-9: no goodbye to the scheduler)
        busy = wait_for(lambda: [k for k in client.processing().get(victim, ())] or None, 120, "w0 flying")
        workers[0].kill()
        workers[0].wait(timeout=10)
        assert camp.wait(timeout=240) == 0, (tmp_path / "campaign.log").read_text()[-3000:]
        rows = _rows(out)
        assert sorted(r["flight_id"] for r in rows) == list(range(12))  # none lost, none twice
        assert all(r["outcome"] == "timeout" and r["error"] is None for r in rows), [r["error"] for r in rows]
        survivor = by_name["w1"]
        killed_ids = {int(k.rsplit("-", 2)[1]) for k in busy}  # flight-NAME-ID-TOKEN
        assert killed_ids
        # the flights w0 was flying when it died were flown again by w1
        assert all(r["worker"] == survivor for r in rows if r["flight_id"] in killed_ids), (killed_ids, rows)
        client.close()
    finally:
        _stop(procs)


def _try_client(address: str):
    from dask.distributed import Client

    try:
        return Client(address, timeout="2s")
    except (OSError, TimeoutError):
        return None


@pytest.mark.slow  # about 60 s: a campaign killed with -9 half way and started again
def test_kill_9_of_the_campaign_and_a_restart_lose_no_flight_and_fly_none_twice(tmp_path):
    spec = write(tmp_path / "s.yaml", SHORT.format(repeats=5))  # 10 flights
    out = tmp_path / "out"
    args = [FTGROUND, "campaign", "run", str(spec), "--out", str(out), "--workers", "1", "--batch-rows", "1", "--json"]
    first = _start(args, tmp_path / "first.log")
    try:
        wait_for(lambda: len(Store(out).parts()) >= 2 if (out / "rows").is_dir() else False, 180, "two part files")
        os.kill(first.pid, signal.SIGKILL)  # `ftground campaign run` itself, no goodbye
        first.wait(timeout=10)
        os.killpg(first.pid, signal.SIGKILL)  # then its orphaned local workers (they write nothing)
    finally:
        _stop([first])
    before = Store(out).done_ids()
    assert 2 <= len(before) < 10, before
    second = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    rows = _rows(out)
    ids = [r["flight_id"] for r in rows]
    assert sorted(ids) == list(range(10))  # none lost, none twice
    assert json.loads(second.stdout.strip().splitlines()[-1])["duplicates"] == 0
    status = ftground("campaign", "status", str(out), "--json", cwd=tmp_path)
    assert last_json(status)["complete"] is True


# ---------------------------------------------------------------------------------------------- statistics, report

def test_binomial_intervals_and_the_lowest_safe_height():
    from ftground.campaign import stats

    p, lo, hi = stats.wilson(0, 10, 0.95)
    assert (p, lo) == (0.0, 0.0) and hi == pytest.approx(1.959964 ** 2 / (10 + 1.959964 ** 2), rel=1e-5)
    # the interval holds its estimate for every count (a plot's error bars are estimate minus bounds)
    for n in range(1, 60):
        for k in range(n + 1):
            p, lo, hi = stats.wilson(k, n, 0.95)
            assert lo <= p <= hi, (k, n, lo, p, hi)
    p, lo, hi = stats.wilson(5, 10, 0.95)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert stats.clopper_pearson(0, 10, 0.95)[2] == pytest.approx(1 - 0.025 ** 0.1)
    assert stats.upper_bound(0, 29, 0.95) == pytest.approx(1 - 0.05 ** (1 / 29))
    assert stats.flights_needed(0.1, 0.95) == 29  # 0.9^29 = 0.047 <= 0.05 < 0.9^28
    by_h = {0.5: (10, 30), 1.0: (1, 30), 2.0: (0, 30), 4.0: (0, 30), 8.0: (0, 29)}
    assert stats.lowest_safe_height(by_h, risk=0.1, confidence=0.95) == 2.0
    assert stats.lowest_safe_height({**by_h, 4.0: (3, 30)}, risk=0.1, confidence=0.95) == 8.0  # not safe above 2 m
    assert stats.lowest_safe_height({1.0: (0, 10)}, risk=0.1, confidence=0.95) is None  # too few flights to say
    with pytest.raises(ValueError):
        stats.wilson(3, 2)


def test_the_report_states_probabilities_the_lowest_safe_height_and_replay_commands(tmp_path):
    from ftground.campaign.report import write_report

    spec = parse_spec({"name": "rep", "scenario": "fault-landing", "seed": 9, "repeats": 30,
                       "grid": {"fault_rotor": [2], "fault_below_m": [1.0, 3.0], "wind_m_s": [0, 6]}})
    store = Store(tmp_path / "c")
    store.create_or_check(spec, "x", "0")
    rows = []
    for i in range(spec.n_flights):
        f = spec.flight(i)
        crashed = f["fault_below_m"] == 1.0 and f["wind_m_s"] == 6.0 and i % 3 == 0  # 10 of 30 crash there
        rows.append(dict(f, outcome="crashed" if crashed else "landed", crashed=crashed, safe=not crashed,
                         on_pad=not crashed, landing_error_m=None if crashed else 0.01 + 0.001 * (i % 7),
                         crash_reason="rotor strike" if crashed else None, identified_correct=True, fault_t_s=30.0,
                         identification_latency_s=0.05, time_to_land_s=12.0, replay=replay_command(f),
                         version="0.1.0", git="abc"))
    store.append(rows)
    s = write_report(store, tmp_path / "report", worst=3)
    md = (tmp_path / "report" / "report.md").read_text()
    assert s["lowest_safe_height_m"]["2"] == {"0": 1.0, "6": 3.0}
    # with the figures that decide it: unsafe flights at that height and above, and the binding one-sided bound
    assert "| 2 | 1 m (0/60 unsafe, P <= 9.5%) | 3 m (0/30 unsafe, P <= 9.5%) |" in md
    # too few flights per cell to show the risk: the cell says from where none was unsafe, and the bound reached
    from ftground.campaign.report import _from_height, _lowest_cell
    by_h = {1.0: (1, 16), 2.0: (0, 16), 8.0: (0, 16)}
    assert _lowest_cell(None, _from_height(by_h, None, 0.95)) == "- (none unsafe from 2 m: 0/32 unsafe, P <= 17.1%)"
    assert _lowest_cell(None, _from_height({8.0: (2, 16)}, None, 0.95)) == "-"
    assert s["lowest_safe_height_detail"]["2"]["6"] == {"height_m": 3.0, "unsafe": 0, "flights": 30,
                                                        "upper_bound": round(1 - 0.05 ** (1 / 30), 4)}
    assert "| 6 | 10/30 [" in md and "rotor strike" in md and "camera mode: render" in md
    assert md.count("`ftground sim run fault-landing --seed") == 3
    for p in s["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parent.parent / "campaigns").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_shipped_campaign_spec_validates(path):
    spec = load_spec(path)
    assert spec.n_flights >= 1 and replay_command(spec.flight(spec.n_flights - 1)).startswith("ftground sim run ")
    if spec.name == "fault-landing-heights":  # the campaign: every rotor, 0.5-8 m, 0-6 m/s, >= 2000 flights
        assert spec.n_flights >= 2000 and spec.grid["fault_rotor"] == [1, 2, 3, 4, 5, 6]
        assert min(spec.grid["fault_below_m"]) == 0.5 and max(spec.grid["fault_below_m"]) == 8.0
        assert spec.grid["wind_m_s"] == [0.0, 3.0, 6.0]


@pytest.mark.slow  # about 9 s of CPU (18-42 s wall at load 15-20): over the default run's budget
def test_a_campaign_through_a_real_dask_scheduler_over_tcp_in_this_process(tmp_path):
    """The engine against a real Dask scheduler and two workers (threads of this process, talking TCP): every
    flight once, flown by both workers; the cheap variant of the slow multi-process tests."""
    from dask.distributed import LocalCluster

    from ftground.campaign import engine

    spec = parse_spec({"name": "tcp", "scenario": "hover", "seed": 9, "repeats": 2, "camera_mode": "model",
                       "fixed": {"duration_s": 0.2}, "grid": {"wind_m_s": [0.0, 2.0]}})
    store = Store(tmp_path / "out")
    store.create_or_check(spec, "tcp", "test")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        prog = engine.run(spec, store, scheduler=cluster.scheduler_address, batch_rows=2)
    rows = store.rows()
    assert prog.done == 4 and sorted(r["flight_id"] for r in rows) == list(range(4))
    assert {r["outcome"] for r in rows} == {"timeout"} and all(r["error"] is None for r in rows)
    assert all(r["camera_mode"] == "model" and "--camera-mode model --log" in r["replay"] for r in rows)
    assert len({r["worker"] for r in rows}) == 2 and len(store.parts()) == 2


@pytest.mark.slow  # 20-60 s on the shared machine: a model-mode fault landing in-process, then its replay
def test_a_fast_mode_fault_landing_is_the_flight_its_replay_command_flies(tmp_path):
    """camera_mode: model goes into the row, into the replay command (--camera-mode model), and the replay gives
    the same landing."""
    from ftground.campaign.flight import fly

    spec = parse_spec({"name": "m", "scenario": "pad-descent-fault", "seed": 31, "camera_mode": "model",
                       "fixed": {"wind_m_s": 2.0, "fault_rotor": 4, "fault_below_m": 3.0}})
    row = fly(spec.flight(0))
    assert row["camera_mode"] == "model" and "--camera-mode model" in row["replay"]
    assert row["outcome"] == "landed" and row["on_pad"] and row["vision_fraction"] > 0.3
    args = row["replay"].split()[1:]
    args[args.index("--log") + 1] = str(tmp_path / "replay.mcap")
    proc = ftground(*args, "--json", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rep = last_json(proc)
    assert rep["landing_error_m"] == row["landing_error_m"] and rep["sim_duration_s"] == row["sim_duration_s"]
    assert rep["landing"]["aborts"] == row["aborts"]


def test_the_campaign_scenario_fails_the_rotor_on_the_descent_onto_the_pad_and_lands_there():
    """pad-descent-fault (campaigns/fault-landing-heights.yaml): airborne above the pad, the landing from 10 m; a
    rotor failing at the campaign's highest height, 8 m, fails during that landing (not on a cruise leg), is
    identified, and the vehicle aborts, recovers and lands on the pad. About 3 s of CPU."""
    from ftground.campaign.flight import fly

    spec = load_spec(Path(__file__).resolve().parent.parent / "campaigns" / "fault-landing-heights.yaml")
    assert spec.fixed["scenario"] == "pad-descent-fault"
    f = next(spec.flight(i) for i in range(spec.grid_points) if spec.flight(i)["fault_below_m"] == 8.0
             and spec.flight(i)["wind_m_s"] == 3.0 and spec.flight(i)["fault_rotor"] == 5)
    row = fly(f)
    assert row["error"] is None and row["outcome"] == "landed" and row["on_pad"], row
    assert row["identified_rotor"] == 5 and row["identification_latency_s"] <= 0.1
    assert row["altitude_loss_m"] is None  # the fault came during the landing: the loss is not counted as one
    assert row["aborts"] >= 1 and row["restarts"] >= 1 and row["landing_error_m"] < 0.1
    assert row["fault_t_s"] > 3.0  # after the 3 s hover that starts it
    assert row["replay"].startswith("ftground sim run pad-descent-fault --seed ")


def test_parameter_files_are_parsed_once_and_no_caller_sees_another_callers_edits(tmp_path):
    """A campaign worker loads the same parameter files for every flight: parsed once, a copy for each load, and an
    edited file read again (whatever its modification time)."""
    from onboard import params

    a = params.load("airframe")
    a.values["mass_kg"] = 99.0
    b = params.load("airframe")
    assert b["mass_kg"] != 99.0 and b.values is not a.values
    path = tmp_path / "sim.yaml"
    text = params.DEFINITIONS["sim"].read_text()
    path.write_text(text)
    first = params.load("sim", path)
    assert first.path == path
    before = path.stat()
    edited = text.replace("wind_speed_m_s: {value: ", "wind_speed_m_s: {value: 1", 1)
    assert edited != text
    path.write_text(edited)
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns))  # the old times back: still read anew
    assert params.load("sim", path)["wind_speed_m_s"] != first["wind_speed_m_s"]
    path.write_text("params: {wind_speed_m_s: 3}")
    with pytest.raises(params.ParamError):
        params.load("sim", path)
