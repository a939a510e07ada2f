"""Precision landing: the controller's state machine, and closed-loop vision landings with and without faults."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from onboard import params
from onboard.landing.controller import LandingController, LandingInput
from onboard.msgs import FlightOutcome, LandingPhase
from golden_cases import SHORT_FAULT_LANDING, SHORT_LAND, assert_golden
from onboard.sim.scenarios import FaultPlan, run_scenario
from onboard.sim.lockstep_camera import Blinding

LANDING = params.load("landing")
BIN = Path(sys.executable).parent


def _inp(t, rel, age=0.0, vel=(0.0, 0.0, 0.0), inner=False, detected=False, handled=False, rates=0.0):
    return LandingInput(t, None if rel is None else np.array(rel, float), age, np.array(vel, float), inner,
                        detected, handled, rates)


def _run(ctrl, t0, t1, rel, dt=0.02, **kw):
    out = None
    t = t0
    while t < t1 - 1e-9:
        out = ctrl.step(_inp(t, rel, **kw))
        t = round(t + dt, 9)
    return out, t


def test_aligns_then_descends_with_bounded_speed_slower_when_misaligned():
    c = LandingController(LANDING)
    out, t = _run(c, 0.0, 0.5, (0.02, -0.01, -6.0))
    assert c.phase == LandingPhase.ALIGN and abs(out.vel_ned_m_s[2]) < 0.05
    out, t = _run(c, t, 2.0, (0.02, -0.01, -6.0))
    assert c.phase == LandingPhase.DESCEND
    assert out.vel_ned_m_s[2] == pytest.approx(LANDING["max_descent_m_s"])  # 0.25/s * 6 m, capped at 0.8 m/s
    # misaligned: the descent slows, and stops beyond stop_error_factor alignment radii
    radius = c.align_radius_m(6.0)
    half = c.step(_inp(t, (2.0 * radius, 0.0, -6.0))).vel_ned_m_s[2]
    stop = c.step(_inp(t + 0.02, (LANDING["stop_error_factor"] * radius * 1.01, 0.0, -6.0))).vel_ned_m_s
    assert 0.0 < half < LANDING["max_descent_m_s"] and stop[2] == 0.0
    assert np.hypot(*stop[:2]) <= LANDING["max_speed_h_m_s"] + 1e-9 and stop[0] < 0.0  # toward the pad
    far = c.step(_inp(t + 0.04, (50.0, 0.0, -6.0))).vel_ned_m_s
    assert np.hypot(*far[:2]) == pytest.approx(LANDING["max_speed_h_m_s"])


def test_lost_target_holds_climbs_retries_then_falls_back():
    c = LandingController(LANDING)
    _run(c, 0.0, 2.0, (0.0, 0.0, -3.0))
    out, t = _run(c, 2.0, 2.6, (0.0, 0.0, -3.0), age=5.0)
    assert c.phase == LandingPhase.HOLD and np.allclose(out.vel_ned_m_s, 0.0)
    out, t = _run(c, t, t + 1.0, (0.0, 0.0, -3.0), age=5.0)
    assert c.phase == LandingPhase.REACQUIRE and out.vel_ned_m_s[2] < 0.0  # climbing
    out, t = _run(c, t, t + 0.1, (0.0, 0.0, -3.5))  # seen again
    assert c.phase == LandingPhase.ALIGN and c.record.retries == 1
    # never seen again: retries run out, then the configured fallback (a plain landing)
    out, t = _run(c, t, t + 60.0, (0.0, 0.0, -3.5), age=99.0)
    assert c.record.retries == LANDING["max_retries"] and c.record.fallback == "land"
    assert out.plain_land or out.vel_ned_m_s is None


def test_losing_the_marker_just_above_the_pad_is_not_a_lost_target():
    c = LandingController(LANDING)
    _run(c, 0.0, 2.0, (0.0, 0.0, -1.0))
    _run(c, 2.0, 4.0, (0.0, 0.0, -0.5), vel=(0, 0, 0.25))
    assert c.phase == LandingPhase.FINAL
    out, t = _run(c, 4.0, 4.3, (0.0, 0.0, -0.4), age=1.0, vel=(0, 0, 0.25))
    assert c.phase == LandingPhase.FINAL and out.vel_ned_m_s[2] == pytest.approx(LANDING["final_speed_m_s"])
    out, t = _run(c, t, t + 1.0, (0.0, 0.0, -0.2), age=2.0, vel=(0, 0, 0.0))  # on the ground: stalled
    assert out.disarm and c.record.touchdown_t_s is not None


def test_failure_during_the_landing_aborts_recovers_and_restarts():
    c = LandingController(LANDING)
    _run(c, 0.0, 3.0, (0.0, 0.0, -4.0))
    out = c.step(_inp(3.0, (0.0, 0.0, -4.0), detected=True))
    assert c.phase == LandingPhase.ABORT and c.record.aborts == 1
    out, t = _run(c, 3.02, 4.0, (0.0, 0.0, -4.0), detected=True)
    assert out.vel_ned_m_s[2] < 0.0  # climbing away from the ground
    out, t = _run(c, t, t + 1.0, (0.0, 0.0, -5.0), detected=True, handled=True, rates=1.0)  # still shaking
    assert c.phase == LandingPhase.ABORT
    out, t = _run(c, t, t + LANDING["recover_time_s"] + 0.1, (0.0, 0.0, -5.0), detected=True, handled=True)
    assert c.phase == LandingPhase.ALIGN and c.record.restarts == 1


def test_failure_too_low_to_recover_goes_straight_down_slowly():
    c = LandingController(LANDING)
    _run(c, 0.0, 2.0, (0.0, 0.0, -1.0))
    _run(c, 2.0, 3.0, (0.0, 0.0, -1.0), vel=(0, 0, 0.2))
    out = c.step(_inp(3.0, (0.05, 0.0, -1.0), detected=True, vel=(0, 0, 0.2)))
    assert c.phase == LandingPhase.FINAL and c.record.aborts == 1
    assert out.vel_ned_m_s[2] == pytest.approx(LANDING["final_speed_m_s"]) and out.vel_ned_m_s[0] < 0.0


def test_bad_fallback_is_refused():
    with pytest.raises(params.ParamError, match="'fallback' must be one of land, hold"):
        LandingController(LANDING.with_values(fallback="pray"))


# ---------------------------------------------------------------------- closed loop, vision only


#: mission-land and fault-landing shortened for the default test run (the benchmark flies the full ones): the
#: same kind of flight, a take-off, one waypoint and the vision landing, from 4 m (5.5 m before a fault at 4 m)
# the shortened scenarios, shared with the golden cases (one definition)


@pytest.mark.parametrize("wind,seed,bound_m", [pytest.param(0.0, 1, 0.05, marks=pytest.mark.slow),  # calm: -m slow
                                               (3.0, 2, 0.10)])
def test_mission_land_lands_on_the_pad(wind, seed, bound_m):
    r = run_scenario(SHORT_LAND, seed=seed, wind_m_s=wind, pad_offset_m=(0.8, -0.6))
    if (wind, seed) == (0.0, 1):
        assert_golden("short-land-s1-offset", r)  # and bit for bit the recorded flight (tests/golden_cases.py)
    assert r.outcome == FlightOutcome.LANDED and r.crash_reason is None
    assert r.landing_error_m <= bound_m  # stated bounds: 5 cm calm, 10 cm at 3 m/s (benchmark: median, p95)
    L = r.landing
    assert [p["phase"] for p in L["phases"]][0] == "align" and L["phases"][-1]["phase"] == "touchdown"
    assert L["aborts"] == 0 and L["fallback"] is None and 0.5 < L["vision_fraction"] <= 1.0
    assert r.touchdown_speed_m_s < 0.5


@pytest.mark.slow  # over 15 s; the default run keeps a faster flight of the same path (README: -m slow)
def test_a_blinded_camera_is_re_acquired_and_the_vehicle_still_lands_on_the_pad():
    r = run_scenario(SHORT_LAND, seed=5, blinding=Blinding(below_m=3.0, duration_s=2.0))
    assert r.outcome == FlightOutcome.LANDED
    phases = [p["phase"] for p in r.landing["phases"]]
    assert "hold" in phases and r.landing["retries"] >= 1 and r.landing["fallback"] is None
    assert r.landing_error_m <= 0.10


@pytest.mark.slow  # about 50 s; the golden short-fault-landing-r4-s3 keeps a fault landing in the default run
def test_fault_landing_at_4_m_aborts_recovers_restarts_and_lands(tmp_path):
    from onboard.log import FlightLogWriter
    from onboard.bus import Bus

    bus = Bus()
    log = tmp_path / "fl.mcap"
    with FlightLogWriter(log) as w:
        bus.subscribe_all(w.write)
        r = run_scenario(SHORT_FAULT_LANDING, seed=3, faults=[FaultPlan(rotor=4, below_alt_m=4.0)], bus=bus)
    assert_golden("short-fault-landing-r4-s3", r)  # a logged flight is the recorded flight, bit for bit
    assert r.outcome == FlightOutcome.LANDED and r.fdi["identified_rotor"] == 4
    assert r.landing["aborts"] == 1 and r.landing["restarts"] == 1
    phases = [p["phase"] for p in r.landing["phases"]]
    assert phases.index("abort") < phases.index("touchdown") and "align" in phases[phases.index("abort"):]
    assert r.landing_error_m <= 0.10
    # the plot and the summary of that flight
    out = tmp_path / "landing.png"
    p = subprocess.run([str(BIN / "ftground"), "log", "plot", "landing", str(log), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    import matplotlib.image

    assert matplotlib.image.imread(out).shape[1] > 800
    s = subprocess.run([str(BIN / "ftground"), "log", "summary", str(log), "--json"], capture_output=True,
                       text=True, timeout=120)
    assert s.returncode == 0 and json.loads(s.stdout.strip().splitlines()[-1])["landing_error_m"] == pytest.approx(
        r.landing_error_m)


def test_the_flight_computers_velocity_error_is_estimated_from_vision_and_added_low_down():
    """The flight computer reports 3 cm/s east more than the vehicle moves over the pad (the vision estimate's rate):
    the controller learns that error (vel_error_bandwidth_rad_s) and adds it to the setpoint below
    vel_error_height_m, so that the flight computer, flying its own estimate, moves the vehicle as commanded; above
    that height the setpoint is the plain one; without a fresh observation the error is held, not learned;
    vel_error_gain 0 gives the setpoint of the controller without it."""
    p = LANDING
    bias = 0.03
    low, high = 0.8 * p["vel_error_height_m"], p["vel_error_height_m"] + 1.0
    for h, applies in ((low, True), (high, False)):
        c, plain = LandingController(p), LandingController(p.with_values(vel_error_gain=0.0))
        c.phase = plain.phase = LandingPhase.DESCEND
        t, e, out = 0.0, 0.0, None
        while t < 3.0:  # moving east at 5 cm/s over the pad, reported as 8 cm/s
            x = _inp(t, (0.002, e, -h), vel=(0.0, 0.05 + bias, 0.0), inner=True)
            out, ref = c.step(x), plain.step(x)
            t, e = round(t + 0.02, 9), e + 0.05 * 0.02
        assert c._vel_err[1] == pytest.approx(bias, rel=0.01) and abs(c._vel_err[0]) < 1e-6
        if applies:
            assert out.vel_ned_m_s[1] - ref.vel_ned_m_s[1] == pytest.approx(p["vel_error_gain"] * bias, rel=0.01)
            assert out.vel_ned_m_s[0] == pytest.approx(ref.vel_ned_m_s[0], abs=1e-6)
        else:
            assert np.array_equal(out.vel_ned_m_s, ref.vel_ned_m_s)
    held = c._vel_err  # the target then lost (the estimate dead-reckoned with the reported velocity): held
    c.step(_inp(t, (0.002, e, -low), age=2 * p["lost_timeout_s"], vel=(0.0, 0.5, 0.0), inner=True))
    c.step(_inp(t + 0.02, (0.002, e + 0.001, -low), age=2 * p["lost_timeout_s"], vel=(0.0, 0.5, 0.0), inner=True))
    assert c._vel_err == held


def test_calm_landings_end_within_a_centimetre_of_the_pad_centre():
    """Bound: median <= 0.8 cm and every landing <= 1.5 cm over seeds 0..4 of bench_landing's calm set (model mode,
    about 1 s of CPU a flight). Without the flight computer's velocity error compensated (vel_error_gain 0) these
    seeds gave a median of 1.18 cm and 2.90 cm at most; with it 0.54 and 0.96 cm (bench_landing's 20-seed median is
    the figure held against the 0.8 cm target)."""
    rs = [run_scenario("mission-land", seed=s, wind_m_s=0.0, camera_mode="model") for s in range(5)]
    assert all(r.outcome == FlightOutcome.LANDED and r.crash_reason is None for r in rs)
    errors = sorted(r.landing_error_m for r in rs)
    assert errors[2] <= 0.008 and errors[-1] <= 0.015, errors
    assert np.median([r.touchdown_speed_m_s for r in rs]) <= 0.3


@pytest.mark.parametrize("motion, fc_error, learned", [
    ("accelerating", 0.0, 0.0), ("swinging", 0.0, 0.0), ("steady", 0.03, 0.03)])
def test_the_velocity_error_is_the_flight_computers_not_the_vehicles_motion(motion, fc_error, learned):
    """With the real estimator between them (it propagates the estimate with the mean velocity over each step) and
    exact observations at 30 Hz: an accelerating or swinging vehicle whose flight computer reports its velocity
    without error teaches no error (comparing the step's end velocity alone learned half of each velocity change:
    0.5 cm/s at 0.5 m/s^2, 1.3 cm/s rms in a 1 Hz swing); a steady +3 cm/s error is learned as such. Steps come
    with jitter (5-35 ms)."""
    from onboard.vision.estimator import KalmanEstimator

    vel = {"accelerating": lambda t: 0.5 * t, "swinging": lambda t: 0.3 * np.sin(2 * np.pi * t),
           "steady": lambda t: 0.05}[motion]
    pos_of = {"accelerating": lambda t: 0.25 * t * t, "swinging": lambda t: 0.3 * (1 - np.cos(2 * np.pi * t)) / (2 * np.pi),
              "steady": lambda t: 0.05 * t}[motion]
    est, c = KalmanEstimator(), LandingController(LANDING)
    level = (1.0, 0.0, 0.0, 0.0)
    times = np.cumsum(np.random.default_rng(3).uniform(0.005, 0.035, 200))
    t_obs, t_prev, seen = 0.0, None, []
    for t in times:
        est.predict(float(t), (0.0, vel(t) + fc_error, 0.0), level)
        while t_obs <= t + 1e-12:  # the pad seen at t_obs: the vehicle's east position then, 2 m up
            est.update(t_obs, (0.0, -pos_of(t_obs), 2.0), np.eye(3), None)
            t_obs += 1.0 / 30.0
        rel = None if est.position_ned_m is None else tuple(est.position_ned_m.tolist())  # None before the first
        c._learn_vel_error(rel, (0.0, vel(t) + fc_error, 0.0), 0.0 if t_prev is None else float(t - t_prev), True)
        t_prev = t
        if t > 1.0:
            seen.append(c._vel_err[1])
    assert abs(np.mean(seen) - learned) < 0.002 and np.std(seen) < 0.008, (np.mean(seen), np.std(seen))


def test_the_first_observation_after_a_loss_is_not_learned_as_a_velocity():
    """The estimate jumps by the dead-reckoned drift when the pad is seen again: that jump is no velocity."""
    c = LandingController(LANDING)
    c._learn_vel_error((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.02, True)
    c._learn_vel_error((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.02, False)  # lost: dead-reckoned
    c._learn_vel_error((0.0, 0.05, -2.0), (0.0, 0.0, 0.0), 0.02, True)  # seen again, 5 cm off
    assert c._vel_err == (0.0, 0.0)
    c._learn_vel_error((0.0, 0.05, -2.0), (0.0, 0.0, 0.0), 0.02, True)  # then steady: learning resumes (nothing)
    assert c._vel_err == (0.0, 0.0)
