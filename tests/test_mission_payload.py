"""Payload items reach the flight computer: a .plan with a camera trigger and a gripper release, uploaded by the
flight core through the MAVSDK link (``--fc-mission``: mission_raw, nav and payload items in order) to
`onboard sitl`, read back by pymavlink (MISSION_REQUEST_LIST) and carried out in their place during the flight
(STATUSTEXT "payload: ...", CAMERA_TRIGGER, the SITL's report); and the plan the core builds keeps them in order.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_fence_sitl import download  # noqa: E402
from test_mavlink_sitl import HOME, SitlProcess, gcs, recv  # noqa: E402

from onboard import params  # noqa: E402
from onboard.bus import Bus  # noqa: E402
from onboard.commands import StartMission, UploadMission  # noqa: E402
from onboard.core.flight import FlightCore  # noqa: E402
from onboard.core.plan import plan_from_mission  # noqa: E402
from onboard.links.mavsdk_link import MavsdkLink  # noqa: E402
from onboard.mission import (LocalPosition, Mission, MissionItem, format_mission, parse_mission, review,  # noqa: E402
                             validate)
from onboard.vision.camera import sr305_camera  # noqa: E402

P = LocalPosition
NAN = math.nan
CAMERA = MissionItem.payload(2000, (0, 0, 1, 0, NAN, NAN, NAN))  # IMAGE_START_CAPTURE: one image
GRIPPER = MissionItem.payload(211, (1, 0, 0, 0, 0, 0, 0))  # DO_GRIPPER 1: release
EVERY_1_5_M = MissionItem.payload(206, (1.5, 0, 0, 0, 0, 0, 0))  # DO_SET_CAM_TRIGG_DIST: an image every 1.5 m
DISTANCE_OFF = MissionItem.payload(206, (0, 0, 0, 0, 0, 0, 0))


def plan_file_mission(distance_trigger: bool = False) -> Mission:
    """Take off, a waypoint, the camera, a second waypoint, the gripper; no landing (it ends holding). With
    ``distance_trigger``, images every 1.5 m on the leg to the second waypoint."""
    dist = (EVERY_1_5_M,) if distance_trigger else ()
    off = (DISTANCE_OFF,) if distance_trigger else ()
    m = Mission((MissionItem.takeoff(3.0), MissionItem.waypoint(P(4, 0), 3.0), CAMERA, *dist,
                 MissionItem.waypoint(P(4, 4), 3.0), *off, GRIPPER), HOME)
    return parse_mission(format_mission(m, "plan"), "plan", "payload.plan")  # through the .plan file


def test_the_plan_keeps_the_payload_items_in_their_place_and_validate_says_who_carries_them_out():
    m = plan_file_mission()
    plan = plan_from_mission(m)
    assert [(after, cmd) for after, cmd, _, _ in plan.payload] == [(1, 2000), (2, 211)]
    assert plan.payload[0][3][2] == 1.0 and plan.payload[1][3][:2] == (1.0, 0.0)
    r = review(m)
    assert [p["command"] for p in r["passed_through"]] == [2000, 211]
    assert not any("not carried out" in s for s in r["skipped"]), r["skipped"]
    assert any("--fc-mission" in n for n in r["notes"]), r["notes"]


def test_payload_items_in_a_loop_repeat_with_it_in_their_place():
    wp = MissionItem.waypoint(P(5, 0), 3.0)
    m = Mission((MissionItem.takeoff(3.0), CAMERA, wp, MissionItem.jump(2, 2), GRIPPER,
                 MissionItem.land(P(0, 0), precision=False)), HOME)
    validate(m)
    plan = plan_from_mission(m)
    # the camera before the first waypoint, then after each pass of the loop; the gripper before the landing
    assert [(after, cmd) for after, cmd, _, _ in plan.payload] == [(0, 2000), (1, 2000), (2, 2000), (3, 211)]


@pytest.mark.slow
def test_payload_items_are_uploaded_in_order_read_back_and_carried_out_by_the_sitl(tmp_path):
    """About 25 s (the SITL's start and a 20 s flight)."""
    node = SitlProcess("--json")
    try:
        conn = gcs(node.gcs_port)
        recv(conn, "HEARTBEAT", 30.0)
        link = MavsdkLink(f"udpin://127.0.0.1:{node.mavlink_port}").connect()
        seen: dict[str, list] = {"CAMERA_TRIGGER": [], "STATUSTEXT": []}
        try:
            core = FlightCore(link, sr305_camera(), Bus(), fdi_enabled=False, has_camera=False, fc_mission=True,
                              **{k: params.load(k) for k in ("airframe", "controller", "fdi", "landing")})
            core.handle(UploadMission(plan_file_mission(distance_trigger=True)))
            core.handle(StartMission())
            t_end = time.monotonic() + 60.0
            while core.state != "holding" and time.monotonic() < t_end:
                link.wait_telemetry(0.5)
                core.step(link.vehicle_state())
                while (msg := conn.recv_match(type=list(seen), blocking=False)) is not None:
                    seen[msg.get_type()].append(msg)
            assert core.state == "holding", core.state
            texts = [t for _, t in link.take_events()]
            items = download(conn, 0)
        finally:
            link.close()
            conn.close()
    finally:
        rc = node.stop()
    assert rc == 0, "\n".join(node.lines)
    # the upload: a speed item, the waypoints and the payload items in the mission's order, their params kept
    assert [i.command for i in items] == [178, 16, 2000, 206, 16, 206, 211], [i.command for i in items]
    cam, dist, grip = items[2], items[3], items[6]
    assert (cam.frame, cam.param1, cam.param2, cam.param3) == (2, 0.0, 0.0, 1.0)
    assert (dist.param1, items[5].param1) == (1.5, 0.0) and (grip.frame, grip.param1, grip.param2) == (2, 1.0, 0.0)
    # carried out in sequence: every item reached in order; one image, then one every 1.5 m of the leg
    truth = node.report()
    assert truth["errors"] == 0, truth
    assert truth["mission_items_reached"] == list(range(7)), truth
    assert [(d["seq"], d["command"]) for d in truth["payload_done"]] == [(2, 2000), (3, 206), (5, 206), (6, 211)]
    n = truth["camera_triggers"]
    # the leg from where the 206 starts (within the 1 m acceptance of the first waypoint) to within 1 m of the
    # second is 2..6 m: 1 to 4 images; none after the trigger is turned off
    assert 2 <= n <= 5 and [m.seq for m in seen["CAMERA_TRIGGER"]] == list(range(n)), (n, seen)
    payload_texts = [t for t in texts if "payload: " in t]  # "flight computer: payload: ..."
    assert len(payload_texts) == 4 and "camera trigger" in payload_texts[0] and "every 1.5 m" in payload_texts[1] \
        and "gripper 1 release" in payload_texts[3], texts
