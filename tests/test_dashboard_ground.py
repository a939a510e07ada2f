"""The dashboard as a ground station (issue 17): view modes, the far marker, labels that never overlap,
planning on the ground (checked as `ftground mission validate`, uploaded, saved as a .plan), and the
replay of a finished flight on a timeline.

The geometry, the plan and the replay are tested without a browser. The page is tested in Debian's
headless Chromium (Playwright, software WebGL): the default run replays a short flight log written
here with the project's log writer (no vehicle), switches the view modes and finds the vehicle's
colours in screenshots, plans a waypoint by clicking the ground, drags it with its gizmo, saves the
plan as a .plan and reads it back, plays the log to its touchdown, jumps with the events, and measures
the page's frame rate. The slow test flies `onboard run --sim`, uploads a plan made on the page to it,
and replays the runner's own log.
"""

from __future__ import annotations

import base64
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard import mission as mm
from onboard.log import FlightLogWriter
from onboard.msgs import (AllocationStatus, CameraFrame, Event, FaultEvent, FaultKind, FdiStatus, FlightMode,
                          LandingPhase, LandingStatus, MissionWaypoints, MotorThrusts, PadTruth, VehicleState)
from web.planner import GroundPlan, parse_home
from web.view import CameraPose, Label, ViewMode, camera_pose, declutter, marker_scale, project
from cliproc import free_port, interrupt

CHROMIUM = Path("/usr/bin/chromium")
FOV = math.radians(50.0)
HOME = "47.397742,8.545594,488"

# --------------------------------------------------------------------------- a short flight, logged


def _q_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def write_flight_log(path: Path, duration_s: float = 20.0, rate_hz: float = 10.0) -> Path:
    """A 20 s flight through the project's log writer: take off to 5 m, fly 10 m north toward the pad, lose
    rotor 3 at 8 s (detected, identified, handled with rotor 6 tilted), descend and touch down on the pad
    at 18 s; with the mission, the pad's truth, camera pictures and events, as the runner logs them."""
    pad = (10.0, 0.0, 0.0)
    with FlightLogWriter(path, metadata={"scenario": "test flight"}) as w:
        w.write("truth/pad", PadTruth(0.0, pad, 0.0, 0.8))
        w.write("mission/waypoints", MissionWaypoints(0.0, ((0.0, 0.0, -5.0), (10.0, 0.0, -5.0)), (10.0, 0.0)))
        w.write("events", Event(0.0, "mode", "mission started: take-off to 5 m"))
        img = np.full((120, 160, 3), 90, np.uint8)
        cv2.rectangle(img, (50, 30), (110, 90), (255, 255, 255), -1)
        jpeg = base64.b64encode(cv2.imencode(".jpg", img)[1].tobytes()).decode()
        n = int(duration_s * rate_hz) + 1
        for k in range(n):
            t = k / rate_hz
            alt = min(5.0, 1.5 * t) if t < 14.0 else max(0.0, 5.0 - 1.25 * (t - 14.0))
            north = 0.0 if t < 4.0 else min(10.0, 1.25 * (t - 4.0))
            on_ground = t < 0.2 or t >= 18.0
            failed = t >= 8.2
            w.write("fc/vehicle_state", VehicleState(t, (north, 0.0, -alt), (0.0, 0.0, 0.0), _q_yaw(0.3 * failed),
                                                     (0.0, 0.0, 0.0), True, FlightMode.POSITION, on_ground))
            w.write("truth/vehicle_state", VehicleState(t, (north, 0.02, -alt), (0.0, 0.0, 0.0), _q_yaw(0.3 * failed),
                                                        (0.0, 0.0, 0.0), True, FlightMode.POSITION, on_ground))
            res = 0.9 if t >= 8.0 else 0.03
            w.write("fdi/status", FdiStatus(t, t >= 8.0, 3 if t >= 8.1 else None, 3 if failed else None,
                                            (res,) + (0.05,) * 6, (0.2,) + (0.0,) * 6))
            w.write("fc/allocation_status", AllocationStatus(t, 3 if failed else None, 6 if failed else None,
                                                             0.35 if failed else 0.0, (0.0,) * 4, (0.0,) * 4,
                                                             (False,) * 6))
            w.write("truth/motor_thrusts", MotorThrusts(t, (4.0,) * 6, (0.0,) * 5 + ((0.35 if failed else 0.0),)))
            if k % 5 == 0:
                w.write("camera/frame", CameraFrame(t, 160, 120, jpeg))
            if t >= 14.0:
                phase = LandingPhase.TOUCHDOWN if t >= 18.0 else LandingPhase.DESCEND
                w.write("landing/status", LandingStatus(t, phase, (10.0 - north, 0.0, alt), 0.05))
            if abs(t - 8.0) < 1e-9:
                w.write("faults", FaultEvent(t, 3, FaultKind.LOSS, 0.0))
                w.write("events", Event(t, "fault", "rotor 3: total loss injected"))
            if abs(t - 8.2) < 1e-9:
                w.write("events", Event(t, "reconfigure", "allocation switched to rotor 3 failed, rotor 6 tilts"))
            if abs(t - 18.0) < 1e-9:
                w.write("events", Event(t, "landed", "touchdown, disarmed"))
    return path


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory) -> Path:
    return write_flight_log(tmp_path_factory.mktemp("replay") / "flight.mcap")


# --------------------------------------------------------------------------- the view, without a browser

def test_every_mode_keeps_the_vehicle_in_view():
    scene = np.array([[0.0, 0.0, 0.0], [10.0, 30.0, 10.0], [10.0, 30.0, 0.0]])  # take-off, waypoint, pad (ENU)
    for vehicle in ([0.0, 0.0, 0.2], [5.0, 15.0, 10.0], [10.0, 30.0, 1.0], [60.0, -20.0, 30.0]):
        v = np.array(vehicle)
        for mode in (ViewMode.MISSION, ViewMode.CHASE, ViewMode.TOP):
            cam = camera_pose(mode, v, 0.4, scene, FOV, 16 / 9)
            px, depth = project(np.vstack([v, scene]) if mode == ViewMode.MISSION else v[None], cam, FOV, 1280, 720)
            assert np.all(depth > 0) and np.all(px[:, 0] > 0) and np.all(px[:, 0] < 1280), (mode, vehicle, px)
            assert np.all(px[:, 1] > 0) and np.all(px[:, 1] < 720), (mode, vehicle, px)
    chase = camera_pose(ViewMode.CHASE, np.array([0.0, 0.0, 5.0]), math.pi / 2, scene, FOV)  # heading east
    assert chase.position[0] < -3.0 and chase.position[2] > 5.0  # behind (west of) the vehicle, above it
    top = camera_pose(ViewMode.TOP, np.array([1.0, 2.0, 5.0]), 0.0, scene, FOV)
    px, _ = project(np.array([[1.0, 2.0, 5.0], [1.0, 3.0, 5.0], [2.0, 2.0, 5.0]]), top, FOV, 800, 800)
    assert px[1, 1] < px[0, 1] and px[2, 0] > px[0, 0]  # north is up on screen, east to the right
    assert camera_pose(ViewMode.FREE, None, 0.0, scene, FOV) is None
    far = camera_pose(ViewMode.MISSION, np.array([0.0, 0.0, 0.0]), 0.0, scene, FOV)
    assert not far.differs(CameraPose(far.position + 0.01, far.look_at)) and far.differs(None)


def test_marker_keeps_a_minimum_size_only_when_far():
    assert marker_scale(2.0, FOV, 720, 0.55) == 0.0  # close: the true-scale model is large enough
    s40 = marker_scale(40.0, FOV, 720, 0.55)
    assert s40 > 0.55
    px, _ = project(np.array([[0.0, 40.0, 0.0], [s40, 40.0, 0.0]]), CameraPose(np.zeros(3), np.array([0, 1.0, 0])),
                    FOV, 1280, 720)
    assert px[1, 0] - px[0, 0] == pytest.approx(20.0, rel=1e-6)  # 20 px on screen whatever the distance
    assert marker_scale(80.0, FOV, 720, 0.55) == pytest.approx(2 * s40)


def test_labels_never_overlap():
    cam = camera_pose(ViewMode.MISSION, np.array([10.0, 30.0, 1.0]), 0.0,
                      np.array([[0.0, 0.0, 0.0], [10.0, 30.0, 6.0]]), FOV)
    # the rotor numbers 0.3 m apart and the pad's label at the pad: from afar they fall on each other
    labels = [Label("pad", 3, (10.0, 30.0, 0.15))] + [
        Label(f"rotor{k + 1}", 2, (10.0 + 0.3 * math.cos(k), 30.0 + 0.3 * math.sin(k), 1.0)) for k in range(6)]
    labels.append(Label("wp2", 4, (10.0, 30.0, 6.3)))
    shown = declutter(labels, cam, FOV, 1280, 720)
    assert "wp2" in shown and "pad" in shown and not any(k.startswith("rotor") for k in shown)
    px, _ = project(np.array([lb.point for lb in labels if lb.key in shown]), cam, FOV, 1280, 720)
    d = np.linalg.norm(px[:, None, :] - px[None, :, :], axis=2) + np.eye(len(px)) * 1e9
    assert d.min() >= 30.0
    close = CameraPose(np.array([10.0, 28.5, 2.5]), np.array([10.0, 30.0, 1.0]))  # 2 m away: all rotors apart
    assert {f"rotor{k}" for k in range(1, 7)} <= declutter(labels[1:7], close, FOV, 1280, 720)
    behind = CameraPose(np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 1.0]))
    assert declutter(labels, behind, FOV, 1280, 720) == set()


# --------------------------------------------------------------------------- the plan, without a browser

def test_plan_is_checked_as_mission_validate_checks_a_file(tmp_path):
    from typer.testing import CliRunner

    from ftground.cli.main import app
    plan = GroundPlan()
    with pytest.raises(mm.MissionError, match="no waypoint"):
        plan.mission()
    k = plan.add(10.0, 0.0, 8.0)
    plan.add(20.0, 5.0, 6.0)
    plan.move(k, 12.0, -1.0, 9.0)
    plan.set_land(30.0, 10.0)
    check = plan.check("hold")
    assert check.valid and check.error is None and "precision landing" in check.end
    # the .plan QGroundControl reads: the same mission back, around the home given
    text = plan.plan_text(parse_home(HOME))
    obj = json.loads(text)
    assert obj["fileType"] == "Plan" and obj["mission"]["plannedHomePosition"] == [47.397742, 8.545594, 488.0]
    back = mm.parse_mission(text, "plan").in_frame("local")
    assert [it.kind.value for it in back.items] == ["takeoff", "waypoint", "waypoint", "land"]
    assert back.items[1].position.north_m == pytest.approx(12.0, abs=1e-3) and back.items[1].alt_m == 9.0
    assert back.items[3].precision
    # a waypoint too high: the same sentence `ftground mission validate` prints for the same mission in a file
    plan.add(0.0, 0.0, 500.0)
    bad = plan.check("hold")
    f = tmp_path / "planned.yaml"
    f.write_text(plan.yaml_text())
    r = CliRunner().invoke(app, ["mission", "validate", str(f)])
    assert not bad.valid and r.exit_code == 2 and bad.error in r.stderr, (bad.error, r.stderr)
    plan.delete(2)
    assert plan.check("hold").valid and len(plan.waypoints) == 2
    with pytest.raises(IndexError):
        plan.delete(5)
    with pytest.raises(ValueError):
        plan.add(math.nan, 0.0)
    with pytest.raises(mm.MissionError, match="LAT,LON,ALT"):
        parse_home("47.3,8.5")
    with pytest.raises(mm.MissionError, match="LAT,LON,ALT"):
        parse_home("147.3,8.5,400")


# --------------------------------------------------------------------------- the replay, without a browser

def test_replay_follows_the_timeline_forward_and_back(flight_log):
    from web.dashboard import TOPICS
    from web.replay import Replay

    r = Replay(flight_log, TOPICS)
    assert r.t0_s == 0.0 and r.t1_s == pytest.approx(20.0)
    assert [k for _t, k, _x in r.events] == ["mode", "fault", "reconfigure", "landed"]
    assert not r.seek(5.0)
    s = r.state
    assert s.fdi is not None and not s.fdi.detected and s.fc_state.t_s == pytest.approx(5.0)
    assert s.camera_frame is not None and s.pad_truth is not None and s.waypoints_ned_m.shape == (2, 3)
    r.seek(19.0)
    notes = [n.title for n in r.state.pop_notices()]
    assert {"Fault injected: rotor 3", "Failure detected", "Failure handled", "Landed"} <= set(notes), notes
    assert r.state.rotor_states()[2].value == "failed" and r.state.rotor_states()[5].value == "tilted"
    assert r.seek(3.0) and r.rebuilds == 1  # back: rebuilt from the start
    assert r.state.fc_state.t_s == pytest.approx(3.0) and r.state.faults == {}
    assert len(r.state.trail_ned(last_s=1.0)) < len(r.state.trail_ned())
    r.seek(1e9)
    assert r.at_end and r.t_s == r.t1_s


def test_replay_refuses_bad_logs_in_one_line(tmp_path, flight_log):
    from typer.testing import CliRunner

    from ftground.cli.main import app
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a log at all" * 10)
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(b"ULog\x01\x12\x35" + b"\x00" * 40)
    for path, words in ((tmp_path / "none.mcap", "no such file"), (bad, "bad.mcap"), (cut, "cut.ulg")):
        r = CliRunner().invoke(app, ["dashboard", "--replay", str(path), "--port", str(free_port())])
        out = r.output.strip()
        assert r.exit_code == 2 and out.startswith("error: ") and "\n" not in out and words in out, out
    r = CliRunner().invoke(app, ["dashboard", "--replay", str(flight_log), "--home", "1,2"])
    assert r.exit_code == 2 and "--home" in r.output and "LAT,LON,ALT" in r.output


def test_replay_of_a_px4_ulog(tmp_path):
    """A PX4 log is imported as `ftground log import` does and replayed the same way."""
    from test_log_import import BOOT_US, CA_PARAMS, SAMPLES, TEXTS, write_ulog

    from ftground.cli.dashboard import load_replay
    ulg = tmp_path / "px4.ulg"
    write_ulog(ulg, BOOT_US, SAMPLES, params_=CA_PARAMS, info={"sys_name": "PX4"}, texts=TEXTS)
    rep = load_replay(ulg, 30.0, tmp_path)
    assert len(rep) > 0 and rep.t1_s > rep.t0_s
    rep.seek(rep.t1_s)
    assert rep.state.fc_state is not None


# --------------------------------------------------------------------------- the page (Chromium)

from test_dashboard import (_NOTIFIED, _PAGE_OPTIONS, _PAGE_TIMEOUT_MS, _WATCH_NOTIFICATIONS,  # noqa: E402
                            _spawn, _stop, _wait_http)

#: the page's frame rate over ``ms``: requestAnimationFrame callbacks per s (is the page responsive) and WebGL
#: frames drawn per s (three.js's render counter; the canvas renders on demand, when the scene changes)
FRAME_RATE = """async (ms) => {
  const info = (window.__viserTestpoints || {}).rendererInfo;
  const f0 = info ? info.render.frame : 0;
  let n = 0;
  const t0 = performance.now();
  await new Promise(done => { const tick = () => { n++; (performance.now() - t0 < ms) ? requestAnimationFrame(tick)
                                                                                       : done(); };
                              requestAnimationFrame(tick); });
  const dt = (performance.now() - t0) / 1000;
  return {raf_fps: n / dt, drawn_fps: info ? (info.render.frame - f0) / dt : null};
}"""
#: the floor asserted on the page's responsiveness (requestAnimationFrame rate, frames/s) in software WebGL;
#: measured 2.0-4.6 during the replay and 33-42 with the plan, at a load average of 17-19 on 2 cores
MIN_PAGE_FPS = 1.0
#: how long each frame rate is measured (ms)
_FPS_MS = 1500
#: the page's options here: a third of the device pixel ratio (viser's `fixedDpr`): software WebGL renders a
#: ninth of the pixels; screenshots keep the CSS size
_GROUND_PAGE_OPTIONS = "?fixedDpr=0.35"


def _browser(p):
    return p.chromium.launch(executable_path=str(CHROMIUM), args=[
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"])


def _colour_share(png: Path, rgb: tuple[int, int, int], tol: int = 45) -> float:
    """Share of the 3D view's pixels (between the notifications and the panel) within ``tol`` of ``rgb``."""
    img = cv2.imread(str(png))[:, :, ::-1].astype(int)
    view = img[:, 330: int(img.shape[1] * 0.68)]
    return float(np.all(np.abs(view - np.array(rgb)) <= tol, axis=2).mean())


def _vehicle_seen(page, tmp_path: Path, name: str) -> tuple[float, float]:
    """(share of rotor-green, share of marker-teal) in a screenshot of the page."""
    from web.dashboard import MARKER_COLOUR
    from web.state import ROTOR_COLOURS, RotorState
    shot = tmp_path / f"{name}.png"
    page.screenshot(path=str(shot))
    return _colour_share(shot, ROTOR_COLOURS[RotorState.NORMAL]), _colour_share(shot, MARKER_COLOUR)


#: the colour of a transform gizmo's x (east) arrow (drei's PivotControls, which viser's gizmo is)
_GIZMO_X_COLOUR = (255, 32, 96)


def _wait_colour_tip(page, png: Path, rgb: tuple[int, int, int], timeout_s: float = 30.0) -> tuple[float, float]:
    """Screen position (px) of the right-most of the 3D view's pixels of colour ``rgb`` (waiting for them)."""
    deadline = time.monotonic() + timeout_s
    while True:
        page.screenshot(path=str(png))
        img = cv2.imread(str(png))[:, :, ::-1].astype(int)
        x0 = 330  # right of the notifications, whose colour bars could be any colour
        view = img[:, x0: int(img.shape[1] * 0.68)]
        ys, xs = np.nonzero(np.all(np.abs(view - np.array(rgb)) <= 30, axis=2))
        if len(xs) >= 20:
            k = int(np.argmax(xs))
            return float(xs[k]) + x0, float(ys[k])
        assert time.monotonic() < deadline, f"no pixel of colour {rgb} in the view within {timeout_s} s"
        page.wait_for_timeout(500)


def _view_and_look(page, tmp_path: Path, mode: str, timeout_s: float = 40.0) -> tuple[float, float]:
    """Press the view button ``mode``; the vehicle's colours once the page's camera has moved to the new view."""
    camera0 = page.evaluate(_CAMERA)  # before the click: the dashboard may move the camera before the next call
    page.get_by_role("button", name=mode, exact=True).click()
    deadline = time.monotonic() + timeout_s
    page.wait_for_function(_CAMERA_MOVED_FROM, arg=camera0)
    name = mode.lower()
    while True:
        green, teal = _vehicle_seen(page, tmp_path, name)
        if green > 1e-4 or teal > 1e-4 or time.monotonic() > deadline:
            return green, teal
        page.wait_for_timeout(500)  # the next scene update moves the camera


#: the page's camera position (viser keeps its camera controls in __viserMutable)
_CAMERA = """() => { const m = window.__viserMutable; const c = m && m.camera;
                     return c ? [c.position.x, c.position.y, c.position.z] : null; }"""
_CAMERA_MOVED_FROM = """(p0) => { const m = window.__viserMutable; const c = m && m.camera;
  if (!c || !p0) return true;
  return Math.hypot(c.position.x - p0[0], c.position.y - p0[1], c.position.z - p0[2]) > 0.5; }"""


def _clock():
    """A printer of where the time went (shown with the output of a failure)."""
    t0 = time.monotonic()

    def phase(what: str) -> None:
        print(f"{time.monotonic() - t0:6.1f} s  {what}", flush=True)
    return phase


_WAYPOINT_ROW = "text=/P1: N [-+]/"
#: true once the panel's row of waypoint P1 gives an east (m) more than 0.5 m from the argument's
_P1_MOVED_EAST = """(e0) => [...document.querySelectorAll('p, li')].some(x => {
  const m = x.textContent.match(/P1: N [-+][0-9.]+ m, E ([-+][0-9.]+) m/);
  return m && Math.abs(parseFloat(m[1]) - e0) > 0.5; })"""


def _east_m(row: str) -> float:
    """The east (m) of a waypoint's row in the panel ("P1: N +4.5 m, E -3.2 m, alt 5.0 m")."""
    return float(row.split("E ")[1].split(" m")[0])


def _add_and_drag_waypoint(page, tmp_path: Path, phase, drag_px: int = 100) -> tuple[str, str]:
    """In the top-down view: tick "Click to add waypoints", click the ground left of the middle, untick, drag the new
    waypoint's gizmo east by its arrow (``drag_px`` px, in 20 px steps), set the land point on the pad; the
    waypoint's panel row before and after."""
    page.get_by_text("Click to add waypoints").click()
    canvas = page.locator("canvas").first
    box = canvas.bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.click(cx - 120, cy)
    page.locator(_WAYPOINT_ROW).first.wait_for()
    page.get_by_text("Click to add waypoints").click()
    before = page.locator(_WAYPOINT_ROW).first.inner_text()
    phase(f"waypoint added: {before}")
    gx, gy = _wait_colour_tip(page, tmp_path / "gizmo.png", _GIZMO_X_COLOUR)  # the gizmo's east arrow
    phase(f"gizmo's east arrow ends at {gx:.0f}, {gy:.0f} px")
    page.mouse.move(gx - 25, gy)  # on the arrow, short of its tip
    page.mouse.down()
    for k in range(1, drag_px // 20 + 1):
        page.mouse.move(gx - 25 + 20 * k, gy)
    page.mouse.up()
    page.wait_for_function(_P1_MOVED_EAST, arg=_east_m(before))
    after = page.locator(_WAYPOINT_ROW).first.inner_text()
    phase(f"waypoint dragged: {after}")
    page.get_by_role("button", name="Land on pad").click()
    page.get_by_text("valid", exact=True).wait_for()  # the check's verdict (not "invalid")
    return before, after


#: (t, start, end) of the replay's status line ("Replay of `x.mcap`: t = 7.5 s of 0.0..20.0 s")
_REPLAY_CLOCK = """() => { const m = document.body.innerText.match(/t = ([0-9.]+) s of ([0-9.]+)\\.\\.([0-9.]+) s/);
                          return m ? [parseFloat(m[1]), parseFloat(m[2]), parseFloat(m[3])] : null; }"""
_REPLAY_AT_END = """() => { const m = document.body.innerText.match(/t = ([0-9.]+) s of ([0-9.]+)\\.\\.([0-9.]+) s/);
                           return !!m && m[1] === m[3]; }"""


def _play(page, speed: str) -> None:
    """Set the replay's speed and press Play."""
    page.get_by_role("combobox", name="Speed", exact=True).click()
    page.get_by_role("listbox").get_by_role("option", name=speed, exact=True).click()
    page.get_by_role("button", name="Play").click()


@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium")
def test_browser_replay_views_and_plan(tmp_path, flight_log):
    from playwright.sync_api import sync_playwright

    phase = _clock()
    port = free_port()
    bindir = Path(sys.executable).parent
    dash = _spawn([str(bindir / "ftground"), "dashboard", "--replay", str(flight_log), "--port", str(port),
                   "--home", HOME], dict(os.environ, PYTHONUNBUFFERED="1"), tmp_path / "dashboard.log")
    try:
        with sync_playwright() as p:
            browser = _browser(p)  # while the dashboard starts
            page = browser.new_page(viewport={"width": 1280, "height": 800}, accept_downloads=True)
            page.set_default_timeout(_PAGE_TIMEOUT_MS)
            phase("browser up")
            _wait_http(f"http://127.0.0.1:{port}/", dash, 60.0)
            phase("dashboard up")
            page.goto(f"http://127.0.0.1:{port}/{_GROUND_PAGE_OPTIONS}", wait_until="domcontentloaded")
            page.get_by_role("button", name="Play").wait_for()
            page.evaluate(_WATCH_NOTIFICATIONS)
            phase("page up")
            # replay: 10x, play to the touchdown
            _play(page, "10x")
            replay_fps = page.evaluate(FRAME_RATE, _FPS_MS)
            phase(f"frame rate during the replay: {replay_fps}")
            page.wait_for_function(_NOTIFIED, arg=["Failure detected", "Landed"])
            page.get_by_text("Replay of").filter(has_text="t = 20.0 s").wait_for()
            phase("replayed to the touchdown")
            # the events list jumps the timeline to an event
            page.get_by_role("button", name="8.0 s  fault").click()
            page.get_by_text("Replay of").filter(has_text="t = 7.5 s").wait_for()
            phase("jumped to the fault")
            # the view modes: the vehicle's colours in the frame (top-down last: the plan is made in it)
            seen = {}
            for mode in ("Chase", "Mission", "Top-down"):
                seen[mode] = _view_and_look(page, tmp_path, mode)
            phase(f"views (rotor green, marker teal): {seen}")
            assert seen["Chase"][0] > 1e-3 and seen["Top-down"][0] > 1e-4, seen
            assert max(seen["Mission"]) > 1e-5, seen
            # plan on the ground: a click adds a waypoint below the top-down camera, its gizmo drags it east
            before, after = _add_and_drag_waypoint(page, tmp_path, phase)
            with page.expect_download() as dl:
                page.get_by_role("button", name="Save as .plan (QGroundControl)").click()
            saved = tmp_path / "saved.plan"
            dl.value.save_as(str(saved))
            view_fps = page.evaluate(FRAME_RATE, _FPS_MS)
            phase(f"frame rate with the plan: {view_fps}")
            browser.close()
        m = mm.load_mission(saved).in_frame("local")
        east0, east = _east_m(before), _east_m(after)
        assert [it.kind.value for it in m.items] == ["takeoff", "waypoint", "land"]
        assert m.items[1].position.east_m == pytest.approx(east, abs=0.06) and abs(east - east0) > 0.5
        assert m.items[2].position.north_m == pytest.approx(10.0, abs=1e-3) and m.items[2].precision
        for fps in (replay_fps, view_fps):
            assert fps["raf_fps"] >= MIN_PAGE_FPS, (replay_fps, view_fps)
    finally:
        _stop(dash)


@pytest.mark.slow
@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium")
def test_browser_live_plan_upload_fly_and_replay(tmp_path):
    """The live path: `onboard run --sim` on the ground, a plan made on the page (a click adds a waypoint, its gizmo
    drags it, the land point on the pad), uploaded from the page and read back from the vehicle, flown from the
    page's Start to the touchdown, then the runner's own log replayed in the page to its touchdown event."""
    from playwright.sync_api import sync_playwright

    from onboard.client import VehicleClient

    phase = _clock()
    api_port, page_port, replay_port = free_port(), free_port(), free_port()
    state_dir = tmp_path / "state"
    log = tmp_path / "flight.mcap"
    bindir = Path(sys.executable).parent
    env = dict(os.environ, ONBOARD_STATE_DIR=str(state_dir), PYTHONUNBUFFERED="1")
    runner = _spawn([str(bindir / "onboard"), "run", "--sim", "--api", f"127.0.0.1:{api_port}", "--state-dir",
                     str(state_dir), "--log", str(log)], env, tmp_path / "runner.log")
    dash = replay = None
    vehicle = f"http://127.0.0.1:{api_port}"
    try:
        with sync_playwright() as p:
            browser = _browser(p)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.set_default_timeout(_PAGE_TIMEOUT_MS)
            _wait_http(f"{vehicle}/api/status", runner, 90.0)
            phase("runner up")
            dash = _spawn([str(bindir / "ftground"), "dashboard", "--vehicle", vehicle, "--port", str(page_port),
                           "--rate-hz", "20"], env, tmp_path / "dashboard.log")
            _wait_http(f"http://127.0.0.1:{page_port}/", dash, 60.0)
            page.goto(f"http://127.0.0.1:{page_port}/{_GROUND_PAGE_OPTIONS}", wait_until="domcontentloaded")
            page.get_by_role("button", name="Upload plan to the vehicle").wait_for()
            page.evaluate(_WATCH_NOTIFICATIONS)
            phase("page up")
            green, _teal = _view_and_look(page, tmp_path, "Top-down")
            assert green > 1e-4, green
            # 160 px: the waypoint (5 m up) is closer to this camera than in the replay's view
            before, after = _add_and_drag_waypoint(page, tmp_path, phase, drag_px=160)
            page.get_by_role("button", name="Upload plan to the vehicle").click()
            page.wait_for_function(_NOTIFIED, arg=["Plan uploaded"])
            phase("plan uploaded")
            with VehicleClient(vehicle, (state_dir / "api_token").read_text().strip()) as client:
                status = client.status()
                got = mm.parse_mission(client.download_mission("yaml"), "yaml").in_frame("local")
            assert status["mission"]["loaded"] and status["mission"]["state"] == "idle", status["mission"]
            assert [it.kind.value for it in got.items] == ["takeoff", "waypoint", "land"]
            wp, land = got.items[1], got.items[2]
            assert wp.position.east_m == pytest.approx(_east_m(after), abs=0.06)
            assert abs(_east_m(after) - _east_m(before)) > 0.5 and wp.alt_m == pytest.approx(5.0)
            assert land.precision and land.position.north_m == pytest.approx(0.0, abs=0.05)
            # fly it from the page, to the touchdown
            page.get_by_role("button", name="Start", exact=True).click()
            page.wait_for_function(_NOTIFIED, arg=["Start: sent"])
            phase("started")
            flight_fps = page.evaluate(FRAME_RATE, _FPS_MS)  # the page while the vehicle flies
            phase(f"frame rate during the flight: {flight_fps}")
            assert flight_fps["raf_fps"] >= MIN_PAGE_FPS, flight_fps
            page.wait_for_function(_NOTIFIED, arg=["Landed"], timeout=240_000)  # the page's own notification
            phase("landed")
            _stop(dash)
            assert interrupt(runner, 90.0) == 0, _log_tail(runner)  # Ctrl-C: the runner closes its log
            phase("runner exited")
            # the runner's own log, replayed in the page from its start to its touchdown event
            replay = _spawn([str(bindir / "ftground"), "dashboard", "--replay", str(log), "--port", str(replay_port)],
                            env, tmp_path / "replay.log")
            _wait_http(f"http://127.0.0.1:{replay_port}/", replay, 180.0)  # reads the whole log first
            page.goto(f"http://127.0.0.1:{replay_port}/{_GROUND_PAGE_OPTIONS}", wait_until="domcontentloaded")
            page.get_by_role("button", name="Play").wait_for()
            page.evaluate(_WATCH_NOTIFICATIONS)
            clock0 = page.evaluate(_REPLAY_CLOCK)
            _play(page, "20x")
            replay_fps = page.evaluate(FRAME_RATE, _FPS_MS)  # the page while the replay plays
            phase(f"frame rate during the replay: {replay_fps}")
            assert replay_fps["raf_fps"] >= MIN_PAGE_FPS, replay_fps
            page.wait_for_function(_NOTIFIED, arg=["Landed"], timeout=120_000)
            page.wait_for_function(_REPLAY_AT_END, timeout=120_000)
            clock1 = page.evaluate(_REPLAY_CLOCK)
            landed = page.get_by_role("button", name="landed").first.inner_text()
            phase(f"replayed {clock0} -> {clock1}; event {landed!r}")
            browser.close()
        assert clock0[0] == clock0[1] and clock1[0] == clock1[2] > clock0[0] + 10.0, (clock0, clock1)
        assert "touchdown" in landed, landed
    finally:
        for proc in (replay, dash, runner):
            if proc is not None:
                _stop(proc)
