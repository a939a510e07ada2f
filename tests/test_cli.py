"""The `ftground` command line, run as real processes (the installed console script).

One short real flight (`sim run hover --duration-s 3 --json --log FILE`) serves the
report and the log tests; every other command fails or prints before any flight.
"""

from __future__ import annotations

import json
import math
import subprocess
import warnings
from pathlib import Path

import pytest

from onboard import params
from onboard.log import IncompleteLogWarning, read_log

from cliproc import ftground, one_error_line

FLIGHT_S = 3.0
REPORT_FIELDS = ("scenario", "seed", "outcome", "landing_error_m", "touchdown_speed_m_s", "max_tilt_deg",
                 "max_position_error_m", "sim_duration_s", "wall_s", "realtime_factor")


# --------------------------------------------------------------------------- help and list

@pytest.mark.parametrize("args, words", [
    pytest.param(["--help"], ["sim", "analyze"], id="ftground"),
    pytest.param(["sim", "--help"], ["run", "list"], id="sim"),
    pytest.param(["sim", "run", "--help"],
                 ["--seed", "--wind-m-s", "--duration-s", "--airframe", "--log", "--json",
                  "m/s", "seconds", "Exit status: 0 landed, 1 any other outcome, 2 bad input"], id="sim run"),
])
def test_help(tmp_path: Path, args: list[str], words: list[str]) -> None:
    proc = ftground(*args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in proc.stdout, f"{word!r} not in the help of {args}"


@pytest.fixture(scope="module")
def scenario_names(tmp_path_factory) -> dict[str, str]:
    proc = ftground("sim", "list", "--json", cwd=tmp_path_factory.mktemp("list"))
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_sim_list_json(scenario_names: dict[str, str]) -> None:
    assert {"hover", "waypoints"} <= set(scenario_names)
    assert all(isinstance(d, str) and d for d in scenario_names.values())


# --------------------------------------------------------------------------- refused input

def test_unknown_scenario(tmp_path: Path, scenario_names: dict[str, str]) -> None:
    proc = ftground("sim", "run", "nosuch", cwd=tmp_path)
    assert proc.returncode == 2
    line = one_error_line(proc)
    assert "'nosuch'" in line
    assert f"(known: {', '.join(scenario_names)})" in line, line
    assert proc.stdout == ""


@pytest.mark.parametrize("args, option", [
    pytest.param(["--wind-m-s", "-1"], "--wind-m-s", id="negative wind"),
    pytest.param(["--wind-m-s", "31"], "--wind-m-s", id="wind over the sim file's range"),
    pytest.param(["--duration-s", "0"], "--duration-s", id="zero duration"),
    pytest.param(["--duration-s", "-5"], "--duration-s", id="negative duration"),
    pytest.param(["--duration-s", "abc"], "--duration-s", id="duration not a number"),
    pytest.param(["--duration-s", "nan"], "--duration-s", id="nan duration"),
    pytest.param(["--wind-m-s", "nan"], "--wind-m-s", id="nan wind"),
])
def test_bad_option_values_are_refused(tmp_path: Path, args: list[str], option: str) -> None:
    proc = ftground("sim", "run", "hover", *args, cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert option in proc.stderr
    assert proc.stdout == "", "no flight report for refused input"


def test_log_into_missing_folder(tmp_path: Path) -> None:
    folder = tmp_path / "nonexistent" / "dir"
    proc = ftground("sim", "run", "hover", "--log", str(folder / "x.mcap"), cwd=tmp_path)
    assert proc.returncode == 2
    line = one_error_line(proc)
    assert str(folder) in line and "does not exist" in line, line
    assert not (tmp_path / "nonexistent").exists()


def test_log_into_literal_nonexistent_folder(tmp_path: Path) -> None:
    assert not Path("/nonexistent").exists()
    proc = ftground("sim", "run", "hover", "--log", "/nonexistent/dir/x.mcap", cwd=tmp_path)
    assert proc.returncode == 2
    assert "/nonexistent/dir" in one_error_line(proc)


def test_log_onto_a_folder(tmp_path: Path) -> None:
    proc = ftground("sim", "run", "hover", "--duration-s", "0.1", "--log", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-300:])
    assert str(tmp_path) in one_error_line(proc)


# --------------------------------------------------------------------------- one real flight

@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    """`ftground sim run hover --duration-s 3 --json --log FILE` (the first run in a fresh
    checkout compiles the numba kernels, about a minute)."""
    folder = tmp_path_factory.mktemp("flight")
    log = folder / "hover.mcap"
    proc = ftground("sim", "run", "hover", "--duration-s", f"{FLIGHT_S:g}", "--json", "--log", str(log),
                    cwd=folder, timeout=300)
    return proc, log


def test_flight_report_json(flight) -> None:
    proc, _ = flight
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 1, (proc.returncode, proc.stderr)  # timeout is not `landed`
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    for field in REPORT_FIELDS:
        assert field in report, f"report lacks {field}"
    assert report["scenario"] == "hover"
    assert report["seed"] == 0
    assert report["outcome"] == "timeout"
    assert report["landing_error_m"] is None and report["touchdown_speed_m_s"] is None
    tick_s = 1.0 / params.load("sim")["runner_rate_hz"]
    assert abs(report["sim_duration_s"] - FLIGHT_S) <= tick_s + 1e-9, report["sim_duration_s"]
    for field in ("max_tilt_deg", "max_position_error_m", "wall_s", "realtime_factor"):
        assert isinstance(report[field], float) and math.isfinite(report[field]) and report[field] >= 0, field
    assert report["realtime_factor"] == pytest.approx(report["sim_duration_s"] / report["wall_s"])
    assert report["max_tilt_deg"] < 30.0, "a 3 s take-off stays near level"


def test_flight_log(flight) -> None:
    proc, log = flight
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert log.is_file() and log.stat().st_size > 0
    counts: dict[str, int] = {}
    truth_t: list[float] = []
    fc_t: list[float] = []
    reports = []
    with warnings.catch_warnings():
        warnings.simplefilter("error", IncompleteLogWarning)  # the writer was closed: a finalised file
        for topic, msg in read_log(log):
            counts[topic] = counts.get(topic, 0) + 1
            if topic == "truth/vehicle_state":
                truth_t.append(msg.t_s)
            elif topic == "fc/vehicle_state":
                fc_t.append(msg.t_s)
            elif topic == "report":
                reports.append(msg)
    assert {"truth/vehicle_state", "fc/vehicle_state"} <= set(counts), counts
    runner_hz = params.load("sim")["runner_rate_hz"]
    expected = round(FLIGHT_S * runner_hz)  # 150 at the shipped 50 Hz
    assert counts["truth/vehicle_state"] == expected, counts
    assert counts["fc/vehicle_state"] == expected, counts
    assert all(b > a for a, b in zip(truth_t, truth_t[1:])), "truth t_s must increase strictly"
    assert all(b > a for a, b in zip(fc_t, fc_t[1:])), "fc t_s must increase strictly"
    assert truth_t[0] == pytest.approx(1.0 / runner_hz)
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert truth_t[-1] == pytest.approx(report["sim_duration_s"])
    assert len(reports) == 1
    assert reports[0].scenario == "hover" and reports[0].sim_duration_s == report["sim_duration_s"]
