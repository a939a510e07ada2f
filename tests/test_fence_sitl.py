"""`onboard sitl`'s geofence and rally points over MAVLink: the fence (mission_type 1) and rally (2) lists uploaded,
downloaded and cleared by pymavlink; the flight core handing a mission's fence to the flight computer through the
MAVSDK link, and MAVSDK's own QGC importer reading the project's .plan; and (slow) a flight into the fence
(GF_ACTION hold), then a return to the nearest rally point.

`onboard sitl` runs as a process on free UDP ports (tests/test_mavlink_sitl.py's ``sitl`` fixture, which also
checks that it stopped with 0 errors).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_mavlink_sitl import (HOME, M, command, gcs, recv, set_mode, sitl, upload,  # noqa: E402,F401
                               wait_mode)

from onboard import params  # noqa: E402
from onboard.bus import Bus  # noqa: E402
from onboard.commands import UploadMission  # noqa: E402
from onboard.core.flight import FlightCore  # noqa: E402
from onboard.links.mavsdk_link import MavsdkLink  # noqa: E402
from onboard.vision.camera import sr305_camera  # noqa: E402
from onboard.mission import (FenceCircle, FencePolygon, Geofence, LocalPosition, Mission, MissionItem,  # noqa: E402
                             RallyPoint, format_mission, global_to_local)
from onboard.mission.fence import convert_rally, fence_to_mavlink, rally_to_mavlink  # noqa: E402

P = LocalPosition
SQUARE = FencePolygon((P(-10, -15), P(-10, 15), P(20, 15), P(20, -15)))
FENCE = Geofence((SQUARE,), (FenceCircle(P(10, 8), 3.0, inclusion=False),), RallyPoint(P(-2, 3), 15.0))
RALLY = (RallyPoint(P(5, 10), 8.0), RallyPoint(P(-8, -12), 8.0))
LINE_N = 20.0  # the square's north edge


def as_msgs(items, mission_type: int) -> list:
    """MISSION_ITEM_INT messages of onboard.mission.fence items."""
    return [M.MAVLink_mission_item_int_message(1, 1, k, it.frame, it.command, 0, 1, it.param1, it.param2, it.param3,
                                               it.param4, round(it.lat_deg * 1e7), round(it.lon_deg * 1e7), it.alt_m,
                                               mission_type) for k, it in enumerate(items)]


def global_items(fence=FENCE, rally=RALLY):
    """The MAVLink fence and rally items of a local fence and rally points, placed from the SITL's home."""
    return fence_to_mavlink(fence.in_frame("global", HOME)), rally_to_mavlink(convert_rally(rally, "global", HOME))


def upload_texts(conn, items: list, mission_type: int) -> tuple[int, list[str]]:
    """Upload as tests/test_mavlink_sitl.py's upload does, keeping the STATUSTEXTs: (MISSION_ACK type, texts)."""
    conn.mav.mission_count_send(1, 1, len(items), mission_type)
    texts = []
    while True:
        m = recv(conn, ["MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"], 3.0)
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)  # a long text comes in 50-character chunks
        elif m.get_type() == "MISSION_ACK":
            return m.type, texts
        else:
            it = items[m.seq]
            conn.mav.mission_item_int_send(1, 1, m.seq, it.frame, it.command, 0, 1, it.param1, it.param2, it.param3,
                                           it.param4, it.x, it.y, it.z, mission_type)


def download(conn, mission_type: int) -> list:
    conn.mav.mission_request_list_send(1, 1, mission_type)
    n = recv(conn, "MISSION_COUNT", 3.0, lambda m: m.mission_type == mission_type).count
    out = []
    for seq in range(n):
        conn.mav.mission_request_int_send(1, 1, seq, mission_type)
        out.append(recv(conn, "MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s and m.mission_type == mission_type))
    conn.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return out


def same(got, sent) -> None:
    assert [(m.command, m.frame, m.x, m.y, m.mission_type) for m in got] == \
        [(m.command, m.frame, m.x, m.y, m.mission_type) for m in sent]
    for a, b in zip(got, sent):
        assert (a.param1, a.z) == pytest.approx((b.param1, b.z), abs=1e-4)


def test_fence_and_rally_lists_upload_download_and_clear_apart_from_the_mission(sitl):
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    fence_items, rally_items = global_items()
    fence_msgs, rally_msgs = as_msgs(fence_items, 1), as_msgs(rally_items, 2)
    assert upload(conn, fence_msgs, 1) == M.MAV_MISSION_ACCEPTED
    assert upload(conn, rally_msgs, 2) == M.MAV_MISSION_ACCEPTED
    same(download(conn, 1), fence_msgs)
    same(download(conn, 2), rally_msgs)
    assert download(conn, 0) == []  # the mission list is another list
    # a polygon cut short, a crossing polygon, a command that is no fence item: refused, the lists stay as they were
    ack, texts = upload_texts(conn, fence_msgs[:3], 1)
    assert ack == M.MAV_MISSION_INVALID and "polygon of 4 vertices ends after 3" in "".join(texts), texts
    bowtie = as_msgs([fence_items[i] for i in (0, 2, 1, 3)], 1)  # the square's vertices out of order
    ack, texts = upload_texts(conn, bowtie, 1)
    assert ack == M.MAV_MISSION_INVALID and "crosses itself" in "".join(texts), texts
    wp = M.MAVLink_mission_item_int_message(1, 1, 0, 0, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, fence_msgs[0].x,
                                            fence_msgs[0].y, 5.0, 1)
    assert upload(conn, [wp], 1) == M.MAV_MISSION_UNSUPPORTED
    same(download(conn, 1), fence_msgs)
    # MISSION_CLEAR_ALL of one type clears that list only
    conn.mav.mission_clear_all_send(1, 1, 1)
    assert recv(conn, "MISSION_ACK", 3.0, lambda m: m.mission_type == 1).type == M.MAV_MISSION_ACCEPTED
    assert download(conn, 1) == []
    same(download(conn, 2), rally_msgs)
    conn.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_ALL)
    recv(conn, "MISSION_ACK", 3.0)
    assert download(conn, 2) == []
    conn.close()


def test_the_companion_link_uploads_a_missions_fence_and_mavsdk_reads_the_plan_the_same(sitl):
    """The core's mission upload over MavsdkLink (mission_raw, fence and rally types) puts the fence on the SITL,
    where pymavlink reads it back, and a mission without one clears it; MAVSDK's QGC importer reads the same items
    out of the project's .plan."""
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    link = MavsdkLink(f"udpin://127.0.0.1:{sitl.mavlink_port}").connect()
    try:
        core = FlightCore(link, sr305_camera(), Bus(), fdi_enabled=False, has_camera=False,
                          **{k: params.load(k) for k in ("airframe", "controller", "fdi", "landing")})
        m = Mission((MissionItem.takeoff(5.0), MissionItem.land(P(0, 0))), HOME, geofence=FENCE, rally=RALLY)
        core.handle(UploadMission(m))  # the runner's upload hands the fence to the flight computer
        fence_items, rally_items = global_items()
        same(download(conn, 1), as_msgs(fence_items, 1))
        same(download(conn, 2), as_msgs(rally_items, 2))
        core.handle(UploadMission(replace(m, geofence=Geofence(), rally=())))  # one without: clears the FC's
        assert download(conn, 1) == [] and download(conn, 2) == []
        link.upload_geofence(FENCE, RALLY)
        same(download(conn, 1), as_msgs(fence_items, 1))

        text = format_mission(m, "plan")

        async def imported():
            return await MissionRawAsync(link.system).import_qgroundcontrol_mission_from_string(text)
        data = link._call(imported(), 10.0)
        got = [(i.command, i.x, i.y, i.mission_type) for i in data.geofence_items]
        want = [(f.command, round(f.lat_deg * 1e7), round(f.lon_deg * 1e7), 1) for f in fence_items]
        # MAVSDK's importer leaves out QGC's breach return point (5000); the polygons and circles are the same
        assert got == [w for w in want if w[0] != 5000], (got, want)
        for a, f in zip(data.geofence_items, fence_items):
            assert a.param1 == pytest.approx(f.param1)
        rally = [(i.command, i.x, i.y, round(i.z, 3)) for i in data.rally_items]
        assert rally == [(r.command, round(r.lat_deg * 1e7), round(r.lon_deg * 1e7), r.alt_m) for r in rally_items]

        link.upload_geofence(Geofence(), ())  # empty: clears the flight computer's
        assert download(conn, 1) == [] and download(conn, 2) == []
    finally:
        link.close()
        conn.close()


@pytest.mark.slow
def test_a_flight_into_the_fence_holds_past_the_line_then_returns_to_the_nearest_rally_point(sitl):
    """GF_ACTION 2 (hold), GF_PREDICT 0: the vehicle stops past the north edge by its braking distance, the
    STATUSTEXT names the fence; an RTL then lands at the nearest rally point, not at home. About 40 s."""
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    fence_items, rally_items = global_items()
    assert upload(conn, as_msgs(fence_items, 1), 1) == M.MAV_MISSION_ACCEPTED
    assert upload(conn, as_msgs(rally_items, 2), 2) == M.MAV_MISSION_ACCEPTED
    mission = Mission((MissionItem.takeoff(5.0), MissionItem.waypoint(P(40, 0), 5.0, speed_m_s=5.0),
                       MissionItem.land(P(40, 0), precision=False)), HOME).in_frame("global")
    wp = mission.items[1].position
    items = [M.MAVLink_mission_item_int_message(1, 1, 0, 3, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, math.nan,
                                                round(HOME[0] * 1e7), round(HOME[1] * 1e7), 5.0, 0),
             M.MAVLink_mission_item_int_message(1, 1, 1, 3, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0.5, 0, math.nan,
                                                round(wp.lat_deg * 1e7), round(wp.lon_deg * 1e7), 5.0, 0)]
    assert upload(conn, items) == M.MAV_MISSION_ACCEPTED
    assert set_mode(conn, 4, 4) == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    text = recv(conn, "STATUSTEXT", 40.0, lambda m: "Geofence violated" in m.text).text
    assert "outside inclusion polygon 1" in text, text
    wait_mode(conn, 4, 3, timeout=3.0)  # AUTO.LOITER: holding
    farthest, still_since = -math.inf, None
    t_end = time.monotonic() + 15.0
    while time.monotonic() < t_end:
        m = recv(conn, "LOCAL_POSITION_NED", 3.0)
        farthest = max(farthest, m.x)
        if math.hypot(m.vx, m.vy) < 0.1:
            still_since = still_since or time.monotonic()
            if time.monotonic() - still_since > 1.0:
                break
        else:
            still_since = None
    assert still_since is not None, "the vehicle did not come to a stop"
    assert LINE_N < farthest <= LINE_N + 6.0, farthest  # past the line by at most its braking distance and delay

    assert set_mode(conn, 4, 5) == M.MAV_RESULT_ACCEPTED  # RTL: to the nearest of home and the rally points
    t_end = time.monotonic() + 60.0
    last = None
    while time.monotonic() < t_end:
        hb = recv(conn, ["HEARTBEAT", "LOCAL_POSITION_NED"], 3.0)
        if hb.get_type() == "LOCAL_POSITION_NED":
            last = hb
        elif hb.get_srcComponent() == 1 and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    else:
        raise AssertionError("no landing after the RTL")
    rally_ne = global_to_local(rally_items[0].lat_deg, rally_items[0].lon_deg, HOME)
    assert math.dist((last.x, last.y), rally_ne) < 1.5, (last.x, last.y, rally_ne)  # rally point 1, not home
    conn.close()
