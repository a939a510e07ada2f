"""The simulated autopilot's mission executor: AUTO.MISSION flies the stored mission, item by item.

AUTO.MISSION flies NAV_TAKEOFF, NAV_WAYPOINT (hold p1, acceptance radius p2) and NAV_SPLINE_WAYPOINT (as a
straight waypoint), DO_CHANGE_SPEED, NAV_LAND (a plain landing at the item's position), NAV_RETURN_TO_LAUNCH,
NAV_LOITER_TIME, NAV_LOITER_UNLIM and NAV_DELAY (a hold of p1 s where it is); CONDITION_YAW (p1 deg, p3
direction, p4 1 = relative), DO_SET_ROI_LOCATION / DO_SET_ROI (mode 3) and DO_SET_ROI_NONE / DO_SET_ROI
(mode 0) set the heading (a region of interest is faced from each point flown to after it); DO_JUMP (p1 the
target's sequence number, p2 the repeat count) jumps back, each jump counting its own repeats as PX4 does.
It reports MISSION_CURRENT and MISSION_ITEM_REACHED. Payload items are carried out in their place in the
sequence as PX4 does on a vehicle with no payload fitted (:meth:`MissionExecutor._payload_item`): each gives a
STATUSTEXT "payload: ..." and an entry of the report's ``payload_done``; the camera commands trigger a
simulated camera, which sends CAMERA_TRIGGER for each image (IMAGE_START_CAPTURE 2000: p3 images, 0 until
IMAGE_STOP_CAPTURE, every p2 s; DO_DIGICAM_CONTROL 203 with p5 1: one image; DO_SET_CAM_TRIGG_DIST 206: an image
every p1 m flown, p3 1 one at once; DO_SET_CAM_TRIGG_INTERVAL 214: every p1 ms); other DO commands are
acknowledged and skipped with a STATUSTEXT. From the ground it takes off to ``MIS_TAKEOFF_ALT`` first if the
mission does not begin with a take-off. After the last item of a mission that neither lands nor returns,
``MIS_DONE_ACT`` says what follows: 0 hold (PX4's behaviour), 1 return to launch, 2 land. Each item becomes a plan
of the navigator (:mod:`onboard.sim.autopilot.navigator`).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.mission.mavlink import PAYLOAD
from onboard.sim.autopilot.common import GLOBAL_FRAMES, mavlink
from onboard.sim.autopilot.mission import NAV_COMMANDS, MissionItemRecord
from onboard.sim.autopilot.modes import AUTO, LOITER
from onboard.sim.autopilot.navigator import _Step

MAV_CMD_NAV_SPLINE_WAYPOINT = 82
MAV_CMD_NAV_DELAY = 93
#: MIS_DONE_ACT values
DONE_HOLD, DONE_RETURN, DONE_LAND = 0, 1, 2
_ENDS = (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)


class MissionExecutor:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: flying ``missions[0]`` from ``current_seq``."""

    # ------------------------------------------------------------------ flying a mission
    def _start_mission(self) -> None:
        items = self.missions[0]
        if self.mission_state == mavlink.MISSION_STATE_COMPLETE or self.current_seq >= len(items):
            self.current_seq = 0
        if self.current_seq == 0:
            self._jumps_done = {}
            self._nav_roi = None
            self._nav_yaw_rad = None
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
        it = items[self.current_seq]
        if it.command == mavlink.MAV_CMD_DO_JUMP:
            jumps = self._jumps_done
            target, repeat = int(it.params[0]), int(it.params[1])
            if jumps.get(it.seq, 0) < repeat and 0 <= target < len(items):
                jumps[it.seq] = jumps.get(it.seq, 0) + 1
                self.current_seq = target
                self._start_item()
                return
        if self.current_seq + 1 < len(items):
            self.current_seq += 1
            self._start_item()
            return
        self.mission_state = mavlink.MISSION_STATE_COMPLETE
        self.statustext(mavlink.MAV_SEVERITY_INFO, "Mission finished")
        done = int(self.params["MIS_DONE_ACT"])
        if self.armed and self.airborne and it.command not in _ENDS and done == DONE_RETURN:
            self._send(self._mission_current())
            self._rtl_mode()
            return
        if self.armed and self.airborne and it.command not in _ENDS and done == DONE_LAND:
            self._send(self._mission_current())
            self._land_mode()
            return
        if self.armed and self.airborne:
            self.link.hold()
        self._set_mode(AUTO, LOITER)
        self._send(self._mission_current())

    def _item_steps(self, it: MissionItemRecord) -> list[_Step]:
        c = it.command
        reached = _Step("reached", value=it.seq)
        if c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            return [_Step("speed", value=it.params[1]), reached]
        if c == mavlink.MAV_CMD_DO_JUMP:
            return [reached]  # the jump itself: _item_done
        if c == mavlink.MAV_CMD_CONDITION_YAW:
            angle, direction, relative = it.params[0], it.params[2], it.params[3]
            st, _, _ = self._estimate()
            if relative:
                yaw = self._heading_rad(st) + math.radians(-abs(angle) if direction == -1 else angle)
            else:
                yaw = math.radians(angle)
            self._nav_roi, self._nav_yaw_rad = None, (yaw + math.pi) % (2.0 * math.pi) - math.pi
            return [_Step("yaw", value=self._nav_yaw_rad), reached]
        roi_mode = it.params[0] if c == mavlink.MAV_CMD_DO_SET_ROI else None
        if c == mavlink.MAV_CMD_DO_SET_ROI_NONE or roi_mode == mavlink.MAV_ROI_NONE:
            self._nav_roi = None
            return [reached]
        if c == mavlink.MAV_CMD_DO_SET_ROI_LOCATION or roi_mode == mavlink.MAV_ROI_LOCATION:
            self._nav_roi = self._global_ne(it.x / 1e7, it.y / 1e7) if it.frame in GLOBAL_FRAMES else None
            self._nav_yaw_rad = None
            st, _, _ = self._estimate()
            yaw = self._nav_heading(np.array(st.pos_ned_m))
            return [_Step("yaw", value=yaw), reached] if yaw is not None else [reached]
        if c == MAV_CMD_NAV_DELAY:
            return [_Step("wait", value=max(it.params[0], 0.0)), reached]
        if c not in NAV_COMMANDS:
            self._payload_item(it)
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
        waypoint = c in (mavlink.MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_SPLINE_WAYPOINT)
        radius = it.params[1] if waypoint and it.params[1] > 0 else self.params["NAV_ACC_RAD"]
        steps = [_Step("goto", target=target, value=radius, yaw_rad=self._nav_heading(target)), reached]
        if waypoint and it.params[0] > 0:
            steps.append(_Step("wait", value=it.params[0]))
        elif c == mavlink.MAV_CMD_NAV_LOITER_TIME:
            steps.append(_Step("wait", value=max(it.params[0], 0.0)))
        elif c == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            steps.append(_Step("forever"))
        return steps

    # ------------------------------------------------------------------ payload items
    def _payload_item(self, it: MissionItemRecord) -> None:
        """Carry out a payload item with no payload fitted (the module doc): a STATUSTEXT, an entry of
        ``payload_done``, the simulated camera's triggers."""
        c, p = it.command, it.params
        p5 = it.x  # MAV_FRAME_MISSION: param5 as it came
        name = PAYLOAD.get(c)
        if name is None:
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Mission item {it.seq}: command {c} skipped")
            return
        what = name
        if c == 2000:  # IMAGE_START_CAPTURE: p2 interval s, p3 images (0: until stopped)
            count = int(p[2]) if math.isfinite(p[2]) else 1
            if count == 1 or not (math.isfinite(p[1]) and p[1] > 0):
                what = "camera trigger (1 image)"
                self._camera_trigger()
            else:
                self._camera_start(interval_s=p[1], count=count)
                what = f"camera: an image every {p[1]:g} s" + (f", {count} images" if count else "")
        elif c == 2001:
            self._camera_stop()
            what = "camera: stop capture"
        elif c == 203:  # DO_DIGICAM_CONTROL: p5 1 = shoot
            if p5 == 1:
                what = "camera trigger (DIGICAM_CONTROL)"
                self._camera_trigger()
            else:
                what = "camera control (no shot)"
        elif c == 206:  # DO_SET_CAM_TRIGG_DIST: p1 m (0: stop), p3 1: one image now
            if math.isfinite(p[0]) and p[0] > 0:
                self._camera_start(distance_m=p[0])
                what = f"camera: an image every {p[0]:g} m"
            else:
                self._camera_stop()
                what = "camera: distance trigger off"
            if p[2] == 1:
                self._camera_trigger()
        elif c == 214:  # DO_SET_CAM_TRIGG_INTERVAL: p1 ms (0: stop)
            if math.isfinite(p[0]) and p[0] > 0:
                self._camera_start(interval_s=p[0] / 1000.0)
                what = f"camera: an image every {p[0]:g} ms"
            else:
                self._camera_stop()
                what = "camera: interval trigger off"
        elif c == 211:
            what = f"gripper {p[0]:g} {'grab' if p[1] == 1 else 'release'}"
        elif c == 183:
            what = f"servo {p[0]:g} to {p[1]:g} us"
        elif c == 181:
            what = f"relay {p[0]:g} {'on' if p[1] else 'off'}"
        elif c in (205, 1000):  # DO_MOUNT_CONTROL p1 pitch, p3 yaw; GIMBAL_MANAGER_PITCHYAW p1 pitch, p2 yaw
            yaw = p[2] if c == 205 else p[1]
            what = f"gimbal pitch {p[0]:g} deg, yaw {yaw:g} deg"
        self.payload_done.append({"seq": it.seq, "command": c, "what": what})
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"payload: {what} (item {it.seq}, no payload fitted)")

    def _camera_trigger(self) -> None:
        st, _, _ = self._estimate()
        self.camera_triggers += 1
        self._send(mavlink.MAVLink_camera_trigger_message(int(st.t_s * 1e6), self.camera_triggers - 1))

    def _camera_start(self, interval_s: float | None = None, distance_m: float | None = None, count: int = 0) -> None:
        st, _, _ = self._estimate()
        self._camera = {"interval_s": interval_s, "distance_m": distance_m, "left": count or None,
                        "t": st.t_s, "ne": np.array(st.pos_ned_m[:2], dtype=float)}
        if interval_s is not None:
            self._camera_shot(st)

    def _camera_stop(self) -> None:
        self._camera = None

    def _camera_shot(self, st) -> None:
        cam = self._camera
        self._camera_trigger()
        cam["t"], cam["ne"] = st.t_s, np.array(st.pos_ned_m[:2], dtype=float)
        if cam["left"] is not None:
            cam["left"] -= 1
            if cam["left"] <= 0:
                self._camera = None

    def _camera_tick(self, st) -> None:
        """Each tick: the interval or distance trigger of the simulated camera."""
        cam = self._camera
        if cam is None:
            return
        if cam["interval_s"] is not None and st.t_s - cam["t"] >= cam["interval_s"]:
            self._camera_shot(st)
        elif cam["distance_m"] is not None and \
                float(np.hypot(*(np.array(st.pos_ned_m[:2]) - cam["ne"]))) >= cam["distance_m"]:
            self._camera_shot(st)

