"""`onboard sitl` as a MAVLink autopilot, driven by real ground stations: pymavlink, MAVSDK 4 (native), MAVProxy.

Each test starts `onboard sitl` as a process on free UDP ports of 127.0.0.1 and stops it by its PID
with SIGINT. The SITL sends to the ports, as PX4 SITL sends to 14540 and 14550; the clients listen
(``udpin``) and the SITL answers from its own socket.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavutil, mavwp  # noqa: E402

from onboard.mission import global_to_local, local_to_global, mission_from_wpl  # noqa: E402
from onboard.sim.autopilot import PARAMS  # noqa: E402
from cliproc import interrupt  # noqa: E402
from runnerproc import FlightComputerProcess  # noqa: E402

M = mavutil.mavlink
HOME = (47.397742, 8.545594, 488.0)
START_TIMEOUT_S = 90.0  # first start compiles / loads the numba caches


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SitlProcess(FlightComputerProcess):
    """`onboard sitl` on two free ports (and a free camera port), started and ready."""

    def __init__(self, *extra: str):
        self.mavlink_port, self.gcs_port = free_udp_port(), free_udp_port()
        super().__init__("sitl", "--mavlink-port", str(self.mavlink_port), "--gcs-port", str(self.gcs_port),
                         "--seed", "3", "--home", ",".join(map(str, HOME)), "--camera-port", "0", *extra,
                         ready="sitl: MAVLink autopilot", timeout_s=START_TIMEOUT_S)


@contextlib.contextmanager
def running_sitl(*extra: str) -> Iterator[SitlProcess]:
    """An `onboard sitl` for one test; on the way out it must stop cleanly, with no handler error counted."""
    node = SitlProcess(*extra)
    try:
        yield node
    finally:
        rc = node.stop()
    out = "\n".join(node.lines)
    assert rc == 0, out
    assert "Traceback" not in out, out
    assert "sitl: stopped" in out and ", 0 errors" in out, out


@pytest.fixture
def sitl():
    with running_sitl() as node:
        yield node


# ---------------------------------------------------------------------------------------------- pymavlink helpers

def gcs(port: int) -> mavutil.mavfile:
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)


def recv(conn, types, timeout: float = 5.0, cond=lambda m: True):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        msg = conn.recv_match(type=types, blocking=True, timeout=max(0.01, t_end - time.monotonic()))
        if msg is not None and cond(msg):
            return msg
    raise AssertionError(f"no {types} within {timeout} s")


def command(conn, cmd: int, *params: float, timeout: float = 3.0) -> int:
    p = list(params) + [math.nan] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return recv(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd).result


def px4_mode(hb) -> tuple[int, int]:
    return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF


def set_mode(conn, main: int, sub: int = 0) -> int:
    return command(conn, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)


def wait_mode(conn, main: int, sub: int, timeout: float = 5.0):
    return recv(conn, "HEARTBEAT", timeout, lambda m: m.get_srcComponent() == 1 and px4_mode(m) == (main, sub))


def params_of(conn) -> dict[str, tuple[float, int, int, int]]:
    conn.mav.param_request_list_send(1, 1)
    got: dict[str, tuple[float, int, int, int]] = {}
    while True:
        m = recv(conn, "PARAM_VALUE", 3.0)
        got[m.param_id] = (m.param_value, m.param_type, m.param_index, m.param_count)
        if len(got) == m.param_count:
            return got


def upload(conn, items: list, mission_type: int = 0) -> int:
    """MISSION_COUNT, answer every MISSION_REQUEST_INT with the item, return the MISSION_ACK type."""
    conn.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        m = recv(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3.0)
        if m.get_type() == "MISSION_ACK":
            return m.type
        assert m.get_type() == "MISSION_REQUEST_INT", "PX4 asks for MISSION_ITEM_INT"
        assert m.target_system == 255 and m.target_component == 190
        it = items[m.seq]
        conn.mav.mission_item_int_send(1, 1, m.seq, it.frame, it.command, 0, it.autocontinue, it.param1, it.param2,
                                       it.param3, it.param4, it.x, it.y, it.z, mission_type)


def download(conn, as_int: bool = True) -> list:
    conn.mav.mission_request_list_send(1, 1, 0)
    n = recv(conn, "MISSION_COUNT", 3.0).count
    out = []
    for seq in range(n):
        if as_int:
            conn.mav.mission_request_int_send(1, 1, seq, 0)
            out.append(recv(conn, "MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s))
        else:
            conn.mav.mission_request_send(1, 1, seq, 0)
            out.append(recv(conn, "MISSION_ITEM", 3.0, lambda m, s=seq: m.seq == s))
    conn.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, 0)
    return out


def wpl_mission(tmp_path: Path, takeoff_alt: float = 3.0) -> tuple[Path, list]:
    """A QGC WPL 110 file (home, take-off, a speed change, two waypoints, land) and its items as MISSION_ITEM_INT."""
    lat0, lon0, alt0 = HOME
    wp1 = local_to_global(6.0, 0.0, HOME)
    wp2 = local_to_global(6.0, 4.0, HOME)
    rows = [
        (0, 1, 0, 16, 0, 0, 0, 0, lat0, lon0, alt0, 1),
        (1, 0, 3, 22, 0, 0, 0, 0, lat0, lon0, takeoff_alt, 1),
        (2, 0, 2, 178, 1, 3.0, -1, 0, 0, 0, 0, 1),
        (3, 0, 3, 16, 0, 0.5, 0, 0, wp1[0], wp1[1], 4.0, 1),
        (4, 0, 3, 16, 1.0, 0.5, 0, 0, wp2[0], wp2[1], 4.0, 1),
        (5, 0, 3, 21, 0, 0, 0, 0, wp2[0], wp2[1], 0.0, 1),
    ]
    path = tmp_path / "square.waypoints"
    path.write_text("QGC WPL 110\n" + "".join("\t".join(f"{v:.8f}" if isinstance(v, float) else str(v) for v in r)
                                                + "\n" for r in rows))
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    assert loader.load(str(path)) == len(rows)
    items = []
    for k in range(1, loader.count()):  # item 0 of the file is home: PX4's mission starts at the take-off
        w = loader.wp(k)
        glob = w.frame in (0, 3)
        items.append(M.MAVLink_mission_item_int_message(
            1, 1, k - 1, w.frame, w.command, 0, w.autocontinue, w.param1, w.param2, w.param3,
            w.param4, int(round(w.x * 1e7)) if glob else int(w.x), int(round(w.y * 1e7)) if glob else int(w.y),
            w.z, 0))
    return path, items


def same_items(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for f in ("seq", "frame", "command", "autocontinue", "x", "y"):
            assert getattr(x, f) == getattr(y, f), (f, x, y)
        for f in ("param1", "param2", "param3", "param4", "z"):
            assert getattr(x, f) == pytest.approx(getattr(y, f), abs=1e-6), (f, x, y)


# ---------------------------------------------------------------------------------------------- (a) pymavlink

def test_pymavlink_heartbeat_params_and_mission_round_trip(sitl, tmp_path):
    conn = gcs(sitl.gcs_port)
    hb = recv(conn, "HEARTBEAT", 30.0)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_HEXAROTOR
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert px4_mode(hb) == (4, 3)  # AUTO.LOITER (Hold) on the ground, as PX4
    assert mavutil.mode_string_v10(hb) == "LOITER"  # pymavlink decodes it as a PX4 mode

    ps = params_of(conn)
    assert sorted(p[2] for p in ps.values()) == list(range(len(ps)))
    assert ps["MIS_TAKEOFF_ALT"][:2] == (2.5, M.MAV_PARAM_TYPE_REAL32)
    value, kind = ps["SYS_FAILURE_EN"][:2]
    assert kind == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", value))[0] == 1

    conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.5, M.MAV_PARAM_TYPE_REAL32)
    assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 7.5
    conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", -3.0, M.MAV_PARAM_TYPE_REAL32)  # out of range: kept
    assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 7.5
    conn.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 7.5

    path, items = wpl_mission(tmp_path)
    assert len(mission_from_wpl(path.read_text()).items) == 4  # the project's own reader agrees on the file
    assert upload(conn, items) == M.MAV_MISSION_ACCEPTED
    back = download(conn)
    same_items(back, items)
    legacy = download(conn, as_int=False)  # MISSION_REQUEST -> MISSION_ITEM, degrees as floats
    assert legacy[2].x == pytest.approx(items[2].x / 1e7, abs=1e-6) and legacy[2].command == 16
    cur = recv(conn, "MISSION_CURRENT", 3.0)
    assert (cur.seq, cur.total, cur.mission_state) == (0, len(items), M.MISSION_STATE_NOT_STARTED)

    bad = list(items)
    bad[2] = M.MAVLink_mission_item_int_message(1, 1, 2, M.MAV_FRAME_GLOBAL_TERRAIN_ALT, 16, 0, 1, 0, 0, 0, 0,
                                                items[2].x, items[2].y, 4.0, 0)
    assert upload(conn, bad) == M.MAV_MISSION_UNSUPPORTED_FRAME
    same_items(download(conn), items)  # a refused upload leaves the mission as it was

    conn.mav.mission_clear_all_send(1, 1, 0)
    assert recv(conn, "MISSION_ACK", 3.0).type == M.MAV_MISSION_ACCEPTED
    assert download(conn) == []
    assert set_mode(conn, 4, 4) == M.MAV_RESULT_DENIED  # no mission to fly

    # unknown and refused commands get their proper results, at once and from component 1
    t0 = time.monotonic()
    assert command(conn, 31000) == M.MAV_RESULT_UNSUPPORTED
    assert time.monotonic() - t0 < 0.5
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_TEMPORARILY_REJECTED  # disarmed
    assert command(conn, M.MAV_CMD_INJECT_FAILURE, 101, 1, 0) == M.MAV_RESULT_DENIED  # all motors: refused
    assert command(conn, M.MAV_CMD_INJECT_FAILURE, 100, 1, 1) == M.MAV_RESULT_UNSUPPORTED  # not a motor
    assert command(conn, M.MAV_CMD_INJECT_FAILURE, 101, 5, 1) == M.MAV_RESULT_UNSUPPORTED  # "slow": not modelled
    assert set_mode(conn, 6) == M.MAV_RESULT_TEMPORARILY_REJECTED  # offboard without setpoints
    assert command(conn, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
    ver = recv(conn, "AUTOPILOT_VERSION", 3.0)
    for cap in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
                M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED):
        assert ver.capabilities & cap
    home = recv(conn, "HOME_POSITION", 5.0)
    assert (home.latitude, home.longitude, home.altitude) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7), 488000)
    ext = recv(conn, "EXTENDED_SYS_STATE", 3.0)
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND

    # the FDI residuals on the ground-station link: NAMED_VALUE_FLOAT FDI_R0..FDI_R6 and FDI_THR at FDI_RES_RATE
    # (4 Hz by default; tests/test_gcs_connect.py changes it and counts the offboard link's 50 Hz)
    names: dict[str, int] = {}
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.0:
        m = conn.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.5)
        if m is not None:
            names[m.name] = names.get(m.name, 0) + 1
    assert set(names) == {f"FDI_R{i}" for i in range(7)} | {"FDI_THR"}
    assert all(3 <= n <= 16 for n in names.values()), names
    conn.close()


@pytest.mark.slow  # over 15 s; the default run keeps a faster flight of the same path (README: -m slow)
def test_pymavlink_flies_the_uploaded_mission_and_offboard_loss_holds(sitl, tmp_path):
    """Arm + AUTO.MISSION flies take-off, speed change, two waypoints and the landing, with MISSION_ITEM_REACHED."""
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    _, items = wpl_mission(tmp_path, takeoff_alt=3.0)
    assert upload(conn, items) == M.MAV_MISSION_ACCEPTED
    assert set_mode(conn, 4, 4) == M.MAV_RESULT_ACCEPTED
    wait_mode(conn, 4, 4)
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    reached, landed_seen, max_alt = [], False, 0.0
    wp2 = global_to_local(items[4].x / 1e7, items[4].y / 1e7, HOME)
    t_end = time.monotonic() + 60.0
    while time.monotonic() < t_end:
        m = recv(conn, ["MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT", "HEARTBEAT", "LOCAL_POSITION_NED"], 5.0)
        if m.get_type() == "MISSION_ITEM_REACHED" and m.seq not in reached:
            reached.append(m.seq)
        elif m.get_type() == "GLOBAL_POSITION_INT":
            max_alt = max(max_alt, m.relative_alt / 1000.0)
        elif m.get_type() == "LOCAL_POSITION_NED" and len(reached) >= 4:
            assert math.hypot(m.x - wp2[0], m.y - wp2[1]) < 1.0  # it lands at the last waypoint
        elif m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and len(reached) == len(items):
            if not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
                landed_seen = True
                break
    assert reached == list(range(len(items))), reached
    assert landed_seen
    assert 3.5 < max_alt < 4.6, max_alt  # climbed to the waypoints' 4 m
    cur = recv(conn, "MISSION_CURRENT", 3.0)
    assert cur.mission_state == M.MISSION_STATE_COMPLETE
    assert recv(conn, "EXTENDED_SYS_STATE", 3.0).landed_state == M.MAV_LANDED_STATE_ON_GROUND

    # offboard: setpoints first, then the mode; when the stream stops the vehicle holds (AUTO.LOITER)
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + 2.0) \
        == M.MAV_RESULT_ACCEPTED
    wait_mode(conn, 4, 3, timeout=15.0)  # take-off done: Hold
    mask = 0b110111000111  # velocity only, yaw and yaw rate ignored
    for _ in range(5):
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, 0.0, 0.8, 0.0,
                                                    0, 0, 0, 0, 0)
        time.sleep(0.05)
    assert set_mode(conn, 6) == M.MAV_RESULT_ACCEPTED
    hb = wait_mode(conn, 6, 0, timeout=1.0)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    t_stop = time.monotonic()
    wait_mode(conn, 4, 3, timeout=3.0)  # COM_OF_LOSS_T 0.5 s
    assert time.monotonic() - t_stop < 2.0
    conn.close()


# ---------------------------------------------------------------------------------------------- (b) MAVSDK

@pytest.mark.slow  # over 15 s; the default run keeps a faster flight of the same path (README: -m slow)
def test_mavsdk_mission_takeoff_offboard_and_motor_failure(sitl):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async def first(gen, cond=lambda x: True, timeout: float = 10.0):
        async def scan():
            async for x in gen:
                if cond(x):
                    return x
        return await asyncio.wait_for(scan(), timeout)

    async def flow() -> None:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{sitl.mavlink_port}")
            system = await mavsdk.first_autopilot(timeout_s=30.0)
            assert system is not None
            action, mission, offboard = ActionAsync(system), MissionAsync(system), OffboardAsync(system)
            telemetry, failure = TelemetryAsync(system), FailureAsync(system)
            texts: list[str] = []

            async def collect() -> None:
                async for st in telemetry.subscribe_status_text():
                    texts.append(st.text)
            collector = asyncio.create_task(collect())

            plan_pts = [local_to_global(5.0, 0.0, HOME), local_to_global(5.0, 5.0, HOME)]
            plan = MissionPlan([MissionItem(lat, lon, 6.0, speed_m_s=2.0, is_fly_through=False,
                                            acceptance_radius_m=1.0) for lat, lon in plan_pts])
            await mission.upload_mission(plan)
            down = await mission.download_mission()
            assert len(down.mission_items) == 2
            for a, b in zip(plan.mission_items, down.mission_items):
                assert (b.latitude_deg, b.longitude_deg) == pytest.approx((a.latitude_deg, a.longitude_deg), abs=1e-7)
                assert b.relative_altitude_m == pytest.approx(6.0) and b.speed_m_s == pytest.approx(2.0)

            await action.set_takeoff_altitude(4.0)  # MIS_TAKEOFF_ALT
            assert await action.get_takeoff_altitude() == pytest.approx(4.0)
            await first(telemetry.subscribe_health_all_ok(), bool)
            await action.arm()
            assert await first(telemetry.subscribe_armed(), bool)
            await action.takeoff()
            pos = await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 3.6, 20.0)
            assert pos.relative_altitude_m < 4.5
            assert await first(telemetry.subscribe_in_air(), bool)
            mode = await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "HOLD", 10.0)
            assert mode.name == "HOLD"

            start = await first(telemetry.subscribe_position_velocity_ned())
            await offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
            await offboard.start()
            assert (await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "OFFBOARD", 3.0)).name \
                == "OFFBOARD"
            await asyncio.sleep(3.0)
            now = await first(telemetry.subscribe_position_velocity_ned())
            moved_n = now.position.north_m - start.position.north_m
            moved_e = now.position.east_m - start.position.east_m
            assert 1.5 < moved_n < 4.0 and abs(moved_e) < 0.5, (moved_n, moved_e)
            assert now.velocity.north_m_s == pytest.approx(1.0, abs=0.3)

            await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(1.0)
            await failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 2)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 8.0 and not any("allocation switched" in t for t in texts):
                await asyncio.sleep(0.1)
            joined = " | ".join(texts)
            assert "motor 2 off" in joined and "failure detected" in joined, joined
            assert "rotor 2 identified as failed" in joined, joined
            assert "allocation switched to rotor 2 failed" in joined, joined
            await asyncio.sleep(2.0)
            after = await first(telemetry.subscribe_position())
            assert after.relative_altitude_m > 2.0  # reconfigured: still flying
            await offboard.stop()
            assert (await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "HOLD", 3.0)).name == "HOLD"
            collector.cancel()

    asyncio.run(asyncio.wait_for(flow(), 100.0))


# ---------------------------------------------------------------------------------------------- (c) MAVProxy

def test_mavproxy_sees_the_vehicle_and_its_mode(sitl):
    exe = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
    if not Path(exe).exists():
        pytest.skip("MAVProxy (mavproxy.py) is not installed: pip install 'MAVProxy>=1.8'")
    out_port = free_udp_port()
    proc = subprocess.Popen([exe, f"--master=udpin:127.0.0.1:{sitl.gcs_port}", f"--out=udpout:127.0.0.1:{out_port}",
                             "--non-interactive", "--default-modules=link,signing,wp,param,mode,cmdlong",
                             "--state-basedir", tempfile_dir()],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(x.rstrip()) for x in proc.stdout], daemon=True).start()
    try:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out_port}", source_system=254, source_component=190)
        hb = recv(conn, "HEARTBEAT", 30.0, lambda m: m.get_srcSystem() == 1)  # forwarded by MAVProxy
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4
        def printed(text: str, timeout: float) -> bool:
            t_end = time.monotonic() + timeout
            while time.monotonic() < t_end and not any(text in x for x in lines):
                time.sleep(0.2)
            return any(text in x for x in lines)

        assert printed("Detected vehicle 1:1", 20.0), "\n".join(lines)
        assert printed("Mode LOITER", 5.0), "\n".join(lines)  # MAVProxy decodes the PX4 custom mode
        assert printed(f"Received {len(PARAMS)} parameters", 10.0), "\n".join(lines)  # its parameter fetch completed
        # a mode change sent through MAVProxy's forwarded link: acked, and MAVProxy shows the new PX4 mode
        conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 6,
                                   0, 0, 0, 0)
        assert printed("DO_SET_MODE: ACCEPTED", 5.0), "\n".join(lines)
        assert printed("Mode LAND", 5.0), "\n".join(lines)
    finally:
        interrupt(proc, 10.0)


def tempfile_dir() -> str:
    import tempfile
    return tempfile.mkdtemp(prefix="mavproxy-")
