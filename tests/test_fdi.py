"""Fault injection, the FDI observer bank and reconfiguration in the closed loop."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from onboard import params
from onboard.fdi.bank import FdiBank
from onboard.log import read_log
from onboard.msgs import FaultEvent, FaultKind, FdiStatus, FlightOutcome
from onboard.bus import Bus
from onboard.sim.scenarios import FaultPlan, run_scenario

BIN = Path(sys.executable).parent
AIRFRAME = params.load("airframe")


@pytest.mark.parametrize("rotor", [1, 2, 3, 4, 5, 6])
def test_fault_hover_identifies_reconfigures_and_lands(rotor):
    r = run_scenario("fault-hover", seed=10 + rotor, wind_m_s=3.0, faults=[FaultPlan(rotor=rotor, at_t_s=15.0)])
    assert r.outcome == FlightOutcome.LANDED
    assert r.fault == {"rotor": rotor, "t_s": pytest.approx(15.0), "kind": "loss", "factor": 0.0}
    f = r.fdi
    assert f["identified_rotor"] == rotor and f["false_alarms"] == 0
    assert 0.0 < f["detection_latency_s"] <= f["identification_latency_s"] <= 0.12
    assert f["reconfigured_t_s"] >= 15.0 + f["identification_latency_s"] - 1e-9
    assert r.altitude_loss_m <= 0.5
    after = r.extra["after_fault"]
    assert after["max_horizontal_drift_m"] <= 1.0 and after["max_heading_error_deg"] <= 10.0
    assert r.landing_error_m <= 0.3


@pytest.mark.parametrize("scenario,wind,seed", [("hover", 0.0, 1), ("hover", 6.0, 2), ("waypoints", 3.0, 3),
                                                pytest.param("waypoints", 6.0, 4, marks=pytest.mark.slow),
                                                pytest.param("waypoints", 6.0, 5, marks=pytest.mark.slow)])
def test_nominal_flights_raise_no_alarm(scenario, wind, seed):
    bus = Bus()
    worst = [0.0]
    bus.subscribe("fdi/status", lambda _t, m: worst.__setitem__(0, max(worst[0], m.residuals[0] / m.thresholds[0])))
    r = run_scenario(scenario, seed=seed, wind_m_s=wind, bus=bus)
    assert r.outcome == FlightOutcome.LANDED
    assert r.fdi["false_alarms"] == 0 and r.fdi["detected_t_s"] is None and r.fdi["withdrawn_detections"] == 0
    assert 0.0 < worst[0] < 0.7  # the bank ran, and stayed clear of its threshold


def test_model_errors_during_hard_manoeuvres_raise_no_alarm():
    # the simulated vehicle is 15 % heavier in inertia than the bank believes, and turns at full speed
    j = np.array(AIRFRAME["inertia_kg_m2"]) * 1.15
    real = AIRFRAME.with_values(inertia_kg_m2=j.tolist())
    r = run_scenario("waypoints", seed=6, wind_m_s=3.0, airframe=real, model_airframe=AIRFRAME)
    assert r.outcome == FlightOutcome.LANDED and r.fdi["detected_t_s"] is None
    f = run_scenario("fault-hover", seed=6, airframe=real, model_airframe=AIRFRAME,
                     faults=[FaultPlan(rotor=5, at_t_s=15.0)])
    assert f.fdi["identified_rotor"] == 5


#: the default run flies a severe and a mild loss on different rotors; the rest of the grid is `-m slow`
@pytest.mark.parametrize("rotor,factor", [
    (rotor, factor) if (rotor, factor) in ((2, 0.5), (4, 0.85)) else pytest.param(rotor, factor, marks=pytest.mark.slow)
    for rotor in (2, 4) for factor in (0.2, 0.5, 0.7, 0.85)])
def test_partial_loss_is_never_blamed_on_the_wrong_rotor(rotor, factor):
    r = run_scenario("fault-hover", seed=rotor, wind_m_s=3.0,
                     faults=[FaultPlan(rotor=rotor, at_t_s=15.0, kind=FaultKind.LOE, factor=factor)])
    assert r.fault["kind"] == "loe" and r.fault["factor"] == factor
    assert r.fdi["identified_rotor"] in (None, rotor)
    assert r.outcome == FlightOutcome.LANDED
    if factor <= 0.5:  # half the thrust gone or more: the total-loss hypothesis explains it best
        assert r.fdi["identified_rotor"] == rotor


@pytest.mark.slow  # over 15 s; the default run keeps a faster flight of the same path (README: -m slow)
def test_without_fdi_the_hexarotor_is_lost():
    with_fdi = run_scenario("fault-hover", seed=3, faults=[FaultPlan(rotor=2, at_t_s=15.0)])
    without = run_scenario("fault-hover", seed=3, faults=[FaultPlan(rotor=2, at_t_s=15.0)], fdi_enabled=False)
    assert without.fdi is None and without.fault["rotor"] == 2
    assert without.outcome == FlightOutcome.CRASHED and with_fdi.outcome == FlightOutcome.LANDED
    a, b = with_fdi.extra["after_fault"], without.extra["after_fault"]
    # the standard hexarotor spins up in yaw and drifts away; the reconfigured one holds
    assert b["max_yaw_rate_deg_s"] > 5 * a["max_yaw_rate_deg_s"] and b["max_yaw_rate_deg_s"] > 10.0
    assert b["max_horizontal_drift_m"] > 10 * a["max_horizontal_drift_m"]


def test_fault_when_descending_through_an_altitude():
    r = run_scenario("hover", seed=7, faults=[FaultPlan(rotor=6, below_alt_m=4.0)])
    assert r.fault["rotor"] == 6 and r.fdi["identified_rotor"] == 6
    assert r.outcome == FlightOutcome.LANDED
    # injected on the way down, during the landing, at 4 m
    assert 15.0 < r.fault["t_s"] < r.extra["touchdown_t_s"] - 3.0  # after take-off (5 s) and hold (10 s)
    assert r.altitude_loss_m is None  # a landing loses height on purpose
    after = r.extra["after_fault"]
    assert 0.0 < after["max_horizontal_drift_m"] <= 1.0 and 0.0 < after["max_yaw_rate_deg_s"]
    assert after["max_heading_error_deg"] <= 10.0


def test_fault_plans_refuse_bad_input():
    with pytest.raises(ValueError, match="rotor number"):
        FaultPlan(rotor=7, at_t_s=1.0)
    with pytest.raises(ValueError, match="exactly one trigger"):
        FaultPlan(rotor=1)
    with pytest.raises(ValueError, match="exactly one trigger"):
        FaultPlan(rotor=1, at_t_s=1.0, below_alt_m=3.0)
    with pytest.raises(ValueError, match="thrust factor"):
        FaultPlan(rotor=1, at_t_s=1.0, kind=FaultKind.LOE, factor=1.0)


def test_faults_and_fdi_decisions_are_on_the_bus_and_in_the_log(tmp_path):
    from onboard.log import FlightLogWriter

    path = tmp_path / "f.mcap"
    bus = Bus()
    with FlightLogWriter(path) as w:
        bus.subscribe_all(w.write)
        r = run_scenario("fault-hover", seed=1, faults=[FaultPlan(rotor=4, at_t_s=12.0)], bus=bus, duration_s=14.0)
    faults = [m for t, m in read_log(path, topics=["faults"])]
    assert faults == [FaultEvent(pytest.approx(12.0), 4, FaultKind.LOSS, 0.0)]
    events = [m.text for _, m in read_log(path, topics=["events"])]
    assert any("rotor 4: total loss injected" in e for e in events)
    assert any("rotor 4 identified" in e for e in events)
    assert any(e.startswith("allocation switched to rotor 4 failed, rotor") for e in events)
    status = [m for _, m in read_log(path, topics=["fdi/status"])]
    assert all(isinstance(m, FdiStatus) and len(m.residuals) == 7 for m in status)
    rate = params.load("fdi")["fdi_rate_hz"]
    dts = np.diff([m.t_s for m in status])
    assert np.allclose(dts, 1.0 / rate)  # every FDI period, for live plots
    last = status[-1]
    assert last.detected and last.detected_rotor == 4 and last.handled_rotor == 4
    before = [m for m in status if m.t_s < 12.0]
    assert before and not any(m.detected for m in before)
    assert r.fdi["identified_rotor"] == 4


def test_bank_rejects_rates_that_do_not_fit():
    for rate in (300, 100, 500):  # 100 and 500 divide the physics rate but are not whole control periods
        fdi = params.load("fdi").with_values(fdi_rate_hz=rate)
        with pytest.raises(params.ParamError, match=f"fdi_rate_hz = {rate} Hz must divide control_rate_hz = 250 Hz"):
            FdiBank.check_rates(fdi, 500, 50, 250)


def test_bank_is_idle_on_the_ground():
    bank = FdiBank(AIRFRAME, params.load("fdi"))
    thrust = np.full(6, 9.0)  # nothing like the gyro says: it would be a failure if airborne
    for k in range(100):
        d = bank.step(k * 0.004, np.array([0.5, -0.3, 0.1]), thrust, np.zeros(6), airborne=False, altitude_m=0.2)
    assert not bank.active and d.detected_t_s is None


def _cli(*args, tmp_path):
    return subprocess.run([str(BIN / "ftground"), *args], capture_output=True, text=True, timeout=300, cwd=tmp_path)


@pytest.mark.slow  # over 15 s; the default run keeps a faster flight of the same path (README: -m slow)
def test_cli_fault_hover_and_plots(tmp_path):
    log = tmp_path / "f.mcap"
    p = _cli("sim", "run", "fault-hover", "--fault-rotor", "5", "--fault-at-s", "12", "--duration-s", "14",
             "--json", "--log", str(log), tmp_path=tmp_path)
    assert p.returncode == 1, p.stderr  # time limit before the landing: outcome timeout
    report = json.loads(p.stdout.strip().splitlines()[-1])
    assert report["outcome"] == "timeout" and report["fdi"]["identified_rotor"] == 5
    assert report["fault"]["t_s"] == pytest.approx(12.0)
    for kind in ("residuals", "attitude"):
        out = tmp_path / f"{kind}.png"
        q = _cli("log", "plot", kind, str(log), "--out", str(out), tmp_path=tmp_path)
        assert q.returncode == 0, q.stderr
        import matplotlib.image

        img = matplotlib.image.imread(out)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert img[..., :3].std() > 0.05  # not a blank canvas
    bad = _cli("log", "plot", "residuals", str(tmp_path / "none.mcap"), "--out", str(tmp_path / "x.png"),
               tmp_path=tmp_path)
    assert bad.returncode == 2 and bad.stderr.strip().startswith("error:") and "Traceback" not in bad.stderr


def test_cli_refuses_fault_options_that_make_no_sense(tmp_path):
    p = _cli("sim", "run", "hover", "--fault-at-s", "5", tmp_path=tmp_path)
    assert p.returncode == 2 and "--fault-rotor" in p.stderr
    p = _cli("sim", "run", "fault-hover", "--fault-kind", "melt", tmp_path=tmp_path)
    assert p.returncode == 2 and "--fault-kind" in p.stderr
    p = _cli("sim", "run", "fault-hover", "--fault-at-s", "5", "--fault-below-m", "3", tmp_path=tmp_path)
    assert p.returncode == 2 and "not both" in p.stderr
    p = _cli("sim", "run", "fault-hover", "--fault-rotor", "7", tmp_path=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr


def test_link_injects_and_clears_faults():
    from onboard.commands import ClearFault, CommandError, InjectFault
    from onboard.sim.link import SimFlightLink
    from onboard.sim.vehicle import SimVehicle

    v = SimVehicle(AIRFRAME, params.load("controller"), params.load("sim"), np.random.default_rng(0))
    link = SimFlightLink(v)
    ev = link.inject_fault(InjectFault(2, FaultKind.LOE, 0.4))
    assert ev == FaultEvent(0.0, 2, FaultKind.LOE, 0.4) and v.ws.thrust_factor.tolist() == [1, 0.4, 1, 1, 1, 1]
    link.inject_fault(InjectFault(5))
    assert v.ws.thrust_factor[4] == 0.0
    cleared = link.clear_fault(ClearFault(2))
    assert cleared.cleared and cleared.rotor == 2 and v.ws.thrust_factor.tolist() == [1, 1, 1, 1, 0, 1]
    link.clear_fault(ClearFault())
    assert v.ws.thrust_factor.tolist() == [1.0] * 6
    # the one rule for each value, whoever builds the command
    with pytest.raises(CommandError, match="strictly between 0 and 1"):
        InjectFault(1, FaultKind.LOE, 1.0)
    with pytest.raises(CommandError, match="takes no thrust factor"):
        InjectFault.of(5, "loss", 0.9)
    with pytest.raises(CommandError, match="rotor number"):
        InjectFault(0)
    with pytest.raises(CommandError, match="rotor True is not a rotor number"):
        InjectFault.of(True)
    assert InjectFault.of("3", "loe", 0.5) == InjectFault(3, FaultKind.LOE, 0.5)


def test_the_bank_gives_the_same_residuals_whatever_the_sample_types():
    """The bank calls its compiled step through the resolved overload when a sample's arrays fit its own (the
    lockstep world's samples); lists and tuples go through the dispatcher: the same numbers."""
    fdi = params.load("fdi")
    rng = np.random.default_rng(8)
    hover = AIRFRAME["mass_kg"] * 9.80665 / 6
    banks = [FdiBank(AIRFRAME, fdi) for _ in range(2)]
    for k in range(300):
        gyro = rng.normal(0.0, 0.02, 3) + (0.0, 0.0, 0.004 * max(0, k - 150))  # a yaw drift starts half way
        thrust = hover + rng.normal(0.0, 0.3, 6)
        tilt = np.zeros(6)
        t = 0.004 * k
        banks[0].step(t, gyro, thrust, tilt, True, 10.0)
        banks[1].step(t, gyro.tolist(), tuple(thrust), tilt.tolist(), True, 10.0)
    assert banks[0]._feed_one is not None and banks[1]._feed_one is None  # the two paths were both taken
    a, b = banks
    assert np.array_equal(a.residuals, b.residuals) and a.decision == b.decision
    assert np.array_equal(a.st.omega_hat, b.st.omega_hat) and a.decision.detected_t_s is not None


def test_no_sample_but_the_last_of_the_free_ones_identifies_a_rotor():
    """``samples_before_decision`` bounds how many samples a world may make before feeding any: fed a rotor
    failure sample by sample, the bank never identifies (nor detects) before the last sample of a bound taken
    when the previous one ran out."""
    fdi = params.load("fdi")
    rng = np.random.default_rng(3)
    hover = AIRFRAME["mass_kg"] * 9.80665 / 6
    bank = FdiBank(AIRFRAME, fdi)
    free, bounds = 0, []
    for k in range(400):
        if free == 0:
            free = bank.samples_before_decision(5)
            bounds.append(free)
        roll = 0.0 if k < 200 else 0.05 * (k - 200)  # rotor 1's loss rolls the vehicle from sample 200
        gyro = rng.normal(0.0, 0.002, 3) + (roll, 0.0, 0.0)
        before = (bank.decision.detected_t_s, bank.decision.identified_rotor)
        bank.step(0.004 * k, gyro, hover + rng.normal(0.0, 0.1, 6), np.zeros(6), True, 10.0)
        free -= 1
        if free > 0:  # not the last of its bound: nothing decided
            assert (bank.decision.detected_t_s, bank.decision.identified_rotor) == before
    assert bank.decision.detected_t_s is not None and bank.decision.identified_rotor is not None
    assert 5 in bounds and 1 in bounds and bank.samples_before_decision(5) == 5  # decided: free again


def test_a_lockstep_flight_is_the_same_with_its_sub_steps_in_one_call_or_each_alone(monkeypatch):
    """The lockstep world advances several sub-steps in one compiled call: while nothing is detected, the bank fed
    each sample in that call up to the first loud one (``FlightCore.fdi_feed``), else as many as none but the last
    sample can reconfigure the vehicle; no fault can fall due before the last. In blocks of samples fed after the
    call, or sub-step by sub-step, it is the same flight (a fault by time and one by height, each detected,
    identified and recovered from)."""
    from dataclasses import replace

    from onboard.core.flight import FlightCore
    from onboard.msgs import to_dict
    from onboard.sim.scenarios import SCENARIOS

    descent = replace(SCENARIOS["pad-descent-fault"], precision_landing=False, duration_s=8.0)
    flights = [("fault-hover", dict(duration_s=5.0, faults=[FaultPlan(rotor=3, at_t_s=2.0)]))] + [
        (descent, dict(faults=[FaultPlan(rotor=5, below_alt_m=h)])) for h in (7.0, 6.99, 6.98)]  # at any sub-step
    # no persistence: every decided sample detects, quiet ones too (none may be fed without its decision)
    flights.append(("fault-hover", dict(duration_s=5.0, faults=[FaultPlan(rotor=3, at_t_s=2.0)],
                                        fdi=params.load("fdi").with_values(detect_persistence_s=0.0))))

    def reports():
        out = []
        for scn, kw in flights:
            d = to_dict(run_scenario(scn, seed=4, **kw))
            d.pop("wall_s")
            d.pop("realtime_factor")
            out.append(d)
        return out

    batched = reports()
    monkeypatch.setattr(FlightCore, "fdi_feed", lambda self: None)  # the samples fed after each call, as a block
    blocks = reports()
    monkeypatch.setattr(FlightCore, "fdi_free_samples", lambda self, limit: 1)  # every sub-step alone
    alone = reports()
    assert [d["fdi"]["identified_rotor"] for d in batched] == [3, 5, 5, 5, 3]
    assert batched[4]["fdi"]["false_alarms"] > 0  # detected on quiet samples before the fault
    assert batched == blocks == alone
