"""A flight computer that falls silent is noticed: `onboard run` over MAVLink (`onboard sitl`) and UART
(`onboard fc-sim`), with the flight computer killed under it.

The runner says so (an event, ``link_state`` lost with the age in its status), refuses commands with 503
and the reason, and still stops cleanly on SIGINT with its log finalised (issue 14, item 1 in part).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cliproc import free_port, interrupt, wait_for  # noqa: E402
from runnerproc import ONBOARD, FlightComputerProcess  # noqa: E402
from test_mavlink_sitl import free_udp_port  # noqa: E402

from onboard.client import VehicleClient  # noqa: E402
from onboard.log import read_log  # noqa: E402


def _far_end(kind: str) -> tuple[FlightComputerProcess, str]:
    if kind == "mavlink":
        port = free_udp_port()
        fc = FlightComputerProcess("sitl", "--mavlink-port", str(port), "--gcs-port", "0", "--no-camera",
                                   ready="sitl: MAVLink autopilot")
        return fc, f"mavlink://udpin:127.0.0.1:{port}"
    fc = FlightComputerProcess("fc-sim", "--pty", "--no-camera", ready="fc-sim: UART flight computer")
    return fc, f"uart://{fc.word_after('fc-sim: UART flight computer', -1)}"


@pytest.mark.parametrize("kind", ["mavlink", "uart"])
def test_a_silent_flight_computer_is_a_state_the_runner_reports(tmp_path, kind):
    fc, link = _far_end(kind)
    port = free_port()
    state, log = tmp_path / "state", tmp_path / "flight.mcap"
    out = open(tmp_path / "runner.out", "w+")
    proc = subprocess.Popen([ONBOARD, "run", "--link", link, "--camera", "none", "--api", f"127.0.0.1:{port}",
                             "--state-dir", str(state), "--log", str(log), "--json"], stdout=out,
                            stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        def up():
            assert proc.poll() is None, (tmp_path / "runner.out").read_text()
            try:
                s = httpx.get(url + "/api/status", timeout=1.0).json()
            except httpx.TransportError:
                return None
            return s["link_state"]["state"] == "up" and s
        st = wait_for(up, 90.0, "the runner with telemetry from the flight computer")
        assert st["link_state"]["age_s"] < 1.0
        token = (state / "api_token").read_text().strip()

        with VehicleClient(url, token) as c:
            stream = c.telemetry(["events", "fc/vehicle_state"], rate_hz=5.0, idle_timeout_s=15.0)
            assert next(stream)[0] == "fc/vehicle_state"  # the stream is open, and telemetry flows
            fc.proc.kill()  # the flight computer dies
            fc.proc.wait()
            ev = next(ev for topic, ev in stream if topic == "events" and ev.kind == "link")
            stream.close()
        assert "link to the flight computer lost: no telemetry for" in ev.text, ev
        lost = httpx.get(url + "/api/status", timeout=2.0).json()
        assert lost["link_state"]["state"] == "lost" and lost["link_state"]["age_s"] >= 1.0, lost["link_state"]
        resp = httpx.post(url + "/api/hold", headers={"Authorization": f"Bearer {token}"}, timeout=10.0)
        assert resp.status_code == 503 and "link to the flight computer is lost" in resp.json()["detail"], resp.text
    finally:
        interrupt(proc)
        fc.stop()
        out.seek(0)
        text = out.read()
        out.close()
    assert proc.returncode == 0 and "Traceback" not in text, text
    report = json.loads(text.strip().splitlines()[-1])
    assert report["mission_state"] == "idle" and report["log"] == str(log)
    topics = {topic for topic, _ in read_log(log)}  # finalised: the project's reader reads it to the end
    assert "events" in topics and "fc/vehicle_state" in topics


def test_the_sitl_holds_then_lands_when_the_offboard_program_dies():
    """PX4's offboard-loss failsafe: hold for COM_FAIL_ACT_T, then COM_OBL_RC_ACT (4: land), disarmed on the ground."""
    from onboard.links.mavsdk_link import MavsdkLink
    from onboard.msgs import FlightMode
    from pymavlink import mavutil
    from test_mavlink_sitl import SitlProcess, gcs, recv

    M = mavutil.mavlink
    node = SitlProcess("--no-camera")
    try:
        conn = gcs(node.gcs_port)
        recv(conn, "HEARTBEAT", 30.0)
        conn.mav.param_set_send(1, 1, b"COM_FAIL_ACT_T", 1.5, M.MAV_PARAM_TYPE_REAL32)
        assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "COM_FAIL_ACT_T").param_value == 1.5
        link = MavsdkLink(f"udpin://127.0.0.1:{node.mavlink_port}").connect()
        try:
            link.takeoff(3.0)
            wait_for(lambda: link.vehicle_state().mode == FlightMode.POSITION, 30.0, "take-off done")
            link.set_velocity((0.0, 0.0, 0.0))  # offboard
            wait_for(lambda: link._fc_mode == "OFFBOARD", 10.0, "OFFBOARD")
        finally:
            link.close()  # the offboard program dies: its setpoints stop
        texts = []

        def said(words):
            m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
            if m is not None:
                texts.append(m.text)
            return any(words in t for t in texts)
        wait_for(lambda: said("offboard setpoints lost, holding"), 10.0, "the hold", 0.0)
        wait_for(lambda: said("offboard still lost, landing"), 10.0, "the landing after COM_FAIL_ACT_T", 0.0)
        hb = recv(conn, "HEARTBEAT", 60.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        ext = recv(conn, "EXTENDED_SYS_STATE", 10.0)
        assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    finally:
        rc = node.stop()
    assert rc == 0 and "Traceback" not in "\n".join(node.lines)
