"""The simulated autopilot's telemetry scheduler: the streams, their rates, one-shot messages and STATUSTEXT.

Telemetry goes out per peer, at the rates of the peer's profile, as PX4 runs one MAVLink instance
per link in a mode of its own (``mavlink start -m onboard`` for the offboard API, the default
"normal" mode for a ground station):

- ``onboard`` (the offboard API port, 14540; :data:`DEFAULT_RATES_HZ`): HEARTBEAT 1 Hz, SYS_STATUS
  2 Hz, ATTITUDE, ATTITUDE_QUATERNION, HIGHRES_IMU and LOCAL_POSITION_NED 50 Hz, GLOBAL_POSITION_INT
  25 Hz, POSITION_TARGET_LOCAL_NED 10 Hz (the offboard setpoint in force, else the position target),
  GPS_RAW_INT and VFR_HUD 5 Hz, EXTENDED_SYS_STATE 2 Hz, MISSION_CURRENT 1 Hz, HOME_POSITION 0.5 Hz,
  the FDI residuals (NAMED_VALUE_FLOAT) 50 Hz;
- ``normal`` (the GCS port, 14550, and any other peer that sends to the SITL; :data:`RADIO_RATES_HZ`):
  PX4's normal-mode rates, sized for a 57600-baud telemetry radio (PROTOCOL.md gives the budget):
  ATTITUDE 15 Hz, ATTITUDE_QUATERNION 10 Hz, GLOBAL_POSITION_INT 5 Hz, VFR_HUD 4 Hz, the others 1 Hz
  or less, no HIGHRES_IMU, and the residuals at the ``FDI_RES_RATE`` parameter (4 Hz by default).

SET_MESSAGE_INTERVAL changes a stream of the peer that sends it (up to the 50 Hz loop; 0: the
profile's rate, -1: off), GET_MESSAGE_INTERVAL reads it. Positions are the flight computer's
estimates; times are the vehicle clock. STATUSTEXT (to every peer) reports arming, take-off and
landing, failsafes, injected faults and the FDI events (detection, withdrawal, identification:
CRITICAL; reconfiguration: WARNING), split into MAVLink 2 chunks beyond 50 characters.

One-shot messages (MAV_CMD_REQUEST_MESSAGE): AUTOPILOT_VERSION, PROTOCOL_VERSION (MAVLink 2; the
message is defined here, :class:`ProtocolVersionMessage`, as pymavlink's common dialect has dropped
it while QGroundControl still asks for it), HOME_POSITION and every stream but the residuals.
"""

from __future__ import annotations

import math
import struct
import time

import numpy as np

from onboard.flight.rotations import quat_to_dcm, quat_to_euler
from onboard.mission import local_to_global
from onboard.msgs import FlightMode
from onboard.sim.autopilot.common import LOOP_RATE_HZ, SYSTEM_ID, mavlink
from onboard.sim.autopilot.modes import (ACC_IGNORE, AUTO, OFFBOARD, POS_IGNORE, VEL_IGNORE,
                                         YAW_RATE_IGNORE)

FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reported as PX4 1.15.0 release
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS
           | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
#: the telemetry streams of the ``onboard`` profile (the offboard API link): message id -> rate (Hz)
DEFAULT_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 25.0, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 5.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 50.0, mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
}
_M = mavlink
#: the telemetry streams of the ``normal`` profile (ground stations; PX4's normal mode): message id -> rate (Hz);
#: 0: not streamed (SET_MESSAGE_INTERVAL starts it); the residuals' rate is the FDI_RES_RATE parameter
RADIO_RATES_HZ = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, _M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    _M.MAVLINK_MSG_ID_ATTITUDE: 15.0, _M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    _M.MAVLINK_MSG_ID_HIGHRES_IMU: 0.0, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0, _M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    _M.MAVLINK_MSG_ID_VFR_HUD: 4.0, _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    _M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, _M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 0.0, _M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.0,
}
#: a peer's profile -> its stream rates
PROFILES = {"onboard": DEFAULT_RATES_HZ, "normal": RADIO_RATES_HZ}
RESIDUALS = _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
#: MAVLink's PROTOCOL_VERSION message id; this autopilot speaks MAVLink 2 only (version 200, min 100, max 200)
PROTOCOL_VERSION_ID = 300


class ProtocolVersionMessage(mavlink.MAVLink_message):
    """PROTOCOL_VERSION (#300): version, min_version, max_version (MAVLink version * 100), spec_version_hash and
    library_version_hash (8 bytes each); CRC extra 217, as MAVLink's common.xml defined it."""

    id = PROTOCOL_VERSION_ID
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = list(fieldnames)
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(self, version, min_version, max_version, spec_version_hash, library_version_hash):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash, self.library_version_hash = list(spec_version_hash), list(library_version_hash)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version, *self.spec_version_hash,
                                     *self.library_version_hash)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


# decoded in this process too (pymavlink peers, the tests), where the dialect has no such message
mavlink.mavlink_map.setdefault(PROTOCOL_VERSION_ID, ProtocolVersionMessage)

#: the simulated Earth field (gauss, NED): 0.5 G pointing north, 60 deg down
MAG_FIELD_NED_G = 0.5 * np.array([math.cos(math.radians(60.0)), 0.0, math.sin(math.radians(60.0))])


def _magnetometer_frd(q_ned_frd) -> tuple[float, float, float]:
    """What a magnetometer (gauss, FRD) reads of :data:`MAG_FIELD_NED_G` at this attitude."""
    return tuple(float(x) for x in quat_to_dcm(np.array(q_ned_frd)).T @ MAG_FIELD_NED_G)


class TelemetryScheduler:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: what is sent when, and how it is built."""

    def _init_telemetry(self) -> None:
        self._statustext_id = 0
        self.events: list[tuple[float, str, str]] = []
        for peer in self._peers.values():
            self._init_peer_streams(peer)

    def _init_peer_streams(self, peer) -> None:
        """A new peer's streams at its profile's rates."""
        peer.intervals = {mid: self._profile_interval(peer, mid) for mid in DEFAULT_RATES_HZ}
        peer.next_due = {mid: 0.0 for mid in DEFAULT_RATES_HZ}

    def _profile_interval(self, peer, mid: int) -> float:
        """The interval (s, inf: off) of stream ``mid`` in ``peer``'s profile (the residuals: FDI_RES_RATE there)."""
        hz = PROFILES[peer.profile][mid]
        if mid == RESIDUALS and peer.profile == "normal":
            hz = float(self.params["FDI_RES_RATE"])
        return 1.0 / hz if hz > 0 else math.inf

    def _residual_rate_changed(self) -> None:
        """FDI_RES_RATE was set: the ground-station links stream the residuals at the new rate."""
        for peer in self._peers.values():
            if peer.profile == "normal":
                peer.intervals[RESIDUALS] = self._profile_interval(peer, RESIDUALS)

    def statustext(self, severity: int, text: str) -> None:
        """A STATUSTEXT to every peer, in 50-character chunks (MAVLink 2 ``id`` / ``chunk_seq``) when longer."""
        self.events.append((self.vehicle.t_s, mavlink.enums["MAV_SEVERITY"][severity].name, text))
        data = text.encode("utf-8", "replace")
        if len(data) <= 50:
            self._send(mavlink.MAVLink_statustext_message(severity, data, 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")  # a chunk shorter than 50 ends the text
        for k, chunk in enumerate(chunks):
            self._send(mavlink.MAVLink_statustext_message(severity, chunk, self._statustext_id, k))

    def _heartbeat_soon(self) -> None:
        """A HEARTBEAT on the next tick (after the command's ack) to show a new mode or arming state."""
        for peer in self._peers.values():
            peer.next_due[mavlink.MAVLINK_MSG_ID_HEARTBEAT] = 0.0

    # ------------------------------------------------------------------ telemetry
    def _telemetry(self) -> None:
        """Send each live peer the streams due for it; a message is built once per tick for all peers."""
        now = time.monotonic()
        built: dict[int, list] = {}
        snap = None
        for peer in self._live_peers(now):
            for mid, iv in peer.intervals.items():
                if math.isinf(iv) or now + 0.25 / LOOP_RATE_HZ < peer.next_due[mid]:
                    continue
                nxt = peer.next_due[mid] + iv
                peer.next_due[mid] = nxt if nxt > now - iv else now + iv
                if mid not in built:
                    snap = snap or self._estimate()
                    built[mid] = self._stream_messages(mid, snap)
                for msg in built[mid]:
                    self._send(msg, peer)

    def _one_shot(self, mid: int):
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version
        if mid == PROTOCOL_VERSION_ID:
            return self._protocol_version
        if mid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position
        if mid in DEFAULT_RATES_HZ and mid != mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            return lambda: self._stream_messages(mid, self._estimate())[0]
        return None

    def _stream_messages(self, mid: int, snap) -> list:
        st, imu, collective = snap
        t_ms = int(st.t_s * 1000.0)
        pos, vel = st.pos_ned_m, st.vel_ned_m_s
        roll, pitch, yaw = quat_to_euler(np.array(st.q_ned_frd))
        w = st.omega_frd_rad_s
        M = mavlink
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return [self._heartbeat()]
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return [M.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0)]
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            return [M.MAVLink_attitude_message(t_ms, roll, pitch, yaw, *w)]
        if mid == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return [M.MAVLink_attitude_quaternion_message(t_ms, *st.q_ned_frd, *w, [0.0] * 4)]
        if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return [M.MAVLink_local_position_ned_message(t_ms, *pos, *vel)]
        if mid == M.MAVLINK_MSG_ID_HIGHRES_IMU:
            alt_amsl = self.origin.alt_amsl_m - pos[2]
            pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt_amsl) ** 5.25588
            mag = _magnetometer_frd(st.q_ned_frd)
            return [M.MAVLink_highres_imu_message(int(st.t_s * 1e6), *imu[3:], *imu[:3], *mag, pressure_hpa, 0.0,
                                                  alt_amsl, 25.0, 0x1FFF, 0)]
        lat, lon = local_to_global(pos[0], pos[1], self.origin)
        alt_mm = int(round((self.origin.alt_amsl_m - pos[2]) * 1000))
        hdg = math.degrees(yaw) % 360.0
        if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            rel_mm = int(round((-pos[2] + self.home_ned_m[2]) * 1000))
            return [M.MAVLink_global_position_int_message(t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm,
                                                          rel_mm, *(int(round(v * 100)) for v in vel),
                                                          int(round(hdg * 100)) % 36000)]
        ground_speed = math.hypot(vel[0], vel[1])
        if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            cog = int(round(math.degrees(math.atan2(vel[1], vel[0])) % 360.0 * 100)) % 36000
            return [M.MAVLink_gps_raw_int_message(int(st.t_s * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                                  int(round(lon * 1e7)), alt_mm, 80, 120, int(ground_speed * 100),
                                                  cog, 14)]
        if mid == M.MAVLINK_MSG_ID_VFR_HUD:
            hover = self.vehicle.K.mass_kg * self.vehicle.K.gravity_m_s2
            throttle = int(min(100.0, max(0.0, 50.0 * collective / hover))) if self.armed else 0
            return [M.MAVLink_vfr_hud_message(ground_speed, ground_speed, int(hdg) % 360, throttle,
                                              self.origin.alt_amsl_m - pos[2], -vel[2])]
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return [M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, self._landed_state(st))]
        if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return [self._mission_current()]
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return [self._home_position()]
        if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            return [self._position_target(t_ms)]
        if mid == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            return self._fdi_residuals(t_ms)
        return []

    def _heartbeat(self):
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.main_mode in (AUTO, OFFBOARD):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.world.crashed:
            status = mavlink.MAV_STATE_EMERGENCY
        elif self._fdi_unhandled():
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        custom = (self.main_mode << 16) | (self.sub_mode << 24)
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_AUTOPILOT_PX4, base, custom,
                                                 status, 3)

    def _position_target(self, t_ms: int):
        """The target in force: the offboard setpoint in OFFBOARD, else the flight computer's position target."""
        frame = mavlink.MAV_FRAME_LOCAL_NED
        if self.main_mode == OFFBOARD and self._sp is not None and self._sp[0] == "vel":
            mask = POS_IGNORE | ACC_IGNORE | 1024
            return mavlink.MAVLink_position_target_local_ned_message(t_ms, frame, mask, 0, 0, 0, *self._sp[1], 0, 0, 0,
                                                                     0, self._sp[2])
        with self.world.lock:
            pos = self.vehicle.sp.pos_ned_m.tolist()
        mask = VEL_IGNORE | ACC_IGNORE | 1024 | YAW_RATE_IGNORE
        return mavlink.MAVLink_position_target_local_ned_message(t_ms, frame, mask, *pos, 0, 0, 0, 0, 0, 0, 0, 0)

    def _landed_state(self, st) -> int:
        M = mavlink
        if self.vehicle.mode == FlightMode.TAKEOFF:
            return M.MAV_LANDED_STATE_TAKEOFF if self.armed else M.MAV_LANDED_STATE_ON_GROUND
        if not self.airborne:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.vehicle.mode == FlightMode.LAND:
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def _home_position(self):
        h = self.home
        return mavlink.MAVLink_home_position_message(
            int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), int(round(h.alt_amsl_m * 1000)),
            *(float(x) for x in self.home_ned_m), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.vehicle.t_s * 1e6))

    def _autopilot_version(self):
        uid = 0x5F1700000000 + SYSTEM_ID
        return mavlink.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, uid)

    @staticmethod
    def _protocol_version():
        """MAVLink 2 only: version 200, from 100 (a MAVLink 1 frame is parsed) to 200; no hashes."""
        return ProtocolVersionMessage(200, 100, 200, [0] * 8, [0] * 8)
