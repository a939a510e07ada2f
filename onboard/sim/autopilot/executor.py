"""The simulated autopilot's mission executor: AUTO.MISSION flies the stored mission, item by item.

AUTO.MISSION flies NAV_TAKEOFF, NAV_WAYPOINT (hold p1, acceptance radius p2), DO_CHANGE_SPEED, NAV_LAND (a
plain landing at the item's position), NAV_RETURN_TO_LAUNCH, NAV_LOITER_TIME and
NAV_LOITER_UNLIM, reporting MISSION_CURRENT and MISSION_ITEM_REACHED; other DO commands are
skipped. From the ground it takes off to ``MIS_TAKEOFF_ALT`` first if the mission does not
begin with a take-off. Each item becomes a plan of the navigator (:mod:`onboard.sim.autopilot.navigator`).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.sim.autopilot.common import GLOBAL_FRAMES, mavlink
from onboard.sim.autopilot.mission import NAV_COMMANDS, MissionItemRecord
from onboard.sim.autopilot.modes import AUTO, LOITER
from onboard.sim.autopilot.navigator import _Step


class MissionExecutor:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: flying ``missions[0]`` from ``current_seq``."""

    # ------------------------------------------------------------------ flying a mission
    def _start_mission(self) -> None:
        items = self.missions[0]
        if self.mission_state == mavlink.MISSION_STATE_COMPLETE or self.current_seq >= len(items):
            self.current_seq = 0
        self.mission_state = mavlink.MISSION_STATE_ACTIVE
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"Mission started at item {self.current_seq}")
        self._start_item()

    def _start_item(self) -> None:
        items = self.missions[0]
        it = items[self.current_seq]
        steps = self._item_steps(it)
        if not self.airborne and it.command != mavlink.MAV_CMD_NAV_TAKEOFF \
                and it.command != mavlink.MAV_CMD_NAV_LAND:
            steps.insert(0, _Step("takeoff", value=self.params["MIS_TAKEOFF_ALT"]))
        self.mission_state = mavlink.MISSION_STATE_ACTIVE
        self._run_steps(steps, self._item_done)
        self._send(self._mission_current())

    def _item_done(self) -> None:
        items = self.missions[0]
        if self.current_seq + 1 < len(items):
            self.current_seq += 1
            self._start_item()
            return
        self.mission_state = mavlink.MISSION_STATE_COMPLETE
        self.statustext(mavlink.MAV_SEVERITY_INFO, "Mission finished")
        if self.armed and self.airborne:
            self.link.hold()
        self._set_mode(AUTO, LOITER)
        self._send(self._mission_current())

    def _item_steps(self, it: MissionItemRecord) -> list[_Step]:
        c = it.command
        reached = _Step("reached", value=it.seq)
        if c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            return [_Step("speed", value=it.params[1]), reached]
        if c not in NAV_COMMANDS:
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Mission item {it.seq}: command {c} skipped")
            return [reached]
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return [*self._rtl_steps(), reached]
        st, _, _ = self._estimate()
        pos = np.array(st.pos_ned_m)
        target = pos.copy()
        if it.frame in GLOBAL_FRAMES and (it.x, it.y) != (0, 0):
            target[:2] = self._global_ne(it.x / 1e7, it.y / 1e7)
        alt = self._alt_above_home(it.frame, it.z) if it.frame in GLOBAL_FRAMES and math.isfinite(it.z) else None
        if c == mavlink.MAV_CMD_NAV_TAKEOFF:
            return [_Step("takeoff", value=alt if alt and alt >= 0.5 else self.params["MIS_TAKEOFF_ALT"]), reached]
        if c == mavlink.MAV_CMD_NAV_LAND:
            steps = []
            if self.airborne and np.hypot(*(target[:2] - pos[:2])) > self.params["NAV_ACC_RAD"]:
                steps.append(_Step("goto", target=np.array([target[0], target[1], pos[2]]),
                                   value=self.params["NAV_ACC_RAD"]))
            return [*steps, _Step("land", target=target[:2].copy()), reached]
        if alt is not None:
            target[2] = -alt
        radius = it.params[1] if c == mavlink.MAV_CMD_NAV_WAYPOINT and it.params[1] > 0 else self.params["NAV_ACC_RAD"]
        steps = [_Step("goto", target=target, value=radius), reached]
        if c == mavlink.MAV_CMD_NAV_WAYPOINT and it.params[0] > 0:
            steps.append(_Step("wait", value=it.params[0]))
        elif c == mavlink.MAV_CMD_NAV_LOITER_TIME:
            steps.append(_Step("wait", value=max(it.params[0], 0.0)))
        elif c == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            steps.append(_Step("forever"))
        return steps
