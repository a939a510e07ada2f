"""FDI on recorded flights (issue 16): ULogs written from the project's own simulated flights, replayed.

Bounds stated here (simulated logs, the simulator's gyro noise, the shipped fdi.yaml):
- a motor failure of a quadrotor or hexarotor log at 250 or 100 Hz is detected and identified (the right
  rotor) within 0.15 s (an octorotor's within 0.3 s), with no detection before it; at 50 Hz identified within 0.25 s, but the bank with the
  shipped thresholds (tuned at 250 Hz) also raises false detections at manoeuvres there
  (scripts/bench_fdi_replay.py measures how many), so a detection may already be open when the failure comes;
- no detection in a nominal log at 250 Hz or 100 Hz.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fdi_replay_sim import short_quad_flight, simulate, write_sim_ulog
from ftground.cli.main import app
from ftground.fdireplay import ReplayError, read_flight, replay
from ftground.fdireplay_ulog import UlogTopic, write_ulog
from onboard import params
from onboard.fdi.bank import FdiBank
from onboard.flight.airframe import load_airframe, load_multirotor
from onboard.params import ParamError

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = ROOT / "onboard" / "params" / "airframes"
FAULT_T_S = 9.0  # simulated time; the log's clock is 12 s ahead (PX4's time since boot)


@pytest.fixture(scope="module")
def quad():
    return load_multirotor(LAYOUTS / "quad_x.yaml")


@pytest.fixture(scope="module")
def quad_flight(quad):
    return short_quad_flight(quad, FAULT_T_S, 3)


@pytest.fixture(scope="module")
def quad_logs(quad, quad_flight, tmp_path_factory):
    d = tmp_path_factory.mktemp("ulogs")
    return {rate: write_sim_ulog(d / f"quad_{rate}.ulg", quad, quad_flight, rate) for rate in (250, 50)}


# ---------------------------------------------------------------------------- the ULog writer

def test_written_ulog_reads_back_with_pyulog_and_survives_its_writer(tmp_path: Path) -> None:
    from pyulog import ULog

    t = np.arange(5, dtype=np.uint64) * 4000 + 1_000_000
    gyro = np.arange(15, dtype=np.float32).reshape(5, 3)
    write_ulog(tmp_path / "a.ulg", [UlogTopic("sensor_combined", [("float", "gyro_rad", 3)],
                                              {"timestamp": t, "gyro_rad": gyro})],
               params={"THR_MDL_FAC": 0.25, "CA_ROTOR_COUNT": 4}, info={"sys_name": "PX4"},
               messages=[(1_002_000, 4, "CMD_INJECT_FAILURE, motor 2 off")])
    u = ULog(str(tmp_path / "a.ulg"))
    assert not u.file_corruption
    d = u.get_dataset("sensor_combined").data
    assert d["timestamp"].tolist() == t.tolist()
    assert np.array_equal(d["gyro_rad[2]"], gyro[:, 2])
    assert u.initial_parameters["CA_ROTOR_COUNT"] == 4 and abs(u.initial_parameters["THR_MDL_FAC"] - 0.25) < 1e-6
    assert u.msg_info_dict["sys_name"] == "PX4" and u.logged_messages[0].message.endswith("motor 2 off")
    u.write_ulog(str(tmp_path / "b.ulg"))  # pyulog's own writer takes what it read and writes the same data
    again = ULog(str(tmp_path / "b.ulg")).get_dataset("sensor_combined").data
    assert np.array_equal(again["gyro_rad[1]"], gyro[:, 1])


# ---------------------------------------------------------------------------- airframe files of any layout

@pytest.mark.parametrize("name, n", [("quad_x", 4), ("quad_plus", 4), ("hexa_x", 6), ("octo_plus", 8),
                                     ("octo_coax", 8)])
def test_every_layout_loads_with_its_px4_motor_numbers(name: str, n: int) -> None:
    af = load_multirotor(LAYOUTS / f"{name}.yaml")
    assert len(af["rotor_azimuth_deg"]) == n
    assert sorted(af.sections["px4"]["motor_of_rotor"]) == list(range(1, n + 1))
    bank = FdiBank(af, params.load("fdi"))
    assert bank.residuals.shape == (n + 1,)


def test_flight_still_takes_only_the_hexarotor() -> None:
    with pytest.raises(ParamError, match="list of 6 numbers"):
        load_airframe(LAYOUTS / "quad_x.yaml", need_table=False)


def _edited(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = (LAYOUTS / f"{name}.yaml").read_text()
    assert old in text
    p = tmp_path / f"{name}_bad.yaml"
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize("old, new, words", [
    ("rotor_spin: {value: [1, 1, -1, -1]", "rotor_spin: {value: [1, 1, -1]", "the counts differ"),
    ("motor_of_rotor: [1, 2, 3, 4]", "motor_of_rotor: [1, 2, 2, 4]", "each of 1..4 once"),
    ("rotor_azimuth_deg: {value: [45.0, -135.0, -45.0, 135.0]", "rotor_azimuth_deg: {value: [45.0, 45.0, -45.0, 135.0]",
     "same place twice"),
    ("px4:\n", "px4:\n  pwm_min_us: 2000\n  pwm_max_us: 1000\n", "must be above"),
])
def test_bad_layout_files_are_refused_with_one_reason(tmp_path: Path, old: str, new: str, words: str) -> None:
    with pytest.raises(ParamError, match=words) as exc:
        load_multirotor(_edited(tmp_path, "quad_x", old, new))
    assert "\n" not in str(exc.value)


def test_a_coaxial_pair_needs_opposite_spins(tmp_path: Path) -> None:
    bad = _edited(tmp_path, "octo_coax", "rotor_spin: {value: [1, -1, 1, -1, 1, -1, 1, -1]",
                  "rotor_spin: {value: [1, -1, 1, -1, -1, 1, 1, -1]")
    with pytest.raises(ParamError, match="coaxial pair"):
        load_multirotor(bad)


def test_the_hexa_layout_file_runs_the_bank_as_the_flight_airframe_does() -> None:
    fdi = params.load("fdi")
    a = FdiBank(load_airframe(), fdi)
    b = FdiBank(load_multirotor(LAYOUTS / "hexa_x.yaml"), fdi)
    rng = np.random.default_rng(0)
    for k in range(300):
        g, f = rng.normal(0, 0.05, 3), 4.6 + rng.normal(0, 0.3, 6)
        a.step(k * 0.004, g, f, np.zeros(6), True, 5.0)
        b.step(k * 0.004, g, f, np.zeros(6), True, 5.0)
    assert np.array_equal(a.residuals, b.residuals)


# ---------------------------------------------------------------------------- replay

@pytest.mark.parametrize("rate, bound_s", [(250, 0.15), (50, 0.25)])
def test_replay_finds_the_injected_failure_and_nothing_before_it(quad, quad_logs, rate: int, bound_s: float) -> None:
    data = read_flight(quad_logs[rate], quad)
    assert [f.rotor for f in data.failures] == [3]  # from the log's VEHICLE_CMD_INJECT_FAILURE, motor 3
    assert math.isclose(data.failures[0].t_s, FAULT_T_S + 12.0, abs_tol=1e-5)
    s = replay(data, quad, params.load("fdi")).summary()
    assert s["rate_hz"] == pytest.approx(rate, rel=1e-3)
    assert 0.0 <= s["identification_latency_s"] <= bound_s
    assert s["identified_rotor"] == 3 and s["identified_correctly"]
    if rate == 250:
        assert 0.0 <= s["detection_latency_s"] <= bound_s
        assert s["false_alarms"] == 0 and s["withdrawn"] == 0


def test_a_given_failure_replaces_the_logs_own(quad, quad_logs) -> None:
    from ftground.fdireplay import KnownFailure

    data = read_flight(quad_logs[250], quad)
    s = replay(data, quad, params.load("fdi"), failure=KnownFailure(FAULT_T_S + 12.5, 1, "given")).summary()
    # the real failure came 0.5 s earlier: its detection is a false alarm for the failure given
    assert s["false_alarms"] >= 1 and s["failure"]["rotor"] == 1


def test_replay_cli_json_and_plot(quad_logs, tmp_path: Path) -> None:
    import json

    out = tmp_path / "r.png"
    res = CliRunner().invoke(app, ["fdi", "replay", str(quad_logs[250]), "--airframe", str(LAYOUTS / "quad_x.yaml"),
                                   "--json", "--plot", str(out)])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output.strip().splitlines()[-1])
    assert s["identified_rotor"] == 3 and s["identifications"][0]["px4_motor"] == 3
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _cli_error(*args: str) -> str:
    res = CliRunner().invoke(app, list(args))
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


def test_bad_logs_and_airframes_give_one_line(quad_logs, tmp_path: Path) -> None:
    quad_file = str(LAYOUTS / "quad_x.yaml")
    text = tmp_path / "notes.txt"
    text.write_text("not a log\n")
    assert "neither a PX4 ULog nor an MCAP" in _cli_error("fdi", "replay", str(text), "--airframe", quad_file)
    assert "no such log file" in _cli_error("fdi", "replay", str(tmp_path / "none.ulg"), "--airframe", quad_file)
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(quad_logs[250].read_bytes()[:300])  # inside the definitions
    assert "cut.ulg" in _cli_error("fdi", "replay", str(cut), "--airframe", quad_file)
    # a hexarotor airframe for a quadrotor's log
    assert "4 rotors" in _cli_error("fdi", "replay", str(quad_logs[250]), "--airframe", str(LAYOUTS / "hexa_x.yaml"))
    assert "rotor number" in _cli_error("fdi", "replay", str(quad_logs[250]), "--airframe", quad_file,
                                        "--fault-time", "20", "--fault-rotor", "5")
    assert "go together" in _cli_error("fdi", "replay", str(quad_logs[250]), "--airframe", quad_file,
                                       "--fault-time", "20")
    assert "too slow" in _cli_error("fdi", "replay", str(quad_logs[50]), "--airframe", quad_file, "--rate-hz", "2")


def test_a_log_without_motor_outputs_is_refused(quad, tmp_path: Path) -> None:
    t = np.arange(100, dtype=np.uint64) * 4000
    p = tmp_path / "gyro_only.ulg"
    write_ulog(p, [UlogTopic("sensor_combined", [("float", "gyro_rad", 3)],
                             {"timestamp": t, "gyro_rad": np.zeros((100, 3), np.float32)})],
               params={"CA_ROTOR_COUNT": 4})
    with pytest.raises(ReplayError, match="no motor outputs"):
        read_flight(p, quad)


def test_help_states_units() -> None:
    res = CliRunner().invoke(app, ["fdi", "replay", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    for unit in ("(s,", "rad/s", "Hz"):
        assert unit in res.output


# ---------------------------------------------------------------------------- slow: hexa, 100 Hz, every layout

@pytest.mark.slow
@pytest.mark.parametrize("name", ["hexa_x", "quad_x", "quad_plus", "octo_plus", "octo_coax"])
@pytest.mark.parametrize("rate, bound_s", [(250, 0.15), (100, 0.15), (50, 0.25)])
def test_every_layout_detects_and_identifies(name: str, rate: int, bound_s: float, tmp_path: Path) -> None:
    af = load_multirotor(LAYOUTS / f"{name}.yaml")
    n = len(af["rotor_azimuth_deg"])
    fdi = params.load("fdi")
    for seed, rotor in ((11, 1), (12, n)):
        rec = simulate(af, seed=seed, duration_s=20.0, fault_t_s=15.0, fault_rotor=rotor)
        s = replay(read_flight(write_sim_ulog(tmp_path / f"{seed}.ulg", af, rec, rate), af), af, fdi).summary()
        assert s["identified_rotor"] == rotor, s
        bound = bound_s * (2.0 if n == 8 else 1.0)  # an octorotor's rotor moves it less; a coaxial pair differs in yaw
        assert s["identification_latency_s"] <= bound, s
        if rate >= 100:
            assert s["detection_latency_s"] <= bound and s["false_alarms"] == 0, s


@pytest.mark.slow
def test_nominal_logs_raise_no_alarm(tmp_path: Path) -> None:
    fdi = params.load("fdi")
    for name in ("quad_x", "hexa_x"):
        af = load_multirotor(LAYOUTS / f"{name}.yaml")
        rec = simulate(af, seed=21, duration_s=40.0)
        for rate in (250, 100):
            s = replay(read_flight(write_sim_ulog(tmp_path / f"{name}{rate}.ulg", af, rec, rate), af), af,
                       fdi).summary()
            assert s["detections"] == [] and s["identifications"] == [], (name, rate, s)


@pytest.mark.slow
def test_replay_of_a_project_mcap_log(tmp_path: Path) -> None:
    from cliproc import ftground, last_json

    log = tmp_path / "f.mcap"
    proc = ftground("sim", "run", "fault-hover", "--seed", "1", "--duration-s", "25", "--log", str(log), cwd=tmp_path,
                    timeout=600)
    # a hover flight ends in "timeout" (it never lands), which `sim run` exits 1 for; the log is what counts
    assert proc.returncode in (0, 1) and log.stat().st_size > 0, proc.stderr[-500:]
    res = ftground("fdi", "replay", str(log), "--airframe", str(LAYOUTS / "hexa_x.yaml"), "--json", cwd=tmp_path)
    s = last_json(res)
    assert s["failure"] is not None and s["identified_correctly"], s


def test_struct_sizes_of_the_writer_match_pyulog() -> None:
    # the packed record of a topic is what pyulog expects: uint64 timestamp then the fields, no padding
    t = UlogTopic("x", [("float", "a", 3), ("uint8_t", "b", 0), ("double", "c", 0)],
                  {"timestamp": np.array([1], np.uint64), "a": np.ones((1, 3)), "b": np.array([7]), "c": np.array([2.5])})
    assert t.size == 8 + 12 + 1 + 8 and len(t.records()) == t.size
    assert struct.unpack("<Q3fBd", t.records()) == (1, 1.0, 1.0, 1.0, 7, 2.5)
