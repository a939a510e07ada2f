"""`ftground airframe fit` (issue 16): the bank's rotor model fitted from simulated PX4 logs.

Tolerances stated here (simulated 40 s nominal flights with position and yaw steps, 250 Hz, PWM outputs
through THR_MDL_FAC 0.3): each rotor's roll/pitch effect within 10 % of the largest true one, its yaw effect
within 50 % of the largest true one, the hover output within 0.01 of the PWM range, the output time constant
within -50 %..+10 % of the simulator's motor time constant (a log's outputs are samples held over a period
while the controller changes them faster, so the lag that explains the log is shorter than the motor's own).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fdi_replay_sim import short_quad_flight, simulate, true_effect_rad_s2, true_hover_output, write_sim_ulog
from ftground.airframefit import fit_airframe
from ftground.cli.main import app
from ftground.fdireplay import read_flight, replay
from onboard import params
from onboard.flight.airframe import fitted_model, load_multirotor
from onboard.params import ParamError

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = ROOT / "onboard" / "params" / "airframes"


@pytest.fixture(scope="module")
def quad():
    return load_multirotor(LAYOUTS / "quad_x.yaml")


def test_fit_cli_writes_a_file_the_replay_uses_and_warns_on_a_short_stretch(quad, tmp_path: Path) -> None:
    log = write_sim_ulog(tmp_path / "q.ulg", quad, short_quad_flight(quad, 9.0, 3), 250)
    out = tmp_path / "fitted.yaml"
    res = CliRunner().invoke(app, ["airframe", "fit", str(log), "--airframe", str(LAYOUTS / "quad_x.yaml"),
                                   "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output.strip().splitlines()[-1])
    assert any("too short" in w for w in s["warnings"])  # about 8 s airborne before the failure
    assert s["stretch_s"][1] <= 9.0 + 12.0 - 0.5  # stops before the logged failure
    af = load_multirotor(out)
    fit = fitted_model(af)
    assert fit is not None and fit.rate_effect_rad_s2.shape == (4, 3)
    assert af["motor_time_constant_s"] == pytest.approx(s["output_time_constant_s"], abs=1e-5)
    # the signs of every rotor's roll and pitch effect are the layout's, even from a short stretch
    assert np.array_equal(np.sign(fit.rate_effect_rad_s2[:, :2]), np.sign(true_effect_rad_s2(quad)[:, :2]))
    r = replay(read_flight(log, af), af, params.load("fdi")).summary()
    assert r["identified_rotor"] == 3 and r["false_alarms"] == 0
    again = CliRunner().invoke(app, ["airframe", "fit", str(log), "--airframe", str(LAYOUTS / "quad_x.yaml"),
                                     "--out", str(out)])
    assert again.exit_code == 2 and "--force" in again.output


def test_a_damaged_fitted_section_is_refused(tmp_path: Path) -> None:
    text = (LAYOUTS / "quad_x.yaml").read_text() + (
        "fitted:\n  rate_effect_rad_s2: [[1, 2, 3], [1, 2, 3], [1, 2, 3]]\n  rate_bias_rad_s2: [0, 0, 0]\n"
        "  hover_thrust: 0.4\n")
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ParamError, match="4 rows"):
        load_multirotor(p)


def test_fit_help_states_units() -> None:
    res = CliRunner().invoke(app, ["airframe", "fit", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    for unit in ("rad/s^2", "(s,", "us"):
        assert unit in res.output


@pytest.mark.slow
@pytest.mark.parametrize("name", ["quad_x", "hexa_x"])
def test_fit_recovers_the_simulated_airframe(name: str, tmp_path: Path) -> None:
    af = load_multirotor(LAYOUTS / f"{name}.yaml")
    rec = simulate(af, seed=1000, duration_s=40.0)
    fit = fit_airframe(read_flight(write_sim_ulog(tmp_path / "n.ulg", af, rec, 250), af), af)
    true_e = true_effect_rad_s2(af)
    assert np.abs(fit.effect_rad_s2[:, :2] - true_e[:, :2]).max() <= 0.10 * np.abs(true_e[:, :2]).max()
    assert np.abs(fit.effect_rad_s2[:, 2] - true_e[:, 2]).max() <= 0.50 * np.abs(true_e[:, 2]).max()
    assert abs(fit.hover_output - true_hover_output(af)) <= 0.01
    assert 0.5 <= fit.tau_s / af["motor_time_constant_s"] <= 1.1
    assert not any("too short" in w for w in fit.warnings)


@pytest.mark.slow
def test_a_calm_hover_is_too_calm_to_fit(quad, tmp_path: Path) -> None:
    rec = simulate(quad, seed=5, duration_s=25.0, calm=True)
    fit = fit_airframe(read_flight(write_sim_ulog(tmp_path / "calm.ulg", quad, rec, 250), quad), quad)
    assert any("too calm" in w for w in fit.warnings), fit.warnings
