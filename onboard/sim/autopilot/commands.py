"""The simulated autopilot's command handlers: COMMAND_LONG and COMMAND_INT.

Commands (COMMAND_LONG and COMMAND_INT; the ack comes from component 1 at once, targeted at the
sender): COMPONENT_ARM_DISARM (disarm in the air only with the force code 21196), NAV_TAKEOFF
(p7 is an altitude above sea level as for PX4; NaN: the ``MIS_TAKEOFF_ALT`` parameter),
NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_UNLIM (hold), DO_SET_MODE, MISSION_START,
DO_SET_MISSION_CURRENT, DO_CHANGE_SPEED, DO_REPOSITION, DO_SET_HOME, SET_MESSAGE_INTERVAL and
GET_MESSAGE_INTERVAL (of the sender's link), REQUEST_MESSAGE (AUTOPILOT_VERSION, PROTOCOL_VERSION,
HOME_POSITION, the streams; any other message: UNSUPPORTED), REQUEST_AUTOPILOT_CAPABILITIES,
REQUEST_PROTOCOL_VERSION (519: MAVLink 2), GET_HOME_POSITION (410) and INJECT_FAILURE
(unit SYSTEM_MOTOR 101; type OFF 1 = total loss of motor ``instance`` 1..6, OK 0 = recovery,
instance 0 = all motors for OK only; refused with DENIED while ``SYS_FAILURE_EN`` is 0 and
UNSUPPORTED for other units or types) and MAV_CMD_RECONFIGURE (31010, MAV_CMD_USER_1: p1 failed
rotor, p2 tilted rotor, 0 = none, p3 tilt in rad; switches the allocation, idempotent). Others: UNSUPPORTED.

A handler (``_cmd_*``, in :data:`_COMMANDS` by command id) returns the MAV_RESULT and what to do after
the ack is sent (or None).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.commands import ClearFault, CommandError, InjectFault
from onboard.links.mavsdk_link import MAV_CMD_RECONFIGURE  # MAV_CMD_USER_1 from the companion: switch the allocation
from onboard.flight.geometry import N_ROTORS, FailureState
from onboard.mission import Home, MissionError, local_to_global
from onboard.sim.autopilot.common import GLOBAL_FRAMES, LOOP_RATE_HZ, mavlink
from onboard.sim.autopilot.modes import AUTO, LOITER, MISSION, OFFBOARD
from onboard.sim.autopilot.navigator import _Step
from onboard.sim.autopilot.telemetry import DEFAULT_RATES_HZ
from onboard.sim.autopilot.transport import _Peer

FORCE_DISARM = 21196  # COMPONENT_ARM_DISARM p2: disarm in the air


class CommandHandlers:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: COMMAND_LONG / COMMAND_INT, acked at once."""

    def _on_command_long(self, peer, msg) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(peer, msg, msg.command, p, mavlink.MAV_FRAME_GLOBAL)

    def _on_command_int(self, peer, msg) -> None:
        glob = msg.frame in GLOBAL_FRAMES
        p = [msg.param1, msg.param2, msg.param3, msg.param4,
             msg.x / 1e7 if glob else float(msg.x), msg.y / 1e7 if glob else float(msg.y), msg.z]
        self._command(peer, msg, msg.command, p, msg.frame)

    def _command(self, peer, msg, command: int, p: list[float], frame: int) -> None:
        handler = _COMMANDS.get(command)
        if handler is None:
            result = mavlink.MAV_RESULT_UNSUPPORTED
            after = None
        else:
            try:
                result, after = handler(self, peer, msg, p, frame)
            except MissionError as exc:  # a position the vehicle cannot fly to (too far from home, not a number)
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Command {command} denied: {exc}")
                result, after = mavlink.MAV_RESULT_DENIED, None
        self._ack(peer, msg, command, result)
        if after is not None:
            after()

    def _ack(self, peer: _Peer, msg, command: int, result: int) -> None:
        self._send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), peer)

    # ------------------------------------------------------------------ arming, flight modes
    def _cmd_arm(self, peer, msg, p, frame):
        if p[0] == 1.0:
            if self.armed:
                return mavlink.MAV_RESULT_ACCEPTED, None
            if self.world.crashed:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: the vehicle has crashed")
                return mavlink.MAV_RESULT_DENIED, None
            self.armed_idle = True
            self._armed_at = self.vehicle.t_s
            self._was_armed = True
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Armed by external command")
            self._heartbeat_soon()
            if self.main_mode == AUTO and self.sub_mode == MISSION:
                self._start_mission()
            elif self.main_mode == OFFBOARD and self._sp is not None:
                self._apply_setpoint()
            return mavlink.MAV_RESULT_ACCEPTED, None
        if p[0] == 0.0:
            if not self.armed:
                return mavlink.MAV_RESULT_ACCEPTED, None
            if self.airborne and p[1] != FORCE_DISARM:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
                return mavlink.MAV_RESULT_DENIED, None
            self._disarm("Disarmed by external command")
            return mavlink.MAV_RESULT_ACCEPTED, None
        return mavlink.MAV_RESULT_DENIED, None

    def _cmd_takeoff(self, peer, msg, p, frame):
        if not self.armed:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, None
        alt = self.params["MIS_TAKEOFF_ALT"]
        if math.isfinite(p[6]):
            alt = self._alt_above_home(frame, p[6])
            if alt < 0.5:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                f"Takeoff denied: altitude {p[6]:g} m is not 0.5 m above home (p7 is AMSL)")
                return mavlink.MAV_RESULT_DENIED, None
        self._takeoff_mode(alt)
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_land(self, peer, msg, p, frame):
        if not self.armed:
            return mavlink.MAV_RESULT_DENIED, None
        target = None
        if math.isfinite(p[4]) and math.isfinite(p[5]) and (p[4], p[5]) != (0.0, 0.0):
            target = self._global_ne(p[4], p[5])
        self._land_mode(target)
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_rtl(self, peer, msg, p, frame):
        if not self.armed:
            return mavlink.MAV_RESULT_DENIED, None
        self._rtl_mode()
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_loiter(self, peer, msg, p, frame):
        return self._mode_result(AUTO, LOITER), None

    def _cmd_set_mode(self, peer, msg, p, frame):
        if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED, None
        main = int(p[1])
        sub = int(p[2]) if math.isfinite(p[2]) else 0
        return self._mode_result(main, sub), None

    # ------------------------------------------------------------------ missions, navigation, home
    def _cmd_mission_start(self, peer, msg, p, frame):
        if not self.missions[0]:
            return mavlink.MAV_RESULT_DENIED, None
        first = int(p[0]) if math.isfinite(p[0]) and 0 <= p[0] < len(self.missions[0]) else None
        if first is not None:
            self.current_seq = first
        return self._mode_result(AUTO, MISSION), None

    def _cmd_set_current(self, peer, msg, p, frame):
        return (mavlink.MAV_RESULT_ACCEPTED if self._set_current(int(p[0]) if math.isfinite(p[0]) else -1)
                else mavlink.MAV_RESULT_DENIED), None

    def _cmd_change_speed(self, peer, msg, p, frame):
        if not (math.isfinite(p[1]) and (p[1] > 0 or p[1] == -2.0)):
            return mavlink.MAV_RESULT_DENIED, None
        self._speed_m_s = None if p[1] == -2.0 else float(p[1])
        for s in self._steps:
            if s.kind == "goto" and s.started:
                s.started = False  # re-commanded at the new speed on the next tick
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_reposition(self, peer, msg, p, frame):
        if not self.armed or not self.airborne:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, None
        st, _, _ = self._estimate()
        pos = np.array(st.pos_ned_m)
        if math.isfinite(p[4]) and math.isfinite(p[5]):
            pos[:2] = self._global_ne(p[4], p[5])
        if math.isfinite(p[6]):
            pos[2] = -self._alt_above_home(frame, p[6])
        speed = float(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        self._set_mode(AUTO, LOITER)
        self._run_steps([_Step("goto", target=pos, value=0.5, speed_m_s=speed)], lambda: None)
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_set_home(self, peer, msg, p, frame):
        st, _, _ = self._estimate()
        if p[0] == 1.0:
            pos = np.array(st.pos_ned_m)
        elif all(math.isfinite(x) for x in p[4:7]):
            pos = np.array([*self._global_ne(p[4], p[5]), -self._alt_above_home(mavlink.MAV_FRAME_GLOBAL, p[6])])
        else:
            return mavlink.MAV_RESULT_DENIED, None
        lat, lon = local_to_global(pos[0], pos[1], self.origin)
        self.home, self.home_ned_m = Home(lat, lon, self.origin.alt_amsl_m - pos[2]), pos
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(self._home_position())

    # ------------------------------------------------------------------ telemetry requests
    def _cmd_set_interval(self, peer, msg, p, frame):
        """The interval of one stream on the sender's link: us > 0, 0 (its profile's rate) or -1 (off)."""
        mid = int(p[0]) if math.isfinite(p[0]) else -1
        if mid not in DEFAULT_RATES_HZ or not math.isfinite(p[1]):
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        us = p[1]
        if us == 0:
            peer.intervals[mid] = self._profile_interval(peer, mid)
        elif us < 0:
            peer.intervals[mid] = math.inf
        else:
            peer.intervals[mid] = max(us * 1e-6, 1.0 / LOOP_RATE_HZ)
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_get_interval(self, peer, msg, p, frame):
        mid = int(p[0]) if math.isfinite(p[0]) else -1
        if mid not in DEFAULT_RATES_HZ:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        iv = peer.intervals[mid]
        us = -1 if math.isinf(iv) else int(round(iv * 1e6))
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(mavlink.MAVLink_message_interval_message(mid, us), peer)

    def _cmd_request_message(self, peer, msg, p, frame):
        mid = int(p[0]) if math.isfinite(p[0]) else -1
        make = self._one_shot(mid)
        if make is None:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(make(), peer)

    def _cmd_capabilities(self, peer, msg, p, frame):
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(self._autopilot_version(), peer)

    def _cmd_protocol_version(self, peer, msg, p, frame):
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(self._protocol_version(), peer)

    def _cmd_get_home(self, peer, msg, p, frame):
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self._send(self._home_position(), peer)

    # ------------------------------------------------------------------ faults and the allocation
    def _cmd_inject_failure(self, peer, msg, p, frame):
        if self.params["SYS_FAILURE_EN"] != 1:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Failure injection disabled (SYS_FAILURE_EN 0)")
            return mavlink.MAV_RESULT_DENIED, None
        unit, kind = int(p[0]), int(p[1])
        instance = int(p[2]) if math.isfinite(p[2]) else 0
        if unit != mavlink.FAILURE_UNIT_SYSTEM_MOTOR or kind not in (mavlink.FAILURE_TYPE_OK, mavlink.FAILURE_TYPE_OFF):
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        try:  # the one rule for a rotor number (onboard.commands); 0 clears every motor
            cmd = (InjectFault(instance) if kind == mavlink.FAILURE_TYPE_OFF
                   else ClearFault(None if instance == 0 else instance))
        except CommandError:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Failure injection: motor {instance} refused "
                            f"(one motor 1..{N_ROTORS} at a time)")
            return mavlink.MAV_RESULT_DENIED, None
        if isinstance(cmd, InjectFault):
            ev = self.link.inject_fault(cmd)
            self.injected.append(ev)
            text = f"Failure injected: motor {instance} off (total loss)"
        else:
            ev = self.link.clear_fault(cmd)
            text = "Failure cleared: all motors" if not instance else f"Failure cleared: motor {instance}"
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self.statustext(mavlink.MAV_SEVERITY_WARNING, text)

    def _cmd_reconfigure(self, peer, msg, p, frame):
        """MAV_CMD_RECONFIGURE (31010): p1 failed rotor, p2 tilted rotor (0: none), p3 tilt (rad). Idempotent."""
        failed, tilted = (int(v) if math.isfinite(v) else 0 for v in p[:2])
        tilt = float(p[2]) if math.isfinite(p[2]) else 0.0
        if not (0 <= failed <= N_ROTORS and 0 <= tilted <= N_ROTORS):
            return mavlink.MAV_RESULT_DENIED, None
        state = FailureState(failed or None, tilted or None, tilt if tilted else 0.0)
        with self.world.lock:
            current = self.vehicle.failure_state
        if (current.failed_rotor, current.tilted_rotor) == (state.failed_rotor, state.tilted_rotor) \
                and abs(current.tilt_rad - state.tilt_rad) < 1e-6:
            return mavlink.MAV_RESULT_ACCEPTED, None  # already in force (e.g. by the SITL's own FDI)
        self.link.reconfigure(state)
        text = (f"allocation switched to rotor {failed} failed (commanded)" if failed
                else "allocation switched to nominal (commanded)")
        return mavlink.MAV_RESULT_ACCEPTED, lambda: self.statustext(mavlink.MAV_SEVERITY_WARNING, text)


_COMMANDS = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: CommandHandlers._cmd_arm,
    mavlink.MAV_CMD_NAV_TAKEOFF: CommandHandlers._cmd_takeoff,
    mavlink.MAV_CMD_NAV_LAND: CommandHandlers._cmd_land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandHandlers._cmd_rtl,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: CommandHandlers._cmd_loiter,
    mavlink.MAV_CMD_DO_SET_MODE: CommandHandlers._cmd_set_mode,
    mavlink.MAV_CMD_MISSION_START: CommandHandlers._cmd_mission_start,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: CommandHandlers._cmd_set_current,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: CommandHandlers._cmd_change_speed,
    mavlink.MAV_CMD_DO_REPOSITION: CommandHandlers._cmd_reposition,
    mavlink.MAV_CMD_DO_SET_HOME: CommandHandlers._cmd_set_home,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: CommandHandlers._cmd_set_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: CommandHandlers._cmd_get_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: CommandHandlers._cmd_request_message,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandHandlers._cmd_capabilities,
    mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: CommandHandlers._cmd_protocol_version,
    mavlink.MAV_CMD_GET_HOME_POSITION: CommandHandlers._cmd_get_home,
    mavlink.MAV_CMD_INJECT_FAILURE: CommandHandlers._cmd_inject_failure,
    MAV_CMD_RECONFIGURE: CommandHandlers._cmd_reconfigure,
}
