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
