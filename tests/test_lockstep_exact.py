"""The lockstep world's shortcuts give the numbers of the plain computations, bit for bit: the truth metrics'
plain-float estimates (``_Tracker.leg_floats``, ``hold_floats``), the waypoint-reached test
(``onboard.core.flight._within``), the wind written in place (``WindModel.step_into``) and the compiled advance
that hands the FDI bank each sample (``SimVehicle.advance_fdi``). The last is also the guard against a stale numba
cache (``onboard/flight/jit.py``): the vehicle's compiled call holds its own copy of the bank's per-sample rule
(``onboard.fdi.bank.fdi_feed_one``), which numba does not recompile when only ``onboard/fdi/bank.py`` changes; a
failure of it after such an edit alone may be that (delete ``onboard/sim/__pycache__/vehicle.*.nb[ic]``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard import params
from onboard.core.flight import _within
from onboard.sim.scenarios import _Tracker
from onboard.sim.wind import WindModel


def test_the_trackers_float_estimates_keep_the_exact_maxima():
    """Paths near legs and held points, far from the origin too, with positions that come back to within rounding
    of the maximum so far: the estimating tracker ends with the same maxima as the one that computes each."""
    rng = np.random.default_rng(5)
    for scale in (1.0, 20.0, 3e4):
        exact, est = _Tracker(), _Tracker()
        legs = [(rng.normal(0.0, scale, 3), rng.normal(0.0, scale, 3)) for _ in range(4)]
        legs.append((legs[0][0], legs[0][0].copy()))  # a leg of no length
        for a, b in legs:
            best = None
            for k in range(300):
                s = rng.uniform(-0.2, 1.2)
                pos = a + s * (b - a) + rng.normal(0.0, 0.05, 3)
                if best is not None and k % 7 == 0:  # the point that made the maximum, again, or a hair off it
                    pos = best + rng.choice([0.0, 1e-15, -1e-15]) * scale
                elif k % 5 == 0:
                    best = pos.copy()
                px, py, pz = pos.tolist()
                exact.leg(pos, a, b)
                est.leg_floats(pos, px, py, pz, a, b)
                exact.hold(pos, b)
                est.hold_floats(pos, px, py, pz, b)
                assert est.max_cross_track_m == exact.max_cross_track_m
                assert est.max_hold_error_m == exact.max_hold_error_m
        nan = np.array([math.nan, 0.0, 0.0])  # a diverged state: as the exact computation takes it
        exact.leg(nan, a, b)
        est.leg_floats(nan, math.nan, 0.0, 0.0, a, b)
        assert est.max_cross_track_m == exact.max_cross_track_m


def test_the_waypoint_test_answers_as_numpys_norm():
    """Points well inside, well outside, and within rounding of the acceptance radius (where the estimate hands
    over to ``np.linalg.norm``), and not-a-number positions."""
    rng = np.random.default_rng(9)
    for _ in range(3000):
        target = rng.normal(0.0, rng.choice([1.0, 50.0, 1e4]), 3)
        radius = float(rng.choice([0.3, 1.0, 2.5]))
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        d = radius * float(rng.choice([0.5, 1.0 - 1e-15, 1.0, 1.0 + 1e-15, 1.0 + 1e-10, 2.0]))
        pos = tuple((target + d * u).tolist())
        assert _within(pos, target, radius) == bool(np.linalg.norm(np.array(pos) - target) <= radius)
        # just outside the band where the estimate hands over (``_within``'s tolerance, a few times over, and
        # 1e-8 of the radius where that is wider): the float estimate decides alone, as numpy's norm does
        tol = 1e-9 * (1.0 + float(np.abs(target).sum()) + float(np.abs(target + radius * u).sum()) + radius)
        for off in (3.0 * tol, 1e-8 * radius + 3.0 * tol, 1e-7 * radius + 3.0 * tol):
            for sign in (-1.0, 1.0):
                pos = tuple((target + (radius + sign * off) * u).tolist())
                assert _within(pos, target, radius) == (sign < 0)
                assert _within(pos, target, radius) == bool(np.linalg.norm(np.array(pos) - target) <= radius)
    # float32 coordinates, a hair outside the radius, that float32 arithmetic would put inside, past the band
    pos = tuple(np.float32(float.fromhex(h)) for h in ("0x1.bf039ep-1", "-0x1.d73cfp-2", "0x1.49fec6p-3"))
    assert _within(pos, np.zeros(3), 1.0) == bool(np.linalg.norm(np.array(pos) - np.zeros(3)) <= 1.0) is False
    assert _within((math.nan, 0.0, 0.0), np.zeros(3), 1.0) is False


def test_wind_written_in_place_is_the_wind_returned():
    a, b = (WindModel(6.0, 30.0, 0.3, 2.0, 0.02, np.random.default_rng(3)) for _ in range(2))
    out = np.zeros(3)
    for _ in range(600):  # past a block of drawn normals
        b.step_into(out)
        assert np.array_equal(a.step(), out)


@pytest.mark.parametrize("persistence_s", [None, 0.0])
def test_a_compiled_advance_that_feeds_the_bank_is_the_bank_stepped_on_each_sample(persistence_s):
    """``SimVehicle.advance_fdi`` (the bank handed each sample inside the compiled call, ``FdiBank.feed_inputs`` /
    ``fed``) against sub-steps advanced alone and each sample through ``FdiBank.step``: on the gear (bank off),
    the climb through the bank's height (its start), quiet flight, then a rotor lost (loud samples, the call
    stopping at each, up to the detection); the same vehicle, observers, decisions and counts throughout. With
    ``detect_persistence_s`` 0 every decided sample detects, quiet ones too: the bank admits no feeding
    (``FdiBank.feed_ready``), and every sample goes through ``step``."""
    from onboard.fdi.bank import FdiBank
    from onboard.sim.vehicle import SimVehicle

    airframe, controller, sim, fdi = (params.load(n) for n in ("airframe", "controller", "sim", "fdi"))
    if persistence_s is not None:
        fdi = fdi.with_values(detect_persistence_s=persistence_s)
    fed_v, alone_v = (SimVehicle(airframe, controller, sim, np.random.default_rng(2)) for _ in range(2))
    fed_b, alone_b = FdiBank(airframe, fdi), FdiBank(airframe, fdi)
    sub = sim["physics_rate_hz"] // fdi["fdi_rate_hz"]
    n_sub = fed_v.block_steps // sub
    seen = {"stops": 0, "starts": 0, "fed": 0}
    for tick in range(500):
        if tick == 10:
            for v in (fed_v, alone_v):
                v.takeoff(3.0)
        if tick == 300:
            for v in (fed_v, alone_v):
                v.set_rotor_factor(2, 0.0)
        for _ in range(n_sub):
            alone_v.advance(sub)
            v = alone_v
            alone_b.step(v.imu_t_s, v.imu[:3], v.fs.thrust_cmd, v.fs.tilt_cmd, v.airborne, -v.fs.pos_est.item(2))
        i = 0
        while i < n_sub:
            if not fed_b.feed_ready():  # detected: each sample through step, as the lockstep world does then
                fed_v.advance(sub)
                v = fed_v
                fed_b.step(v.imu_t_s, v.imu[:3], v.fs.thrust_cmd, v.fs.tilt_cmd, v.airborne, -v.fs.pos_est.item(2))
                i += 1
                continue
            was_active = fed_b.active
            seen["fed"] += 1
            rec, taken, active = fed_v.advance_fdi((n_sub - i) * sub, sub, -math.inf, fed_b.feed_inputs())
            seen["starts"] += active and not was_active
            if fed_b.fed(taken, active, fed_v.imu_t_s):
                fed_b.decide_stepped()
                seen["stops"] += rec.shape[0] < n_sub - i
            i += rec.shape[0]
        for v in (fed_v, alone_v):
            v.update_modes(v.block_steps * v.dt_s)
        assert np.array_equal(fed_v.ws.rb, alone_v.ws.rb) and np.array_equal(fed_v.imu, alone_v.imu)
        assert np.array_equal(fed_b.residuals, alone_b.residuals) and fed_b.decision == alone_b.decision
        assert (fed_b._above_s, fed_b._candidate, fed_b._candidate_s, fed_b.active, fed_b.t_s) == \
            (alone_b._above_s, alone_b._candidate, alone_b._candidate_s, alone_b.active, alone_b.t_s)
    assert alone_b.decision.detected_t_s is not None and alone_b.decision.withdrawn == fed_b.decision.withdrawn
    if persistence_s is None:
        assert seen["starts"] == 1 and seen["stops"] >= 1
    else:
        assert seen["fed"] == 0 and alone_b.decision.withdrawn > 0  # detected on quiet samples, then withdrawn
