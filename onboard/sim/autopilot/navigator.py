"""The simulated autopilot's navigator: the primitive steps that the modes and the mission executor fly.

A plan is a list of :class:`_Step` (takeoff, goto, yaw, wait, land, speed, reached, forever) and what to do
when the last one is finished; :meth:`Navigator._step_nav` starts and finishes them, each tick and on
every new plan, commanding the simulated flight computer (``link``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onboard.flight.rotations import quat_to_euler
from onboard.msgs import FlightMode
from onboard.sim.autopilot.common import mavlink


@dataclass
class _Step:
    """One primitive of the navigator: takeoff, goto (with heading ``yaw_rad``, None: keep it), yaw (turn to
    ``value`` rad where the vehicle is), wait, land, speed, reached, forever."""

    kind: str
    target: np.ndarray | None = None
    value: float = 0.0
    speed_m_s: float | None = None
    yaw_rad: float | None = None
    started: bool = False
    t0: float = 0.0


#: a yaw step is done within this of its heading, or after this long (PX4: MIS_YAW_ERR, MIS_YAW_TMT)
YAW_ACCEPT_RAD = math.radians(12.0)
YAW_TIMEOUT_S = 15.0


class Navigator:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the plan of steps in flight."""

    def _init_navigator(self) -> None:
        self._steps: list[_Step] = []
        self._on_steps_done = None
        self._speed_m_s: float | None = None
        self._nav_roi: np.ndarray | None = None  # the region of interest of the mission (north, east m)
        self._nav_yaw_rad: float | None = None  # the heading of the mission's CONDITION_YAW
        self._jumps_done: dict[int, int] = {}  # DO_JUMP seq -> jumps made (the mission executor)
        self.items_reached: list[int] = []  # mission items reached in AUTO.MISSION, in order (for the report)
        self.payload_done: list[dict] = []  # payload items carried out: seq, command, what (the executor)
        self.camera_triggers = 0  # images of the simulated camera (CAMERA_TRIGGER sent)
        self._camera: dict | None = None  # its interval or distance trigger

    # ------------------------------------------------------------------ the navigator
    def _run_steps(self, steps: list[_Step], done) -> None:
        self._steps = steps
        self._on_steps_done = done
        self._step_nav()

    def _step_nav(self) -> None:
        """Start and finish the navigator's steps (each tick and on every new plan); the camera's trigger."""
        if self._camera is not None:
            self._camera_tick(self._estimate()[0])
        while self._steps:
            s = self._steps[0]
            st, _, _ = self._estimate()
            if not s.started:
                s.started, s.t0 = True, st.t_s
                self._start_step(s, st)
            if not self._step_finished(s, st):
                return
            self._steps.pop(0)
            if not self._steps:
                self._on_steps_done()

    def _start_step(self, s: _Step, st) -> None:
        self.armed_idle = False if s.kind in ("takeoff", "goto", "land") else self.armed_idle
        if s.kind == "takeoff":
            if self.airborne:
                self.link.goto([st.pos_ned_m[0], st.pos_ned_m[1], -s.value])
            else:
                self.link.takeoff(s.value)
        elif s.kind == "goto":
            speed = s.speed_m_s or self._speed_m_s or self.params["MPC_XY_CRUISE"]
            if s.yaw_rad is None:
                self.link.goto(s.target, speed_m_s=speed)
            else:
                self.link.goto(s.target, speed_m_s=speed, yaw_rad=s.yaw_rad)
        elif s.kind == "yaw":
            self.link.goto(np.array(st.pos_ned_m), yaw_rad=s.value)
        elif s.kind == "land":
            if self.airborne:
                self.link.land(s.target)
        elif s.kind == "speed":
            if s.value > 0:
                self._speed_m_s = s.value
            elif s.value == -2.0:
                self._speed_m_s = None
        elif s.kind == "reached":
            self.items_reached.append(int(s.value))
            self._send(mavlink.MAVLink_mission_item_reached_message(int(s.value)))

    def _step_finished(self, s: _Step, st) -> bool:
        pos = np.array(st.pos_ned_m)
        if s.kind == "takeoff":
            return st.mode == FlightMode.POSITION and abs(-pos[2] - s.value) < 0.5
        if s.kind == "goto":
            return (float(np.hypot(*(pos[:2] - s.target[:2]))) <= s.value
                    and abs(pos[2] - s.target[2]) <= max(0.8, s.value))
        if s.kind == "land":
            return not self.armed
        if s.kind == "wait":
            return st.t_s - s.t0 >= s.value
        if s.kind == "yaw":
            err = abs((self._heading_rad(st) - s.value + math.pi) % (2.0 * math.pi) - math.pi)
            return err <= YAW_ACCEPT_RAD or st.t_s - s.t0 >= YAW_TIMEOUT_S
        return s.kind != "forever"

    # ------------------------------------------------------------------ heading
    @staticmethod
    def _heading_rad(st) -> float:
        return float(quat_to_euler(np.array(st.q_ned_frd))[2])

    def _nav_heading(self, at_ned_m: np.ndarray) -> float | None:
        """The heading (rad) to fly to ``at_ned_m`` with: toward the region of interest from there, else the
        mission's CONDITION_YAW heading, else None (keep the heading)."""
        if self._nav_roi is not None:
            d = np.asarray(self._nav_roi, dtype=float) - np.asarray(at_ned_m, dtype=float)[:2]
            return None if float(np.hypot(*d)) < 1.0 else math.atan2(d[1], d[0])
        return self._nav_yaw_rad
