"""The simulated autopilot's parameter protocol (PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET).

Parameters (PX4 names; integers travel bytewise in the float field, as PX4 sends them):
:data:`PARAMS`.
"""

from __future__ import annotations

import math
import struct

from onboard.sim.autopilot.common import mavlink

REAL32, INT32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
#: name: (type, default, minimum, maximum, meaning)
PARAMS = {
    "MIS_TAKEOFF_ALT": (REAL32, 2.5, 0.5, 100.0, "take-off altitude above home, m"),
    "MPC_XY_CRUISE": (REAL32, 5.0, 0.1, 30.0, "mission speed without DO_CHANGE_SPEED, m/s"),
    "NAV_ACC_RAD": (REAL32, 1.0, 0.05, 50.0, "waypoint acceptance radius without item param2, m"),
    "RTL_RETURN_ALT": (REAL32, 10.0, 1.0, 150.0, "return altitude above home, m"),
    "COM_OF_LOSS_T": (REAL32, 0.5, 0.05, 60.0, "offboard setpoint age that makes the vehicle hold, s"),
    "COM_FAIL_ACT_T": (REAL32, 5.0, 0.0, 60.0, "hold this long after a failsafe before its action, s"),
    "COM_OBL_RC_ACT": (INT32, 4, 3, 5, "action after an offboard loss and its hold: 3 return, 4 land, 5 hold"),
    "COM_DISARM_PRFLT": (REAL32, 10.0, 0.0, 60.0, "armed on the ground this long without take-off: disarm, s"),
    "MAV_SYS_ID": (INT32, 1, 1, 255, "MAVLink system id (fixed here)"),
    "MAV_TYPE": (INT32, mavlink.MAV_TYPE_HEXAROTOR, 0, 255, "MAVLink vehicle type"),
    "SYS_AUTOSTART": (INT32, 6001, 0, 9_999_999, "airframe (6001: generic hexarotor x)"),
    "SYS_FAILURE_EN": (INT32, 1, 0, 1, "1: MAV_CMD_INJECT_FAILURE is accepted"),
    "FDI_EN": (INT32, 1, 0, 1, "1: the FDI observer bank runs (reconfiguration on identification)"),
}


def int_as_float(value: int) -> float:
    """An int32 parameter as PX4 sends it: its bits copied into the float field."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def float_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _text(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class ParameterProtocol:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the parameters in force (``params``), their
    protocol."""

    def _init_params(self, fdi_enabled: bool) -> None:
        self.params = {name: spec[1] for name, spec in PARAMS.items()}
        self.params["FDI_EN"] = int(fdi_enabled)

    def _param_message(self, name: str):
        kind = PARAMS[name][0]
        value = self.params[name]
        wire = int_as_float(value) if kind == INT32 else float(value)
        return mavlink.MAVLink_param_value_message(name.encode(), wire, kind, len(PARAMS), list(PARAMS).index(name))

    def _on_param_request_list(self, peer, msg) -> None:
        for name in PARAMS:
            self._send(self._param_message(name), peer)

    def _on_param_request_read(self, peer, msg) -> None:
        names = list(PARAMS)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send(self._param_message(names[msg.param_index]), peer)
            return
        name = _text(msg.param_id)
        if name in PARAMS:  # PX4 does not answer for a parameter it does not have
            self._send(self._param_message(name), peer)

    def _on_param_set(self, peer, msg) -> None:
        name = _text(msg.param_id)
        if name not in PARAMS:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"parameter {name} unknown")
            return
        kind, _, lo, hi, _ = PARAMS[name]
        if kind == INT32:
            value: float = float_as_int(msg.param_value) if msg.param_type == INT32 else msg.param_value
            if msg.param_type == INT32 and abs(value) > 1 << 24 and float(msg.param_value).is_integer():
                value = msg.param_value  # a ground station that sent the number, not its bits
        else:
            value = msg.param_value
        ok = math.isfinite(value) and lo <= value <= hi and (kind != INT32 or float(value).is_integer())
        if ok and name == "FDI_EN" and int(value) != int(self.bank is not None):
            ok = False  # the bank is chosen at start (onboard sitl --no-fdi)
        if ok:
            self.params[name] = int(value) if kind == INT32 else float(value)
        else:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"{name}: {value:g} refused (allowed {lo:g}..{hi:g})")
        self._send(self._param_message(name))  # every peer learns the value in force
