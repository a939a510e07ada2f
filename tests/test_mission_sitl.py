"""`onboard sitl`'s mission executor flies the items users' missions carry: a heading (CONDITION_YAW), a delay
(NAV_DELAY), a loop (DO_JUMP), a payload item carried out in its place (a STATUSTEXT "payload: ..."), and what
follows the last item of a mission without a landing (MIS_DONE_ACT: 2, land) — a real pymavlink ground station
against the process."""

from __future__ import annotations

import math
import time

import pytest

from onboard.mission import local_to_global
from onboard.sim.autopilot.parameters import INT32, int_as_float

from test_mavlink_sitl import HOME, M, command, gcs, recv, set_mode, sitl, upload, wait_mode  # noqa: F401

A, B = (8.0, 0.0), (8.0, 6.0)


def item(seq: int, cmd: int, p=(0.0, 0.0, 0.0, 0.0), ne=None, alt: float = 0.0, frame: int = 3):
    x = y = 0
    if ne is not None:
        lat, lon = local_to_global(ne[0], ne[1], HOME)
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, *p, x, y, alt, 0)


@pytest.mark.slow
def test_sitl_flies_heading_delay_jump_and_lands_after_the_last_item(sitl):
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    conn.mav.param_set_send(1, 1, b"MIS_DONE_ACT", int_as_float(2), INT32)
    assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_DONE_ACT").param_value == int_as_float(2)
    items = [
        item(0, M.MAV_CMD_NAV_TAKEOFF, alt=3.0),
        item(1, M.MAV_CMD_NAV_WAYPOINT, ne=A, alt=3.0),
        item(2, M.MAV_CMD_CONDITION_YAW, (90.0, 0.0, 0.0, 0.0), frame=2),
        item(3, 93, (3.0, -1.0, -1.0, -1.0), frame=2),  # NAV_DELAY 3 s
        item(4, 211, (1.0, 0.0, 0.0, 0.0), frame=2),  # DO_GRIPPER: the SITL has none, carries it out and says so
        item(5, M.MAV_CMD_NAV_WAYPOINT, ne=B, alt=3.0),
        item(6, M.MAV_CMD_DO_JUMP, (1.0, 1.0, 0.0, 0.0), frame=2),  # back to seq 1, once
    ]
    assert upload(conn, items) == M.MAV_MISSION_ACCEPTED
    assert set_mode(conn, 4, 4) == M.MAV_RESULT_ACCEPTED
    wait_mode(conn, 4, 4)
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    reached: list[tuple[int, float]] = []
    yaw_after_turn, gripper, landed_at = [], 0, None
    last_pos = None
    t_end = time.monotonic() + 120.0
    while time.monotonic() < t_end:
        m = recv(conn, ["MISSION_ITEM_REACHED", "ATTITUDE", "STATUSTEXT", "HEARTBEAT", "LOCAL_POSITION_NED"], 5.0)
        kind = m.get_type()
        if kind == "MISSION_ITEM_REACHED":
            reached.append((m.seq, time.monotonic()))
        elif kind == "ATTITUDE" and reached and reached[-1][0] in (2, 3):
            yaw_after_turn.append(math.degrees(m.yaw))
        elif kind == "STATUSTEXT" and m.text.startswith("payload: gripper 1 release (item 4"):
            gripper += 1
        elif kind == "LOCAL_POSITION_NED":
            last_pos = (m.x, m.y, m.z)
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1 and len(reached) >= 13:
            if not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
                landed_at = last_pos
                break
    seqs = [s for s, _ in reached]
    assert seqs == [0, 1, 2, 3, 4, 5, 6, 1, 2, 3, 4, 5, 6], seqs  # the loop flown twice, then the end
    t_of = [t for _, t in reached]
    assert t_of[3] - t_of[2] >= 2.9 and t_of[9] - t_of[8] >= 2.9  # the delay held 3 s on each pass
    assert yaw_after_turn and all(abs(y - 90.0) < 12.0 for y in yaw_after_turn[-5:])  # nose east
    assert gripper == 2  # once on each pass of the loop
    assert landed_at is not None, "MIS_DONE_ACT 2: it lands after the last item"
    assert math.hypot(landed_at[0] - B[0], landed_at[1] - B[1]) < 1.5 and landed_at[2] > -0.5
    conn.close()


def test_the_end_action_parameter_is_checked(sitl):
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    conn.mav.param_set_send(1, 1, b"MIS_DONE_ACT", int_as_float(7), INT32)
    assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_DONE_ACT").param_value == int_as_float(0)
    conn.close()


