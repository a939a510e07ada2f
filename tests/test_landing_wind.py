"""Landing in wind: the disturbance estimate, the compensation it drives, and the landing error at 3 m/s."""

import math

import numpy as np
import pytest

from onboard import params
from onboard.constants import GRAVITY_M_S2
from onboard.landing.controller import LandingController, LandingInput
from onboard.landing.wind import DisturbanceEstimator, thrust_accel_h
from onboard.msgs import FlightOutcome, LandingPhase
from onboard.sim.scenarios import run_scenario

LANDING = params.load("landing")


def _pitch(theta_rad: float) -> np.ndarray:
    """q_ned_frd of a nose-up pitch ``theta_rad`` (the thrust then tilts toward south)."""
    return np.array([math.cos(theta_rad / 2), 0.0, math.sin(theta_rad / 2), 0.0])


def test_the_thrust_of_a_tilted_vehicle_pushes_it_the_way_it_leans():
    a = thrust_accel_h(_pitch(math.radians(10.0)))
    assert a[0] == pytest.approx(-GRAVITY_M_S2 * math.tan(math.radians(10.0))) and a[1] == pytest.approx(0.0)
    assert np.allclose(thrust_accel_h(np.array([1.0, 0.0, 0.0, 0.0])), 0.0)


def test_a_steady_wind_and_a_gust_are_told_apart():
    est = DisturbanceEstimator(bandwidth_rad_s=4.0, mean_time_s=3.0)
    # holding still against a wind from the south: leaning into it (nose down = thrust to the south) ...
    lean = math.atan(0.3 / GRAVITY_M_S2)
    t = 0.0
    for _ in range(1000):  # 20 s at 50 Hz
        est.update(t, np.zeros(3), _pitch(lean))
        t += 0.02
    assert est.mean == pytest.approx([0.3, 0.0], abs=0.01)  # ... is a 0.3 m/s^2 push to the north
    assert np.hypot(*est.gust) < 0.01
    # then the vehicle speeds up to the east at 0.2 m/s^2 with no more lean: a gust from the west
    v = np.zeros(3)
    for _ in range(50):
        v = v + np.array([0.0, 0.2 * 0.02, 0.0])
        est.update(t, v, _pitch(lean))
        est.update(t, v, _pitch(lean))  # the same telemetry twice (a step on an observation): ignored
        t += 0.02
    assert est.fast[1] == pytest.approx(0.2, abs=0.02) and est.gust[1] > 0.1
    n = est.samples
    est.update(t + 5.0, v, _pitch(lean))  # after a gap the velocity's change means nothing: no sample
    assert est.samples == n


def _inp(vel, gust, mean):
    return LandingInput(0.0, np.array([0.1, 0.0, -3.0]), 0.0, np.array(vel, float), True, False, False, 0.0,
                        np.array(gust, float), np.array(mean, float))


def test_calm_is_flown_on_vision_alone_and_wind_is_compensated():
    c = LandingController(LANDING)
    plain = c._horizontal(np.array([0.1, 0.0, -3.0]))
    calm = c._compensated(plain, _inp((0.0, 0.05, 0.0), (0.0, 0.2), (0.0, 0.0)))
    assert np.allclose(calm, plain)  # no steady disturbance: the vision loop alone
    windy = c._compensated(plain, _inp((0.0, 0.05, 0.0), (0.0, 0.2), (0.0, 1.0)))
    p = LANDING
    expect_e = -p["wind_vel_feedback"] * 0.05 - p["wind_ff_gain"] * 0.2 / p["fc_vel_gain_1_s"]
    assert windy[1] == pytest.approx(expect_e)  # drifting east in a gust to the east: pushed back west
    assert windy[0] == pytest.approx(plain[0] * (1.0 + p["wind_vel_feedback"]))
    fast = c._compensated(plain, _inp((0.0, 5.0, 0.0), (0.0, 0.0), (0.0, 1.0)))
    assert np.hypot(*fast) == pytest.approx(p["max_speed_h_m_s"])  # still bounded


def _final(c, t, rel):
    return c.step(LandingInput(t, np.array(rel, float), 0.0, np.zeros(3), True, False, False, 0.0))


def test_the_final_descent_waits_to_be_over_the_pad_then_commits():
    """Timing the touchdown: above final_commit_height_m the final phase stops while the error exceeds
    stop_error_factor x final_align_radius_m, goes down when aligned, never waits below the commit height, and
    gives up waiting after final_gate_max_s; final_align_radius_m = 0 (the default) gives the old final phase."""
    p = LANDING.with_values(final_align_radius_m=0.004)
    r, commit = p["final_align_radius_m"], p["final_commit_height_m"]
    above = -0.5 * (p["final_height_m"] + max(commit, p["touchdown_height_m"]))  # a height inside the gated band
    c = LandingController(p)
    c.phase = LandingPhase.FINAL
    c._t_start = 0.0
    off = (p["stop_error_factor"] * r * 1.2, 0.0)  # 1.2 x the stop radius off the pad: well inside the old radius
    out = _final(c, 0.0, (*off, above))
    assert c.phase == LandingPhase.FINAL and out.vel_ned_m_s[2] == 0.0 and out.vel_ned_m_s[0] < 0.0
    assert _final(c, 0.02, (0.5 * r, 0.0, above)).vel_ned_m_s[2] == pytest.approx(p["final_speed_m_s"])
    below = -(max(commit, p["touchdown_height_m"]) - 0.01)
    assert _final(c, 0.04, (*off, below)).vel_ned_m_s[2] == pytest.approx(p["final_speed_m_s"])  # committed
    t = 0.06
    while t < p["final_gate_max_s"] + 0.1:  # held off the pad for longer than the gate may wait
        out = _final(c, t, (*off, above))
        t += 0.02
    assert out.vel_ned_m_s[2] == pytest.approx(p["final_speed_m_s"])
    old = LandingController(LANDING.with_values(final_align_radius_m=0.0))
    old.phase, old._t_start = LandingPhase.FINAL, 0.0
    assert _final(old, 0.0, (*off, above)).vel_ned_m_s[2] == pytest.approx(p["final_speed_m_s"])


@pytest.mark.slow  # seven rendered vision landings, about 3 min of one core
def test_median_landing_error_in_a_3_m_s_wind_is_under_2_5_cm():
    """Bound: median <= 2.5 cm over seeds 300..306 of bench_landing's 3 m/s set (the controller without the wind
    compensation: 2.8 cm on these seeds; bench_landing's 20-seed figure is the one held against the 1.5 cm target)."""
    rs = [run_scenario("mission-land", seed=300 + s, wind_m_s=3.0) for s in range(7)]
    assert all(r.outcome == FlightOutcome.LANDED for r in rs)
    errors = sorted(r.landing_error_m for r in rs)
    assert errors[3] <= 0.025, errors
    assert np.median([r.touchdown_speed_m_s for r in rs]) <= 0.3
