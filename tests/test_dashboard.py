"""The dashboard: its state rules without a browser, then the real page in headless Chromium.

The browser test flies a simulated runner (`onboard run --sim --api`), serves `ftground dashboard`
against it, injects a failure of rotor 3 from the page and checks that the page says so and that the
residual chart keeps growing. It needs Debian's chromium (scripts/install_test_deps.sh).
"""

from __future__ import annotations

import base64
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.client import VehicleClient
from onboard.commands import CommandError, InjectFault
from onboard.msgs import (AllocationStatus, CameraFrame, Event, FaultEvent, FaultKind, FdiStatus, FlightMode,
                          FrameMarker, LandingPhase, LandingStatus, VehicleState, to_dict)
from onboard.topics import decode
from web.frames import R_ZUP_NED, ned_to_zup, wxyz_pad_zup, wxyz_z_to, wxyz_zup_frd
from web.state import DashboardState, RotorState, camera_image
from cliproc import free_port

CHROMIUM = Path("/usr/bin/chromium")
MISSION_YAML = """frame: local
items:
  - takeoff: {alt_m: 3.0}
  - waypoint: {north_m: 0.0, east_m: 0.0, alt_m: 3.0, hold_s: 120.0}
  - land: {north_m: 0.0, east_m: 0.0, precision: false}
"""


# --------------------------------------------------------------------------- frames

def _R(wxyz: np.ndarray) -> np.ndarray:
    from onboard.flight.rotations import quat_to_dcm
    return quat_to_dcm(np.asarray(wxyz, float))


def test_ned_to_zup_is_east_north_up():
    assert ned_to_zup([1.0, 2.0, -3.0]).tolist() == [2.0, 1.0, 3.0]  # 1 m north, 2 m east, 3 m up
    assert ned_to_zup(np.zeros((5, 3))).shape == (5, 3)
    assert np.linalg.det(R_ZUP_NED) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        ned_to_zup([1.0, 2.0])


def test_body_pose_nose_and_belly():
    level_north = wxyz_zup_frd([1.0, 0.0, 0.0, 0.0])
    R = _R(level_north)
    assert R @ np.array([1.0, 0, 0]) == pytest.approx([0.0, 1.0, 0.0])  # nose (FRD x) points north
    assert R @ np.array([0, 0, 1.0]) == pytest.approx([0.0, 0.0, -1.0])  # belly (FRD z) points down
    yaw_east = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]  # yaw +90 deg: nose to the east
    assert _R(wxyz_zup_frd(yaw_east)) @ np.array([1.0, 0, 0]) == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)


def test_local_z_onto_axis_and_pad_heading():
    for axis in ([0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0], [0.3, -0.5, 0.8]):
        a = np.asarray(axis) / np.linalg.norm(axis)
        assert _R(wxyz_z_to(a)) @ np.array([0, 0, 1.0]) == pytest.approx(a, abs=1e-12)
    top = _R(wxyz_pad_zup(math.radians(90.0))) @ np.array([0, 1.0, 0])  # pad top toward the east
    assert top == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)


# --------------------------------------------------------------------------- state
# The state ingests (topic, message) with the typed messages of onboard.msgs, as the client's stream yields them.

def _fdi(t, detected=False, rotor=None, handled=None, r0=0.02):
    return "fdi/status", FdiStatus(t, detected, rotor, handled, (r0,) + (0.05,) * 6, (0.2,) + (0.0,) * 6)


def _vs(t, pos=(0.0, 0.0, -3.0), on_ground=False):
    return "fc/vehicle_state", VehicleState(t, tuple(pos), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                            True, FlightMode.POSITION, on_ground)


def _alloc(t, failed=None, tilted=None, tilt=0.0):
    return "fc/allocation_status", AllocationStatus(t, failed, tilted, tilt, (0.0,) * 4, (0.0,) * 4, (False,) * 6)


def _fault(t, rotor, kind=FaultKind.LOSS, factor=0.0, cleared=False):
    return "faults", FaultEvent(t, rotor, kind, factor, cleared)


def test_failure_sequence_notifies_once_and_colours_rotor_3():
    s = DashboardState()
    for k in range(10):
        s.ingest(*_fdi(0.1 * k))
    assert s.pop_notices() == []
    assert len(s.residual_series()[0]) == 10
    assert s.rotor_states() == [RotorState.NORMAL] * 6
    # the faults message as the API's stream sends it, decoded as the client does
    s.ingest("faults", decode("faults", {"t_s": 1.0, "rotor": 3, "kind": "loss", "factor": 0.0, "cleared": False}))
    assert s.rotor_states()[2] == RotorState.INJECTED
    for k in range(10, 20):  # detected, not yet identified, every sample
        s.ingest(*_fdi(0.1 * k, detected=True, r0=0.9))
    notes = s.pop_notices()
    assert [n.title for n in notes] == ["Fault injected: rotor 3", "Failure detected"]
    # the flight core's sentence for the fault (onboard.core.flight.fault_text), as its event says it
    assert notes[0].body == "Rotor 3: total loss injected (t = 1.0 s)."
    s.ingest(*_alloc(2.0, failed=3, tilted=6, tilt=math.radians(20.0)))
    for k in range(20, 30):
        s.ingest(*_fdi(0.1 * k, detected=True, rotor=3, handled=3, r0=0.9))
    notes = s.pop_notices()
    assert [n.title for n in notes] == ["Rotor 3 identified", "Failure handled"]
    assert "rotor 6 tilts +20.0 deg" in notes[1].body
    assert s.pop_notices() == []  # the same state again raises nothing
    states = s.rotor_states()
    assert states[2] == RotorState.FAILED and states[5] == RotorState.TILTED
    assert states[:2] == [RotorState.NORMAL] * 2
    assert s.rotor_tilts_rad()[5] == pytest.approx(math.radians(20.0))
    t, *series = s.residual_series()
    assert len(t) == 30 and len(series) == 8 and series[0][-1] == pytest.approx(0.9) and series[7][0] == 0.2


def test_detection_after_a_withdrawal_is_a_new_event():
    s = DashboardState()
    s.ingest(*_fdi(0.0, detected=True))
    s.ingest(*_fdi(0.1, detected=False))
    s.ingest(*_fdi(0.2, detected=True))
    assert [n.title for n in s.pop_notices()] == ["Failure detected", "Failure detected"]


def test_handled_without_allocation_message_still_colours_failed():
    s = DashboardState()
    s.ingest(*_fdi(1.0, detected=True, rotor=3, handled=3))
    assert s.rotor_states()[2] == RotorState.FAILED


def test_loe_fault_notice_and_clearing():
    s = DashboardState()
    s.ingest(*_fdi(1.0))
    s.ingest(*_fault(1.2, 2, FaultKind.LOE, 0.5))
    s.ingest(*_fault(1.3, 5))
    assert [n.body for n in s.pop_notices()] == ["Rotor 2: loss of effectiveness, factor 0.5 injected (t = 1.2 s).",
                                                 "Rotor 5: total loss injected (t = 1.3 s)."]
    assert [st == RotorState.INJECTED for st in s.rotor_states()] == [False, True, False, False, True, False]
    s.ingest(*_fault(1.4, 2, None, 0.0, cleared=True))
    assert s.rotor_states()[1] == RotorState.NORMAL and s.rotor_states()[4] == RotorState.INJECTED
    s.ingest(*_fault(1.5, None, None, 0.0, cleared=True))
    assert s.rotor_states() == [RotorState.NORMAL] * 6 and s.pop_notices() == []


def test_window_is_bounded_in_time_and_points():
    s = DashboardState(window_s=5.0, max_points=40)
    for k in range(200):
        s.ingest(*_fdi(0.1 * k))
    t = s.residual_series()[0]
    assert len(t) <= 40 and t[-1] == pytest.approx(19.9) and t[-1] - t[0] <= 5.0
    s.ingest(*_fdi(19.5))  # older than the newest (a replay after reconnecting): ignored
    assert s.residual_series()[0][-1] == pytest.approx(19.9)


def test_trail_landing_and_replayed_events():
    s = DashboardState(trail_step_m=0.5)
    s.ingest(*_vs(0.0, (0.0, 0.0, 0.0), on_ground=True))
    for k in range(1, 21):
        s.ingest(*_vs(0.1 * k, (0.1 * k, 0.0, -2.0)))
    trail = s.trail_ned()
    assert 3 <= len(trail) <= 6 and np.all(np.linalg.norm(np.diff(trail, axis=0), axis=1) >= 0.5 - 1e-9)
    alt = s.altitude_series()
    assert alt[1][-1] == pytest.approx(2.0) and math.isnan(alt[2][-1])  # no truth on a real vehicle
    landed = Event(3.0, "landed", "landed 0.04 m from the pad")
    s.ingest("events", landed)
    s.ingest("landing/status", LandingStatus(3.1, LandingPhase.DISARM, (0.0, 0.0, 0.2), 0.04))
    s.ingest("events", Event(3.0, "landed", "landed 0.04 m from the pad"))  # replayed after a reconnect
    notes = s.pop_notices()
    assert [n.title for n in notes] == ["Landed"] and notes[0].body == "Landed 0.04 m from the pad (t = 3.0 s)"
    assert len(s.events) == 1
    assert s.pad_estimate_ned() == pytest.approx([2.0, 0.0, -1.8])


def test_link_notices_once_per_drop_and_bad_messages_are_counted():
    s = DashboardState()
    s.link_lost("cannot reach the vehicle.")
    s.link_lost("cannot reach the vehicle.")
    s.link_restored()
    s.link_lost("telemetry dropped.")
    assert [n.title for n in s.pop_notices()] == ["Link lost", "Link restored", "Link lost"]
    s.ingest("fdi/status", to_dict(_fdi(1.0)[1]))  # a dict is not the topic's message
    s.ingest("fdi/status", _vs(1.0)[1])  # nor another topic's
    s.ingest(*_alloc(1.0, failed=7))  # no rotor 7
    s.ingest(*_vs(1.0, (math.nan, 0.0, -2.0)))  # a position the scene cannot draw
    s.ingest("some/new_topic", object())  # a topic the dashboard does not draw: ignored, not counted
    assert s.bad_messages == 4 and s.messages == 5
    assert s.fdi is None and s.allocation is None and s.fc_state is None and len(s.trail_ned()) == 0
    s.ingest(*_fdi(1.1))
    assert s.bad_messages == 4 and s.fdi is not None


def test_clock_restart_clears_the_flight():
    s = DashboardState()
    for k in range(20):
        s.ingest(*_vs(10.0 + k))
        s.ingest(*_fdi(10.0 + k, detected=k > 10))
    s.ingest(*_vs(0.5))
    assert len(s.altitude_series()[0]) == 1 and s.fdi is None and s.run == 1


def test_old_latched_messages_after_a_reconnect_keep_the_flight():
    s = DashboardState()
    for k in range(20):
        s.ingest(*_vs(40.0 + 0.1 * k))
        s.ingest(*_fdi(40.0 + 0.1 * k))
    s.ingest(*_fault(40.5, 3))
    # a new stream starts with the latest message of every topic: the mission uploaded at t = 6.7 s
    s.ingest("mission/waypoints", decode("mission/waypoints", {"t_s": 6.7, "waypoints_ned_m": [[0.0, 0.0, -3.0]],
                                                               "land_ne_m": [0.0, 0.0]}))
    s.ingest("events", Event(7.0, "mode", "position"))
    assert s.run == 0 and len(s.residual_series()[0]) == 20 and s.rotor_states()[2] == RotorState.INJECTED
    assert s.waypoints_ned_m is not None and s.t_s == pytest.approx(41.9)


def test_camera_image_outlines_markers_in_the_sent_resolution():
    img = np.full((90, 160, 3), 128, np.uint8)
    ok, jpg = cv2.imencode(".jpg", img)
    # the camera/frame message as the API's stream sends it, decoded as the client does
    frame = decode("camera/frame", {"t_s": 1.0, "width": 320, "height": 180,
                                    "jpeg_b64": base64.b64encode(jpg.tobytes()).decode(),
                                    "markers": [{"id": 16,
                                                 "corners_px": [[100, 40], [200, 40], [200, 140], [100, 140]]}]})
    assert isinstance(frame, CameraFrame) and frame.markers[0] == FrameMarker(16, ((100.0, 40.0), (200.0, 40.0),
                                                                                   (200.0, 140.0), (100.0, 140.0)))
    out = camera_image(frame)
    assert out.shape == (90, 160, 3)
    g = out[:, :, 1].astype(int) - out[:, :, 0].astype(int)  # outline drawn in green, at half the coordinates
    assert g[45, 50] > 60 and g[45, 75] < 20
    s = DashboardState()
    s.ingest("camera/frame", frame)
    assert s.camera_frame is frame and s.camera_seq == 1
    with pytest.raises(ValueError):
        camera_image(CameraFrame(1.0, 320, 180, base64.b64encode(b"not a jpeg").decode()))


# --------------------------------------------------------------------------- CLI

def test_cli_rejects_bad_input_in_one_line():
    from typer.testing import CliRunner

    from ftground.cli.main import app
    r = CliRunner().invoke(app, ["dashboard", "--vehicle", "localhost:1"])
    assert r.exit_code != 0 and r.output.strip().startswith("error: ") and "\n" not in r.output.strip()
    r = CliRunner().invoke(app, ["dashboard", "--host", "not a host"])
    assert r.exit_code != 0 and "error: --host" in r.output
    r = CliRunner().invoke(app, ["dashboard", "--airframe", "/nonexistent/airframe.yaml"])
    assert r.exit_code != 0 and r.output.strip().startswith("error: ")


class _FakeVehicle:
    """Stands in for the VehicleClient behind the page's controls: records the fault injections asked of it."""

    url, token = "http://127.0.0.1:1", "token"

    def __init__(self):
        self.injected = []

    def inject_fault(self, rotor, kind="loss", factor=None):
        self.injected.append((rotor, kind, factor))
        return FaultEvent(1.0, rotor, FaultKind(kind), 0.0 if factor is None else factor)


class _FakePage:
    """A browser page's handle: the notifications it was shown."""

    def __init__(self):
        self.notices = []

    def add_notification(self, title, body, color=None, auto_close_seconds=None):
        self.notices.append((title, body, color))


def test_fault_form_refuses_what_the_cli_and_the_api_refuse():
    """The page's failure form goes through onboard.commands.InjectFault: a refused value never reaches the
    vehicle, and the red notification says what the CLI (and the API's 400) say for the same values."""
    from types import SimpleNamespace

    from typer.testing import CliRunner

    from ftground.cli.dashboard import build_dashboard
    from ftground.cli.main import app
    from web.dashboard import fault_command

    assert fault_command("3", "loss", 0.5) == InjectFault(3)  # the slider counts for loe only
    assert fault_command("2", "loe", 0.25) == InjectFault(2, FaultKind.LOE, 0.25)
    vehicle = _FakeVehicle()
    dash = build_dashboard(vehicle, port=free_port())
    try:
        page = _FakePage()
        event = SimpleNamespace(client=page)
        dash._fault_rotor.value = "2"
        dash._fault_kind.value = "loe"
        for left in (1.0, 0.0):  # the slider's ends: no fault at all, a total loss
            dash._fault_factor.value = left
            dash._on_inject(event)
            with pytest.raises(CommandError) as info:
                InjectFault.of(2, "loe", left)
            cli = CliRunner().invoke(app, ["fault", "inject", "--rotor", "2", "--kind", "loe", "--factor", str(left),
                                           "--vehicle", f"http://127.0.0.1:{free_port()}", "--token", "x"])
            assert cli.exit_code == 2 and str(info.value) in cli.stderr, cli.stderr
            assert page.notices[-1] == ("Fault on rotor 2 refused", str(info.value), "red")
        assert vehicle.injected == [] and len(page.notices) == 2
        dash._fault_factor.value = 0.5
        dash._on_inject(event)
        dash._fault_rotor.value = "3"
        dash._fault_kind.value = "loss"
        dash._on_inject(event)
        assert vehicle.injected == [(2, "loe", 0.5), (3, "loss", None)] and len(page.notices) == 2
    finally:
        dash.stop()


def test_share_tunnel_is_refused():
    from web.dashboard import _LocalOnlyServer

    server = _LocalOnlyServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        assert server.request_share_url() is None
        assert server._share_tunnel is None
    finally:
        server.stop()


# --------------------------------------------------------------------------- the page


def _spawn(args: list[str], env: dict, log: Path) -> subprocess.Popen:
    """Start a command with its output in ``log`` (a pipe nobody reads would block it once full)."""
    with open(log, "w") as out:
        proc = subprocess.Popen(args, env=env, stdout=out, stderr=subprocess.STDOUT, text=True)
    proc.log = log
    return proc


def _log_tail(proc: subprocess.Popen) -> str:
    return Path(proc.log).read_text(errors="replace")[-2000:]


def _wait_http(url: str, proc: subprocess.Popen, timeout_s: float) -> None:
    import httpx
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"{proc.args[0]} exited early ({proc.returncode}): {_log_tail(proc)}")
        try:
            httpx.get(url, timeout=1.0)
            return
        except httpx.TransportError:
            time.sleep(0.3)
    raise AssertionError(f"nothing answered at {url} within {timeout_s} s")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


_RESIDUAL_CHART = """() => {
  const charts = Object.values((window.__viserTestpoints || {}).uplots || {});
  const c = charts.find(x => x.chart.series.some(s => s.label === 'threshold'));
  if (!c) return null;
  const t = c.chart.data[0];
  return {n: t.length, last: t.length ? t[t.length - 1] : null};
}"""
_CANVAS = """() => {
  const c = [...document.querySelectorAll('canvas')].sort((a, b) => b.clientWidth * b.clientHeight
                                                            - a.clientWidth * a.clientHeight)[0];
  if (!c) return null;
  return {w: c.clientWidth, h: c.clientHeight, webgl: !!(window.__viserTestpoints || {}).rendererInfo};
}"""


# Records the title of every notification the page shows (Mantine notifications come and go: an
# auto-closing one may be gone by the time a locator looks for it on a slow machine).
_WATCH_NOTIFICATIONS = """() => {
  window.__notificationTitles = window.__notificationTitles || [];
  const seen = window.__notificationTitles;
  const scan = () => document.querySelectorAll('.mantine-Notification-title').forEach(e => {
    const t = e.textContent.trim();
    if (t && !seen.includes(t)) seen.push(t);
  });
  scan();
  new MutationObserver(scan).observe(document.body, {childList: true, subtree: true, characterData: true});
}"""
_NOTIFIED = """(titles) => titles.every(t => (window.__notificationTitles || []).includes(t))"""
# The page's 3D view renders in software WebGL here (no GPU; SwiftShader in Chromium's GPU process),
# which costs about a core per full-resolution frame stream on this 2-core machine and, while it is
# behind, stalls the page's main thread for seconds: every Playwright action waits on that thread.
# Half the device pixel ratio (viser's own `fixedDpr` page option) quarters that cost; the canvas
# keeps its CSS size and still renders.
_PAGE_OPTIONS = "?fixedDpr=0.5"
#: bound on every single page action / wait (the page can be slow, never this slow)
_PAGE_TIMEOUT_MS = 45_000


# about 60 s beside the rest of the default run: slow; tests/test_dashboard_ground.py's replay browser test keeps the
# page in the default run, and its slow live test flies, plans and uploads from the page
@pytest.mark.slow
@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium "
                    "(scripts/install_test_deps.sh installs it)")
def test_browser_inject_rotor_3_from_the_page(tmp_path):
    from playwright.sync_api import expect, sync_playwright

    t0 = time.monotonic()

    def phase(what: str) -> None:  # shown with the output of a failure: where the time went
        print(f"{time.monotonic() - t0:6.1f} s  {what}", flush=True)

    api_port, page_port = free_port(), free_port()
    state_dir = tmp_path / "state"
    bindir = Path(sys.executable).parent
    env = dict(os.environ, ONBOARD_STATE_DIR=str(state_dir), PYTHONUNBUFFERED="1")
    runner = _spawn([str(bindir / "onboard"), "run", "--sim", "--api", f"127.0.0.1:{api_port}",
                     "--state-dir", str(state_dir)], env, tmp_path / "runner.log")
    dash = None
    try:
        vehicle = f"http://127.0.0.1:{api_port}"
        _wait_http(f"{vehicle}/api/status", runner, 60.0)
        phase("runner up")
        # 20 Hz a topic is plenty for the charts and spares the two cores the runner, the dashboard
        # and the browser share
        dash = _spawn([str(bindir / "ftground"), "dashboard", "--vehicle", vehicle, "--port", str(page_port),
                       "--rate-hz", "20"], env, tmp_path / "dashboard.log")
        with VehicleClient(vehicle, (state_dir / "api_token").read_text().strip()) as client:
            # take off and hold above the take-off point long enough for the page to fly along
            client.upload_mission(MISSION_YAML, "yaml")
            client.start_mission()
            deadline = time.monotonic() + 30.0
            while -client.status()["vehicle"]["pos_ned_m"][2] < 1.5:
                assert time.monotonic() < deadline, "the vehicle did not climb above 1.5 m within 30 s"
                time.sleep(0.5)
        phase("vehicle above 1.5 m")
        _wait_http(f"http://127.0.0.1:{page_port}/", dash, 60.0)
        phase("dashboard up")

        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=[
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run"])
            page = browser.new_page(viewport={"width": 1280, "height": 860})
            page.set_default_timeout(_PAGE_TIMEOUT_MS)
            page.goto(f"http://127.0.0.1:{page_port}/{_PAGE_OPTIONS}", wait_until="domcontentloaded")
            inject = page.get_by_role("button", name="Inject failure")
            inject.wait_for()
            phase("page shows its controls")
            page.wait_for_function(_RESIDUAL_CHART.replace("return {n", "return t.length < 2 ? null : {n"))
            before = page.evaluate(_RESIDUAL_CHART)
            page.evaluate(_WATCH_NOTIFICATIONS)
            phase(f"residual chart drawn: {before}")

            # viser draws the dropdown as a Mantine Select: a searchable combobox <input> (labelled
            # "Rotor") that opens a listbox of options in a portal; choose by the option's text
            rotor = page.get_by_role("combobox", name="Rotor", exact=True)
            expect(rotor).to_have_value("1", timeout=_PAGE_TIMEOUT_MS)
            rotor.click()
            phase("rotor dropdown clicked")
            page.get_by_role("listbox").get_by_role("option", name="3", exact=True).click()
            expect(rotor).to_have_value("3", timeout=_PAGE_TIMEOUT_MS)
            phase("rotor 3 chosen")
            kind = page.get_by_role("combobox", name="Kind", exact=True)
            expect(kind).to_have_value("loss", timeout=_PAGE_TIMEOUT_MS)
            inject.click()
            phase("inject clicked")
            page.wait_for_function(_NOTIFIED, arg=["Fault injected: rotor 3", "Failure detected"])
            phase("notified: " + ", ".join(page.evaluate("window.__notificationTitles")))
            page.wait_for_function(_RESIDUAL_CHART.replace("return {n", f"return t[t.length - 1] <= {before['last']} "
                                                            "? null : {n"))

            after = page.evaluate(_RESIDUAL_CHART)
            assert after["last"] > before["last"] and after["n"] >= 2, (before, after)
            canvas = page.evaluate(_CANVAS)
            assert canvas and canvas["w"] > 300 and canvas["h"] > 300 and canvas["webgl"], canvas
            shot = tmp_path / "dashboard.png"
            page.screenshot(path=str(shot))
            phase(f"screenshot {shot}")
            browser.close()
        pixels = cv2.imread(str(shot))
        assert pixels is not None and pixels[:, : pixels.shape[1] // 2].std() > 5.0, "the 3D view looks blank"
        if os.environ.get("TEST_ARTIFACTS"):
            out = Path(os.environ["TEST_ARTIFACTS"])
            out.mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, out / "dashboard.png")
    finally:
        if dash is not None:
            _stop(dash)
        _stop(runner)
