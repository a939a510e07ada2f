"""The simulated autopilot's parameter protocol (PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET).

Parameters (PX4 names and types; integers travel bytewise in the float field, as PX4 sends them):
:data:`PARAMS`. Two kinds:

- the parameters the autopilot acts on (the first block of :data:`PARAMS`);
- :data:`SETUP_PARAMS`: what ground stations' setup pages read without checking that it exists
  (QGroundControl's PX4 Sensors, Airframe, Radio, Flight Modes, Power, Safety and Tuning pages, and
  the list PX4 itself keeps in ``mavlink_parameters.cpp`` of "parameters QGC can't tolerate not
  finding"), served with the values of an F550-class hexarotor (airframe 6001, hexa X, 6 rotors,
  4S 5000 mAh battery). The simulation does not model them: a ground station may set them within
  their range and reads back what it set, and the vehicle flies the same.

PARAM_SET answers as PX4 does: the value in force goes back to every peer (PARAM_VALUE), also when the
value is refused (out of range, or one of :data:`FIXED`: a STATUSTEXT says why); an unknown name is
answered with the STATUSTEXT ``[pm] unknown param: NAME`` and no PARAM_VALUE; ``_HASH_CHECK`` (QGC's
cache handshake) is ignored. PARAM_REQUEST_READ of an unknown name gets no answer, of an index out of
range the STATUSTEXT ``[pm] unknown param ID: N``.
"""

from __future__ import annotations

import math
import struct

from onboard.sim.autopilot.common import mavlink

REAL32, INT32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
#: the residual stream's default rate on ground-station links (Hz): PROTOCOL.md's budget for a 57600-baud radio
FDI_RES_RATE_DEFAULT_HZ = 4.0
#: name: (type, default, minimum, maximum, meaning)
PARAMS = {
    "MIS_TAKEOFF_ALT": (REAL32, 2.5, 0.5, 100.0, "take-off altitude above home, m"),
    "MPC_XY_CRUISE": (REAL32, 5.0, 0.1, 30.0, "mission speed without DO_CHANGE_SPEED, m/s"),
    "NAV_ACC_RAD": (REAL32, 1.0, 0.05, 50.0, "waypoint acceptance radius without item param2, m"),
    "RTL_RETURN_ALT": (REAL32, 10.0, 1.0, 150.0, "return altitude above home, m"),
    "MIS_DONE_ACT": (INT32, 0, 0, 2, "after a mission's last item (no landing, no return in it): 0 hold (as PX4), "
                                     "1 return, 2 land (this simulator's own parameter; ArduPilot: MIS_DONE_BEHAVE)"),
    "COM_OF_LOSS_T": (REAL32, 0.5, 0.05, 60.0, "offboard setpoint age that makes the vehicle hold, s"),
    "COM_FAIL_ACT_T": (REAL32, 5.0, 0.0, 60.0, "hold this long after a failsafe before its action, s"),
    "COM_OBL_RC_ACT": (INT32, 4, 3, 5, "action after an offboard loss and its hold: 3 return, 4 land, 5 hold"),
    "COM_DISARM_PRFLT": (REAL32, 10.0, 0.0, 60.0, "armed on the ground this long without take-off: disarm, s"),
    "MAV_SYS_ID": (INT32, 1, 1, 255, "MAVLink system id (fixed here)"),
    "MAV_TYPE": (INT32, mavlink.MAV_TYPE_HEXAROTOR, 0, 255, "MAVLink vehicle type"),
    "SYS_AUTOSTART": (INT32, 6001, 0, 9_999_999, "airframe (6001: generic hexarotor x)"),
    "SYS_FAILURE_EN": (INT32, 1, 0, 1, "1: MAV_CMD_INJECT_FAILURE is accepted"),
    "FDI_EN": (INT32, 1, 0, 1, "1: the FDI observer bank runs (reconfiguration on identification)"),
    # the geofence (onboard.sim.autopilot.geofence)
    "GF_ACTION": (INT32, 2, 0, 5, "geofence breach: 0 none, 1 warning, 2 hold, 3 return, 4 (termination, not "
                                  "simulated) land, 5 land"),
    "GF_PREDICT": (INT32, 0, 0, 1, "1: act on the point where the vehicle would stop, not where it is"),
    "GF_MAX_HOR_DIST": (REAL32, 0.0, 0.0, 10_000.0, "largest horizontal distance from home (0: no limit), m"),
    "GF_MAX_VER_DIST": (REAL32, 0.0, 0.0, 10_000.0, "largest height above home (0: no limit), m"),
    "FDI_RES_RATE": (REAL32, FDI_RES_RATE_DEFAULT_HZ, 0.0, 50.0,
                     "FDI residual stream (NAMED_VALUE_FLOAT FDI_R0..FDI_R6, FDI_THR) on ground-station links, Hz "
                     "(0: off; the offboard link keeps 50 Hz)"),
}

_NM = "served for ground stations, not modelled"
#: what QGroundControl's PX4 setup pages read without checking (PROTOCOL.md lists the QGC file of each group)
SETUP_PARAMS = {
    # Sensors (SensorsComponentSummary.qml, SensorsSetup.qml): a non-zero device id reads "calibrated"
    "CAL_ACC0_ID": (INT32, 1310988, 0, 2_147_483_647, "accelerometer 0 device id (non-zero: calibrated); " + _NM),
    "CAL_GYRO0_ID": (INT32, 1310988, 0, 2_147_483_647, "gyroscope 0 device id (non-zero: calibrated); " + _NM),
    "CAL_MAG0_ID": (INT32, 197388, 0, 2_147_483_647, "magnetometer 0 device id (non-zero: calibrated); " + _NM),
    "CAL_MAG0_ROT": (INT32, 0, -1, 40, "magnetometer 0 rotation (0: none, -1: internal); " + _NM),
    "CAL_MAG1_ID": (INT32, 0, 0, 2_147_483_647, "magnetometer 1 device id (0: none); " + _NM),
    "CAL_MAG1_ROT": (INT32, -1, -1, 40, "magnetometer 1 rotation; " + _NM),
    "CAL_MAG2_ID": (INT32, 0, 0, 2_147_483_647, "magnetometer 2 device id (0: none); " + _NM),
    "CAL_MAG2_ROT": (INT32, -1, -1, 40, "magnetometer 2 rotation; " + _NM),
    "CAL_MAG3_ID": (INT32, 0, 0, 2_147_483_647, "magnetometer 3 device id (0: none); " + _NM),
    "CAL_MAG3_ROT": (INT32, -1, -1, 40, "magnetometer 3 rotation; " + _NM),
    "CAL_MAG_SIDES": (INT32, 63, 34, 63, "sides of the magnetometer calibration (bitmask); " + _NM),
    "SENS_BOARD_ROT": (INT32, 0, 0, 40, "autopilot board rotation (0: none); " + _NM),
    "SENS_BOARD_X_OFF": (REAL32, 0.0, -90.0, 90.0, "board roll trim, deg; " + _NM),
    "SENS_BOARD_Y_OFF": (REAL32, 0.0, -90.0, 90.0, "board pitch trim, deg; " + _NM),
    "SENS_BOARD_Z_OFF": (REAL32, 0.0, -90.0, 90.0, "board yaw trim, deg; " + _NM),
    "SENS_DPRES_OFF": (REAL32, 0.0, -1000.0, 1000.0, "airspeed sensor offset (no airspeed sensor), Pa; " + _NM),
    "SYS_HAS_MAG": (INT32, 1, 0, 1, "1: a magnetometer is fitted; " + _NM),
    # Airframe (AirframeComponent.cc): SYS_AUTOSTART above; the geometry of the F550 hexa X
    "CA_AIRFRAME": (INT32, 0, 0, 0, "control allocation airframe (0: multirotor; fixed)"),
    "CA_ROTOR_COUNT": (INT32, 6, 6, 6, "rotors (6: hexa X; fixed)"),
    # Radio (PX4RadioComponent.cc): no RC receiver in the SITL, joystick/MAVLink input only
    "COM_RC_IN_MODE": (INT32, 1, 0, 4, "manual control input (1: MAVLink joystick only, no RC); " + _NM),
    "RC_MAP_ROLL": (INT32, 1, 0, 18, "RC channel of roll; " + _NM),
    "RC_MAP_PITCH": (INT32, 2, 0, 18, "RC channel of pitch; " + _NM),
    "RC_MAP_THROTTLE": (INT32, 3, 0, 18, "RC channel of throttle; " + _NM),
    "RC_MAP_YAW": (INT32, 4, 0, 18, "RC channel of yaw; " + _NM),
    "RC_MAP_AUX1": (INT32, 0, 0, 18, "RC channel of AUX1 (0: none); " + _NM),
    "RC_MAP_AUX2": (INT32, 0, 0, 18, "RC channel of AUX2 (0: none); " + _NM),
    # Flight modes (FlightModesComponentSummary.qml, PX4SimpleFlightModes.qml)
    "RC_MAP_FLTMODE": (INT32, 5, 0, 18, "RC channel of the mode switch; " + _NM),
    "COM_FLTMODE1": (INT32, 2, -1, 14, "mode switch slot 1 (2: Position); " + _NM),
    "COM_FLTMODE2": (INT32, 1, -1, 14, "mode switch slot 2 (1: Altitude); " + _NM),
    "COM_FLTMODE3": (INT32, 4, -1, 14, "mode switch slot 3 (4: Hold); " + _NM),
    "COM_FLTMODE4": (INT32, 3, -1, 14, "mode switch slot 4 (3: Mission); " + _NM),
    "COM_FLTMODE5": (INT32, 5, -1, 14, "mode switch slot 5 (5: Return); " + _NM),
    "COM_FLTMODE6": (INT32, 11, -1, 14, "mode switch slot 6 (11: Land); " + _NM),
    "RC_MAP_ARM_SW": (INT32, 0, 0, 18, "RC channel of the arm switch (0: none); " + _NM),
    "RC_MAP_KILL_SW": (INT32, 0, 0, 18, "RC channel of the kill switch (0: none); " + _NM),
    "RC_MAP_LOITER_SW": (INT32, 0, 0, 18, "RC channel of the hold switch (0: none); " + _NM),
    "RC_MAP_OFFB_SW": (INT32, 0, 0, 18, "RC channel of the offboard switch (0: none); " + _NM),
    "RC_MAP_RETURN_SW": (INT32, 0, 0, 18, "RC channel of the return switch (0: none); " + _NM),
    "RC_MAP_GEAR_SW": (INT32, 0, 0, 18, "RC channel of the landing-gear switch (0: none); " + _NM),
    "RC_ARMSWITCH_TH": (REAL32, 0.75, -1.0, 1.0, "arm switch threshold; " + _NM),
    "RC_KILLSWITCH_TH": (REAL32, 0.75, -1.0, 1.0, "kill switch threshold; " + _NM),
    "RC_LOITER_TH": (REAL32, 0.75, -1.0, 1.0, "hold switch threshold; " + _NM),
    "RC_OFFB_TH": (REAL32, 0.75, -1.0, 1.0, "offboard switch threshold; " + _NM),
    "RC_RETURN_TH": (REAL32, 0.75, -1.0, 1.0, "return switch threshold; " + _NM),
    "RC_GEAR_TH": (REAL32, 0.75, -1.0, 1.0, "landing-gear switch threshold; " + _NM),
    # Power (PowerComponentSummary.qml, BatteryParams.qml): a 4S 5000 mAh pack (SYS_STATUS reports 16.2 V)
    "BAT1_SOURCE": (INT32, 0, -1, 2, "battery 1 source (0: power module); " + _NM),
    "BAT1_N_CELLS": (INT32, 4, 1, 50, "battery 1 cells in series; " + _NM),
    "BAT1_V_CHARGED": (REAL32, 4.05, 0.0, 5.0, "battery 1 full cell voltage, V; " + _NM),
    "BAT1_V_EMPTY": (REAL32, 3.6, 0.0, 5.0, "battery 1 empty cell voltage, V; " + _NM),
    "BAT1_V_LOAD_DROP": (REAL32, 0.1, 0.0, 0.5, "battery 1 cell voltage drop under load, V; " + _NM),
    "BAT1_R_INTERNAL": (REAL32, 0.005, -1.0, 0.2, "battery 1 internal resistance per cell, Ohm; " + _NM),
    "BAT1_CAPACITY": (REAL32, 5000.0, -1.0, 100_000.0, "battery 1 capacity, mAh; " + _NM),
    "BAT1_V_DIV": (REAL32, 18.1, -1.0, 100.0, "power module voltage divider; " + _NM),
    "BAT1_A_PER_V": (REAL32, 36.367, -1.0, 1000.0, "power module current scale, A/V; " + _NM),
    "BAT_LOW_THR": (REAL32, 0.15, 0.12, 0.5, "low battery warning, fraction of capacity; " + _NM),
    "BAT_CRIT_THR": (REAL32, 0.07, 0.05, 0.25, "critical battery failsafe, fraction of capacity; " + _NM),
    "BAT_EMERGEN_THR": (REAL32, 0.05, 0.03, 0.1, "emergency battery, fraction of capacity; " + _NM),
    "UAVCAN_ENABLE": (INT32, 0, 0, 3, "DroneCAN (0: off); " + _NM),
    # Safety (SafetyComponentSummary.qml, SafetyComponent.qml); RTL_RETURN_ALT above
    "RTL_DESCEND_ALT": (REAL32, 5.0, 0.0, 150.0, "return: loiter altitude before landing, m; " + _NM),
    "RTL_LAND_DELAY": (REAL32, 0.0, -1.0, 300.0,
                       "return: wait before landing (0: land at once, as flown here), s; " + _NM),
    "COM_RC_LOSS_T": (REAL32, 0.5, 0.0, 35.0, "RC loss timeout, s; " + _NM),
    "COM_DL_LOSS_T": (INT32, 10, 5, 300, "data link loss timeout, s; " + _NM),
    "COM_LOW_BAT_ACT": (INT32, 0, 0, 3, "low battery action (0: warning); " + _NM),
    "NAV_RCL_ACT": (INT32, 2, 0, 6, "RC loss action (2: return); " + _NM),
    "NAV_DLL_ACT": (INT32, 0, 0, 6, "data link loss action (0: none); " + _NM),
    "COM_DISARM_LAND": (REAL32, 2.0, -1.0, 20.0, "disarm this long after landing, s; " + _NM),
    # Camera (PX4AutoPilotPlugin.cc shows the camera page when TRIG_MODE exists; PX4 always serves it)
    "TRIG_MODE": (INT32, 0, 0, 4, "camera trigger mode (0: off); " + _NM),
    # Tuning and flight behaviour (PX4TuningComponent, PX4FirmwarePlugin's speed limits)
    "MPC_XY_VEL_MAX": (REAL32, 12.0, 0.0, 20.0, "maximum horizontal speed, m/s; " + _NM),
    "MPC_Z_VEL_MAX_UP": (REAL32, 3.0, 0.5, 8.0, "maximum climb speed, m/s; " + _NM),
    "MPC_Z_VEL_MAX_DN": (REAL32, 1.5, 0.5, 4.0, "maximum descent speed, m/s; " + _NM),
    "MPC_ACC_HOR": (REAL32, 3.0, 2.0, 15.0, "horizontal acceleration in missions, m/s^2; " + _NM),
    "MPC_TILTMAX_AIR": (REAL32, 45.0, 20.0, 89.0, "maximum tilt, deg; " + _NM),
    "MPC_THR_HOVER": (REAL32, 0.47, 0.1, 0.8, "hover thrust (2.8 kg on 6 x 9.81 N), fraction; " + _NM),
    "MPC_LAND_SPEED": (REAL32, 0.7, 0.6, 1.5, "landing descent speed, m/s; " + _NM),
    "MC_ROLL_P": (REAL32, 6.5, 0.0, 12.0, "roll angle gain, 1/s; " + _NM),
    "MC_PITCH_P": (REAL32, 6.5, 0.0, 12.0, "pitch angle gain, 1/s; " + _NM),
    "MC_YAW_P": (REAL32, 2.8, 0.0, 5.0, "yaw angle gain, 1/s; " + _NM),
    "MC_ROLLRATE_P": (REAL32, 0.15, 0.01, 0.5, "roll rate gain; " + _NM),
    "MC_PITCHRATE_P": (REAL32, 0.15, 0.01, 0.6, "pitch rate gain; " + _NM),
    "MC_YAWRATE_P": (REAL32, 0.2, 0.0, 0.6, "yaw rate gain; " + _NM),
}
# the parameters the autopilot acts on win over a setup entry of the same name (geofence parameters, say)
for _name, _spec in SETUP_PARAMS.items():
    PARAMS.setdefault(_name, _spec)
#: what a ground station cannot change here, and why (the value in force is sent back)
FIXED = {"CA_AIRFRAME": "the airframe is a multirotor", "CA_ROTOR_COUNT": "the vehicle has 6 rotors",
         "FDI_EN": "the FDI bank is chosen at start (onboard sitl --no-fdi)"}
#: QGroundControl's parameter-cache handshake name (PX4 answers a PARAM_SET of it with nothing)
HASH_CHECK = "_HASH_CHECK"


def int_as_float(value: int) -> float:
    """An int32 parameter as PX4 sends it: its bits copied into the float field."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def float_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _text(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def check_param(name: str, value: float) -> str | None:
    """Why ``value`` cannot be the value of parameter ``name`` (None: it can); the one rule for a PARAM_SET."""
    kind, _, lo, hi, _ = PARAMS[name]
    if not (math.isfinite(value) and lo <= value <= hi and (kind != INT32 or float(value).is_integer())):
        return f"{name}: {value:g} refused (allowed {lo:g}..{hi:g})"
    return None


class ParameterProtocol:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the parameters in force (``params``), their
    protocol. :class:`~onboard.sim.autopilot.telemetry.TelemetryScheduler` provides ``_residual_rate_changed``."""

    def _init_params(self, fdi_enabled: bool) -> None:
        self.params = {name: spec[1] for name, spec in PARAMS.items()}
        self.params["FDI_EN"] = int(fdi_enabled)
        self._param_index = {name: i for i, name in enumerate(PARAMS)}

    def _param_message(self, name: str):
        kind = PARAMS[name][0]
        value = self.params[name]
        wire = int_as_float(value) if kind == INT32 else float(value)
        return mavlink.MAVLink_param_value_message(name.encode(), wire, kind, len(PARAMS), self._param_index[name])

    def _on_param_request_list(self, peer, msg) -> None:
        for name in PARAMS:
            self._send(self._param_message(name), peer)

    def _on_param_request_read(self, peer, msg) -> None:
        names = list(PARAMS)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send(self._param_message(names[msg.param_index]), peer)
            else:
                self.statustext(mavlink.MAV_SEVERITY_INFO, f"[pm] unknown param ID: {msg.param_index}")
            return
        name = _text(msg.param_id)
        if name in PARAMS:  # PX4 does not answer for a parameter it does not have
            self._send(self._param_message(name), peer)

    def _on_param_set(self, peer, msg) -> None:
        name = _text(msg.param_id)
        if name == HASH_CHECK:
            return
        if name not in PARAMS:
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"[pm] unknown param: {name}")
            return
        kind = PARAMS[name][0]
        if kind == INT32:
            value: float = float_as_int(msg.param_value) if msg.param_type == INT32 else msg.param_value
            if msg.param_type == INT32 and abs(value) > 1 << 24 and float(msg.param_value).is_integer():
                value = msg.param_value  # a ground station that sent the number, not its bits
        else:
            value = msg.param_value
        if name in FIXED and value != self.params[name]:
            why: str | None = f"{name}: fixed here ({FIXED[name]})"
        else:
            why = check_param(name, value)
        if why is None:
            self.params[name] = int(value) if kind == INT32 else float(value)
            if name == "FDI_RES_RATE":
                self._residual_rate_changed()
        else:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, why)
        self._send(self._param_message(name))  # every peer learns the value in force
