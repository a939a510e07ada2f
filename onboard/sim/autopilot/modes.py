"""The simulated autopilot's PX4 mode machine: modes, arming, the failsafes and offboard control.

Identity and modes
------------------
System 1, component 1 (MAV_COMP_ID_AUTOPILOT1); HEARTBEAT type MAV_TYPE_HEXAROTOR, autopilot
MAV_AUTOPILOT_PX4, PX4 custom modes ``custom_mode = main << 16 | sub << 24``
(:data:`MAIN_MODES`, :data:`AUTO_SUB_MODES`). DO_SET_MODE takes p1 with
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p2 the main mode, p3 the sub mode (SET_MODE too). POSCTL and
ALTCTL hold the position (no sticks); MANUAL, STABILIZED and ACRO are refused (no RC).

Offboard: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED (velocity or position) or
MAV_FRAME_BODY_NED (velocity, rotated by the heading), yaw rate honoured, a yaw angle not. The
OFFBOARD mode needs a setpoint younger than ``COM_OF_LOSS_T``; older than that in OFFBOARD, the
vehicle holds (AUTO.LOITER) as PX4 does, for ``COM_FAIL_ACT_T``, and then takes the offboard-loss
action ``COM_OBL_RC_ACT``: 4 land (the default here), 3 return to home, 5 keep holding.

Each tick, :meth:`ModeMachine._flight_logic` reports a crash, a take-off and a landing, disarms a
vehicle left armed on the ground (``COM_DISARM_PRFLT``) and holds when the offboard setpoints stop.
"""

from __future__ import annotations

import math
import time

import numpy as np

from onboard.flight.rotations import quat_to_euler
from onboard.msgs import FlightMode
from onboard.sim.autopilot.common import SYSTEM_ID, mavlink
from onboard.sim.autopilot.navigator import _Step

MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7}
AUTO_SUB_MODES = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
AUTO, OFFBOARD, POSCTL, ALTCTL = MAIN_MODES["AUTO"], MAIN_MODES["OFFBOARD"], MAIN_MODES["POSCTL"], MAIN_MODES["ALTCTL"]
TAKEOFF, LOITER, MISSION, RTL, LAND = (AUTO_SUB_MODES[k] for k in ("TAKEOFF", "LOITER", "MISSION", "RTL", "LAND"))

POS_IGNORE, VEL_IGNORE, ACC_IGNORE = 0b111, 0b111000, 0b111000000
YAW_RATE_IGNORE = 2048


class ModeMachine:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the PX4 mode, arming and the offboard setpoint."""

    def _init_modes(self) -> None:
        # flight state
        self.main_mode, self.sub_mode = AUTO, LOITER
        self.armed_idle = False  # armed on the ground, motors idling, before a take-off
        self._armed_at = 0.0
        self._was_armed = False
        self._was_airborne = False
        self._sp: tuple | None = None  # ("vel" | "pos", ned vector, yaw rate)
        self._sp_wall = -math.inf
        self.setpoints_received = 0
        self._crash_reported = False
        self._obl_action_at: float | None = None  # when the offboard-loss hold ends in its action (monotonic)

    # ------------------------------------------------------------------ the state the outside sees
    @property
    def armed(self) -> bool:
        return self.armed_idle or self.vehicle.mode != FlightMode.DISARMED

    @property
    def airborne(self) -> bool:
        return self.vehicle.airborne

    def _set_mode(self, main: int, sub: int = 0) -> None:
        if (main, sub) != (self.main_mode, self.sub_mode):
            self.main_mode, self.sub_mode = main, sub
            self._heartbeat_soon()  # MAVSDK waits 3 s for OFFBOARD

    def mode_name(self) -> str:
        main = next((k for k, v in MAIN_MODES.items() if v == self.main_mode), str(self.main_mode))
        if self.main_mode != AUTO:
            return main
        return "AUTO." + next((k for k, v in AUTO_SUB_MODES.items() if v == self.sub_mode), str(self.sub_mode))

    # ------------------------------------------------------------------ arming and the PX4 modes
    def _disarm(self, why: str) -> None:
        self.armed_idle = False
        self._steps = []
        if self.vehicle.mode != FlightMode.DISARMED:
            self.link.disarm(after_landing=not self.airborne)
        self._was_armed = False
        self.statustext(mavlink.MAV_SEVERITY_INFO, why)
        self._heartbeat_soon()

    def _takeoff_mode(self, alt: float) -> None:
        self._set_mode(AUTO, TAKEOFF)
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m above home")
        self._run_steps([_Step("takeoff", value=alt)], lambda: self._set_mode(AUTO, LOITER))

    def _land_mode(self, target_ne=None) -> None:
        self._set_mode(AUTO, LAND)
        self._run_steps([_Step("land", target=target_ne)], lambda: None)

    def _rtl_mode(self) -> None:
        self._set_mode(AUTO, RTL)
        self.statustext(mavlink.MAV_SEVERITY_INFO, "RTL: return to home")
        self._run_steps(self._rtl_steps(), lambda: None)

    def _rtl_steps(self) -> list[_Step]:
        st, _, _ = self._estimate()
        pos = np.array(st.pos_ned_m)
        up = -max(-pos[2], self.params["RTL_RETURN_ALT"])
        home = self._return_destination(pos[:2])  # home or the nearest rally point (onboard.sim.autopilot.geofence)
        return [_Step("goto", target=np.array([pos[0], pos[1], up]), value=1.0),
                _Step("goto", target=np.array([home[0], home[1], up]), value=1.0),
                _Step("land", target=home[:2].copy())]

    def _on_set_mode(self, peer, msg) -> None:
        if msg.target_system == SYSTEM_ID and msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._mode_result((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)

    def _mode_result(self, main: int, sub: int) -> int:
        """Switch to a PX4 mode: the MAV_RESULT."""
        if main == AUTO and sub in (LOITER, AUTO_SUB_MODES["READY"]) or main in (POSCTL, ALTCTL):
            self._steps = []
            if self.armed and self.airborne:
                self.link.hold()
            self._set_mode(main, LOITER if main == AUTO else 0)
            return mavlink.MAV_RESULT_ACCEPTED
        if main == AUTO and sub == MISSION:
            if not self.missions[0]:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Mission rejected: no mission uploaded")
                return mavlink.MAV_RESULT_DENIED
            self._set_mode(AUTO, MISSION)
            if self.armed:
                self._start_mission()
            return mavlink.MAV_RESULT_ACCEPTED
        if main == AUTO and sub == TAKEOFF:
            if not self.armed:
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self._takeoff_mode(self.params["MIS_TAKEOFF_ALT"])
            return mavlink.MAV_RESULT_ACCEPTED
        if main == AUTO and sub in (LAND, RTL):
            if not self.armed:
                self._set_mode(AUTO, sub)
            elif sub == LAND:
                self._land_mode()
            else:
                self._rtl_mode()
            return mavlink.MAV_RESULT_ACCEPTED
        if main == OFFBOARD:
            if self._sp is None or time.monotonic() - self._sp_wall > self.params["COM_OF_LOSS_T"]:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard denied: no setpoints")
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self._steps = []
            self._set_mode(OFFBOARD, 0)
            if self.armed:
                self._apply_setpoint()
            return mavlink.MAV_RESULT_ACCEPTED
        if main in MAIN_MODES.values():
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Mode denied: no manual control (RC) in the SITL")
            return mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_UNSUPPORTED

    # ------------------------------------------------------------------ offboard setpoints
    def _on_set_position_target_local_ned(self, peer, msg) -> None:
        mask = msg.type_mask
        yaw_rate = 0.0 if mask & YAW_RATE_IGNORE or not math.isfinite(msg.yaw_rate) else float(msg.yaw_rate)
        if mask & POS_IGNORE != POS_IGNORE:
            if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
                return
            sp = ("pos", np.nan_to_num(np.array([msg.x, msg.y, msg.z], dtype=float)), 0.0)
        elif mask & VEL_IGNORE != VEL_IGNORE:
            vel = np.nan_to_num(np.array([msg.vx, msg.vy, msg.vz], dtype=float))
            if msg.coordinate_frame == mavlink.MAV_FRAME_BODY_NED:
                st, _, _ = self._estimate()
                yaw = quat_to_euler(np.array(st.q_ned_frd))[2]
                c, s = math.cos(yaw), math.sin(yaw)
                vel[:2] = (c * vel[0] - s * vel[1], s * vel[0] + c * vel[1])
            elif msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
                return
            sp = ("vel", vel, yaw_rate)
        else:
            return  # acceleration or thrust only: not supported
        self._sp, self._sp_wall = sp, time.monotonic()
        self.setpoints_received += 1
        if self.main_mode == OFFBOARD and self.armed:
            self._apply_setpoint()

    def _apply_setpoint(self) -> None:
        kind, vec, yaw_rate = self._sp
        self.armed_idle = False
        if kind == "vel":
            self.link.set_velocity(vec, yaw_rate)
        else:
            self.link.goto(vec)

    # ------------------------------------------------------------------ each tick: failsafes, land detection
    def _offboard_loss_action(self, now: float) -> None:
        """After the hold of an offboard loss: land (COM_OBL_RC_ACT 4) or return (3); 5 keeps holding.
        Anything else that changed the mode in the meantime (an operator, the offboard program back) ends it."""
        due = self._obl_action_at
        if due is None:
            return
        if (self.main_mode, self.sub_mode) != (AUTO, LOITER) or not (self.armed and self.airborne):
            self._obl_action_at = None
            return
        if now < due:
            return
        self._obl_action_at = None
        action = int(self.params["COM_OBL_RC_ACT"])
        if action == 4:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Failsafe: offboard still lost, landing")
            self._land_mode()
        elif action == 3:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Failsafe: offboard still lost, returning")
            self._rtl_mode()

    def _flight_logic(self) -> None:
        st, _, _ = self._estimate()
        now = time.monotonic()
        if self.world.crashed and not self._crash_reported:
            self._crash_reported = True
            self.statustext(mavlink.MAV_SEVERITY_EMERGENCY, f"Crash: {self.world.crashed}")
        if self.airborne and not self._was_airborne:
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Takeoff detected")
        self._was_airborne = self.airborne
        armed = self.armed
        if self._was_armed and not armed:  # the flight computer's land detector disarmed
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Landing detected, disarmed")
            self._heartbeat_soon()
        self._was_armed = armed
        if self.armed_idle and st.t_s - self._armed_at > self.params["COM_DISARM_PRFLT"] > 0:
            self._disarm("Disarmed by auto preflight disarming")
        if self.main_mode == OFFBOARD and now - self._sp_wall > self.params["COM_OF_LOSS_T"]:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Failsafe: offboard setpoints lost, holding")
            if self.armed and self.airborne:
                self.link.hold()
                # PX4 holds for COM_FAIL_ACT_T, then takes the offboard-loss action (COM_OBL_RC_ACT)
                self._obl_action_at = now + self.params["COM_FAIL_ACT_T"]
            self._set_mode(AUTO, LOITER)
        self._offboard_loss_action(now)
