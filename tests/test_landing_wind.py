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


def _descending(c, t, rel, mean, age=0.0, failure=False):
    return c.step(LandingInput(t, np.array(rel, float), age, np.zeros(3), True, failure, False, 0.0, np.zeros(2),
                               np.array(mean, float)))


def test_in_wind_a_lasting_offset_is_integrated_away_and_calm_flies_on_vision_alone():
    """Below integral_height_m a steady horizontal error adds integral_gain_h_1_s2 x error x time to the setpoint
    (toward the pad, bounded by integral_limit_m_s) once the steady disturbance reaches integral_min_accel_m_s2;
    below that level (calm, where the other wind terms still weigh in a little) and after a rotor failure the
    setpoint is exactly that of the controller without the integral; held while the end is dead-reckoned; gone at
    the next alignment."""
    p = LANDING
    assert p["integral_gain_h_1_s2"] > 0.0 and 0.0 < p["integral_min_accel_m_s2"] < p["wind_full_accel_m_s2"]
    h = min(p["integral_height_m"], p["handover_height_m"]) - 0.2
    off = (0.02, -0.01, -h)  # 2 cm north, 1 cm west of the pad, descending
    windy = (p["wind_full_accel_m_s2"], 0.0)
    calm = (0.0, 0.99 * p["integral_min_accel_m_s2"])  # a calm landing's wind estimate: the wind weight is not 0
    without = p.with_values(integral_gain_h_1_s2=0.0)
    c_windy, c_calm, c_calm0 = LandingController(p), LandingController(p), LandingController(without)
    c_fail, c_fail0 = LandingController(p), LandingController(without)
    for c in (c_windy, c_calm, c_calm0, c_fail, c_fail0):
        c.phase, c._t_start = LandingPhase.DESCEND, 0.0
    plain = c_windy._horizontal(np.array(off))
    k = 1.0 + p["wind_vel_feedback"]  # the velocity feedback scales the setpoint (the vehicle at rest here)
    t = 0.0
    for i in range(51):  # 1 s at 50 Hz: 50 steps of 0.02 s integrated
        w = _descending(c_windy, t, off, windy)
        q, q0 = _descending(c_calm, t, off, calm), _descending(c_calm0, t, off, calm)
        assert np.array_equal(q.vel_ned_m_s, q0.vel_ned_m_s)  # calm: bit for bit without the integral
        # a rotor failure (below the restart height: straight down) in a wind: no integral from then on
        f, f0 = (_descending(c, t, (off[0], off[1], -0.5 * p["min_restart_height_m"]), windy, failure=i >= 10)
                 for c in (c_fail, c_fail0))
        if i >= 10:
            assert np.array_equal(f.vel_ned_m_s, f0.vel_ned_m_s)  # the integral grown before it is gone
        elif i == 9:
            assert c_fail._int_h.any()
        t += 0.02
    assert not c_calm._int_h.any() and not c_fail._int_h.any()
    ki = p["integral_gain_h_1_s2"]
    assert w.vel_ned_m_s[:2] == pytest.approx(k * (plain - ki * 1.0 * np.array(off[:2])), rel=1e-6)
    held = c_windy._int_h.copy()
    low = (0.02, -0.01, -(p["final_height_m"] - 0.1))
    _descending(c_windy, t, low, windy, age=p["lost_timeout_s"] + 0.1)  # dead-reckoned
    assert np.array_equal(c_windy._int_h, held)
    far = LandingController(p)
    far.phase, far._t_start = LandingPhase.DESCEND, 0.0
    for i in range(50):  # 1 s, 2 m off: the integral stops at its limit
        _descending(far, i * 0.02, (2.0, 0.0, -h), windy)
    assert far._int_h[0] == pytest.approx(-p["integral_limit_m_s"])
    far.phase = LandingPhase.ALIGN
    _descending(far, 1.0, (0.0, 0.0, -h), windy)
    assert np.array_equal(far._int_h, np.zeros(2))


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
