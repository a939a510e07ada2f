"""Geofences and rally points: geometry, the rule validate applies, the .plan / YAML / MAVLink forms, PX4's own
geofence plan, and lockstep flights into a fence that show the runner's action (hold, land, return).

The lockstep flights step the simulated vehicle and the flight core as onboard.sim.scenarios does (FDI at its
rate, the core at the runner rate, through the simulated flight link): the vehicle flies a mission north at
5 m/s toward the north edge of an inclusion polygon at 20 m.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cliproc import ftground, one_error_line
from onboard import params
from onboard.bus import Bus
from onboard.commands import StartMission, UploadMission
from onboard.core.flight import FlightCore
from onboard.mission import (FenceCircle, FencePolygon, Geofence, GlobalPosition, Home, LocalPosition, Mission,
                             MissionError, MissionItem, RallyPoint, check_geofence, format_mission, load_mission,
                             parse_mission, validate)
from onboard.mission.fence import (FenceItem, convert_rally, fence_from_mavlink, fence_to_mavlink, polygon_problem,
                                   rally_from_mavlink, rally_to_mavlink)
from onboard.msgs import Event, FlightMode
from onboard.sim.link import SimFlightLink
from onboard.sim.vehicle import SimVehicle
from onboard.vision.camera import sr305_camera

ROOT = Path(__file__).resolve().parents[1]
PX4_GEOFENCE_PLAN = (ROOT / "../shared/data/openworld/plan/"
                     "PX4__test__mavsdk_tests__multicopter_mission_geofence_avoid.plan").resolve()
HOME = (47.397742, 8.545594, 488.0)
P = LocalPosition
PS = {k: params.load(k) for k in ("airframe", "controller", "sim", "fdi", "landing")}

#: an inclusion square 30 m x 30 m (north -10..20, east -15..15) with an exclusion circle inside it
SQUARE = FencePolygon((P(-10, -15), P(-10, 15), P(20, 15), P(20, -15)))
HOLE = FenceCircle(P(10, 8), 3.0, inclusion=False)
FENCE = Geofence((SQUARE,), (HOLE,))
LINE_N = 20.0  # the square's north edge


def mission(*items, fence=FENCE, rally=(), home=HOME) -> Mission:
    return Mission(tuple(items), home, geofence=fence, rally=rally)


def north_mission(**kw) -> Mission:
    """Take off to 5 m, fly 40 m north at 5 m/s (through the square's north edge at 20 m), land there."""
    return mission(MissionItem.takeoff(5.0), MissionItem.waypoint(P(40, 0), 5.0, speed_m_s=5.0),
                   MissionItem.land(P(40, 0), precision=False), **kw)


# ---------------------------------------------------------------------------------------------- geometry
def test_inside_and_outside_of_polygons_and_circles_inclusion_and_exclusion():
    assert FENCE.breach(0, 0) is None
    assert FENCE.breach(19.9, 14.9) is None and FENCE.breach(20.0, 0.0) is None  # on the line: inside
    assert FENCE.breach(20.1, 0) == "outside inclusion polygon 1"
    assert FENCE.breach(0, -15.5) == "outside inclusion polygon 1"
    assert FENCE.breach(10, 8) == "inside exclusion circle 1"
    assert FENCE.breach(10, 10.9) == "inside exclusion circle 1" and FENCE.breach(10, 11.1) is None
    assert FENCE.margin_m(-5, 0) == pytest.approx(5.0)  # the south edge is nearest
    assert FENCE.margin_m(0, 0) == pytest.approx(math.hypot(10, 8) - 3.0)  # the hole is nearest
    assert FENCE.margin_m(10, 4) == pytest.approx(1.0)  # 1 m outside the hole
    assert FENCE.margin_m(25, 0) == pytest.approx(-5.0)
    # a concave (L-shaped) inclusion polygon: its notch is outside
    ell = Geofence((FencePolygon((P(0, 0), P(0, 20), P(10, 20), P(10, 10), P(20, 10), P(20, 0))),))
    assert ell.breach(5, 15) is None and ell.breach(15, 5) is None
    assert ell.breach(15, 15) == "outside inclusion polygon 1"
    # several inclusion fences: inside one of them is enough (PX4's rule); outside all names them
    two = Geofence((SQUARE,), (FenceCircle(P(40, 0), 5.0),))
    assert two.breach(40, 0) is None and two.breach(0, 0) is None
    assert two.breach(30, 0) == "outside every inclusion fence (polygon 1, circle 1)"
    # exclusion only: anywhere else is allowed
    assert Geofence(circles=(HOLE,)).breach(500, 500) is None


def test_a_leg_is_checked_exactly_where_it_crosses_fence_lines():
    assert FENCE.leg_breach((0, 0), (19, -14)) is None
    d, why = FENCE.leg_breach((10, 0), (10, 14))  # through the hole (east 5..11)
    assert why == "inside exclusion circle 1" and d == pytest.approx(5.0)
    d, why = FENCE.leg_breach((0, 0), (30, 0))
    assert why == "outside inclusion polygon 1" and d == pytest.approx(20.0)
    # a leg whose ends are inside that cuts the concave notch
    ell = Geofence((FencePolygon((P(0, 0), P(0, 20), P(10, 20), P(10, 10), P(20, 10), P(20, 0))),))
    d, why = ell.leg_breach((5, 19), (19, 5))
    assert why == "outside inclusion polygon 1" and d == pytest.approx(math.dist((5, 19), (10, 14)))


def test_a_polygon_must_be_a_simple_polygon_of_three_vertices_or_more():
    assert polygon_problem([(0, 0), (0, 10), (10, 10), (10, 0)]) is None
    assert "crosses itself: the edge from vertex 1 to 2 meets the edge from vertex 3 to 4" in polygon_problem(
        [(0, 0), (10, 10), (10, 0), (0, 10)])
    assert "no area" in polygon_problem([(0, 0), (5, 5), (10, 10)])
    assert "vertices 2 and 3 are the same point" in polygon_problem([(0, 0), (0, 10), (0, 10), (10, 0)])
    with pytest.raises(MissionError, match="at least 3 vertices, not 2"):
        FencePolygon((P(0, 0), P(1, 1)))
    with pytest.raises(MissionError, match="radius -1 m must be > 0"):
        FenceCircle(P(0, 0), -1.0)
    with pytest.raises(MissionError, match="mixes local"):
        FencePolygon((P(0, 0), P(0, 1), GlobalPosition(47.0, 8.0)))
    with pytest.raises(MissionError, match="more than the limit of 256"):
        FencePolygon(tuple(P(math.cos(a), math.sin(a)) for a in np.linspace(0, 6.2, 300)))


# ---------------------------------------------------------------------------------------------- validate
def test_validate_says_which_item_breaches_which_fence():
    ok = mission(MissionItem.takeoff(5.0), MissionItem.waypoint(P(15, 0), 5.0), MissionItem.waypoint(P(15, 12), 5.0),
                 MissionItem.land(P(0, 12), precision=False), rally=(RallyPoint(P(-5, -5), 10.0),))
    validate(ok)
    cases = [
        (MissionItem.waypoint(P(10, 8), 5.0), "item 2 (waypoint): inside exclusion circle 1"),
        (MissionItem.waypoint(P(30, 0), 5.0), "item 2 (waypoint): outside inclusion polygon 1"),
        (MissionItem.waypoint(P(15, 12), 5.0), "item 2 (waypoint): the leg from home enters exclusion circle 1 after "
                                               "10 m"),
    ]
    for wp, msg in cases:
        with pytest.raises(MissionError, match=msg.replace("(", r"\(").replace(")", r"\)")):
            validate(replace(ok, items=(ok.items[0], wp, ok.items[-1])))
    with pytest.raises(MissionError, match=r"item 3 \(land\): the leg from item 2 enters exclusion circle 1"):
        validate(replace(ok, items=(ok.items[0], MissionItem.waypoint(P(10, 14), 5.0), MissionItem.land(P(10, 0)))))
    with pytest.raises(MissionError, match="home \\(the take-off point\\) is outside inclusion polygon 1"):
        validate(replace(ok, geofence=Geofence((FencePolygon((P(5, 5), P(5, 10), P(10, 10))),))))
    with pytest.raises(MissionError, match="rally point 1: inside exclusion circle 1"):
        validate(replace(ok, rally=(RallyPoint(P(10, 8), 10.0),)))
    with pytest.raises(MissionError, match="rally point 1: altitude 500 m above home is above the limit"):
        validate(replace(ok, rally=(RallyPoint(P(0, 5), 500.0),)))
    with pytest.raises(MissionError, match="geofence polygon 1 \\(inclusion\\): it crosses itself"):
        validate(replace(ok, geofence=Geofence((FencePolygon((P(-10, -10), P(10, 10), P(10, -10), P(-10, 10))),))))


def test_a_mission_without_a_fence_is_unchanged():
    m = Mission((MissionItem.takeoff(5.0), MissionItem.land(P(0, 0))), HOME)
    assert m.geofence.is_empty and m.rally == () and m.geofence.frame is None
    validate(m)
    assert m.in_frame("global").geofence == Geofence()


# ---------------------------------------------------------------------------------------------- frames and files
def test_frames_convert_the_fence_and_the_rally_points_with_the_mission():
    m = north_mission(rally=(RallyPoint(P(5, 10), 8.0),))
    g = m.in_frame("global")
    assert g.geofence.frame == "global" and isinstance(g.rally[0].position, GlobalPosition)
    back = g.in_frame("local")
    for a, b in zip(back.geofence.positions() + [back.rally[0].position], m.geofence.positions() + [P(5, 10)]):
        assert (a.north_m, a.east_m) == pytest.approx((b.north_m, b.east_m), abs=1e-6)
    assert back.rally[0].alt_m == 8.0 and back.geofence.circles[0].radius_m == 3.0
    with pytest.raises(MissionError, match="a local mission needs a geofence with LocalPositions"):
        Mission(m.items, HOME, geofence=g.geofence)


def test_px4s_geofence_plan_reads_its_polygons_and_circle_and_round_trips():
    assert PX4_GEOFENCE_PLAN.is_file(), f"{PX4_GEOFENCE_PLAN}: the shared open-world files are not beside the checkout"
    raw = json.loads(PX4_GEOFENCE_PLAN.read_text())
    m = load_mission(PX4_GEOFENCE_PLAN)
    g = m.geofence
    assert [n for n, _ in g.fences()] == ["exclusion polygon 1", "inclusion polygon 2", "exclusion circle 1"]
    assert [[v.lat_deg, v.lon_deg] for v in g.polygons[1].vertices] == raw["geoFence"]["polygons"][1]["polygon"]
    assert g.circles[0].radius_m == raw["geoFence"]["circles"][0]["circle"]["radius"] and m.rally == ()
    local = m.in_frame("local").geofence
    assert local.breach(0, 0) is None  # home is inside the inclusion polygon, outside both exclusions
    c = local.circles[0].center
    assert local.breach(c.north_m, c.east_m) == "inside exclusion circle 1"
    assert local.breach(300, 0) == "outside inclusion polygon 2"
    # the outbound legs go round the exclusion polygon; the straight return home would cut the circle (PX4 plans
    # its return around it, this vehicle does not): refused with the item, the fence and what to do
    with pytest.raises(MissionError, match=r"item 5 \(return\): the straight return from item 4 to home enters "
                                           r"exclusion circle 1 after 93 m .* add waypoints"):
        check_geofence(m)
    out = json.loads(format_mission(m, "plan"))
    assert out["geoFence"] == raw["geoFence"] and out["rallyPoints"] == raw["rallyPoints"]
    assert parse_mission(format_mission(m, "plan"), "plan").geofence == g


def test_plan_yaml_round_trips_of_a_fence_with_rally_points_and_a_return_point(tmp_path):
    m = north_mission(rally=(RallyPoint(P(5, 10), 8.0), RallyPoint(P(-5, -10), 12.5)))
    m = replace(m, geofence=replace(m.geofence, return_point=RallyPoint(P(-2, 3), 15.0)))
    y = format_mission(m, "yaml")
    assert "geofence:" in y and "rally:" in y
    assert parse_mission(y, "yaml") == m
    g = m.in_frame("global")
    assert parse_mission(format_mission(g, "yaml"), "yaml") == g
    plan = json.loads(format_mission(g, "plan"))
    assert plan["geoFence"]["version"] == 2 and plan["rallyPoints"]["version"] == 2
    assert plan["geoFence"]["polygons"][0]["inclusion"] is True and plan["geoFence"]["circles"][0]["inclusion"] is False
    assert plan["geoFence"]["circles"][0]["circle"]["radius"] == 3.0 and len(plan["geoFence"]["breachReturn"]) == 3
    assert [p[2] for p in plan["rallyPoints"]["points"]] == [8.0, 12.5]
    back = parse_mission(json.dumps(plan), "plan")
    assert back.geofence == g.geofence and back.rally == g.rally
    # a Windows tool's copy (BOM, CRLF) reads the same
    path = tmp_path / "windows.plan"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(plan, indent=2).replace("\n", "\r\n").encode())
    assert load_mission(path).geofence == g.geofence
    # WPL: the fence and rally items after the mission's, read back the same
    wpl = format_mission(g, "wpl")
    assert [int(line.split()[3]) for line in wpl.splitlines()[6:]] == [5001] * 4 + [5004, 5000, 5100, 5100]
    back = parse_mission(wpl, "wpl", "x.waypoints")
    assert back.geofence == g.geofence and back.rally == g.rally and back.items == parse_mission(
        format_mission(replace(g, geofence=Geofence(), rally=()), "wpl"), "wpl").items


@pytest.mark.parametrize("edit, message", [
    (lambda f: f["polygons"][0].update(polygon=[[47.0, 8.0], [47.1, 8.0]]),
     "geoFence polygon 1: a fence polygon needs at least 3 vertices, not 2"),
    (lambda f: f["polygons"][0].update(inclusion="yes"), "geoFence polygon 1: 'inclusion' is 'yes', not true or false"),
    (lambda f: f["polygons"][0]["polygon"].__setitem__(1, [47.0]), r"geoFence polygon 1 vertex 2 is \[47.0\], not"),
    (lambda f: f["polygons"][0]["polygon"].__setitem__(1, [95.0, 8.0]), "latitude 95 deg is outside -90..90 deg"),
    (lambda f: f["circles"][0]["circle"].update(radius=-5), "geoFence circle 1: a fence circle's radius -5 m"),
    (lambda f: f["circles"][0].pop("circle"), "geoFence circle 1 has no 'circle'"),
    (lambda f: f["circles"][0].update(version=3), "geoFence circle 1: version 3 is not supported"),
    (lambda f: f.update(version=7), "geoFence: version 7 is not supported"),
    (lambda f: f.update(version=1, polygon=[[47.0, 8.0]] * 3), "version 1 \\(QGroundControl before 3.3\\) is not read"),
    (lambda f: f.update(polygons={}), "geoFence.polygons is a object, not a list"),
    (lambda f: f.update(breachReturn=[47.0, 8.0]), "geoFence.breachReturn is \\[47.0, 8.0\\], not \\[lat, lon, alt\\]"),
])
def test_a_bad_geofence_section_is_one_clear_line(edit, message):
    plan = json.loads(PX4_GEOFENCE_PLAN.read_text())
    edit(plan["geoFence"])
    with pytest.raises(MissionError, match=message):
        parse_mission(json.dumps(plan), "plan", "x.plan")


def test_ftground_mission_validate_refuses_a_bad_fence_and_a_breach_in_one_line(tmp_path):
    plan = json.loads(PX4_GEOFENCE_PLAN.read_text())
    plan["geoFence"]["polygons"][0]["polygon"] = plan["geoFence"]["polygons"][0]["polygon"][:2]
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(plan))
    proc = ftground("mission", "validate", str(path), cwd=tmp_path)
    assert proc.returncode == 2
    assert "geoFence polygon 1: a fence polygon needs at least 3 vertices, not 2" in one_error_line(proc)
    path = tmp_path / "breach.plan"
    path.write_text(format_mission(north_mission().in_frame("global"), "plan"))
    proc = ftground("mission", "validate", str(path), cwd=tmp_path)
    assert proc.returncode == 2 and "item 2 (waypoint, plan item 3): outside inclusion polygon 1" in one_error_line(proc)


def test_bad_rally_points_and_yaml_fences_are_one_clear_line():
    plan = json.loads(PX4_GEOFENCE_PLAN.read_text())
    plan["rallyPoints"]["points"] = [[47.39, 8.54]]
    with pytest.raises(MissionError, match="rallyPoints point 1 is \\[47.39, 8.54\\], not \\[lat, lon, alt\\]"):
        parse_mission(json.dumps(plan), "plan")
    base = "frame: local\nitems:\n  - takeoff: {alt_m: 5}\n  - land: {north_m: 0, east_m: 0}\n"
    for extra, msg in [
        ("geofence:\n  polygons:\n    - {vertices: [[0, 0], [1, 1]]}\n", "geofence polygon 1: a fence polygon needs at "
                                                                       "least 3 vertices"),
        ("geofence:\n  circles:\n    - {lat: 47, lon: 8, radius_m: 5}\n", "the mission's frame is local: positions "
                                                                         "are north_m and east_m"),
        ("geofence:\n  shapes: []\n", "unknown key\\(s\\) shapes"),
        ("rally:\n  - {north_m: 1, east_m: 2}\n", "rally point 1: needs alt_m"),
    ]:
        with pytest.raises(MissionError, match=msg):
            parse_mission(base + extra, "yaml")


# ---------------------------------------------------------------------------------------------- MAVLink items
def test_mavlink_fence_and_rally_items_round_trip_as_qgc_sends_them():
    g = north_mission(rally=(RallyPoint(P(5, 10), 8.0),)).in_frame("global")
    fence = replace(g.geofence, return_point=RallyPoint(g.rally[0].position, 20.0))
    items = fence_to_mavlink(fence)
    assert [i.command for i in items] == [5001] * 4 + [5004, 5000]
    assert [i.param1 for i in items[:4]] == [4.0] * 4 and items[4].param1 == 3.0 and items[5].alt_m == 20.0
    assert all(i.frame == 0 for i in items[:5]) and items[5].frame == 3
    assert fence_from_mavlink(items) == fence
    rally = rally_to_mavlink(g.rally)
    assert [(r.command, r.frame, r.alt_m) for r in rally] == [(5100, 3, 8.0)]
    assert rally_from_mavlink(rally) == g.rally
    amsl = [r._replace(frame=0, alt_m=HOME[2] + 8.0) for r in rally]  # above sea level: needs home
    assert rally_from_mavlink(amsl, Home(*HOME)) == g.rally
    with pytest.raises(MissionError, match="fence item 4: polygon of 4 vertices ends after 4|fence item 3: polygon"):
        fence_from_mavlink(items[:3] + items[4:])
    with pytest.raises(MissionError, match="fence item 0: command 16 is not a fence item"):
        fence_from_mavlink([FenceItem(16, 0, 0, 0, 0, 0, 47.0, 8.0, 0)])
    with pytest.raises(MissionError, match="vertex count \\(param1\\) 2 is not a whole number within 3..256"):
        fence_from_mavlink([i._replace(param1=2.0) for i in items[:2]])


# ---------------------------------------------------------------------------------------------- flights into a fence
def fly(m: Mission, seconds: float, **landing) -> tuple[SimVehicle, FlightCore, list[Event], float]:
    """Upload and start ``m`` on a flight core over the simulated link and fly it in lockstep for ``seconds``
    (or until landed); (vehicle, core, events, the farthest north the vehicle's truth reached)."""
    v = SimVehicle(PS["airframe"], PS["controller"], PS["sim"], np.random.default_rng(1))
    link = SimFlightLink(v)
    bus = Bus()
    events: list[Event] = []
    bus.subscribe("events", lambda _t, e: events.append(e))
    core = FlightCore(link, sr305_camera(), bus, airframe=PS["airframe"], controller=PS["controller"], fdi=PS["fdi"],
                      landing=PS["landing"].with_values(**landing), has_camera=False)
    core.handle(UploadMission(m))
    core.handle(StartMission())
    sub = PS["sim"]["physics_rate_hz"] // PS["fdi"]["fdi_rate_hz"]
    farthest = -math.inf
    while v.t_s < seconds and core.state not in ("landed", "crashed"):
        for _ in range(v.block_steps // sub):
            v.advance(sub)
            core.fdi(link.fdi_sample())
        v.update_modes(v.block_steps * v.dt_s)
        core.step(link.vehicle_state())
        farthest = max(farthest, float(v.ws.rb[0]))
    return v, core, events, farthest


def test_a_mission_that_runs_into_the_fence_is_refused_by_validate_and_held_short_of_the_line_in_flight():
    m = north_mission()
    with pytest.raises(MissionError, match=r"item 2 \(waypoint\): outside inclusion polygon 1"):
        validate(m)
    # flown anyway (the core does not validate): the stop point is predicted, the vehicle holds before the line
    v, core, events, farthest = fly(m, 30.0)
    fence_events = [e.text for e in events if e.kind == "fence"]
    assert len(fence_events) == 1 and "outside inclusion polygon 1" in fence_events[0], fence_events
    assert "holding where it is" in fence_events[0]
    assert core.state == "holding" and v.mode != FlightMode.DISARMED
    assert LINE_N - 2.0 <= farthest <= LINE_N, farthest  # stopped within 2 m short of the line, never over it
    assert float(np.linalg.norm(v.ws.rb[3:6])) < 0.2  # and it holds there
    assert core.fence_guard.breaches == fence_events


def test_without_prediction_the_vehicle_stops_past_the_line_by_its_braking_distance():
    v, core, events, farthest = fly(north_mission(), 30.0, fence_predict=False)
    assert [e.kind for e in events].count("fence") == 1 and core.state == "holding"
    # braking from 5 m/s at the controller's 4 m/s^2 is 3.1 m; plus the runner period and the response
    assert LINE_N < farthest <= LINE_N + 5.0, farthest


def test_fence_action_land_lands_where_the_vehicle_stopped():
    v, core, events, farthest = fly(north_mission(), 60.0, fence_action="land")
    assert core.state == "landed" and v.mode == FlightMode.DISARMED
    td = v.touchdown()
    assert td is not None and LINE_N - 8.0 <= td.pos_ne_m[0] <= LINE_N, td  # down inside the fence, short of it
    assert farthest <= LINE_N


def test_fence_action_return_flies_to_the_nearest_rally_point_and_lands_there():
    rally = (RallyPoint(P(5, 10), 8.0), RallyPoint(P(-8, -12), 8.0))
    v, core, events, farthest = fly(north_mission(rally=rally), 90.0, fence_action="return")
    assert core.state == "landed" and farthest <= LINE_N
    td = v.touchdown()
    assert math.dist(td.pos_ne_m, (5, 10)) < 1.0, td
    texts = [e.text for e in events]
    assert any("geofence breach" in t and "returning" in t for t in texts)
    assert any("return to launch (geofence breach: outside inclusion polygon 1)" in t and "rally point 1" in t
               for t in texts), texts


def test_a_lockstep_mission_flight_into_the_fence_stops_as_the_fence_action_says():
    """`ftground sim run --mission` flies scenario_from_mission: the mission's fence goes to the lockstep flight core
    as to the runner's, and fence_action land lands short of the line (the mission's own landing is 20 m past it)."""
    from onboard.sim.scenarios import run_scenario, scenario_from_mission

    landing = PS["landing"].with_values(fence_action="land")
    bus = Bus()
    events: list[Event] = []
    bus.subscribe("events", lambda _t, e: events.append(e))
    scn = scenario_from_mission(north_mission(), duration_s=40.0, landing=landing)
    assert scn.mission is not None
    report = run_scenario(scn, landing=landing, bus=bus, fdi_enabled=False)
    fence = [e.text for e in events if e.kind == "fence"]
    assert len(fence) == 1 and "outside inclusion polygon 1" in fence[0] and "landing where it is" in fence[0], fence
    assert report.outcome.value == "landed", report.outcome
    # the planned land point is 40 m north: down at least 20 m short of it, inside the fence
    assert report.landing_error_m is not None and report.landing_error_m >= 40.0 - LINE_N, report.landing_error_m


# ---------------------------------------------------------------------------------------------- WPL fence and rally
def _wpl_lines(rows) -> str:
    return "QGC WPL 110\n" + "".join("\t".join(str(x) for x in (k, 0, *r, 1)) + "\n" for k, r in enumerate(rows))


def _fence_rows():
    """The square and the hole as MAVProxy's `fence save` writes them (no home line: index 0 is a vertex)."""
    g = FENCE.in_frame("global", HOME)
    rows = [(0, 5001, 4, 0, 0, 0, v.lat_deg, v.lon_deg, 0) for v in g.polygons[0].vertices]
    c = g.circles[0]
    return rows + [(0, 5004, c.radius_m, 0, 0, 0, c.center.lat_deg, c.center.lon_deg, 0)], g


def test_wpl_fence_and_rally_items_mixed_into_a_mission_are_its_geofence_and_rally_points(tmp_path):
    fence_rows, g = _fence_rows()
    home = (0, 16, 0, 0, 0, 0, HOME[0], HOME[1], HOME[2])
    rally = convert_rally((RallyPoint(P(5, 10), 8.0),), "global", HOME)[0]
    wp = mission(MissionItem.takeoff(5.0), MissionItem.waypoint(P(10, -5), 5.0)).in_frame("global").items[1].position
    rows = [home, (3, 22, 0, 0, 0, 0, HOME[0], HOME[1], 5.0), *fence_rows[:2],
            (3, 16, 0, 0, 0, 0, wp.lat_deg, wp.lon_deg, 5.0), *fence_rows[2:],
            (3, 5100, 0, 0, 0, 0, rally.position.lat_deg, rally.position.lon_deg, 8.0), (3, 20, 0, 0, 0, 0, 0, 0, 0)]
    text = _wpl_lines(rows)
    m = parse_mission(text, "wpl", "mixed.waypoints")
    assert [it.kind.value for it in m.items] == ["takeoff", "waypoint", "return"]
    assert m.geofence.in_frame("local", HOME) == FENCE and len(m.rally) == 1
    r = m.in_frame("local").rally[0]
    assert math.dist((r.position.north_m, r.position.east_m), (5, 10)) < 1e-6 and r.alt_m == 8.0
    assert any("fence and rally item(s)" in n for n in m.notes)
    # ftground mission validate lists them (text and --json); a Windows copy (BOM, CRLF) reads the same
    path = tmp_path / "mixed.waypoints"
    path.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    proc = ftground("mission", "validate", str(path), "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert [f["fence"] for f in summary["geofence"]] == ["inclusion polygon 1", "exclusion circle 1"]
    assert [r["rally"] for r in summary["rally"]] == [1] and "8 m above home" in summary["rally"][0]["what"]
    proc = ftground("mission", "validate", str(path), cwd=tmp_path)
    assert proc.returncode == 0 and "inclusion polygon 1: 4 vertices" in proc.stdout and "rally points" in proc.stdout
    # the runner's upload (the API's PUT /api/mission answers with it) names the fences and counts the rally points
    v = SimVehicle(PS["airframe"], PS["controller"], PS["sim"], np.random.default_rng(1))
    core = FlightCore(SimFlightLink(v), sr305_camera(), Bus(), has_camera=False,
                      **{k: PS[k] for k in ("airframe", "controller", "fdi", "landing")})
    reply = core.handle(UploadMission(m))
    assert reply["geofence"] == ["inclusion polygon 1", "exclusion circle 1"] and reply["rally_points"] == 1, reply


def test_a_fence_only_wpl_file_reads_as_a_geofence_and_bad_fence_items_are_one_clear_line(tmp_path):
    fence_rows, g = _fence_rows()
    m = parse_mission(_wpl_lines(fence_rows), "wpl", "fence.waypoints")
    assert m.items == () and m.geofence == g
    with pytest.raises(MissionError, match=r"a geofence \(2 fence\(s\)\) and 0 rally point\(s\) but no mission"):
        validate(m)
    with pytest.raises(MissionError, match="cut.waypoints: fence item 3: polygon of 4 vertices ends after 3"):
        parse_mission(_wpl_lines(fence_rows[:3] + fence_rows[4:]), "wpl", "cut.waypoints")
    path = tmp_path / "cut.waypoints"
    path.write_text(_wpl_lines(fence_rows[:3]))
    proc = ftground("mission", "validate", str(path), cwd=tmp_path)
    assert proc.returncode == 2 and "polygon of 4 vertices ends after 3" in one_error_line(proc)


def test_a_return_goes_to_the_nearest_of_home_and_the_rally_points_wherever_it_is_decided():
    """Validation checks the straight return to the nearest of home and the rally points; the plan the core flies
    (a RETURN_TO_LAUNCH item, a mission that ends by returning) lands there too, by the same rule, and only a return
    home is a precision landing (the pad is at home)."""
    near, far = RallyPoint(P(28, 4), 10.0), RallyPoint(P(-40, -40), 10.0)
    to_wp = (MissionItem.takeoff(10.0), MissionItem.waypoint(P(30, 0), 10.0))
    rtl = Mission((*to_wp, MissionItem.return_to_launch()), rally=(near, far))
    plan = rtl.to_local()
    assert plan.end == "return" and plan.land_ne_m == (28.0, 4.0) and not plan.precision_landing
    ends = Mission(to_wp, rally=(near, far)).to_local(end_action="return")
    assert ends.land_ne_m == (28.0, 4.0) and not ends.precision_landing
    home = Mission((*to_wp, MissionItem.return_to_launch()), rally=(far,)).to_local()
    assert home.land_ne_m == (0.0, 0.0) and home.precision_landing
