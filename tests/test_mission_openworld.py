"""Missions users already have: the real .plan and WPL files of ../shared/data/openworld/ (QGroundControl, PX4,
MAVSDK, ArduPilot, MAVProxy), variants of them as other tools write them, and round trips of every item kind."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from onboard import mission as mm
from onboard.mission import GlobalPosition, ItemKind, LocalPosition, Mission, MissionError, MissionItem

from cliproc import ftground, one_error_line

OPENWORLD = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "openworld"
needs_openworld = pytest.mark.skipif(not (OPENWORLD / "plan").is_dir(), reason="../shared/data/openworld is absent")

#: every real file: ("ok", how it ends) or ("refused", what the one line must say), with the default limits
EXPECTED = {
    # QGroundControl / MAVSDK / PX4 .plan
    "plan/MAVSDK__qgroundcontrol_sample.plan": ("ok", "return"),  # camera item passed through, RTL
    "plan/MAVSDK__qgroundcontrol_sample_with_digicam_control.plan": ("refused", "nothing to fly"),  # one camera item
    "plan/MAVSDK__qgroundcontrol_sample_with_structured_scan.plan": ("refused", "ComplexItem (StructureScan)"),
    "plan/MAVSDK__qgroundcontrol_sample_with_survey.plan": ("refused", "ComplexItem (survey)"),
    "plan/MAVSDK__qgroundcontrol_sample_with_survey_missing_items.plan": ("refused", "ComplexItem (survey)"),
    "plan/MAVSDK__qgroundcontrol_sample_with_survey_wrong_version.plan": ("refused", "ComplexItem (survey)"),
    "plan/MAVSDK__qgroundcontrol_sample_without_mission.plan": ("refused", "no 'mission' in the plan"),
    "plan/MAVSDK__qgroundcontrol_sample_wrong_mission_version.plan": ("refused", "mission version 7"),
    "plan/MAVSDK__qgroundcontrol_sample_wrong_overall_version.plan": ("refused", "plan version 42"),
    "plan/PX4__integrationtests__mavros__missions__MC_mission_box.plan": ("ok", "land"),
    "plan/PX4__integrationtests__mavros__missions__MC_safe_landing.plan": ("ok", "land"),
    # a package delivery: land, release the gripper, take off again
    "plan/PX4__test__mavsdk_tests__mission_plans__triangle_gripper_package_delivery.plan":
        ("refused", "landing and taking off again mid-mission is not supported"),
    # the mission flies; its straight return crosses the plan's exclusion circle (the geofence's rule)
    "plan/PX4__test__mavsdk_tests__multicopter_mission_geofence_avoid.plan": ("refused", "exclusion circle"),
    "plan/PX4__test__mavsdk_tests__vtol_mission_with_land_start.plan": ("refused", "84 VTOL_TAKEOFF is not flown"),
    "plan/QGC__test__SITL__MAVLink__resources__simple_square.plan": ("ok", "hold"),  # ends at a waypoint
    # 3 km from home and 150 m high: refused by the default limits, flown with --max-distance-m/--max-alt-m
    "plan/QGC__test__plans__PX4SITL-PX4-MultiRotor.plan": ("refused", "2122 m from home, more than the limit"),
    # ArduPilot / MAVProxy / MAVSDK WPL
    "wpl/ArduPilot__ArduCopter_Tests__AUTO_LAND_TO_BRAKE__mission.txt":
        ("refused", "landing and taking off again mid-mission is not supported"),
    "wpl/ArduPilot__ArduCopter_Tests__CANGPSCopterMission__copter_mission.txt": ("ok", "return"),
    "wpl/ArduPilot__ArduCopter_Tests__CopterMission__copter_mission_CHIAI.txt": ("ok", "land"),
    "wpl/ArduPilot__ArduCopter_Tests__DO_CHANGE_SPEED__mission.txt": ("ok", "return"),
    "wpl/ArduPilot__ArduCopter_Tests__HomeCircleInclusionFence__simple_mission.txt": ("ok", "hold"),
    "wpl/ArduPilot__ArduCopter_Tests__PAUSE_CONTINUE__copter_mission.txt": ("ok", "return"),
    "wpl/ArduPilot__ArduCopter_Tests__SplineWaypoint__copter_spline_mission.txt": ("ok", "land"),
    # a take-off to -10 m (ArduPilot's test of a bad take-off altitude)
    "wpl/ArduPilot__ArduCopter_Tests__TakeoffAlt__copter_takeoff.txt": ("refused", "altitude -10 m above home is below"),
    "wpl/ArduPilot__ArduPlane-Missions__CMAC-VTOL-ccw.txt": ("refused", "84 VTOL_TAKEOFF is not flown"),
    # fixed-wing ("foamy") missions that loop for ever until the pilot lands
    "wpl/MAVProxy__cmac-foamy-mission-ccw.txt": ("refused", "DO_JUMP repeats for ever"),
    "wpl/MAVProxy__cmac-foamy-mission-cw.txt": ("refused", "DO_JUMP repeats for ever"),
    "wpl/MAVProxy__springvalley-foamy-mission-ccw.txt": ("refused", "DO_JUMP repeats for ever"),
    "wpl/MAVProxy__springvalleybottom-foamy-mission-cw.txt": ("refused", "DO_JUMP repeats for ever"),
    # line 0 is a TAKEOFF (not home) in frame 5, 15 m above sea level: no home altitude to place it
    "wpl/MAVSDK__mission_planner_sample.txt": ("refused", "no home altitude above sea level"),
}


def outcome(path: Path, limits: mm.MissionLimits = mm.MissionLimits()) -> tuple[str, str]:
    try:
        m = mm.load_mission(path)
        mm.validate(m, limits)
    except MissionError as exc:
        return "refused", str(exc)
    return "ok", mm.review(m, limits)["end"]["action"]


@needs_openworld
def test_every_real_file_is_accepted_or_refused_for_its_reason() -> None:
    found = sorted(f"{p.parent.name}/{p.name}" for d in ("plan", "wpl") for p in (OPENWORLD / d).iterdir())
    assert found == sorted(EXPECTED)
    got = {name: outcome(OPENWORLD / name) for name in EXPECTED}
    for name, (want, detail) in EXPECTED.items():
        result, text = got[name]
        assert result == want, (name, text)
        if want == "ok":
            assert text == detail, name
        else:
            assert detail in text and "\n" not in text, (name, text)
    plans = sum(r == "ok" for n, (r, _) in got.items() if n.startswith("plan/"))
    wpls = sum(r == "ok" for n, (r, _) in got.items() if n.startswith("wpl/"))
    assert (plans, wpls) == (4, 6)  # of 16 and 15 (the count before: 2 and 0)
    wide = mm.MissionLimits(max_distance_m=5000.0, max_alt_m=200.0)
    assert outcome(OPENWORLD / "plan/QGC__test__plans__PX4SITL-PX4-MultiRotor.plan", wide) == ("ok", "land")


@needs_openworld
def test_ardupilot_conventions_and_items_of_a_real_file() -> None:
    m = mm.load_mission(OPENWORLD / "wpl/ArduPilot__ArduCopter_Tests__CANGPSCopterMission__copter_mission.txt")
    kinds = [it.kind for it in m.items]
    assert kinds == [ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.HEADING, ItemKind.LOITER, *[ItemKind.WAYPOINT] * 5,
                     ItemKind.JUMP, ItemKind.WAYPOINT, ItemKind.RETURN]
    takeoff, wp2, yaw, loiter = m.items[:4]
    assert takeoff.position is None  # its lat/lon are home's
    assert wp2.alt_m == 20.0  # altitude 0: keep the take-off's 20 m, not 0 m
    assert loiter.position == wp2.position and loiter.hold_s == 5.0  # lat/lon 0, 0: where the vehicle is
    assert yaw.yaw_deg == 640.0 and yaw.yaw_relative
    jump = m.items[9]
    assert (jump.jump_to, jump.repeat) == (8, 1)  # index 8 of the file is item 8 (no speed changes before it)
    assert m.items[10].position == m.items[8].position  # 0, 0 after the jump: the point before it
    assert max(math.hypot(*m.local_ne_m(it)) for it in m.items) < 400.0  # not 4,568 km (lat/lon read literally)
    assert any("ArduPilot: keep the altitude" in n for n in m.notes)
    flown = [i for i, _ in m.unrolled()]
    assert flown == [1, 2, 3, 4, 5, 6, 7, 8, 9, 8, 9, 11, 12]  # the jump repeats items 8-9 once


@needs_openworld
def test_payload_kept_and_listed_and_speeds_of_real_files() -> None:
    m = mm.load_mission(OPENWORLD / "plan/MAVSDK__qgroundcontrol_sample.plan")
    cam = m.items[2]
    assert (cam.kind, cam.command, cam.frame, cam.params) == (ItemKind.PAYLOAD, 2000, 2, (0, 0, 1, 0, 0, 0, 0))
    r = mm.review(m)
    assert [p["name"] for p in r["passed_through"]] == ["2000 IMAGE_START_CAPTURE"]
    assert r["end"]["action"] == "return" and r["flown_items"] == 5
    again = mm.parse_mission(mm.format_mission(m, "wpl"), "wpl")
    assert again.items[2] == cam  # passed on through a round trip, not dropped

    s = mm.load_mission(OPENWORLD / "wpl/ArduPilot__ArduCopter_Tests__DO_CHANGE_SPEED__mission.txt")
    assert [it.speed_m_s for it in s.items if it.kind == ItemKind.WAYPOINT] == [4.0, 15.0, 10.0, 16.0]
    notes = mm.review(s)["notes"]
    assert "item 3: speed 15 m/s is above this vehicle's 12 m/s: flown at 12 m/s" in notes
    plan = s.to_local()
    assert plan.end == "return" and plan.land_ne_m == (0.0, 0.0) and plan.precision_landing


@needs_openworld
def test_take_off_position_and_param1_survive_round_trips() -> None:
    m = mm.load_mission(OPENWORLD / "plan/PX4__integrationtests__mavros__missions__MC_mission_box.plan")
    takeoff = m.items[0]
    assert takeoff.pitch_deg == 15.0 and takeoff.position == GlobalPosition(47.39773941040039, 8.5455904006958)
    for fmt in ("plan", "wpl"):
        again = mm.parse_mission(mm.format_mission(m, fmt), fmt)
        assert again.items[0] == takeoff
        assert again == m


@needs_openworld
@pytest.mark.parametrize("name", [n for n, (r, _) in EXPECTED.items() if r == "ok"])
def test_accepted_real_files_round_trip(name: str) -> None:
    m = mm.load_mission(OPENWORLD / name)
    for fmt in ("plan", "wpl"):
        again = mm.parse_mission(mm.format_mission(m, fmt), fmt)
        assert again == m, fmt
        assert [i for i, _ in again.unrolled()] == [i for i, _ in m.unrolled()]


# --------------------------------------------------------------------------- variants other tools write

@needs_openworld
@pytest.mark.parametrize("name", ["wpl/ArduPilot__ArduCopter_Tests__CANGPSCopterMission__copter_mission.txt",
                                  "plan/MAVSDK__qgroundcontrol_sample.plan"])
def test_crlf_and_bom_read_the_same(tmp_path: Path, name: str) -> None:
    raw = (OPENWORLD / name).read_bytes()
    want = mm.load_mission(OPENWORLD / name)
    for variant, data in (("crlf", raw.replace(b"\n", b"\r\n")), ("bom", b"\xef\xbb\xbf" + raw),
                          ("bom-crlf", b"\xef\xbb\xbf" + raw.replace(b"\n", b"\r\n"))):
        path = tmp_path / f"{variant}{Path(name).suffix}"
        path.write_bytes(data)
        assert mm.load_mission(path) == want, variant


@needs_openworld
def test_truncated_files_give_one_line(tmp_path: Path) -> None:
    for name in ("plan/MAVSDK__qgroundcontrol_sample.plan",
                 "wpl/ArduPilot__ArduCopter_Tests__CANGPSCopterMission__copter_mission.txt"):
        raw = (OPENWORLD / name).read_bytes()
        for cut in (len(raw) // 3, len(raw) // 2, len(raw) - 7):
            path = tmp_path / f"cut{Path(name).suffix}"
            path.write_bytes(raw[:cut])
            try:
                m = mm.load_mission(path)
            except MissionError as exc:
                assert "\n" not in str(exc) and str(path) in str(exc)
                continue
            mm.validate(m)  # a WPL cut at a line's end is a shorter mission, still checked
    proc = ftground("mission", "validate", str(path), cwd=tmp_path)
    assert proc.returncode == 2 and one_error_line(proc)


WPL_ITEMS = ("1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t12\t1\n"
             "2\t0\t3\t16\t0\t0\t0\t0\t47.3979\t8.5456\t12\t1\n"
             "3\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1\n")


@pytest.mark.parametrize("home_line, amsl, note", [
    ("0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n", 488.0, None),
    ("0\t1\t5\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n", 488.0, None),
    ("0\t1\t3\t16\t0\t0\t0\t0\t47.3977\t8.5456\t0\t1\n", 0.0, "home line in frame 3"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n", 0.0, "home line at latitude/longitude 0, 0"),
], ids=["frame-0", "frame-5", "frame-3", "home-0-0"])
def test_wpl_home_in_any_frame(tmp_path: Path, home_line: str, amsl: float, note: str | None) -> None:
    path = tmp_path / "m.waypoints"
    path.write_text("QGC WPL 110\n" + home_line + WPL_ITEMS)
    m = mm.load_mission(path)
    mm.validate(m)
    assert [it.kind for it in m.items] == [ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.RETURN]
    assert m.home.alt_amsl_m == amsl
    n, e = m.local_ne_m(m.items[1])
    assert math.hypot(n, e) < 30.0
    assert (note is None) == (not m.notes) and (note is None or note in m.notes[0])


def test_wpl_without_home_line_keeps_its_takeoff(tmp_path: Path) -> None:
    path = tmp_path / "m.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t3\t22\t15\t0\t0\t0\t47.3978\t8.5455\t10\t1\n"
                    "1\t0\t3\t16\t0\t0\t0\t0\t47.3979\t8.5456\t12\t1\n2\t0\t3\t21\t0\t2\t0\t0\t47.3978\t8.5455\t0\t1\n")
    m = mm.load_mission(path)
    mm.validate(m)
    assert [it.kind for it in m.items] == [ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.LAND]
    assert m.items[0].alt_m == 10.0 and m.items[0].pitch_deg == 15.0  # the TAKEOFF did not become home
    assert (m.home.lat_deg, m.home.lon_deg) == (47.3978, 8.5455)
    assert "not a home position" in m.notes[0]
    # an item above sea level cannot be placed without home's altitude
    path.write_text(path.read_text().replace("1\t0\t3\t16", "1\t0\t0\t16"))
    assert "no home altitude above sea level" in str(pytest.raises(MissionError, mm.load_mission, path).value)


def test_terrain_frame_is_flown_as_relative_and_said(tmp_path: Path) -> None:
    path = tmp_path / "m.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n"
                    "1\t0\t10\t22\t0\t0\t0\t0\t0\t0\t12\t1\n2\t0\t10\t16\t0\t0\t0\t0\t47.3979\t8.5456\t15\t1\n")
    m = mm.load_mission(path)
    assert [it.alt_m for it in m.items] == [12.0, 15.0]
    proc = ftground("mission", "validate", str(path), "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.splitlines()[-1])
    assert any("terrain frame" in n and "flown as above home" in n for n in out["notes"])
    assert out["end"]["action"] == "hold" and "landing.mission_end = hold" in out["end"]["by"]
    proc = ftground("mission", "validate", str(path), "--mission-end", "return", cwd=tmp_path)
    assert proc.returncode == 0 and "return to launch and land at home" in proc.stdout


def test_plan_starting_with_a_waypoint_climbs_to_it_first() -> None:
    m = Mission((MissionItem.waypoint(LocalPosition(10.0, 0.0), 7.0), MissionItem.waypoint(LocalPosition(10, 10), 9.0),
                 MissionItem.land(LocalPosition(0.0, 0.0))), frame="local")
    mm.validate(m)
    plan = m.to_local()
    assert plan.takeoff_alt_m == 7.0 and plan.waypoints[0][:3] == (10.0, 0.0, -7.0)


# --------------------------------------------------------------------------- every kind, round trip

def every_kind() -> Mission:
    p = GlobalPosition
    return Mission((
        MissionItem.payload(530, [0, 2, math.nan, math.nan, math.nan, math.nan, math.nan]),
        MissionItem.takeoff(10.0, position=p(47.39776, 8.54561), pitch_deg=15.0),
        MissionItem.waypoint(p(47.3979, 8.5456), 12.0, speed_m_s=3.0, yaw_deg=90.0, hold_s=1.0),
        MissionItem.heading(45.0),
        MissionItem.heading(-30.0, relative=True),
        MissionItem.heading(position=p(47.3980, 8.5460), alt_m=0.0),
        MissionItem.loiter(p(47.3980, 8.5458), 15.0, 20.0, speed_m_s=3.0),
        MissionItem.delay(4.0),
        MissionItem.heading(),
        MissionItem.payload(211, [1, 0, 0, 0, 0, 0, 0]),
        MissionItem.payload(183, [9, 1500, 0, 0, 0, 0, 0]),
        MissionItem.jump(3, 2),
        MissionItem.loiter(p(47.3981, 8.5458), 15.0, None),
        MissionItem.return_to_launch(),
    ), home=mm.Home(47.397742, 8.545594, 488.0), frame="global")


@pytest.mark.parametrize("fmt", ["plan", "wpl"])
def test_every_kind_round_trips(tmp_path: Path, fmt: str) -> None:
    m = every_kind()
    mm.validate(m)
    path = tmp_path / f"m.{'plan' if fmt == 'plan' else 'waypoints'}"
    mm.save_mission(m, path)
    again = mm.load_mission(path)
    assert again == m
    # the jump names its target by the file's numbering: after a speed change it still lands on item 3
    assert [i for i, _ in again.unrolled()] == [i for i, _ in m.unrolled()]


def test_every_kind_flies_as_planned() -> None:
    m = every_kind()
    plan = m.to_local()
    assert plan.end == "return" and plan.precision_landing and plan.land_ne_m == (0.0, 0.0)
    hold = [w.hold_s for w in plan.waypoints]
    assert hold.count(20.0) == 3 and hold.count(4.0) == 3 and hold[-1] == math.inf  # the loop flown 3 times
    yaws = [w.yaw_deg for w in plan.waypoints]
    assert yaws[:3] == [None, 90.0, 45.0] and plan.waypoints[3].yaw_relative
    roi_n, roi_e = m.local_ne_m(m.items[5])
    w = plan.waypoints[5]  # the loiter, faced toward the region of interest
    assert w.yaw_deg == pytest.approx(math.degrees(math.atan2(roi_e - w.east_m, roi_n - w.north_m)) % 360.0)
    with pytest.raises(MissionError, match="the project's YAML holds take-off, waypoint and land items"):
        mm.format_mission(m, "yaml")


def test_cli_validate_lists_flown_passed_skipped(tmp_path: Path) -> None:
    path = tmp_path / "m.plan"
    mm.save_mission(every_kind(), path)
    proc = ftground("mission", "validate", str(path), "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.splitlines()[-1])
    assert [p["name"] for p in out["passed_through"]] == ["530 SET_CAMERA_MODE", "211 DO_GRIPPER", "183 DO_SET_SERVO"]
    assert any("payload item(s) go to the flight computer" in s for s in out["notes"])
    assert not any("payload" in s for s in out["skipped"])  # carried out by the flight computer, not skipped
    assert out["end"]["action"] == "return" and out["flight_time_s"] is None  # it loiters until commanded
    assert out["flown_items"] == 1 + 3 * 7 + 2  # take-off; the loop (waypoint .. no ROI) 3 times; loiter, return
    text = ftground("mission", "validate", str(path), cwd=tmp_path).stdout
    for words in ("flown (", "passed through (payload items", "notes:", "end: return to launch"):
        assert words in text
