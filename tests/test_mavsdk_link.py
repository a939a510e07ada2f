"""The MAVSDK flight link (onboard.links.mavsdk_link) against `onboard sitl`, and `onboard run --link mavlink://`
landing by the SITL's frame stream (mission-land and fault-landing).

`onboard sitl` runs as a process on free UDP ports (tests/test_mavlink_sitl.py's SitlProcess) and is stopped by
its PID with SIGINT; the link (MAVSDK 4 native) listens with ``udpin`` on the port the SITL sends to.
"""

from __future__ import annotations

import os
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_mavlink_sitl import free_udp_port, sitl  # noqa: E402,F401  (the SITL fixture, shared with that file)

from onboard.commands import CommandError, InjectFault  # noqa: E402
from onboard.flight.geometry import FailureState  # noqa: E402
from onboard.links.mavsdk_link import MavsdkLink, mavsdk_url  # noqa: E402
from onboard.msgs import FaultKind, FlightMode  # noqa: E402
from cliproc import wait_for  # noqa: E402
from runnerproc import PAD_NE, FlightComputerProcess, check_landing, fly_mission  # noqa: E402


def test_mavsdk_url_from_the_link_option():
    assert mavsdk_url("mavlink://udpin:127.0.0.1:14540") == "udpin://127.0.0.1:14540"
    assert mavsdk_url("mavlink://udpin://127.0.0.1:14540") == "udpin://127.0.0.1:14540"
    assert mavsdk_url("mavlink://serial:/dev/ttyTHS2:921600") == "serial:///dev/ttyTHS2:921600"
    assert mavsdk_url("tcpout://10.0.0.2:5760") == "tcpout://10.0.0.2:5760"
    for bad in ("mavlink://nonsense", "mavlink://ftp://x"):
        with pytest.raises(ValueError):
            mavsdk_url(bad)


def test_link_flies_the_sitl_and_hears_its_fdi(sitl):
    link = MavsdkLink(f"udpin://127.0.0.1:{sitl.mavlink_port}").connect()
    try:
        assert link.wait_telemetry(5.0)
        st = wait_for(lambda: link.samples > 20 and link.vehicle_state(), 10.0, "telemetry")
        assert not st.armed and st.on_ground and st.mode == FlightMode.DISARMED
        assert max(abs(x) for x in st.pos_ned_m) < 0.5 and abs(sum(q * q for q in st.q_ned_frd) - 1.0) < 1e-3
        assert link.fdi_samples() == [] and link.motor_commands() is None
        t0 = st.t_s
        assert link.wait_telemetry(1.0) and link.wait_telemetry(1.0)  # a new sample each 20 ms
        assert link.vehicle_state().t_s > t0

        link.takeoff(3.0)
        assert link.vehicle_state().mode == FlightMode.TAKEOFF  # not the stale mode of the last HEARTBEAT
        st = wait_for(lambda: (s := link.vehicle_state()).mode == FlightMode.POSITION and s, 20.0, "take-off done")
        assert st.armed and not st.on_ground and 2.4 < -st.pos_ned_m[2] < 3.5, st

        start = link.vehicle_state().pos_ned_m
        link.set_velocity((1.0, 0.0, 0.0))
        assert link.vehicle_state().mode == FlightMode.VELOCITY
        t0 = link.vehicle_state().t_s
        st = wait_for(lambda: (s := link.vehicle_state()).pos_ned_m[0] - start[0] > 1.5 and s, 15.0, "1.5 m north")
        assert link._fc_mode == "OFFBOARD" and st.mode == FlightMode.VELOCITY
        moved_n, moved_e = st.pos_ned_m[0] - start[0], st.pos_ned_m[1] - start[1]
        assert moved_n < 1.0 * (st.t_s - t0) + 0.5 and abs(moved_e) < 0.5, (moved_n, moved_e, st.t_s - t0)
        assert st.vel_ned_m_s[0] == pytest.approx(1.0, abs=0.3)
        assert link.setpoints_sent > 20  # streamed at >= 20 Hz by the loop thread, for more than a second

        link.hold()
        st = wait_for(lambda: (s := link.vehicle_state()).mode == FlightMode.POSITION and abs(s.vel_ned_m_s[0]) < 0.4
                      and s, 10.0, "a hold, at rest")
        assert link._fc_mode == "HOLD"

        link.reconfigure(FailureState())  # nominal already: idempotent, no change
        link.inject_fault(InjectFault(2))
        status = wait_for(lambda: (f := link.fc_fdi_status()) is not None and f.handled_rotor == 2 and f,
                            8.0, "the FC's FDI to handle rotor 2")
        assert status.detected and status.residuals[0] > 0.0 and status.thresholds[0] > 0.0
        texts = " | ".join(t for _, _, t in link.status_texts)
        assert "motor 2 off" in texts and "failure detected" in texts, texts
        assert "rotor 2 identified as failed" in texts and "allocation switched to rotor 2 failed" in texts, texts
        kinds = {k for k, _ in link.take_events()}
        assert {"fdi", "reconfigure"} <= kinds
        n_texts = len(link.status_texts)
        with pytest.raises(CommandError, match="only loss"):  # a partial loss cannot be injected over MAVLink
            link.inject_fault(InjectFault(2, FaultKind.LOE, 0.5))
        t1 = link.vehicle_state().t_s
        wait_for(lambda: link.vehicle_state().t_s >= t1 + 1.0, 10.0, "a second more of the FC's clock")
        assert -link.vehicle_state().pos_ned_m[2] > 2.0  # reconfigured: still flying
        assert not any("commanded" in t for _, _, t in link.status_texts[n_texts:])

        link.land()
        assert link.vehicle_state().mode == FlightMode.LAND
        st = wait_for(lambda: (s := link.vehicle_state()).on_ground and not s.armed and s, 30.0, "landed")
        assert st.mode == FlightMode.DISARMED
        link.disarm(after_landing=True)  # already disarmed: nothing to send
        assert not link.errors, link.errors
    finally:
        link.close()


def test_reconfigure_command_switches_the_sitl_allocation(sitl, monkeypatch):
    """MAV_CMD_RECONFIGURE on the ground: acked, the SITL says so once, a repeat changes nothing. Then set_velocity
    sends at once (the landing's setpoint on a new observation, as MAVSDK's set_velocity_ned does): with the stream
    slowed to one setpoint every 30 s, each of three velocities is still sent within a few seconds."""
    from onboard.links import mavsdk_link

    monkeypatch.setattr(mavsdk_link, "SETPOINT_RATE_HZ", 1.0 / 30.0)  # read as the link's stream starts
    link = MavsdkLink(f"udpin://127.0.0.1:{sitl.mavlink_port}").connect()
    try:
        link.reconfigure(FailureState(3, 4, 0.1))
        wait_for(lambda: any("rotor 3 failed (commanded)" in t for _, _, t in link.status_texts), 3.0, "text")
        link.reconfigure(FailureState(3, 4, 0.1))
        link.reconfigure(FailureState())
        wait_for(lambda: any("nominal (commanded)" in t for _, _, t in link.status_texts), 3.0, "nominal text")
        # the repeat came before the return to nominal: a text of its own would have come before that one
        assert sum("(commanded)" in t for _, _, t in link.status_texts) == 2

        for i in range(3):
            n = link.setpoints_sent
            link.set_velocity((0.1 * i, 0.0, 0.0))
            wait_for(lambda: link.setpoints_sent > n, 5.0, f"velocity {i} sent")
    finally:
        link.close()


@pytest.mark.parametrize("fault_alt_m, fc_mission", [
    pytest.param(None, True, id="mission-land"),
    pytest.param(3.0, False, id="fault-landing", marks=pytest.mark.slow),  # 40-50 s; FDI over MAVLink: other tests
])
def test_onboard_run_over_mavlink_lands_on_the_pad_by_the_frame_stream(tmp_path, fault_alt_m, fc_mission):
    """mission-land and fault-landing over `--link mavlink://` with `--camera udp://`: the runner's vision lands the
    SITL on its pad, as in process; with a rotor lost at 3 m in the descent the SITL identifies and reconfigures,
    the landing aborts, climbs, restarts and still lands on the pad. The mission-land run hands the waypoints to
    the SITL's own mission mode (--fc-mission); the fault-landing run flies them with offboard setpoints."""
    mavlink_port = free_udp_port()
    node = FlightComputerProcess("sitl", "--mavlink-port", str(mavlink_port), "--gcs-port", "0", "--camera-port",
                                 "0", "--pad-ne-m", PAD_NE, "--json", ready="sitl: MAVLink autopilot")
    try:
        report, seen, ground = fly_mission(f"mavlink://udpin:127.0.0.1:{mavlink_port}",
                                           node.word_after("sitl: camera frame stream on ", 5), tmp_path, fault_alt_m,
                                           *(["--fc-mission"] if fc_mission else []))
    finally:
        rc = node.stop()
    assert rc == 0, "\n".join(node.lines)
    truth = node.report()  # the SITL's report: where the vehicle really touched down
    assert ground["link"] == "mavsdk" and truth["errors"] == 0, truth
    check_landing(report, seen, ground, truth, fault_alt_m is not None)
    if fc_mission:  # the SITL flew the waypoints in AUTO.MISSION: one waypoint (with its speed item), reached
        assert truth["mission_items"] >= 1 and truth["mission_items_reached"], truth
    else:
        assert truth["mission_items"] == 0 and truth["mission_items_reached"] == [], truth
    if fault_alt_m is None:
        assert truth["faults_injected"] == 0
    else:
        assert truth["faults_injected"] == 1
        assert truth["fdi"]["identified_rotor"] == 3 and truth["fdi"]["handled_rotor"] == 3, truth
        # the SITL's bank took each sample as the flight computer made it (vehicle clock): its STATUSTEXT went out
        # at the end of the deciding sample's FDI period, not at the next 50 Hz loop tick
        fdi = truth["fdi"]
        print(f"MAVLink FDI (SITL, vehicle clock): {fdi}")
        assert 0.0 < fdi["identification_latency_s"] < 0.1, fdi
        assert fdi["reported_identification_latency_s"] - fdi["identification_latency_s"] == pytest.approx(
            0.004, abs=1e-6), fdi
        assert report["fdi"] == {"source": "flight computer", "detected": True, "handled_rotor": 3}, report


def test_landing_target_reaches_the_flight_computer():
    """LANDING_TARGET through MAVSDK's MAVLink-direct plugin, received by a pymavlink stand-in autopilot."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fc = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    M = mavutil.mavlink
    stop = False

    def beat() -> None:
        while not stop:
            fc.mav.heartbeat_send(M.MAV_TYPE_HEXAROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                  4 << 16 | 3 << 24, M.MAV_STATE_STANDBY)
            time.sleep(0.2)
    th = threading.Thread(target=beat, daemon=True)
    th.start()
    link = MavsdkLink(f"udpin://127.0.0.1:{port}", connect_timeout_s=10.0).connect()
    try:
        link.send_landing_target(0.05, -0.02, 4.0)
        link.send_landing_target(0.0, 0.0, 0.0, pos_ned_m=(1.0, 2.0, 0.1))
        got = []
        t_end = time.monotonic() + 5.0
        while len(got) < 2 and time.monotonic() < t_end:
            m = fc.recv_match(type="LANDING_TARGET", blocking=True, timeout=0.5)
            if m is not None:
                got.append(m)
        assert len(got) == 2, got
        # MAVSDK sends each through its own task: they may arrive in either order (seen under load)
        a, b = sorted(got, key=lambda m: m.position_valid)
        assert a.frame == M.MAV_FRAME_BODY_FRD and a.position_valid == 0
        assert a.type == M.LANDING_TARGET_TYPE_VISION_FIDUCIAL
        assert (a.angle_x, a.angle_y, a.distance) == pytest.approx((0.05, -0.02, 4.0))
        assert b.frame == M.MAV_FRAME_LOCAL_NED and b.position_valid == 1
        assert (b.x, b.y, b.z) == pytest.approx((1.0, 2.0, 0.1))
    finally:
        stop = True
        link.close()
        th.join(2.0)
        fc.close()
