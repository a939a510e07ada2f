"""Effectiveness matrices (golden values from the paper) and allocation properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from onboard import params
from onboard.flight.allocation import allocate, row_weights
from onboard.flight.geometry import (FailureState, RotorGeometry, effectiveness, effectiveness_full,
                                     failure_matrix, rotor_axes, rotor_index, rotor_number)

GEOM = RotorGeometry.from_airframe(params.load("airframe"))
F_MAX = GEOM.max_thrust_n


def test_matrix_a_equals_the_papers():
    d, kt, r3 = 0.275, 0.016, math.sqrt(3.0)
    paper = np.array([
        [-d / 2, d / 2, d, d / 2, -d / 2, -d],
        [r3 * d / 2, r3 * d / 2, 0, -r3 * d / 2, -r3 * d / 2, 0],
        [kt, -kt, kt, -kt, kt, -kt],
        [-1, -1, -1, -1, -1, -1],
    ])
    np.testing.assert_allclose(effectiveness(GEOM), paper, rtol=0, atol=1e-15)


def test_tilt_turns_the_axis_tangentially_and_adds_yaw():
    alpha = math.radians(25.0)
    tilt = np.zeros(6)
    tilt[rotor_index(4)] = alpha
    n = rotor_axes(GEOM, tilt)[rotor_index(4)]
    psi = math.radians(-150.0)
    np.testing.assert_allclose(n, [-math.sin(alpha) * math.sin(psi), math.sin(alpha) * math.cos(psi),
                                   -math.cos(alpha)], atol=1e-15)
    col = effectiveness_full(GEOM, tilt)[:, rotor_index(4)]
    # yaw: d sin(alpha) from the tilt, and rotor 4's drag torque (spin -1) scaled by cos(alpha)
    assert col[2] == pytest.approx(0.275 * math.sin(alpha) - 0.016 * math.cos(alpha), abs=1e-15)
    assert math.hypot(col[3], col[4]) == pytest.approx(math.sin(alpha), abs=1e-15)  # it pushes sideways
    assert col[5] == pytest.approx(-math.cos(alpha), abs=1e-15)


def test_failure_matrix_zeroes_the_failed_column_only():
    state = FailureState(failed_rotor=3, tilted_rotor=1, tilt_rad=0.2)
    A = failure_matrix(GEOM, state)
    assert np.all(A[:, rotor_index(3)] == 0.0)
    tilted = effectiveness(GEOM, state.tilts_rad())
    for r in (2, 4, 5, 6, 1):
        np.testing.assert_array_equal(A[:, rotor_index(r)], tilted[:, rotor_index(r)])


def test_rotor_numbers_are_one_based_at_the_edges():
    assert [rotor_index(n) for n in range(1, 7)] == list(range(6))
    assert [rotor_number(i) for i in range(6)] == list(range(1, 7))
    for bad in (0, 7, -1, 2.0, True):
        with pytest.raises(ValueError):
            rotor_index(bad)
    with pytest.raises(ValueError):
        FailureState(failed_rotor=2, tilted_rotor=2, tilt_rad=0.1)


#: below this (0.006 deg, finer than any tilt servo resolves) a tilt adds about d sin(tilt) < 3e-5 N m of yaw, under
#: the allocator's rank tolerance (sqrt(eps) of the weighted matrix): it allocates as for the untilted rotor and may
#: leave that much yaw unallocated (test_a_tilt_below_the_rank_tolerance_leaves_at_most_its_own_yaw)
TINY_TILT_RAD = 1e-4

states = st.one_of(
    st.just(FailureState()),
    st.integers(1, 6).map(lambda k: FailureState(failed_rotor=k)),
    st.tuples(st.integers(1, 6), st.integers(1, 6), st.floats(-0.7, 0.7)).filter(
        lambda t: t[0] != t[1] and (t[2] == 0.0 or abs(t[2]) >= TINY_TILT_RAD)).map(
        lambda t: FailureState(failed_rotor=t[0], tilted_rotor=t[1], tilt_rad=t[2])),
)


@pytest.mark.parametrize("tilt_rad", [1e-5, -1e-5, 5e-5, -9e-5])
def test_a_tilt_below_the_rank_tolerance_leaves_at_most_its_own_yaw(tilt_rad):
    # found by hypothesis: rotor 1 failed, rotor 2 tilted by -1e-5 rad, thrusts (0, 0, 4, 0, 0, 1) N: the allocation
    # took the untilted geometry's equivalent (0, 1, 3, 0, 1, 0) and left 2.8e-6 N m of yaw
    state = FailureState(failed_rotor=1, tilted_rotor=2, tilt_rad=tilt_rad)
    A = failure_matrix(GEOM, state)
    w = A @ np.array([0.0, 0.0, 4.0, 0.0, 0.0, 1.0])
    al = allocate(A, w, F_MAX)
    assert np.all(al.thrust_n >= 0.0) and np.all(al.thrust_n <= F_MAX) and al.thrust_n[0] == 0.0
    np.testing.assert_allclose(al.unallocated_wrench[[0, 1, 3]], 0.0, atol=1e-6)  # roll, pitch, thrust exact
    assert abs(al.unallocated_wrench[2]) <= 2.0 * 0.275 * abs(math.sin(tilt_rad))  # yaw: the tilt's own lever
thrusts = st.lists(st.floats(0.0, F_MAX), min_size=6, max_size=6).map(np.array)


@settings(max_examples=300, deadline=None)
@given(state=states, f_true=thrusts)
def test_attainable_wrench_is_allocated_exactly_within_bounds(state, f_true):
    A = failure_matrix(GEOM, state)
    w = A @ f_true
    al = allocate(A, w, F_MAX)
    assert np.all(al.thrust_n >= 0.0) and np.all(al.thrust_n <= F_MAX)
    assert al.thrust_n[~state.alive()].tolist() == [0.0] * int((~state.alive()).sum())
    np.testing.assert_allclose(al.unallocated_wrench, 0.0, atol=1e-6)
    np.testing.assert_allclose(A @ al.thrust_n, w, atol=1e-6)


@settings(max_examples=300, deadline=None)
@given(state=states, f_true=thrusts, yaw_extra=st.floats(0.05, 2.0), sign=st.sampled_from([-1.0, 1.0]),
       scale=st.floats(0.1, 10.0))
def test_yaw_is_given_up_before_roll_pitch_and_thrust(state, f_true, yaw_extra, sign, scale):
    A = failure_matrix(GEOM, state)
    w = A @ f_true
    w[2] += sign * yaw_extra * scale  # beyond what any rotor can add in yaw on top of this roll/pitch/thrust
    al = allocate(A, w, F_MAX)
    assert np.all(al.thrust_n >= 0.0) and np.all(al.thrust_n <= F_MAX)
    # roll, pitch and thrust stay exact up to 0.1 % of the yaw given up (the priority weights' trade)
    rpt = al.unallocated_wrench[[0, 1, 3]]
    assert np.all(np.abs(rpt) <= 1e-3 * abs(al.unallocated_wrench[2]) + 1e-6)
    # whatever yaw was left is no more than the request added, and never of the other sign
    assert abs(al.unallocated_wrench[2]) <= yaw_extra * scale + 1e-6


def test_saturation_and_unallocated_part_are_reported():
    A = effectiveness(GEOM)
    al = allocate(A, np.array([0.0, 0.0, 0.0, -6.5 * F_MAX]), F_MAX)  # more thrust than six rotors give
    assert al.saturated.all()
    np.testing.assert_allclose(al.thrust_n, F_MAX)
    assert al.unallocated_wrench[3] == pytest.approx(-0.5 * F_MAX)
    hover = allocate(A, np.array([0.0, 0.0, 0.0, -27.0]), F_MAX)
    assert not hover.saturated.any()
    np.testing.assert_allclose(hover.thrust_n, 4.5, atol=1e-9)  # the smallest thrusts: equal shares


def test_allocate_rejects_malformed_input():
    A = effectiveness(GEOM)
    with pytest.raises(ValueError, match="4 x n"):
        allocate(A[:3], np.zeros(4), F_MAX)
    with pytest.raises(ValueError, match="finite"):
        allocate(A, np.array([0.0, np.nan, 0.0, -10.0]), F_MAX)


def test_row_weights_normalise_rows():
    A = effectiveness(GEOM)
    W = row_weights(A)
    np.testing.assert_allclose(np.linalg.norm(W[:, None] * A, axis=1), [1.0, 1.0, 0.001, 1.0])
