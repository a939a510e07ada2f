"""Mission model and files (onboard/mission/) and `ftground mission` as a real process."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from onboard import mission as mm
from onboard.mission import (
    GlobalPosition,
    Home,
    ItemKind,
    LocalPosition,
    Mission,
    MissionError,
    MissionFrame,
    MissionItem,
    MissionLimits,
)

from cliproc import ftground, one_error_line

HOME = Home(47.397742, 8.545594, 488.0)


def square(home: Home | None = HOME) -> Mission:
    """Take off to 10 m, a 20 m square at 5 m/s, land on the pad at the start (local frame)."""
    return Mission((
        MissionItem.takeoff(10.0),
        MissionItem.waypoint(LocalPosition(20.0, 0.0), 10.0, speed_m_s=5.0, acceptance_radius_m=1.0, hold_s=1.0),
        MissionItem.waypoint(LocalPosition(20.0, 20.0), 12.0, speed_m_s=3.0),
        MissionItem.waypoint(LocalPosition(0.0, 20.0), 12.0),
        MissionItem.land(LocalPosition(0.0, 0.0), precision=True),
    ), home=home, frame="local")


def error_of(fn, *args) -> str:
    with pytest.raises(MissionError) as exc:
        fn(*args)
    return str(exc.value)


# --------------------------------------------------------------------------- QGC .plan, as QGC 4.x saves it

QGC_PLAN = """{
    "fileType": "Plan",
    "geoFence": {
        "circles": [
        ],
        "polygons": [
        ],
        "version": 2
    },
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 15,
        "firmwareType": 12,
        "globalPlanAltitudeMode": 1,
        "hoverSpeed": 5,
        "items": [
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 15,
                "AltitudeMode": 1,
                "autoContinue": true,
                "command": 22,
                "doJumpId": 1,
                "frame": 3,
                "params": [
                    0,
                    0,
                    0,
                    null,
                    47.3977419,
                    8.5455938,
                    15
                ],
                "type": "SimpleItem"
            },
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 15,
                "AltitudeMode": 1,
                "autoContinue": true,
                "command": 16,
                "doJumpId": 2,
                "frame": 3,
                "params": [
                    0,
                    0,
                    0,
                    null,
                    47.3979215,
                    8.5455938,
                    15
                ],
                "type": "SimpleItem"
            },
            {
                "autoContinue": true,
                "command": 178,
                "doJumpId": 3,
                "frame": 2,
                "params": [
                    1,
                    3,
                    -1,
                    0,
                    0,
                    0,
                    0
                ],
                "type": "SimpleItem"
            },
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 20,
                "AltitudeMode": 1,
                "autoContinue": true,
                "command": 16,
                "doJumpId": 4,
                "frame": 3,
                "params": [
                    2,
                    1.5,
                    0,
                    null,
                    47.3979215,
                    8.5458585,
                    20
                ],
                "type": "SimpleItem"
            },
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 0,
                "AltitudeMode": 1,
                "autoContinue": true,
                "command": 21,
                "doJumpId": 5,
                "frame": 3,
                "params": [
                    0,
                    2,
                    0,
                    null,
                    47.3977419,
                    8.5455938,
                    0
                ],
                "type": "SimpleItem"
            }
        ],
        "plannedHomePosition": [
            47.3977419,
            8.5455938,
            488.1
        ],
        "vehicleType": 2,
        "version": 2
    },
    "rallyPoints": {
        "points": [
        ],
        "version": 2
    },
    "version": 1
}
"""


def test_qgc_plan_loads_items_and_speeds(tmp_path: Path) -> None:
    path = tmp_path / "qgc.plan"
    path.write_text(QGC_PLAN)
    m = mm.load_mission(path)
    assert m.frame == MissionFrame.GLOBAL
    assert m.home == Home(47.3977419, 8.5455938, 488.1)
    assert [it.kind for it in m.items] == [ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.WAYPOINT, ItemKind.LAND]
    takeoff, wp1, wp2, land = m.items
    assert takeoff.alt_m == 15.0
    # the DO_CHANGE_SPEED after waypoint 1 sets the speed of the leg to waypoint 2, not to waypoint 1
    assert wp1 == MissionItem.waypoint(GlobalPosition(47.3979215, 8.5455938), 15.0)
    assert wp2 == MissionItem.waypoint(GlobalPosition(47.3979215, 8.5458585), 20.0, speed_m_s=3.0,
                                       acceptance_radius_m=1.5, hold_s=2.0)
    assert land == MissionItem.land(GlobalPosition(47.3977419, 8.5455938), precision=True)
    mm.validate(m)
    plan = m.to_local()
    assert plan.takeoff_alt_m == 15.0
    (n1, e1, d1, s1, a1, h1), (n2, e2, d2, s2, a2, h2) = (w[:6] for w in plan.waypoints)
    assert (n1, e1, d1, s1, a1, h1) == pytest.approx((19.97, 0.0, -15.0, 5.0, 1.0, 0.0), abs=0.01)
    assert (n2, e2, d2, s2, a2, h2) == pytest.approx((19.97, 19.98, -20.0, 3.0, 1.5, 2.0), abs=0.01)
    assert plan.land_ne_m == pytest.approx((0.0, 0.0), abs=1e-9) and plan.precision_landing
    # and what we write for it reads back equal, with the empty geofence and rally points present
    obj = mm.mission_to_plan(m)
    assert obj["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert obj["rallyPoints"] == {"points": [], "version": 2}
    assert [(i["command"], i["doJumpId"]) for i in obj["mission"]["items"]] == [(22, 1), (16, 2), (178, 3),
                                                                               (16, 4), (21, 5)]
    assert obj["mission"]["items"][4]["params"] == [0.0, 2.0, 0.0, None, 47.3977419, 8.5455938, 0.0]
    assert mm.plan_from_text(mm.plan_to_text(m)) == m


def test_plan_export_import_is_equal(tmp_path: Path) -> None:
    g = square().in_frame("global")
    path = tmp_path / "square.plan"
    assert mm.save_mission(g, path) == "plan"
    text = path.read_text()
    assert "NaN" not in text and "null" in text  # yaw NaN is written as null, as QGC does
    obj = json.loads(text)
    assert (obj["fileType"], obj["version"], obj["mission"]["version"]) == ("Plan", 1, 2)
    cmds = [i["command"] for i in obj["mission"]["items"]]
    # speed 5 before waypoint 1, 3 before waypoint 2, back to the default (-2) before waypoint 3
    assert cmds == [22, 178, 16, 178, 16, 178, 16, 21]
    speeds = [i["params"][1] for i in obj["mission"]["items"] if i["command"] == 178]
    assert speeds == [5.0, 3.0, -2.0]
    assert mm.load_mission(path) == g
    # a local mission comes back as latitude/longitude; in the local frame again it is the same within 1 um
    back = mm.load_mission(path).in_frame("local")
    for a, b in zip(back.items, square().items):
        assert a.kind == b.kind and a.alt_m == b.alt_m and a.speed_m_s == b.speed_m_s
        if a.position is not None:
            assert (a.position.north_m, a.position.east_m) == pytest.approx(
                (b.position.north_m, b.position.east_m), abs=1e-6)


_finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def missions(draw: st.DrawFn, frame: str = "global") -> Mission:
    home = Home(draw(st.floats(-70, 70, **_finite)), draw(st.floats(-179, 179, **_finite)),
                draw(st.floats(-100, 4000, **_finite)))
    assume((home.lat_deg, home.lon_deg) != (0.0, 0.0))  # a WPL home line at 0, 0 is ArduPilot's "home not set"

    def position() -> GlobalPosition | LocalPosition:
        if frame == "global":
            return GlobalPosition(home.lat_deg + draw(st.floats(-0.005, 0.005, **_finite)),
                                  home.lon_deg + draw(st.floats(-0.005, 0.005, **_finite)))
        return LocalPosition(draw(st.floats(-500, 500, **_finite)), draw(st.floats(-500, 500, **_finite)))

    alt = st.floats(1.0, 120.0, **_finite)
    items = [MissionItem.takeoff(draw(alt))]
    for _ in range(draw(st.integers(0, 8))):
        items.append(MissionItem.waypoint(
            position(), draw(alt),
            speed_m_s=draw(st.none() | st.floats(0.5, 12.0, **_finite)),
            acceptance_radius_m=draw(st.none() | st.floats(0.1, 50.0, **_finite)),
            hold_s=draw(st.floats(0.0, 600.0, **_finite))))
    items.append(MissionItem.land(position(), precision=draw(st.booleans())))
    return Mission(tuple(items), home=home if (frame == "global" or draw(st.booleans())) else None, frame=frame)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(missions())
def test_random_missions_round_trip_plan_wpl_yaml(m: Mission) -> None:
    mm.validate(m, MissionLimits(max_distance_m=1000.0))
    assert mm.plan_from_text(mm.plan_to_text(m)) == m
    assert mm.mission_from_wpl(mm.mission_to_wpl(m)) == m
    assert mm.mission_from_yaml(mm.mission_to_yaml(m)) == m


@settings(max_examples=40, deadline=None)
@given(missions(frame="local"))
def test_random_local_missions_round_trip_yaml(m: Mission) -> None:
    assert mm.mission_from_yaml(mm.mission_to_yaml(m)) == m


# --------------------------------------------------------------------------- QGC WPL 110 and YAML

def test_wpl_home_absolute_items_relative_and_absolute(tmp_path: Path) -> None:
    rows = [
        "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1",   # home, 488 m above sea level
        "1\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t10.0\t1",     # take-off to 10 m above home
        "2\t0\t3\t16\t0\t0\t0\t0\t47.397922\t8.545594\t12.5\t1",     # frame 3: 12.5 m above home
        "3\t0\t0\t16\t3\t0.5\t0\t0\t47.397922\t8.545860\t503.0\t1",  # frame 0: 503 m AMSL = 15 m above home
        "4\t0\t3\t21\t0\t2\t0\t0\t47.397742\t8.545594\t0.0\t1",
    ]
    path = tmp_path / "mavproxy.txt"
    path.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")
    m = mm.load_mission(path)
    assert m.home == HOME and m.frame == MissionFrame.GLOBAL
    assert [it.alt_m for it in m.items] == [10.0, 12.5, 15.0, None]
    assert m.items[2].hold_s == 3.0 and m.items[2].acceptance_radius_m == 0.5
    assert m.items[3].precision
    # a file that says QGC WPL is read as one whatever its name
    other = tmp_path / "mission.dat"
    other.write_text(path.read_text())
    assert mm.load_mission(other) == m
    # and what we write reads back equal
    out = tmp_path / "out.waypoints"
    mm.save_mission(m, out)
    assert out.read_text().splitlines()[1].split("\t")[2:4] == ["0", "16"]  # home: frame 0, absolute
    assert mm.load_mission(out) == m


def test_yaml_example_and_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("""
home: {lat: 47.397742, lon: 8.545594, alt_m: 488.0}   # optional
frame: local
items:
  - takeoff: {alt_m: 10}
  - waypoint: {north_m: 20, east_m: 0, alt_m: 10, speed_m_s: 5, acceptance_m: 1, hold_s: 1}
  - land: {north_m: 0, east_m: 0, precision: true}
""")
    m = mm.load_mission(path)
    assert m == Mission((MissionItem.takeoff(10.0),
                         MissionItem.waypoint(LocalPosition(20.0, 0.0), 10.0, 5.0, 1.0, 1.0),
                         MissionItem.land(LocalPosition(0.0, 0.0), True)), HOME, MissionFrame.LOCAL)
    out = tmp_path / "out.yml"
    mm.save_mission(square(), out)
    assert mm.load_mission(out) == square()
    g = square().in_frame("global")
    mm.save_mission(g, out)
    assert mm.load_mission(out) == g


def test_to_local_feeds_the_simulator() -> None:
    plan = square(home=None).to_local(default_speed_m_s=4.0, default_acceptance_m=0.5)
    assert plan.takeoff_alt_m == 10.0
    assert plan.waypoints == (  # no heading: the vehicle keeps its own
        (20.0, 0.0, -10.0, 5.0, 1.0, 1.0, None, False),
        (20.0, 20.0, -12.0, 3.0, 0.5, 0.0, None, False),
        (0.0, 20.0, -12.0, 4.0, 0.5, 0.0, None, False),
    )
    assert plan.land_ne_m == (0.0, 0.0) and plan.precision_landing
    assert plan.path_length_m() == pytest.approx(10 + 20 + math.hypot(20, 2) + 20 + 20 + 12)
    # 10 m / 1.2 + 20/5 + 1 + 20/3 + 20/4 + 20/4 (last speed to the pad) + 12 / 0.5
    assert plan.flight_time_s() == pytest.approx(10 / 1.2 + 4 + 1 + 20 / 3 + 5 + 5 + 24)


# --------------------------------------------------------------------------- validation and malformed files

def with_items(*items: MissionItem) -> Mission:
    return Mission(tuple(items), HOME, "local")


TAKEOFF = MissionItem.takeoff(10.0)
LAND = MissionItem.land(LocalPosition(0.0, 0.0))


def wp(n: float = 10.0, e: float = 0.0, alt: float = 10.0, **kw) -> MissionItem:
    return MissionItem.waypoint(LocalPosition(n, e), alt, **kw)


@pytest.mark.parametrize("mission, message", [
    pytest.param(with_items(TAKEOFF, wp(alt=150.0), LAND),
                 "item 2 (waypoint): altitude 150 m above home is above the limit (allowed 1..120 m above home)",
                 id="altitude"),
    pytest.param(with_items(MissionItem.takeoff(0.5), LAND),
                 "item 1 (takeoff): altitude 0.5 m above home is below the limit (allowed 1..120 m above home)",
                 id="takeoff-low"),
    pytest.param(with_items(TAKEOFF, wp(), wp(5000.0, 0.0), LAND),
                 "item 3 (waypoint): 5000 m from home, more than the limit of 1000 m", id="5-km"),
    pytest.param(with_items(TAKEOFF, *[wp()] * 99, LAND),
                 "the mission has 101 items, more than the limit of 100", id="too-many"),
    pytest.param(with_items(TAKEOFF, wp(), LAND, wp(), wp()),
                 "item 3 (land): the landing must be the last item, but 2 more items follow it (landing and "
                 "taking off again mid-mission is not supported: split it into two missions)", id="land-not-last"),
    pytest.param(with_items(TAKEOFF, MissionItem.return_to_launch(), MissionItem.payload(211, [0.0] * 7)),
                 "item 2 (return): the return to launch must be the last item, but 1 more item follows it",
                 id="rtl-not-last"),
    pytest.param(with_items(TAKEOFF, TAKEOFF, LAND),
                 "item 2 (takeoff): a take-off can only be the first item that flies (item 1)", id="second-takeoff"),
    pytest.param(with_items(MissionItem.payload(203, [0.0] * 7)),
                 "the mission has nothing to fly: no take-off, waypoint or loiter (only payload)", id="nothing"),
    pytest.param(with_items(TAKEOFF, wp(speed_m_s=0.1), LAND),
                 "item 2 (waypoint): speed 0.1 m/s is below the limit (allowed 0.5..inf m/s)", id="speed"),
    pytest.param(with_items(TAKEOFF, MissionItem.jump(9, 1), LAND),
                 "item 2 (jump): jumps to item 9, which does not exist (items 1..3)", id="jump-target"),
    pytest.param(with_items(TAKEOFF, wp(), *[MissionItem.jump(2, 100)] * 10, LAND),
                 "unrolled, its jumps repeated, the mission flies more than 1000 items (the limit): fewer repeats, "
                 "or split it", id="unrolled-too-long"),
    pytest.param(with_items(TAKEOFF, MissionItem.delay(900.0), LAND),
                 "item 2 (delay): hold 900 s is above the limit (allowed 0..600 s)", id="delay"),
    pytest.param(with_items(TAKEOFF, wp(acceptance_radius_m=0.01), LAND),
                 "item 2 (waypoint): acceptance radius 0.01 m is below the limit (allowed 0.1..50 m)",
                 id="acceptance"),
    pytest.param(with_items(), "the mission has no items", id="empty"),
])
def test_validation_errors(mission: Mission, message: str) -> None:
    assert error_of(mm.validate, mission) == message


def test_validation_names_the_file_item(tmp_path: Path) -> None:
    obj = json.loads(QGC_PLAN)
    obj["mission"]["items"][3]["params"][6] = 300  # the waypoint after the speed change
    path = tmp_path / "high.plan"
    path.write_text(json.dumps(obj))
    assert error_of(mm.validate, mm.load_mission(path)) == (
        "item 3 (waypoint, plan item 4): altitude 300 m above home is above the limit (allowed 1..120 m above home)")
    assert error_of(mm.validate, mm.load_mission(path), MissionLimits(max_alt_m=400, max_distance_m=10.0)) == (
        "item 2 (waypoint): 20 m from home, more than the limit of 10 m")  # the numbers agree: said once


def plan_with(mutate) -> str:
    obj = json.loads(QGC_PLAN)
    mutate(obj)
    return json.dumps(obj)


def _set_item(k: int, **fields):
    def mutate(obj):
        obj["mission"]["items"][k - 1].update(fields)
    return mutate


@pytest.mark.parametrize("text, message", [
    pytest.param("this is not { json", "f.plan: not a JSON file (line 1 column 1: Expecting value)", id="not-json"),
    pytest.param("[1, 2]", "f.plan: not a QGroundControl plan: the top level is a list, not an object",
                 id="top-list"),
    pytest.param(plan_with(lambda o: o.pop("mission")), "f.plan: no 'mission' in the plan", id="no-mission"),
    pytest.param(plan_with(lambda o: o.update(fileType="GeoFence")),
                 "f.plan: fileType is 'GeoFence', not 'Plan' (a QGroundControl plan)", id="filetype"),
    pytest.param(plan_with(lambda o: o["mission"].update(version=1)),
                 "f.plan: mission version 1 is not supported (only 2)", id="mission-version"),
    pytest.param(plan_with(lambda o: o["mission"].pop("plannedHomePosition")),
                 "f.plan: no 'mission.plannedHomePosition' ([lat, lon, alt above sea level])", id="no-home"),
    pytest.param(plan_with(_set_item(2, command=999)),
                 "f.plan: plan item 2: unknown command 999: neither flown here nor a known payload command, so it "
                 "is refused rather than dropped; remove it", id="command-999"),
    pytest.param(plan_with(_set_item(2, command=84)),
                 "f.plan: plan item 2: 84 VTOL_TAKEOFF is not flown: a VTOL item, and this vehicle is a "
                 "multicopter; use TAKEOFF (22) instead", id="vtol"),
    pytest.param(plan_with(_set_item(2, command=18)),
                 "f.plan: plan item 2: 18 LOITER_TURNS is not flown: circling a point is not flown by this "
                 "multicopter; use LOITER_TIME (hold there) instead", id="loiter-turns"),
    pytest.param(plan_with(_set_item(3, params=[0, -1, 0, 0, 0, 0, 0], command=177)),
                 "f.plan: plan item 3: DO_JUMP repeats for ever (param2 -1): a mission is unrolled before it flies, "
                 "so give a repeat count (at most 100)", id="jump-forever"),
    pytest.param(plan_with(_set_item(3, params=[1, 101, 0, 0, 0, 0, 0], command=177)),
                 "f.plan: plan item 3: DO_JUMP repeat count (param2) 101 is not a whole number 0..100",
                 id="jump-101"),
    pytest.param(plan_with(_set_item(3, params=[77, 1, 0, 0, 0, 0, 0], command=177)),
                 "f.plan: plan item 3: DO_JUMP to item 77, which is not an item of the file", id="jump-nowhere"),
    pytest.param(plan_with(_set_item(2, frame=4)),
                 "f.plan: plan item 2: WAYPOINT in frame 4 is not supported (frames: 3/6 relative to home, 0/5 "
                 "above sea level, 10/11 above terrain, 1 local NED)", id="frame-4"),
    pytest.param(plan_with(_set_item(4, type="ComplexItem", complexItemType="survey")),
                 "f.plan: plan item 4 is a ComplexItem (survey) that QGroundControl has not expanded: survey and "
                 "structure-scan patterns are not flown here; in QGroundControl, replace it with waypoints",
                 id="complex"),
    pytest.param(plan_with(_set_item(2, params=[0, 0, 0, None, None, None, 15])),
                 "f.plan: plan item 2: WAYPOINT latitude, longitude (params 5, 6) are null (NaN), null (NaN): "
                 "a position is required", id="nan-position"),
    pytest.param(plan_with(_set_item(2, params=[0, 0, 0])),
                 "f.plan: plan item 2: 'params' must be a list of 7 numbers or null, not [0, 0, 0]", id="params-3"),
    pytest.param(plan_with(_set_item(2, params=[0, 0, 0, None, "47.1", 8.5, 15])),
                 "f.plan: plan item 2: param5 is '47.1', not a number or null", id="params-str"),
    pytest.param(plan_with(_set_item(2, command="16")),
                 "f.plan: plan item 2: 'command' is '16', not an integer", id="command-str"),
])
def test_malformed_plans(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "f.plan"
    path.write_text(text)
    assert error_of(mm.load_mission, path) == f"{tmp_path}/{message}"


@pytest.mark.parametrize("name, text, message", [
    pytest.param("f.yaml", "items:\n  - takeoff: {alt_m: 10}\n  - waypoint: {north_m: 1, east_m: .nan, alt_m: 5}\n",
                 "f.yaml: item 2 (waypoint): east_m is nan (not a finite number)", id="yaml-nan"),
    pytest.param("f.yaml", "items:\n  - waypoint: {north_m: 1, east: 2, alt_m: 5}\n",
                 "f.yaml: item 1 (waypoint): unknown key(s) east (known: north_m, east_m, alt_m, speed_m_s, "
                 "acceptance_m, hold_s)", id="yaml-typo"),
    pytest.param("f.yaml", "items:\n  - hover: {alt_m: 5}\n",
                 "f.yaml: item 1: unknown kind 'hover' (known: takeoff, waypoint, land)", id="yaml-kind"),
    pytest.param("f.yaml", "frame: global\nitems: []\n",
                 "f.yaml: a global mission (latitude/longitude) needs a home: its altitudes are above home",
                 id="yaml-global-no-home"),
    pytest.param("f.yaml", "items: [\n", None, id="yaml-syntax"),
    pytest.param("f.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t488\t1\n1\t0\t3\t16\t0\t0\n",
                 "f.waypoints: line 3 has 6 fields, not 12 (index, current, frame, command, param1..4, lat, lon, "
                 "alt, autocontinue)", id="wpl-short"),
    pytest.param("f.waypoints", "QGC WPL 110\n0\t1\t3\t16\t0\t0\t0\t0\t47.3\t8.5\t0\t1\n"
                 "1\t0\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t500\t1\n",
                 "f.waypoints: waypoints index 1: altitude 500 m above sea level (frame 0), but the file gives no "
                 "home altitude above sea level to place it: use altitudes relative to home (frame 3)",
                 id="wpl-home-frame-3-amsl-item"),
    pytest.param("f.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t488\t1\n"
                 "1\t0\t3\t999\t0\t0\t0\t0\t47.3\t8.5\t10\t1\n",
                 "f.waypoints: waypoints index 1: unknown command 999: neither flown here nor a known payload "
                 "command, so it is refused rather than dropped; remove it", id="wpl-999"),
    pytest.param("f.waypoints", "hello\n", "f.waypoints: not a waypoint file: the first line is not 'QGC WPL 110'",
                 id="wpl-header"),
])
def test_malformed_other_files(tmp_path: Path, name: str, text: str, message: str | None) -> None:
    path = tmp_path / name
    path.write_text(text)
    got = error_of(mm.load_mission, path)
    if message is None:
        assert got.startswith(f"{path}: not valid YAML at line 2, column 1"), got
    else:
        assert got == f"{tmp_path}/{message}"


def test_local_mission_needs_a_home_for_plan(tmp_path: Path) -> None:
    assert "a local mission needs a home" in error_of(mm.save_mission, square(home=None), tmp_path / "x.plan")


# --------------------------------------------------------------------------- global <-> local

def test_conversion_accuracy() -> None:
    # 100 m north and east of home: independent series for the length of a degree on WGS-84
    phi = math.radians(HOME.lat_deg)
    deg_lat_m = 111132.954 - 559.822 * math.cos(2 * phi) + 1.175 * math.cos(4 * phi)
    deg_lon_m = 111412.84 * math.cos(phi) - 93.5 * math.cos(3 * phi) + 0.118 * math.cos(5 * phi)
    lat, lon = mm.local_to_global(100.0, 0.0, HOME)
    assert (lat - HOME.lat_deg) * deg_lat_m == pytest.approx(100.0, abs=0.01) and lon == pytest.approx(HOME.lon_deg)
    lat, lon = mm.local_to_global(0.0, 100.0, HOME)
    assert (lon - HOME.lon_deg) * deg_lon_m == pytest.approx(100.0, abs=0.01)
    assert mm.global_to_local(lat, lon, HOME) == pytest.approx((0.0, 100.0), abs=1e-6)
    assert mm.local_to_global(0.0, 0.0, HOME) == (HOME.lat_deg, HOME.lon_deg)
    # out to 3 km in any direction: the horizontal distance equals the chord between the two points on
    # the ellipsoid (they differ by d^3/8R^2, 0.1 mm at 3 km), and the inverse is exact
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)

    def ecef(lat_deg: float, lon_deg: float, h: float) -> tuple[float, float, float]:
        p, l = math.radians(lat_deg), math.radians(lon_deg)
        n = a / math.sqrt(1 - e2 * math.sin(p) ** 2)
        return ((n + h) * math.cos(p) * math.cos(l), (n + h) * math.cos(p) * math.sin(l),
                (n * (1 - e2) + h) * math.sin(p))

    for home in (HOME, Home(-33.9, 151.2, 20.0), Home(64.1, -21.9, 0.0), Home(0.0, 179.99, 0.0)):
        for bearing_deg in range(0, 360, 30):
            for d in (10.0, 1000.0, 3000.0):
                b = math.radians(bearing_deg)
                north, east = d * math.cos(b), d * math.sin(b)
                lat, lon = mm.local_to_global(north, east, home)
                assert math.dist(ecef(lat, lon, home.alt_amsl_m), ecef(home.lat_deg, home.lon_deg,
                                                                       home.alt_amsl_m)) == pytest.approx(d, abs=1e-3)
                assert mm.global_to_local(lat, lon, home) == pytest.approx((north, east), abs=1e-6)


# --------------------------------------------------------------------------- the CLI, as a real process


def test_cli_validate_and_convert(tmp_path: Path) -> None:
    mm.save_mission(square(home=None), tmp_path / "square.yaml")
    ok = ftground("mission", "validate", "square.yaml", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert "valid" in ok.stdout and "12 m above home" in ok.stdout

    ok = ftground("mission", "validate", "square.yaml", "--json", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    summary = json.loads(ok.stdout.splitlines()[-1])
    assert summary["valid"] and summary["max_alt_m"] == 12.0 and len(summary["items"]) == 5
    assert summary["max_distance_m"] == pytest.approx(math.hypot(20, 20))
    assert summary["flight_time_s"] > 0

    bad = ftground("mission", "validate", "square.yaml", "--max-alt-m", "11", cwd=tmp_path)
    assert bad.returncode == 2
    assert one_error_line(bad) == ("error: square.yaml: item 3 (waypoint): altitude 12 m above home is above "
                                   "the limit (allowed 1..11 m above home)")
    (tmp_path / "bad.plan").write_text("{ not json")
    bad = ftground("mission", "validate", "bad.plan", cwd=tmp_path)
    assert bad.returncode == 2
    assert one_error_line(bad) == "error: bad.plan: not a JSON file (line 1 column 3: Expecting property name " \
                                  "enclosed in double quotes)"

    no_home = ftground("mission", "convert", "square.yaml", "square.plan", cwd=tmp_path)
    assert no_home.returncode == 2 and "--home LAT,LON,ALT" in one_error_line(no_home)
    conv = ftground("mission", "convert", "square.yaml", "square.plan", "--home", "47.397742,8.545594,488",
                    cwd=tmp_path)
    assert conv.returncode == 0, conv.stderr
    assert mm.load_mission(tmp_path / "square.plan") == square().in_frame("global")
    conv = ftground("mission", "convert", "square.plan", "back.yaml", "--frame", "local", cwd=tmp_path)
    assert conv.returncode == 0, conv.stderr
    assert mm.load_mission(tmp_path / "back.yaml") == square()
    before = (tmp_path / "back.yaml").read_bytes()  # an existing output is kept unless --force
    again = ftground("mission", "convert", "square.plan", "back.yaml", "--frame", "global", cwd=tmp_path)
    assert again.returncode == 2 and one_error_line(again) == ("error: back.yaml: exists; not overwritten (use "
                                                               "--force to replace it)")
    assert (tmp_path / "back.yaml").read_bytes() == before
    forced = ftground("mission", "convert", "square.plan", "back.yaml", "--frame", "global", "--force", cwd=tmp_path)
    assert forced.returncode == 0 and mm.load_mission(tmp_path / "back.yaml") == square().in_frame("global")


def test_a_file_of_too_many_items_is_refused_before_its_items_are_read() -> None:
    """The tester's 100,000-waypoint file took 135-180 s before its error; the count is now checked first."""
    wpl = "QGC WPL 110\n" + "".join(f"{i}\t0\t3\t16\t0\t0\t0\t0\t47.39\t8.54\t10\t1\n" for i in range(1001))
    with pytest.raises(mm.MissionError, match=r"big.wpl: 1001 items, more than a mission file may hold \(1000\)"):
        mm.parse_mission(wpl, "wpl", "big.wpl")
    plan = json.dumps({"fileType": "Plan", "version": 1, "groundStation": "t", "mission": {
        "version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
        "plannedHomePosition": [47.39, 8.54, 488], "items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, 0, 47.39, 8.54, 10],
             "autoContinue": True, "doJumpId": i} for i in range(1, 1002)]}})
    with pytest.raises(mm.MissionError, match=r"big.plan: 1001 items, more than a mission file may hold"):
        mm.parse_mission(plan, "plan", "big.plan")
    yml = "frame: local\nitems:\n" + "".join(
        f"  - {{waypoint: {{north_m: {i % 50}, east_m: 0, alt_m: 10}}}}\n" for i in range(6000))
    with pytest.raises(mm.MissionError, match=r"big.yaml: \d+ KiB of YAML, more than a mission file holds"):
        mm.parse_mission(yml, "yaml", "big.yaml")
