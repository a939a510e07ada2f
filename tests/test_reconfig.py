"""Reconfiguration table: torque margins, the tilt search, the stored table and the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import minimize
from typer.testing import CliRunner

from ftground.cli import analyze
from onboard import params
from onboard.flight import reconfig
from onboard.flight.geometry import FailureState, RotorGeometry
from onboard.params import ParamError

SHIPPED = params.DEFINITIONS["airframe"]


@pytest.fixture(scope="module")
def airframe() -> params.ParamSet:
    return params.load("airframe")


@pytest.fixture(scope="module")
def geometry(airframe) -> RotorGeometry:
    return RotorGeometry.from_airframe(airframe)


@pytest.fixture(scope="module")
def thrust(airframe) -> float:
    return airframe["mass_kg"] * reconfig.GRAVITY_M_S2


@pytest.fixture(scope="module")
def table(airframe) -> reconfig.ReconfigTable:
    return reconfig.compute_table_for_airframe(airframe)


def fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def lp_margin(geometry, state, thrust, n_dirs: int = 200) -> float:
    """min over unit u of the LP support function max u @ tau: the signed margin, hull-free."""

    def h(u: np.ndarray) -> float:
        u = np.asarray(u, float)
        value = reconfig.max_torque_along(geometry, state, thrust, u / np.linalg.norm(u))
        assert value is not None
        return value

    dirs = fibonacci_sphere(n_dirs)
    values = np.array([h(u) for u in dirs])
    best = float(values.min())
    res = minimize(h, dirs[int(np.argmin(values))], method="Nelder-Mead",
                   options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 400})
    return min(best, float(res.fun))


# ------------------------------------------------------------------------------ margins


def test_untilted_hexarotor_loses_margin_after_any_failure(geometry, thrust):
    assert reconfig.torque_margin(geometry, FailureState(), thrust) > 0.1
    for k in range(1, 7):
        assert reconfig.torque_margin(geometry, FailureState(k), thrust) <= 1e-9, k


def test_nominal_margin_is_the_yaw_bound(airframe, geometry, thrust):
    # |tau_z| = k_t |sum s_i f_i| <= k_t sum f_i = k_t T, reached by the three CCW rotors
    # at T/3 each (an equilateral triangle: no roll or pitch) when T/3 <= f_max. So the
    # ball radius is at most k_t T; the hull must find exactly that (roll/pitch arms d
    # are far longer than k_t, so those facets lie farther out).
    assert thrust / 3 <= airframe["max_thrust_n"]
    k_t = airframe["yaw_moment_coeff_m"]
    margin = reconfig.torque_margin(geometry, FailureState(), thrust)
    assert margin == pytest.approx(k_t * thrust, abs=1e-9)
    assert reconfig.yaw_authority(geometry, FailureState(), thrust) == pytest.approx(
        (-k_t * thrust, k_t * thrust), abs=1e-9)


def test_failed_ccw_rotor_loses_positive_yaw(airframe, geometry, thrust):
    # rotor 1 spins CCW (positive yaw reaction): without it and without tilt no pure
    # positive yaw is left, while the CW rotors still give -k_t T
    k_t = airframe["yaw_moment_coeff_m"]
    low, high = reconfig.yaw_authority(geometry, FailureState(1), thrust)
    assert high == pytest.approx(0.0, abs=1e-9)
    assert low == pytest.approx(-k_t * thrust, abs=1e-9)


@pytest.mark.parametrize("state", [  # the default run checks three kinds of state; the others are `-m slow`
    FailureState(),
    pytest.param(FailureState(1), marks=pytest.mark.slow),
    FailureState(1, 2, math.radians(4.84)),
    pytest.param(FailureState(3, 1, math.radians(20.0)), marks=pytest.mark.slow),
    FailureState(1, 3, math.radians(-30.0)),   # origin outside: negative margin
    pytest.param(FailureState(4, 2, math.radians(30.0)), marks=pytest.mark.slow),
], ids=["nominal", "fail1", "fail1-tilt2", "fail3-tilt1-20", "fail1-tilt3-neg30", "fail4-tilt2-30"])
def test_hull_margin_matches_lp_support_function(geometry, thrust, state):
    margin = reconfig.torque_margin(geometry, state, thrust)
    lp = lp_margin(geometry, state, thrust)
    # the LP solver's feasibility tolerance (1e-10) allows a hair beyond the true set
    assert margin <= lp + 1e-7
    assert margin == pytest.approx(lp, abs=1e-5)


def test_margin_of_simple_point_sets():
    cube = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T
    assert reconfig.signed_margin_of_points(cube) == pytest.approx(1.0)
    assert reconfig.signed_margin_of_points(cube * 0.5 + [1.5, 0.0, 0.0]) == pytest.approx(-1.0)
    assert reconfig.signed_margin_of_points(cube * 0.5 + 1.5) == pytest.approx(-math.sqrt(3.0))
    # flat sets have no interior: 0 if they contain the origin, else minus the distance
    square = cube[cube[:, 2] > 0] - [0.0, 0.0, 1.0]
    assert reconfig.signed_margin_of_points(square) == 0.0
    assert reconfig.signed_margin_of_points(square + [2.0, 0.0, 0.0]) == pytest.approx(-1.0, abs=1e-6)
    assert reconfig.signed_margin_of_points(np.zeros((0, 3))) == -math.inf


def test_zero_drag_torque_gives_flat_set(geometry, thrust):
    flat = RotorGeometry(geometry.azimuth_rad, geometry.arm_length_m, geometry.spin, 0.0,
                         geometry.max_thrust_n)
    # without drag torque the untilted vehicle has no yaw at all: a flat set through 0
    assert reconfig.torque_margin(flat, FailureState(), thrust) == 0.0
    # one tilted rotor gives yaw of one sign only (d sin(alpha) f >= 0): still no margin
    tilted = FailureState(1, 3, 0.2)
    assert reconfig.torque_margin(flat, tilted, thrust) == pytest.approx(0.0, abs=1e-9)
    assert reconfig.yaw_authority(flat, tilted, thrust)[0] == pytest.approx(0.0, abs=1e-9)


def test_hover_beyond_the_rotors_is_infeasible(geometry):
    too_much = 6 * geometry.max_thrust_n + 1.0
    assert reconfig.torque_margin(geometry, FailureState(), too_much) == -math.inf
    with pytest.raises(ValueError, match="hover thrust"):
        reconfig.compute_table(geometry, too_much, math.radians(45.0))


# ------------------------------------------------------------------------------ the search


def test_chosen_states_have_positive_margin(table, geometry, thrust):
    assert [e.failed_rotor for e in table.entries] == [1, 2, 3, 4, 5, 6]
    assert len(table.servo_rotors) == 2
    for e in table.entries:
        assert e.tilted_rotor in table.servo_rotors and e.tilted_rotor != e.failed_rotor
        assert abs(e.tilt_rad) <= table.tilt_max_rad + 1e-12
        assert e.margin_failed_untilted_n_m <= 1e-9
        assert e.margin_reconfigured_n_m > 0.05
        assert e.margin_reconfigured_n_m <= e.margin_nominal_n_m + 1e-9
        assert reconfig.torque_margin(geometry, e.state, thrust) == pytest.approx(
            e.margin_reconfigured_n_m, abs=1e-12)
    # two servo rotors, each serving three failures (Pose, Giribet & Mas 2020)
    served = [sum(e.tilted_rotor == s for e in table.entries) for s in table.servo_rotors]
    assert served == [3, 3]


def test_plateau_tilt_is_the_smallest_reaching_the_maximum(table, geometry, thrust):
    e = max(table.entries, key=lambda e: abs(e.tilt_rad))
    for factor in (1.05, 1.5):
        more = FailureState(e.failed_rotor, e.tilted_rotor, e.tilt_rad * factor)
        assert reconfig.torque_margin(geometry, more, thrust) <= e.margin_reconfigured_n_m + 1e-6
    less = FailureState(e.failed_rotor, e.tilted_rotor, e.tilt_rad * 0.95)
    assert reconfig.torque_margin(geometry, less, thrust) < e.margin_reconfigured_n_m - 1e-4


def test_no_other_servo_pair_does_better(table):
    best = {}
    for c in table.candidates:
        best[c.failed_rotor, c.tilted_rotor] = c.margin_n_m
    for a in range(1, 7):
        for b in range(a + 1, 7):
            worst = min(max(best[k, j] for j in (a, b) if j != k) for k in range(1, 7))
            assert worst <= table.worst_margin_n_m + 1e-9


def test_single_servo_cannot_cover_every_failure(geometry, thrust):
    one = reconfig.compute_table(geometry, thrust, math.radians(45.0), servo_count=1)
    assert len(one.servo_rotors) == 1
    servo = one.servo_rotors[0]
    assert one.entry(servo).tilted_rotor is None
    assert one.worst_margin_n_m <= 1e-9
    assert sum(e.margin_reconfigured_n_m > 0.05 for e in one.entries) >= 3


# ------------------------------------------------------------------------------ stored table


def test_stored_table_matches_the_computation(airframe, table, geometry, thrust):
    stored = reconfig.table_from_airframe(airframe)
    assert sorted(stored) == [1, 2, 3, 4, 5, 6]
    assert tuple(sorted(reconfig.servo_rotors_from_airframe(airframe))) == tuple(sorted(table.servo_rotors))
    for e in table.entries:
        s = stored[e.failed_rotor]
        assert s.failed_rotor == e.failed_rotor
        assert s.tilted_rotor == e.tilted_rotor
        assert math.degrees(s.tilt_rad) == pytest.approx(e.tilt_deg, abs=0.5)
        assert reconfig.torque_margin(geometry, s, thrust) > 0.0
    assert reconfig.compare_tables(reconfig.stored_table(airframe), table).matches


def _write_airframe(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(SHIPPED.read_text())
    edit(data)
    path = tmp_path / "airframe.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _row(data, failed: int) -> dict:
    return next(r for r in data["reconfiguration"]["table"] if r["failed_rotor"] == failed)


@pytest.mark.parametrize("edit, key", [
    (lambda d: d.pop("reconfiguration"), "reconfiguration"),
    (lambda d: d["reconfiguration"].pop("servo_rotors"), "reconfiguration.servo_rotors"),
    (lambda d: d["reconfiguration"].update(servo_rotors=[1, 9]), "reconfiguration.servo_rotors[1]"),
    (lambda d: _row(d, 3).update(failed_rotor=7), "reconfiguration.table[2].failed_rotor"),
    (lambda d: _row(d, 3).update(failed_rotor=1), "reconfiguration.table[2].failed_rotor"),
    (lambda d: d["reconfiguration"]["table"].pop(5), "reconfiguration.table"),
    (lambda d: _row(d, 3).update(tilted_rotor=4), "reconfiguration.table[2].tilted_rotor"),
    (lambda d: _row(d, 1).update(tilted_rotor=1), "reconfiguration.table[0].tilted_rotor"),
    (lambda d: _row(d, 4).update(tilt_deg=60.0), "reconfiguration.table[3].tilt_deg"),
    (lambda d: _row(d, 4).update(tilt_deg="steep"), "reconfiguration.table[3].tilt_deg"),
    (lambda d: _row(d, 4).pop("tilt_deg"), "reconfiguration.table[3].tilt_deg"),
], ids=["no-section", "no-servos", "servo-9", "failed-7", "failed-twice", "failed-missing",
        "tilted-not-servo", "tilted-is-failed", "tilt-too-far", "tilt-not-number", "no-tilt"])
def test_broken_section_is_rejected_naming_file_and_key(tmp_path, edit, key):
    path = _write_airframe(tmp_path, edit)
    airframe = params.load("airframe", path)
    with pytest.raises(ParamError) as err:
        reconfig.table_from_airframe(airframe)
    message = str(err.value)
    assert str(path) in message and key in message, message
    assert "\n" not in message


def test_tilt_limit_of_the_airframe_applies(tmp_path):
    path = _write_airframe(tmp_path, lambda d: d["params"]["tilt_servo_max_deg"].update(value=5.0))
    with pytest.raises(ParamError, match="tilt_servo_max_deg"):
        reconfig.table_from_airframe(params.load("airframe", path))


def test_table_yaml_round_trips(table, tmp_path):
    def replace(d):
        d["reconfiguration"] = yaml.safe_load(reconfig.table_yaml(table))["reconfiguration"]

    path = _write_airframe(tmp_path, replace)
    states = reconfig.table_from_airframe(params.load("airframe", path))
    for e in table.entries:
        assert states[e.failed_rotor].tilted_rotor == e.tilted_rotor
        assert states[e.failed_rotor].tilt_rad == pytest.approx(e.tilt_rad, abs=math.radians(0.01))


# ------------------------------------------------------------------------------ CLI

runner = CliRunner()


def test_cli_json(table):
    result = runner.invoke(analyze.app, ["allocation", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert len(out["entries"]) == 6
    assert out["servo_rotors"] == list(table.servo_rotors)
    assert out["stored_table"]["matches"] is True
    for e, row in zip(table.entries, out["entries"]):
        assert row["failed_rotor"] == e.failed_rotor
        assert row["tilted_rotor"] == e.tilted_rotor
        assert row["margin_reconfigured_n_m"] == pytest.approx(e.margin_reconfigured_n_m)
    assert "warning" not in result.output


def test_cli_warns_about_a_stale_table(tmp_path):
    path = _write_airframe(tmp_path, lambda d: _row(d, 3).update(tilt_deg=20.0))
    result = runner.invoke(analyze.app, ["allocation", "--airframe", str(path), "--json"])
    assert result.exit_code == 0, result.output
    assert "warning" in result.stderr and "rotor 3" in result.stderr
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert out["stored_table"]["matches"] is False


def test_cli_missing_file_is_one_line(tmp_path):
    missing = tmp_path / "nope.yaml"
    result = runner.invoke(analyze.app, ["allocation", "--airframe", str(missing)])
    assert result.exit_code != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0], result.output
    assert "Traceback" not in result.output


def test_cli_bad_param_file_is_one_line(tmp_path):
    path = _write_airframe(tmp_path, lambda d: d["params"]["mass_kg"].update(value=-1.0))
    result = runner.invoke(analyze.app, ["allocation", "--airframe", str(path)])
    assert result.exit_code != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "mass_kg" in lines[0] and str(path) in lines[0], result.output


def test_cli_help_explains_units():
    result = runner.invoke(analyze.app, ["allocation", "--help"])
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for unit in ("deg", "N m", "9.80665"):
        assert unit in text
