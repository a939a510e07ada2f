"""The vision position estimator: the paper's Algorithm 1 exactly, and the Kalman filter against it.

Synthetic truth, generated here: a vehicle descending from 8 m to 4 m over a fixed pad while
weaving horizontally (up to 0.9 m/s), rolling, pitching and yawing; a downward camera
(``R_b_c`` of the default mount) 10 cm ahead of and 5 cm below the centre of mass. The
flight computer's velocity has a constant bias plus a Gauss-Markov error (0.03 m/s, 0.3 s,
like this project's simulated flight computer); its attitude is exact. The camera reports
the true pad position in the camera frame at 30 Hz plus noise of 0.4 % of range per axis,
computed at the image time and handed over ``latency_s`` later. ``predict`` runs at 200 Hz.

Run with ``-s`` to see the measured errors.
"""

from __future__ import annotations

import copy
import math
from functools import cache

import numpy as np
import pytest

from onboard.flight.rotations import quat_from_euler, quat_to_dcm
from onboard.vision import estimator as est_mod
from onboard.vision.estimator import (
    PAPER_GAIN_DEFAULT,
    KalmanEstimator,
    PaperEstimator,
    quat_slerp,
    vehicle_minus_pad_ned_m,
)

R_B_C = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
T_B_C = np.array([0.10, 0.0, 0.05])
PAD_NED = np.array([3.0, -2.0, 0.0])
RATE_HZ = 200
VISION_HZ = 30.0


def truth(t: float, roll_amp: float, roll_hz: float, moving: bool = True):
    """Position (NED m), velocity (NED m/s), attitude ``q_ned_frd`` of the vehicle at ``t``."""
    if moving:
        p = np.array([PAD_NED[0] + 1.5 * math.sin(0.6 * t), PAD_NED[1] + 1.0 * math.cos(0.45 * t), -(8.0 - 0.4 * t)])
        v = np.array([0.9 * math.cos(0.6 * t), -0.45 * math.sin(0.45 * t), 0.4])
    else:
        p = PAD_NED + HOVER_REL
        v = np.zeros(3)
    w = 2.0 * math.pi * roll_hz
    q = quat_from_euler(roll_amp * math.sin(w * t), 0.7 * roll_amp * math.sin(0.8 * w * t + 1.0), 0.4 + 0.2 * t)
    return p, v, q


@cache
def flight(seed=0, T=10.0, latency_s=0.05, roll_amp=0.25, roll_hz=0.5, noise_frac=0.004, moving=True,
           pad_jump_at_s=None, pad_jump_ned_m=(1.0, 0.0, 0.0)):
    """Steps ``(t, vel_meas, q, [(t_image, t_cam_pad), ...])`` and the true vehicle-minus-pad at each step."""
    rng = np.random.default_rng(seed)
    bias = np.array([0.02, -0.01, 0.01])
    a = math.exp(-1.0 / (RATE_HZ * 0.3))
    gm = np.zeros(3)
    obs_times = [j / VISION_HZ for j in range(1, int(T * VISION_HZ))]
    jump = np.array(pad_jump_ned_m)

    def pad_at(t):
        return PAD_NED + (jump if pad_jump_at_s is not None and t >= pad_jump_at_s else 0.0)

    steps, true_rel = [], []
    k = 0
    for i in range(round(T * RATE_HZ) + 1):
        t = i / RATE_HZ
        p, v, q = truth(t, roll_amp, roll_hz, moving)
        gm = a * gm + 0.03 * math.sqrt(1.0 - a * a) * rng.standard_normal(3)
        obs = []
        while k < len(obs_times) and obs_times[k] + latency_s <= t + 1e-9:
            ti = obs_times[k]
            pi, _, qi = truth(ti, roll_amp, roll_hz, moving)
            t_cam = R_B_C.T @ (quat_to_dcm(qi).T @ (pad_at(ti) - pi) - T_B_C)
            t_cam = t_cam + noise_frac * np.linalg.norm(t_cam) * rng.standard_normal(3)
            obs.append((ti, t_cam))
            k += 1
        steps.append((t, v + bias + gm, q, obs))
        true_rel.append(p - pad_at(t))
    return steps, np.array(true_rel)


def fly(est, steps, true_rel, settle_s=2.0, t_b_c=T_B_C):
    """Run ``est`` over the steps; RMS error (m) and worst error / range after ``settle_s``, per-step errors."""
    errs, rel = [], []
    for (t, v, q, obs), pt in zip(steps, true_rel):
        est.predict(t, v, q)
        for ti, tc in obs:
            est.update(ti, tc, R_B_C, t_b_c)
        if t >= settle_s:
            e = float(np.linalg.norm(est.position_ned_m - pt))
            errs.append(e)
            rel.append(e / float(np.linalg.norm(pt)))
    errs = np.array(errs)
    return float(np.sqrt(np.mean(errs ** 2))), float(np.max(rel))


# --------------------------------------------------------------------------- helpers

def test_numpy_helpers_match_the_project_rotations():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.standard_normal(4)
        np.testing.assert_allclose(est_mod.quat_to_dcm(q), quat_to_dcm(q), atol=1e-14)
    q0 = quat_from_euler(0.0, 0.0, 0.0)
    q1 = quat_from_euler(0.8, 0.0, 0.0)
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.25), quat_from_euler(0.2, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(quat_slerp(q0, -q1, 0.5), quat_from_euler(0.4, 0.0, 0.0), atol=1e-12)  # short arc
    np.testing.assert_allclose(quat_slerp(q0, q1, 1.0), q1, atol=1e-12)
    # the measurement inverts the camera geometry exactly, lever arm included
    p, _, q = truth(1.3, 0.3, 0.5)
    R = quat_to_dcm(q)
    t_cam = R_B_C.T @ (R.T @ (PAD_NED - p) - T_B_C)
    np.testing.assert_allclose(vehicle_minus_pad_ned_m(t_cam, R, R_B_C, T_B_C), p - PAD_NED, atol=1e-12)
    # without it (the paper's Eq. 3) it is the camera's position
    np.testing.assert_allclose(vehicle_minus_pad_ned_m(t_cam, R, R_B_C), p + R @ T_B_C - PAD_NED, atol=1e-12)


# --------------------------------------------------------------------------- the paper's mode

def literal_algorithm_1(steps, K, p0=None, dt_fixed=None):
    """Algorithm 1 of the paper, written out line by line (Eq. 2's sign, see the module docstring)."""
    p = None if p0 is None else np.array(p0, dtype=float)
    C_b_c = R_B_C
    out = []
    t_prev = None
    for t, v, q, obs in steps:
        dt = dt_fixed if dt_fixed is not None else (0.0 if t_prev is None else t - t_prev)
        t_prev = t
        if p is not None:
            p = p + v * dt                                   # line 1
        C_i_b = quat_to_dcm(q)                              # attitude at this time step
        for _, t_tag in obs:                                 # lines 2-5: a detection with a pose
            y = -C_i_b @ C_b_c @ t_tag                       # line 6
            p = y if p is None else p + K * (y - p)          # line 7 / Eq. 2
        out.append(None if p is None else p.copy())
    return out


@pytest.mark.parametrize("K,p0,dt_fixed", [(PAPER_GAIN_DEFAULT, None, None), (0.35, (1.0, -2.0, -7.0), None),
                                           (1.0, None, 1.0 / RATE_HZ), (0.05, (0.0, 0.0, 0.0), 0.004)])
def test_paper_mode_is_algorithm_1(K, p0, dt_fixed):
    steps, _ = flight(T=3.0, latency_s=0.05, roll_amp=0.3)
    ref = literal_algorithm_1(steps, K, p0, dt_fixed)
    est = PaperEstimator(K, dt_s=dt_fixed, p0_ned_m=p0)
    worst = 0.0
    for (t, v, q, obs), r in zip(steps, ref):
        est.predict(t, v, q)
        for ti, tc in obs:
            assert est.update(ti, tc, R_B_C, T_B_C)          # the lever arm is ignored in the paper's mode
        if r is None:
            assert est.position_ned_m is None
        else:
            worst = max(worst, float(np.max(np.abs(est.position_ned_m - r))))
    assert worst <= 1e-12
    assert est.covariance is None
    assert est.stats["accepted"] == sum(len(s[3]) for s in steps)
    assert est.stats["rejected_outliers"] == est.stats["rejected_stale"] == est.stats["resets"] == 0


def test_paper_mode_accepts_everything_finite():
    est = PaperEstimator(0.5)
    assert not est.update(0.0, [0.0, 0.0, 5.0], R_B_C)       # no attitude yet
    assert est.stats["rejected_invalid"] == 1
    est.predict(0.0, np.zeros(3), [1.0, 0.0, 0.0, 0.0])
    assert est.update(-100.0, [0.0, 0.0, 5.0], R_B_C)        # the timestamp plays no part
    np.testing.assert_allclose(est.position_ned_m, [0.0, 0.0, -5.0])
    assert est.update(+100.0, [5.0, 0.0, 5.0], R_B_C)        # nor is there a gate: 5 m off, half taken
    np.testing.assert_allclose(est.position_ned_m, [0.0, -2.5, -5.0])
    assert not est.update(0.0, [np.nan, 0.0, 5.0], R_B_C)
    assert est.stats == {"accepted": 2, "rejected_outliers": 0, "rejected_stale": 0, "rejected_future": 0,
                         "rejected_invalid": 2, "resets": 0, "bad_predict": 0}


# --------------------------------------------------------------------------- KF against the paper

def _paper_sweep(steps, true_rel):
    """RMS error of the paper's mode for a grid of gains, without and with the lever arm."""
    return {(K, lever): fly(PaperEstimator(K, use_lever_arm=lever), steps, true_rel)[0]
            for K in (0.05, 0.1, 0.2, 0.3, 0.5, 1.0) for lever in (False, True)}


def test_kf_converges_from_a_wrong_prior():
    steps, true_rel = flight(latency_s=0.05, roll_amp=0.25)
    kf = KalmanEstimator()
    t, v, q, _ = steps[0]
    kf.predict(t, v, q)
    kf.initialize(true_rel[0] + np.array([1.0, -1.0, 0.5]), np.eye(3))
    rms, worst_rel = fly(kf, steps[1:], true_rel[1:], settle_s=3.0)
    print(f"\nKF from a 1.5 m wrong prior, after 3 s: rms {rms:.4f} m, worst {100 * worst_rel:.2f} % of range")
    assert worst_rel < 0.02 and rms < 0.03
    assert kf.stats["resets"] == 0 and kf.stats["rejected_outliers"] <= 2


def test_kf_beats_the_paper_without_latency():
    steps, true_rel = flight(latency_s=0.0, roll_amp=0.0)
    kf_rms, kf_rel = fly(KalmanEstimator(), steps, true_rel)
    sweep = _paper_sweep(steps, true_rel)
    best = min(sweep.values())
    print(f"\nno latency, no attitude motion: KF rms {kf_rms:.4f} m (worst {100 * kf_rel:.2f} % of range); "
          f"paper K={PAPER_GAIN_DEFAULT} {sweep[(PAPER_GAIN_DEFAULT, False)]:.4f} m, "
          f"with lever arm {sweep[(PAPER_GAIN_DEFAULT, True)]:.4f} m, best of the sweep {best:.4f} m")
    assert kf_rel < 0.02
    assert kf_rms < sweep[(PAPER_GAIN_DEFAULT, False)] / 3        # the paper's mode drops the lever arm
    assert kf_rms < 1.1 * best   # on par with the best gain of the sweep (tuned on this very data), lever arm added


@pytest.mark.parametrize("latency_s,roll_amp", [(0.05, 0.25), (0.08, 0.35)])
def test_kf_beats_the_paper_with_latency_and_attitude_motion(latency_s, roll_amp):
    steps, true_rel = flight(latency_s=latency_s, roll_amp=roll_amp)
    kf_rms, kf_rel = fly(KalmanEstimator(), steps, true_rel)
    sweep = _paper_sweep(steps, true_rel)
    best = min(sweep.values())
    print(f"\nlatency {latency_s * 1e3:.0f} ms, roll {math.degrees(roll_amp):.0f} deg: KF rms {kf_rms:.4f} m "
          f"(worst {100 * kf_rel:.2f} % of range); paper K={PAPER_GAIN_DEFAULT} "
          f"{sweep[(PAPER_GAIN_DEFAULT, False)]:.4f} m, best of the sweep {best:.4f} m")
    assert kf_rel < 0.02
    assert kf_rms < 0.2 * best


def test_latency_compensation_matters():
    steps, true_rel = flight(latency_s=0.08, roll_amp=0.35, roll_hz=0.5)
    full = fly(KalmanEstimator(), steps, true_rel)[0]
    latest_attitude = fly(KalmanEstimator(compensate_attitude=False), steps, true_rel)[0]
    none = fly(KalmanEstimator(compensate_attitude=False, compensate_position=False), steps, true_rel)[0]
    print(f"\n80 ms latency, rolling: KF rms {full:.4f} m with the image-time attitude, "
          f"{latest_attitude:.4f} m with the latest attitude, {none:.4f} m with no compensation")
    assert full < 0.2 * latest_attitude and latest_attitude <= none
    # without attitude motion, propagating the state back to the image time still pays (vehicle at ~1 m/s)
    steps, true_rel = flight(latency_s=0.08, roll_amp=0.0)
    full = fly(KalmanEstimator(), steps, true_rel)[0]
    no_back = fly(KalmanEstimator(compensate_position=False), steps, true_rel)[0]
    print(f"80 ms latency, level: KF rms {full:.4f} m, without back-propagation {no_back:.4f} m")
    assert full < 0.7 * no_back


# --------------------------------------------------------------------------- gate, reset, timing

HOVER_REL = np.array([0.3, -0.2, -5.0])   # vehicle minus pad of the hovering flights


def hover_t_cam(t_image_s, roll_amp=0.2):
    """The exact pad position in the camera frame for the hovering flight at ``t_image_s``."""
    _, _, q = truth(t_image_s, roll_amp, 0.5, moving=False)
    return R_B_C.T @ (quat_to_dcm(q).T @ (-HOVER_REL) - T_B_C)


def _settled_kf(T=3.0, **kw):
    steps, true_rel = flight(T=T, latency_s=0.05, roll_amp=0.2, moving=False)
    kf = KalmanEstimator(**kw)
    fly(kf, steps, true_rel)
    return kf, steps, true_rel


def test_outlier_is_rejected_and_counted():
    kf, steps, true_rel = _settled_kf()
    t = steps[-1][0]
    before, P_before, n_before = kf.position_ned_m, kf.covariance, kf.stats["accepted"]
    ti = t - 0.05
    t_cam = hover_t_cam(ti)
    assert not kf.update(ti, t_cam + np.array([5.0, 0.0, 0.0]), R_B_C, T_B_C)
    assert kf.stats["rejected_outliers"] == 1 and kf.stats["accepted"] == n_before
    np.testing.assert_array_equal(kf.position_ned_m, before)
    np.testing.assert_array_equal(kf.covariance, P_before)
    assert kf.update(ti, t_cam, R_B_C, T_B_C)                 # the next good one is taken
    assert np.linalg.norm(kf.position_ned_m - true_rel[-1]) < 0.05


def test_scattered_outliers_never_reset():
    kf, steps, true_rel = _settled_kf()
    t = steps[-1][0]
    rng = np.random.default_rng(5)
    for i in range(12):
        d = rng.standard_normal(3)
        t_cam = hover_t_cam(t) + 5.0 * d / np.linalg.norm(d)
        assert not kf.update(t, t_cam, R_B_C, T_B_C)
    assert kf.stats["rejected_outliers"] == 12 and kf.stats["resets"] == 0
    assert np.linalg.norm(kf.position_ned_m - true_rel[-1]) < 0.05


def test_pad_moved_leads_to_a_reset():
    jump_t = 3.0
    steps, true_rel = flight(T=5.0, latency_s=0.05, roll_amp=0.2, moving=False, pad_jump_at_s=jump_t,
                             pad_jump_ned_m=(1.0, 0.0, 0.0))
    kf = KalmanEstimator(reset_after=5)
    old = true_rel[0]
    reset_seen_at = None
    for (t, v, q, obs), pt in zip(steps, true_rel):
        kf.predict(t, v, q)
        for ti, tc in obs:
            kf.update(ti, tc, R_B_C, T_B_C)
        if kf.stats["resets"] and reset_seen_at is None:
            reset_seen_at = t
        if t > jump_t and not kf.stats["resets"]:
            assert np.linalg.norm(kf.position_ned_m - old) < 0.1   # held against the first rejections
    assert kf.stats["resets"] == 1 and kf.stats["rejected_outliers"] == 5
    # the 5th image after the jump, taken at 3 s + 4/30 s, arrives 50 ms later
    assert reset_seen_at == pytest.approx(jump_t + 4 / VISION_HZ + 0.05, abs=1.5 / RATE_HZ)
    assert np.linalg.norm(kf.position_ned_m - true_rel[-1]) < 0.05


def test_stale_and_future_observations_are_refused():
    kf, steps, _ = _settled_kf(history_s=1.0)
    t = steps[-1][0]
    t_cam = hover_t_cam(t)
    before = kf.position_ned_m
    s0 = kf.stats
    assert not kf.update(t - 1.2, t_cam, R_B_C, T_B_C)
    assert not kf.update(t + 0.1, t_cam, R_B_C, T_B_C)
    assert not kf.update(t + 0.0015, t_cam, R_B_C, T_B_C)
    s = kf.stats
    assert s["rejected_stale"] == s0["rejected_stale"] + 1 and s["rejected_future"] == s0["rejected_future"] + 2
    np.testing.assert_array_equal(kf.position_ned_m, before)
    assert kf.update(t - 0.99, hover_t_cam(t - 0.99), R_B_C, T_B_C)   # inside the history
    assert kf.update(t + 0.0005, t_cam, R_B_C, T_B_C)          # within the tolerance: taken as "now"
    # before any predict there is no attitude: refused, counted, no exception
    fresh = KalmanEstimator()
    assert not fresh.update(0.0, t_cam, R_B_C, T_B_C) and fresh.stats["rejected_invalid"] == 1
    assert fresh.position_ned_m is None and fresh.covariance is None
    # predict samples that go back in time or are not finite are ignored and counted
    fresh.predict(1.0, np.zeros(3), [1.0, 0.0, 0.0, 0.0])
    fresh.predict(0.5, np.zeros(3), [1.0, 0.0, 0.0, 0.0])
    fresh.predict(1.1, [np.nan, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    assert fresh.stats["bad_predict"] == 2 and fresh.t_s == 1.0


def test_far_measurements_are_trusted_less():
    """Same prior, a consistent measurement at 2 m and at 20 m: the gain and the covariance shrink differ."""
    out = {}
    for rng_m in (2.0, 20.0):
        kf = KalmanEstimator()
        q = quat_from_euler(0.1, -0.05, 0.3)
        kf.predict(0.0, np.zeros(3), q)
        p = np.array([0.5, -0.3, -math.sqrt(rng_m ** 2 - 0.34)])
        kf.initialize(p, 0.1 ** 2 * np.eye(3))
        t_cam = R_B_C.T @ (quat_to_dcm(q).T @ (-p))
        assert abs(np.linalg.norm(t_cam) - rng_m) < 1e-9
        assert kf.update(0.0, t_cam, R_B_C)
        out[rng_m] = (np.trace(kf.last_gain) / 3, 0.1 ** 2 - np.trace(kf.covariance) / 3)
    (k2, shrink2), (k20, shrink20) = out[2.0], out[20.0]
    print(f"\nKalman gain {k2:.3f} at 2 m, {k20:.3f} at 20 m; variance shrink {shrink2:.2e} / {shrink20:.2e} m^2")
    assert k2 > 0.9 and k20 < 0.4 and shrink2 > 2 * shrink20
    kf = KalmanEstimator()
    assert kf.measurement_sigma_m(20.0) == pytest.approx(0.01 + 0.006 * 20.0)


def test_estimate_result_and_stats_are_copies():
    kf, _, _ = _settled_kf()
    e = kf.estimate
    assert e.t_s == kf.t_s and e.cov_ned_m2.shape == (3, 3)
    e.pos_ned_m[:] = 99.0
    kf.stats["accepted"] = -1
    assert np.all(kf.position_ned_m != 99.0) and kf.stats["accepted"] > 0
    with pytest.raises(AttributeError):
        e.t_s = 0.0
    c = copy.deepcopy(kf)
    assert np.array_equal(c.position_ned_m, kf.position_ned_m)
