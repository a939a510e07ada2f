"""Closed-loop flights of the simulator with the flight-controller model.

Bounds stated here (and in the issue's closing note), from the truth:
calm hover holds within 0.10 m; in 3 m/s mean wind (with 30 % gusts) hover holds
within 0.30 m and the waypoint square stays within 1.0 m of its path and lands
within 0.25 m of its target.
"""

import dataclasses
import math

import numpy as np
import pytest

from onboard import params
from onboard.flight.geometry import FailureState
from onboard.flight.reconfig import table_from_airframe
from onboard.flight.rotations import quat_to_euler
from onboard.msgs import FlightMode, FlightOutcome
from onboard.sim.scenarios import run_scenario
from onboard.sim.vehicle import SimVehicle

AIRFRAME = params.load("airframe")
WALL_FIELDS = {"wall_s", "realtime_factor"}


def _comparable(report):
    d = dataclasses.asdict(report)
    return {k: v for k, v in d.items() if k not in WALL_FIELDS}


def test_hover_in_calm_air_holds_within_ten_centimetres():
    r = run_scenario("hover", seed=1)
    assert r.outcome == FlightOutcome.LANDED
    assert r.extra["max_hold_error_m"] <= 0.10
    assert r.landing_error_m <= 0.10
    assert 0.0 < r.touchdown_speed_m_s <= 0.6
    assert r.max_tilt_deg < 5.0


def test_waypoints_passes_every_waypoint_and_lands():
    r = run_scenario("waypoints", seed=2)
    assert r.outcome == FlightOutcome.LANDED
    assert r.waypoints_total == 4 and r.waypoints_reached == 4
    assert max(r.extra["waypoint_min_distance_m"]) <= 1.0  # the acceptance radius
    assert r.landing_error_m <= 0.2
    assert r.max_position_error_m <= 1.0


@pytest.mark.parametrize("seed", [0, 3])
def test_waypoints_in_3_m_s_wind_stays_within_a_metre(seed):
    r = run_scenario("waypoints", seed=seed, wind_m_s=3.0)
    assert r.wind_m_s == 3.0
    assert r.outcome == FlightOutcome.LANDED
    assert r.waypoints_reached == 4
    assert r.max_position_error_m <= 1.0
    assert r.landing_error_m <= 0.25


def test_hover_in_3_m_s_wind_holds_within_thirty_centimetres():
    r = run_scenario("hover", seed=4, wind_m_s=3.0)
    assert r.outcome == FlightOutcome.LANDED
    assert r.extra["max_hold_error_m"] <= 0.30


def test_wind_actually_pushes_the_vehicle():
    calm = run_scenario("hover", seed=5)
    windy = run_scenario("hover", seed=5, wind_m_s=3.0)
    assert windy.max_tilt_deg > calm.max_tilt_deg + 1.0  # it must lean into the wind


def test_same_seed_same_report_bit_for_bit():
    a = run_scenario("waypoints", seed=11, wind_m_s=3.0)
    b = run_scenario("waypoints", seed=11, wind_m_s=3.0)
    c = run_scenario("waypoints", seed=12, wind_m_s=3.0)
    assert _comparable(a) == _comparable(b)
    assert _comparable(a) != _comparable(c)


def test_time_limit_gives_timeout():
    r = run_scenario("hover", seed=0, duration_s=4.0)
    assert r.outcome == FlightOutcome.TIMEOUT
    assert r.sim_duration_s == pytest.approx(4.0, abs=0.02)
    assert r.landing_error_m is None


def _vehicle(seed=0):
    return SimVehicle(AIRFRAME, params.load("controller"), params.load("sim"), np.random.default_rng(seed),
                      reconfiguration=table_from_airframe(AIRFRAME))


def _fly_with_failure(rotor: int, allocation: str, seconds_after: float = 12.0):
    """Hover at 6 m, fail ``rotor`` at 10 s, switch the allocation 0.1 s later (as FDI would)."""
    v = _vehicle(seed=rotor)
    v.takeoff(6.0)
    while v.t_s < 10.0:
        v.step()
    v.set_rotor_factor(rotor, 0.0)
    held = v.ws.rb[0:3].copy()
    t_fail = v.t_s
    switched = False
    worst = dict(err_m=0.0, yaw_deg=0.0)
    while v.t_s < t_fail + seconds_after:
        v.step()
        if not switched and v.t_s >= t_fail + 0.1:
            if allocation == "reconfigured":
                v.reconfigure_for(rotor)
            elif allocation == "untilted":
                v.set_failure_state(FailureState(failed_rotor=rotor))
            switched = True
        worst["err_m"] = max(worst["err_m"], float(np.linalg.norm(v.ws.rb[0:3] - held)))
        worst["yaw_deg"] = max(worst["yaw_deg"], abs(math.degrees(quat_to_euler(v.ws.rb[6:10])[2])))
        if v.rotor_strike or v.touchdown() is not None:
            break
    return v, worst


@pytest.mark.parametrize("rotor", [1, 2, 3, 4, 5, 6])
def test_reconfigured_allocation_holds_position_and_heading_after_a_rotor_loss(rotor):
    v, worst = _fly_with_failure(rotor, "reconfigured")
    assert not v.rotor_strike and v.touchdown() is None
    state = v.failure_state
    assert state.failed_rotor == rotor and state.tilted_rotor is not None
    # the servo really moved to the commanded tilt, at its own rate
    assert v.ws.tilt_rad[state.tilted_rotor - 1] == pytest.approx(state.tilt_rad, abs=1e-9)
    assert v.ws.thrust_n[rotor - 1] < 1e-3
    assert worst["err_m"] <= 0.35
    assert worst["yaw_deg"] <= 5.0
    # and it still lands
    v.land()
    while v.mode != FlightMode.DISARMED and v.t_s < 60.0:
        v.step()
    td = v.touchdown()
    assert td is not None and v.disarmed_after_landing and not v.rotor_strike
    assert td.vertical_speed_m_s < 0.6


@pytest.mark.parametrize("rotor", [1, 4])
def test_without_tilt_the_hexarotor_loses_its_heading(rotor):
    # no yaw margin after a failure (the reconfiguration table's point): it stays up but turns away
    v, worst = _fly_with_failure(rotor, "untilted")
    assert not v.rotor_strike and v.touchdown() is None
    assert worst["yaw_deg"] > 30.0


def test_without_reconfiguration_the_vehicle_crashes():
    v, _ = _fly_with_failure(3, "nominal")
    assert v.rotor_strike or (v.touchdown() is not None and v.touchdown().vertical_speed_m_s > 2.0)


def test_velocity_setpoints_are_followed_within_bounds():
    v = _vehicle()
    v.takeoff(5.0)
    while v.mode != FlightMode.POSITION:
        v.step()
    v.set_velocity((1.5, -0.5, 0.0))
    for _ in range(5 * 50):
        v.step()
    np.testing.assert_allclose(v.ws.rb[3:6], [1.5, -0.5, 0.0], atol=0.15)
    v.set_velocity((20.0, 0.0, 0.0))  # beyond the FC's speed limit: it is bounded
    for _ in range(8 * 50):
        v.step()
    assert v.ws.rb[3] == pytest.approx(params.load("controller")["max_speed_xy_m_s"], abs=0.3)
