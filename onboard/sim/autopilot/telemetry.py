"""The simulated autopilot's telemetry scheduler: the streams, their rates, one-shot messages and STATUSTEXT.

Telemetry (default rates, changed by SET_MESSAGE_INTERVAL up to the 50 Hz loop): HEARTBEAT 1 Hz,
SYS_STATUS 2 Hz, ATTITUDE, ATTITUDE_QUATERNION, HIGHRES_IMU and LOCAL_POSITION_NED 50 Hz,
GLOBAL_POSITION_INT 25 Hz, POSITION_TARGET_LOCAL_NED 10 Hz (the offboard setpoint in force, else the
position target), GPS_RAW_INT and VFR_HUD 5 Hz, EXTENDED_SYS_STATE 2 Hz, MISSION_CURRENT 1 Hz,
HOME_POSITION 0.5 Hz. Positions are the flight computer's estimates; times are the
vehicle clock. STATUSTEXT reports arming, take-off and landing, failsafes, injected faults and
the FDI events (detection, withdrawal, identification: CRITICAL; reconfiguration: WARNING),
split into MAVLink 2 chunks beyond 50 characters.
"""

from __future__ import annotations

import math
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
#: the telemetry streams: message id -> default rate (Hz)
DEFAULT_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 25.0, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 5.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 50.0, mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
}
#: the simulated Earth field (gauss, NED): 0.5 G pointing north, 60 deg down
MAG_FIELD_NED_G = 0.5 * np.array([math.cos(math.radians(60.0)), 0.0, math.sin(math.radians(60.0))])


def _magnetometer_frd(q_ned_frd) -> tuple[float, float, float]:
    """What a magnetometer (gauss, FRD) reads of :data:`MAG_FIELD_NED_G` at this attitude."""
    return tuple(float(x) for x in quat_to_dcm(np.array(q_ned_frd)).T @ MAG_FIELD_NED_G)


class TelemetryScheduler:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: what is sent when, and how it is built."""

    def _init_telemetry(self) -> None:
        self._intervals_s = {mid: 1.0 / hz for mid, hz in DEFAULT_RATES_HZ.items()}
        self._next_due = {mid: 0.0 for mid in DEFAULT_RATES_HZ}
        self._statustext_id = 0
        self.events: list[tuple[float, str, str]] = []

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
        self._next_due[mavlink.MAVLINK_MSG_ID_HEARTBEAT] = 0.0

    # ------------------------------------------------------------------ telemetry
    def _telemetry(self) -> None:
        now = time.monotonic()
        due = []
        for mid, iv in self._intervals_s.items():
            if math.isinf(iv) or now + 0.25 / LOOP_RATE_HZ < self._next_due[mid]:
                continue
            nxt = self._next_due[mid] + iv
            self._next_due[mid] = nxt if nxt > now - iv else now + iv
            due.append(mid)
        if not due:
            return
        snap = self._estimate()
        for mid in due:
            for msg in self._stream_messages(mid, snap):
                self._send(msg)

    def _one_shot(self, mid: int):
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version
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
