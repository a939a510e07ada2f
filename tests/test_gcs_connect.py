"""`onboard sitl` seen by a ground station as QGroundControl connects to a PX4: its connect requests, its setup
parameters, and the residual stream's rate on a radio-sized link.

A real MAVLink peer (pymavlink, MAVSDK) against a running `onboard sitl` on free ports of 127.0.0.1
(tests/test_mavlink_sitl.py's ``SitlProcess``), stopped by its PID afterwards. The requests and the parameter
list are QGroundControl's (PROTOCOL.md, "MAVLink: `onboard sitl` for ground stations", names the QGC file of
each).
"""

from __future__ import annotations

import asyncio
import math
import os
import struct
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from onboard.sim.autopilot import (FDI_RES_RATE_DEFAULT_HZ, PARAMS, PROTOCOL_VERSION_ID, RADIO_RATES_HZ,  # noqa: E402
                                   SETUP_PARAMS, ProtocolVersionMessage)
from test_mavlink_sitl import command, gcs, params_of, recv, running_sitl  # noqa: E402

M = mavutil.mavlink
# this peer knows PROTOCOL_VERSION as QGroundControl does (pymavlink's dialects have dropped the message)
M.mavlink_map.setdefault(PROTOCOL_VERSION_ID, ProtocolVersionMessage)
ANSWER_S = 3.0  # every request is answered (message or COMMAND_ACK) within this bound

#: parameters QGroundControl's PX4 pages read without checking that they exist (getParameterFact(-1, NAME) or
#: ParameterManager::getParameter without parameterExists), by the QGC file that reads them
QGC_UNCHECKED = {
    "SensorsComponentSummary.qml, SensorsSetup.qml": [
        "CAL_MAG0_ID", "CAL_MAG1_ID", "CAL_MAG2_ID", "CAL_MAG0_ROT", "CAL_MAG1_ROT", "CAL_MAG2_ROT", "CAL_GYRO0_ID",
        "CAL_ACC0_ID", "SENS_BOARD_ROT", "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF", "SENS_BOARD_Z_OFF",
        "SENS_DPRES_OFF", "CAL_MAG_SIDES"],
    "AirframeComponent.cc": ["SYS_AUTOSTART", "MAV_SYS_ID"],
    "PX4RadioComponent.cc": ["COM_RC_IN_MODE", "RC_MAP_ROLL", "RC_MAP_PITCH", "RC_MAP_YAW", "RC_MAP_THROTTLE"],
    "FlightModesComponentSummary.qml, PX4SimpleFlightModes.qml": [
        "RC_MAP_FLTMODE", *(f"COM_FLTMODE{i}" for i in range(1, 7))],
    "BatteryParams.qml (PowerComponentSummary.qml)": ["BAT1_SOURCE"],
    "SafetyComponentSummary.qml, SafetyComponent.qml": [
        "RTL_RETURN_ALT", "RTL_DESCEND_ALT", "RTL_LAND_DELAY", "COM_RC_LOSS_T", "COM_LOW_BAT_ACT", "NAV_RCL_ACT",
        "NAV_DLL_ACT", "COM_DISARM_LAND", "BAT_LOW_THR", "BAT_CRIT_THR", "COM_DL_LOSS_T", "GF_ACTION",
        "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST"],
    "PX4AutoPilotPlugin.cc (camera page)": ["TRIG_MODE"],
    # PX4's own mavlink_parameters.cpp keeps these "parameters QGC can't tolerate not finding" (BAT1_ names now)
    "PX4 mavlink_parameters.cpp": [
        "BAT1_A_PER_V", "BAT_CRIT_THR", "BAT_EMERGEN_THR", "BAT_LOW_THR", "BAT1_N_CELLS", "BAT1_V_CHARGED",
        "BAT1_V_DIV", "BAT1_V_EMPTY", "CAL_MAG3_ID", "CAL_MAG3_ROT", "UAVCAN_ENABLE"],
}
FDI_NAMES = {f"FDI_R{i}" for i in range(7)} | {"FDI_THR"}


@pytest.fixture
def sitl():
    with running_sitl("--no-camera") as node:
        yield node


def as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def request_message(conn, mid: int, *params: float) -> int:
    """MAV_CMD_REQUEST_MESSAGE for ``mid``: the COMMAND_ACK's result."""
    return command(conn, M.MAV_CMD_REQUEST_MESSAGE, mid, *params, timeout=ANSWER_S)


def count_residuals(conn, seconds: float) -> dict[str, int]:
    """NAMED_VALUE_FLOAT messages by name over a window of ``seconds``."""
    names: dict[str, int] = {}
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        m = conn.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=max(0.01, t_end - time.monotonic()))
        if m is not None:
            names[m.name] = names.get(m.name, 0) + 1
    return names


def set_param(conn, name: str, value: float, kind: int, texts: list[str] | None = None):
    """PARAM_SET as QGC sends it (an int32 by its bits) and the PARAM_VALUE that answers it; the STATUSTEXTs
    that come before it go to ``texts``."""
    wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if kind == M.MAV_PARAM_TYPE_INT32 else value
    conn.mav.param_set_send(1, 1, name.encode(), wire, kind)
    while True:
        m = recv(conn, ["PARAM_VALUE", "STATUSTEXT"], ANSWER_S)
        if m.get_type() == "STATUSTEXT":
            if texts is not None:
                texts.append(m.text)
        elif m.param_id == name:
            return m


# ---------------------------------------------------------------------------------------------- the budget

def test_ground_station_profile_fits_a_57600_baud_radio():
    """The GCS link's streams at their worst-case MAVLink 2 frame sizes, with the residuals at the default
    FDI_RES_RATE, stay within the half of a 57600-baud radio that PX4 gives its streams (baud / 20 B/s)."""
    overhead = 12  # MAVLink 2 header 10 + CRC 2, unsigned
    per_s = {mid: (M.mavlink_map[mid].unpacker.size + overhead) * hz
             for mid, hz in RADIO_RATES_HZ.items() if mid != M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT}
    residuals = len(FDI_NAMES) * (M.mavlink_map[M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT].unpacker.size + overhead)
    total = sum(per_s.values()) + residuals * FDI_RES_RATE_DEFAULT_HZ
    assert PARAMS["FDI_RES_RATE"][1] == FDI_RES_RATE_DEFAULT_HZ
    assert total <= 57600 / 20, (total, per_s)
    # the residual rate's range reaches what the whole radio could carry, not more than the 50 Hz loop
    assert PARAMS["FDI_RES_RATE"][2:4] == (0.0, 50.0)


# ---------------------------------------------------------------------------------------------- pymavlink

def test_qgc_connect_requests_are_all_answered(sitl):
    """QGroundControl's connect sequence: every request gets its message or a COMMAND_ACK, within ANSWER_S."""
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0, lambda m: m.get_srcComponent() == 1)
    conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    # 1. AUTOPILOT_VERSION (InitialConnectStateMachine::_stateRequestAutopilotVersion), both ways of asking
    assert request_message(conn, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
    ver = recv(conn, "AUTOPILOT_VERSION", ANSWER_S)
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE and ver.capabilities & \
        M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    assert (ver.flight_sw_version >> 24, (ver.flight_sw_version >> 16) & 0xFF, ver.flight_sw_version & 0xFF) \
        == (1, 15, M.FIRMWARE_VERSION_TYPE_OFFICIAL)
    assert ver.uid != 0
    assert command(conn, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, timeout=ANSWER_S) == M.MAV_RESULT_ACCEPTED
    recv(conn, "AUTOPILOT_VERSION", ANSWER_S)

    # 2. PROTOCOL_VERSION (_stateRequestProtocolVersion): MAVLink 2, in a MAVLink 2 frame; and the older command
    assert request_message(conn, PROTOCOL_VERSION_ID) == M.MAV_RESULT_ACCEPTED
    pv = recv(conn, "PROTOCOL_VERSION", ANSWER_S)
    assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)
    assert pv.get_msgbuf()[0] == 0xFD  # MAVLink 2 start byte
    assert command(conn, M.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1, timeout=ANSWER_S) == M.MAV_RESULT_ACCEPTED
    assert recv(conn, "PROTOCOL_VERSION", ANSWER_S).max_version == 200

    # 3. standard modes (StandardModes::requestMode) and component metadata (RequestMetaDataTypeStateMachine):
    #    refused at once, so that QGC falls back to its PX4 mode list and its own parameter metadata
    assert request_message(conn, 435, 1) == M.MAV_RESULT_UNSUPPORTED  # AVAILABLE_MODES, mode 1
    assert request_message(conn, 397) == M.MAV_RESULT_UNSUPPORTED  # COMPONENT_METADATA
    assert request_message(conn, 395) == M.MAV_RESULT_UNSUPPORTED  # COMPONENT_INFORMATION

    # 4. the parameters (_stateRequestParameters): every one, with a consistent count, index and type
    ps = params_of(conn)
    assert set(ps) == set(PARAMS)
    assert sorted(p[2] for p in ps.values()) == list(range(len(PARAMS)))
    assert {p[3] for p in ps.values()} == {len(PARAMS)}
    assert all(ps[name][1] == spec[0] for name, spec in PARAMS.items())
    missing = {f: [n for n in names if n not in ps] for f, names in QGC_UNCHECKED.items()}
    assert not any(missing.values()), missing
    ints = {name: as_int(v[0]) for name, v in ps.items() if v[1] == M.MAV_PARAM_TYPE_INT32}
    assert ints["SYS_AUTOSTART"] == 6001 and ints["CA_ROTOR_COUNT"] == 6 and ints["MAV_TYPE"] == M.MAV_TYPE_HEXAROTOR
    assert ints["CAL_ACC0_ID"] and ints["CAL_GYRO0_ID"] and ints["CAL_MAG0_ID"]  # QGC: "Ready", not "Setup"
    assert all(ints[f"RC_MAP_{ax}"] for ax in ("ROLL", "PITCH", "YAW", "THROTTLE"))  # radio page complete
    assert ints["BAT1_N_CELLS"] == 4 and ps["BAT1_V_CHARGED"][0] > ps["BAT1_V_EMPTY"][0] > 3.0
    assert ps["BAT_LOW_THR"][0] > ps["BAT_CRIT_THR"][0] > ps["BAT_EMERGEN_THR"][0] > 0.0
    assert ps["FDI_RES_RATE"][0] == pytest.approx(FDI_RES_RATE_DEFAULT_HZ)
    # a retry by index, as QGC asks for what it missed
    conn.mav.param_request_read_send(1, 1, b"", ps["CA_ROTOR_COUNT"][2])
    assert recv(conn, "PARAM_VALUE", ANSWER_S).param_id == "CA_ROTOR_COUNT"

    # 5. mission, geofence and rally lists (_stateRequestMission/GeoFence/RallyPoints): each type is counted
    for mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        conn.mav.mission_request_list_send(1, 1, mtype)
        count = recv(conn, "MISSION_COUNT", ANSWER_S, lambda m, t=mtype: m.mission_type == t)
        assert count.count == 0
        conn.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mtype)

    # 6. after the parameters: SYSTEM_TIME twice (Vehicle::_parametersReady), taken without an answer; then
    #    the gimbal manager is asked of every component that sends a heartbeat (GimbalController::_handleHeartbeat)
    for _ in range(2):
        conn.mav.system_time_send(int(time.time() * 1e6), 0)
    assert request_message(conn, 280) == M.MAV_RESULT_UNSUPPORTED  # GIMBAL_MANAGER_INFORMATION
    assert request_message(conn, 259) == M.MAV_RESULT_UNSUPPORTED  # CAMERA_INFORMATION
    assert command(conn, 521, 1, timeout=ANSWER_S) == M.MAV_RESULT_UNSUPPORTED  # MAV_CMD_REQUEST_CAMERA_INFORMATION

    # 7. home, both ways; and what nobody implements is refused, never left silent
    assert request_message(conn, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    recv(conn, "HOME_POSITION", ANSWER_S)
    assert command(conn, M.MAV_CMD_GET_HOME_POSITION, timeout=ANSWER_S) == M.MAV_RESULT_ACCEPTED
    recv(conn, "HOME_POSITION", ANSWER_S)
    assert request_message(conn, 9999) == M.MAV_RESULT_UNSUPPORTED
    assert request_message(conn, math.nan) == M.MAV_RESULT_UNSUPPORTED
    conn.close()


def test_parameter_writes_answer_as_px4(sitl):
    """PARAM_SET: the value in force always comes back; unknown names and fixed values are said in STATUSTEXT."""
    conn = gcs(sitl.gcs_port)
    recv(conn, "HEARTBEAT", 30.0)
    texts: list[str] = []

    def said(words: str) -> bool:
        """Read STATUSTEXTs until one holds ``words`` (False after ANSWER_S)."""
        t_end = time.monotonic() + ANSWER_S
        while not any(words in t for t in texts) and time.monotonic() < t_end:
            m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if m is not None:
                texts.append(m.text)
        return any(words in t for t in texts)

    # a setup parameter takes the value a ground station sets (int32 by its bits, as QGC sends it)
    int32, real32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32
    assert as_int(set_param(conn, "BAT1_N_CELLS", 6, int32, texts).param_value) == 6
    assert set_param(conn, "BAT1_CAPACITY", 4200.0, real32, texts).param_value == 4200.0
    assert not any("refused" in t for t in texts), texts
    # out of range, or fixed by the vehicle: refused, the value in force comes back and a STATUSTEXT says why
    assert as_int(set_param(conn, "BAT1_N_CELLS", 99, int32, texts).param_value) == 6
    assert as_int(set_param(conn, "CA_ROTOR_COUNT", 4, int32, texts).param_value) == 6
    assert any("BAT1_N_CELLS: 99 refused (allowed 1..50)" in t for t in texts), texts
    assert any("CA_ROTOR_COUNT: fixed here" in t for t in texts), texts
    # an unknown name: PX4's "[pm] unknown param" and no PARAM_VALUE; QGC's cache handshake: nothing at all
    conn.mav.param_set_send(1, 1, b"_HASH_CHECK", 0.0, M.MAV_PARAM_TYPE_UINT32)
    conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert said("[pm] unknown param: NO_SUCH_PARAM") and not any("_HASH_CHECK" in t for t in texts), texts
    # a read by an index past the list: PX4's "[pm] unknown param ID"
    conn.mav.param_request_read_send(1, 1, b"", len(PARAMS) + 5)
    assert said(f"[pm] unknown param ID: {len(PARAMS) + 5}"), texts
    conn.close()


def test_residual_rate_parameter_is_honoured_and_the_offboard_link_keeps_its_rate(sitl):
    """FDI_RES_RATE sets the residual stream on the ground-station link (counted over a window, wide
    tolerance); the offboard link, which the runner's FDI reports come over, keeps 50 Hz."""
    ground = gcs(sitl.gcs_port)
    offboard = gcs(sitl.mavlink_port)
    recv(ground, "HEARTBEAT", 30.0)
    recv(offboard, "HEARTBEAT", 30.0)
    assert command(ground, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT) == M.MAV_RESULT_ACCEPTED
    assert recv(ground, "MESSAGE_INTERVAL", ANSWER_S).interval_us == round(1e6 / FDI_RES_RATE_DEFAULT_HZ)

    at_default = count_residuals(ground, 2.0)  # 4 Hz: 8 of each name
    assert set(at_default) == FDI_NAMES and all(3 <= n <= 16 for n in at_default.values()), at_default
    fast = count_residuals(offboard, 1.0)
    assert set(fast) == FDI_NAMES and all(n >= 25 for n in fast.values()), fast

    assert set_param(ground, "FDI_RES_RATE", 20.0, M.MAV_PARAM_TYPE_REAL32).param_value == 20.0
    at_20 = count_residuals(ground, 1.0)
    assert set(at_20) == FDI_NAMES and all(10 <= n <= 30 for n in at_20.values()), at_20

    assert set_param(ground, "FDI_RES_RATE", 0.0, M.MAV_PARAM_TYPE_REAL32).param_value == 0.0
    assert count_residuals(ground, 1.0) == {}  # off: nothing after the PARAM_VALUE that said so
    still = count_residuals(offboard, 1.0)
    assert all(n >= 25 for n in still.values()) and set(still) == FDI_NAMES, still

    assert set_param(ground, "FDI_RES_RATE", 99.0, M.MAV_PARAM_TYPE_REAL32).param_value == 0.0  # out of range
    ground.close()
    offboard.close()


# ---------------------------------------------------------------------------------------------- MAVSDK

def test_mavsdk_ground_station_reads_version_and_setup_params(sitl):
    """MAVSDK as a ground station on the GCS port: AUTOPILOT_VERSION through its info plugin, the setup
    parameters and FDI_RES_RATE through its param plugin."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.info import InfoAsync
    from mavsdk.asyncio.plugins.param import ParamAsync

    async def flow() -> None:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{sitl.gcs_port}")
            system = await mavsdk.first_autopilot(timeout_s=30.0)
            assert system is not None
            info, param = InfoAsync(system), ParamAsync(system)
            version = await info.get_version()
            assert (version.flight_sw_major, version.flight_sw_minor) == (1, 15)
            everything = await param.get_all_params()
            ints = {p.name: p.value for p in everything.int_params}
            floats = {p.name: p.value for p in everything.float_params}
            assert len(ints) + len(floats) == len(PARAMS)
            assert ints["SYS_AUTOSTART"] == 6001 and ints["CA_ROTOR_COUNT"] == 6 and ints["CAL_GYRO0_ID"] != 0
            assert set(SETUP_PARAMS) <= set(ints) | set(floats)
            await param.set_param_float("FDI_RES_RATE", 10.0)
            assert await param.get_param_float("FDI_RES_RATE") == pytest.approx(10.0)

    asyncio.run(asyncio.wait_for(flow(), 90.0))
