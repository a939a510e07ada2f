"""Missions flown: a lockstep flight of a mission with speeds, a heading, a loiter, a DO_JUMP and RETURN_TO_LAUNCH
(the flight core through the simulated flight computer), and the end-of-mission action; the vehicle's own
states show that it did what the items say."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.bus import Bus
from onboard.core.plan import FlightPlan, Waypoint, plan_legs
from onboard.flight.rotations import quat_to_euler
from onboard.mission import LocalPosition, Mission, MissionItem, validate
from onboard.msgs import FlightOutcome
from onboard.sim.scenarios import run_scenario, scenario_from_mission

A, B = (15.0, 0.0), (15.0, 10.0)


def loop_mission() -> Mission:
    return Mission((
        MissionItem.takeoff(6.0),
        MissionItem.waypoint(LocalPosition(*A), 6.0, speed_m_s=2.0),
        MissionItem.heading(90.0),
        MissionItem.loiter(LocalPosition(*B), 6.0, 6.0, speed_m_s=4.0),
        MissionItem.jump(2, 1),
        MissionItem.return_to_launch(),
    ), frame="local")


def fly(mission: Mission):
    states, events = [], []
    bus = Bus()
    bus.subscribe("fc/vehicle_state", lambda _t, m: states.append(m))
    bus.subscribe("events", lambda _t, m: events.append(m))
    report = run_scenario(scenario_from_mission(mission, "loop"), seed=3, bus=bus)
    return report, states, events


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs of the runs of True in ``mask``."""
    out, start = [], None
    for i, v in enumerate(mask):
        if v and start is None:
            start = i
        if not v and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(mask)))
    return out


@pytest.mark.slow
def test_loop_mission_flies_speeds_heading_loiter_jump_and_returns_to_the_pad() -> None:
    m = loop_mission()
    validate(m)
    report, states, events = fly(m)
    assert report.outcome == FlightOutcome.LANDED, report.crash_reason
    assert report.landing_error_m is not None and report.landing_error_m < 0.15  # on the pad at home, by vision
    t = np.array([s.t_s for s in states])
    pos = np.array([s.pos_ned_m for s in states])
    vel = np.array([s.vel_ned_m_s for s in states])
    yaw = np.array([math.degrees(quat_to_euler(np.array(s.q_ned_frd))[2]) for s in states])
    speed = np.hypot(vel[:, 0], vel[:, 1])

    # the loiter at B held its 6 s on each of the two passes (the jump repeats the loop once)
    at_b = np.hypot(pos[:, 0] - B[0], pos[:, 1] - B[1]) < 1.0
    holds = [t[e - 1] - t[s] for s, e in _segments(at_b)]
    assert len(holds) == 2 and all(h >= 6.0 for h in holds), holds
    reached_a = [e for e in events if e.kind == "waypoint" and "[15.0, 0.0, -6.0]" in e.text]
    assert len(reached_a) == 4, [e.text for e in events]  # each pass: the waypoint, then the turn there

    # the speed asked on each leg was used: 2 m/s from B back to A (westward), 4 m/s from A to B (eastward)
    between = (np.abs(pos[:, 0] - 15.0) < 1.0) & (pos[:, 1] > 2.0) & (pos[:, 1] < 8.0)
    west, east = speed[between & (vel[:, 1] < 0.0)], speed[between & (vel[:, 1] > 0.0)]
    assert 1.6 < west.max() <= 2.4, west.max()
    assert 3.2 < east.max() <= 4.8, east.max()

    # the heading item turned the nose east (90 deg), and the loiter kept it
    assert np.all(np.abs(((yaw[at_b] - 90.0) + 180.0) % 360.0 - 180.0) < 10.0)

    # the return: up to the return altitude (10 m) before flying home, then down over home
    assert -pos[:, 2].min() > 9.5
    leaving = np.argmax((t > t[_segments(at_b)[1][1] - 1]) & (np.hypot(pos[:, 0] - B[0], pos[:, 1] - B[1]) > 2.0))
    assert -pos[leaving, 2] > 9.0  # it climbed above the loiter before leaving it
    assert np.hypot(*pos[-1, :2]) < 0.3


def test_plan_legs_of_the_ends() -> None:
    wp = Waypoint((20.0, 0.0, -5.0))
    ret = plan_legs(FlightPlan(5.0, waypoints=(wp,), end="return", return_alt_m=10.0, return_descend_alt_m=6.0),
                    np.zeros(3))
    assert [leg.kind for leg in ret] == ["takeoff", "hold", "waypoint", "return_climb", "return", "return_descend"]
    assert ret[3].target.tolist() == [20.0, 0.0, -10.0] and ret[4].target.tolist() == [0.0, 0.0, -10.0]
    assert ret[5].target.tolist() == [0.0, 0.0, -6.0]
    hold = plan_legs(FlightPlan(5.0, waypoints=(wp,), end="hold", land_ne_m=(0.0, 0.0)), np.zeros(3))
    assert [leg.kind for leg in hold] == ["takeoff", "hold", "waypoint"]
    with pytest.raises(ValueError, match="a plan's end is one of land, return, hold"):
        FlightPlan(5.0, end="orbit")


def test_a_mission_without_a_landing_holds_at_its_end() -> None:
    m = Mission((MissionItem.takeoff(4.0), MissionItem.waypoint(LocalPosition(6.0, 0.0), 4.0)), frame="local")
    bus = Bus()
    events = []
    bus.subscribe("events", lambda _t, msg: events.append(msg))
    scn = scenario_from_mission(m, "hold", duration_s=40.0)
    assert scn.end == "hold"
    report = run_scenario(scn, bus=bus)
    assert report.outcome == FlightOutcome.TIMEOUT  # still holding when the time ran out: it did not land
    assert any("hold at the last point (landing.mission_end = hold)" in e.text for e in events)
    assert report.waypoints_reached == 1
