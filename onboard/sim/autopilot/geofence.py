"""The simulated autopilot's geofence: the uploaded fence enforced each tick, and the rally points a return flies to.

The fence list (``mission_type`` FENCE) and the rally list (RALLY) are checked when their upload completes
(:func:`onboard.mission.fence.fence_from_mavlink`: whole polygons of 3 or more vertices whose edges do not cross,
circles of positive radius, latitude/longitude frames; refused with MAV_MISSION_INVALID and a STATUSTEXT
naming the item) and placed on the local frame from the take-off point.

Each tick, armed and in the air, the estimated position is checked against the fence as PX4 does (inside at
least one inclusion fence when there are any, outside every exclusion fence), and against ``GF_MAX_HOR_DIST``
(horizontal distance from home) and ``GF_MAX_VER_DIST`` (height above home) where they are not 0. With
``GF_PREDICT`` 1 the point checked is where the vehicle would stop (its velocity, braking at
:data:`BRAKE_M_S2` after a reaction time: :func:`onboard.mission.fence.stop_point_ne`), so that it stops
before the fence line rather than after.
On a breach, once until the vehicle is back inside by :data:`REARM_M`, a STATUSTEXT (CRITICAL) says which
fence and what is done, and ``GF_ACTION`` (PX4's numbers) is taken: 0 none (no message), 1 warning only,
2 hold (AUTO.LOITER, the default), 3 return (AUTO.RTL), 5 land (AUTO.LAND). 4, PX4's flight termination, is
not simulated (no parachute; PX4 keeps it behind a circuit breaker): it lands, as 5, and the message says
so. A vehicle already landing or returning only gets the warning.

A return (AUTO.RTL, NAV_RETURN_TO_LAUNCH, the offboard-loss and fence actions) goes to the nearest of home
and the rally points, horizontally, and lands there, as PX4's RTL does with rally points.
"""

from __future__ import annotations

import math

import numpy as np

from onboard.mission import MissionError
from onboard.mission.fence import (FENCE_COMMANDS, REARM_M, RALLY_COMMANDS, FenceItem, Geofence, convert_rally,
                                   fence_from_mavlink, polygon_problem, rally_from_mavlink, return_destination,
                                   stop_point_ne)
from onboard.sim.autopilot.common import GLOBAL_FRAMES, mavlink
from onboard.sim.autopilot.modes import AUTO, LAND, LOITER, RTL

#: the braking the stop-point prediction (GF_PREDICT) assumes (m/s^2); the delay before it, and how far inside a
#: vehicle must be before the next breach counts, are the mission package's (onboard.mission.fence)
BRAKE_M_S2 = 3.0
GF_ACTION_NONE, GF_ACTION_WARN, GF_ACTION_HOLD, GF_ACTION_RTL, GF_ACTION_TERMINATE, GF_ACTION_LAND = range(6)
_ACTION_TEXT = {GF_ACTION_WARN: "warning only", GF_ACTION_HOLD: "holding", GF_ACTION_RTL: "returning",
                GF_ACTION_TERMINATE: "landing (termination is not simulated)", GF_ACTION_LAND: "landing"}


def _fence_items(records) -> list[FenceItem]:
    return [FenceItem(r.command, r.frame, *r.params, r.x / 1e7, r.y / 1e7, r.z) for r in records]


class GeofenceGuard:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the fence and rally points in force (local, m from
    the take-off point), their checks at upload, the breach check each tick and the return's destination."""

    def _init_geofence(self) -> None:
        self.fence = Geofence()  # local positions
        self.rally_ne_m: list[np.ndarray] = []
        self._fence_from = None  # the stored lists the fence and rally points were made from
        self._rally_from = None
        self._fence_breached = False
        self.fence_breaches: list[str] = []  # the STATUSTEXT of each breach, for the report

    # ------------------------------------------------------------------ uploads
    def _fence_item_problem(self, msg) -> tuple[int, str] | None:
        """An item of a fence or rally upload that cannot be one: (MAV_MISSION result, why)."""
        mtype = getattr(msg, "mission_type", 0)
        known = FENCE_COMMANDS if mtype == mavlink.MAV_MISSION_TYPE_FENCE else RALLY_COMMANDS
        if msg.command not in known:
            kind = "fence" if known is FENCE_COMMANDS else "rally"
            return mavlink.MAV_MISSION_UNSUPPORTED, f"command {msg.command} is not a {kind} item"
        if msg.frame not in GLOBAL_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {msg.frame} not supported"
        return None

    def _fence_list_problem(self, mtype: int, records) -> str | None:
        """Why a complete fence or rally list is refused, or None (the mission list is not this job's)."""
        try:
            if mtype == mavlink.MAV_MISSION_TYPE_FENCE:
                fence = fence_from_mavlink(_fence_items(records), self.origin, "fence").in_frame("local", self.origin)
                for i, p in enumerate(fence.polygons, 1):
                    why = polygon_problem([(v.north_m, v.east_m) for v in p.vertices])
                    if why is not None:
                        return f"fence polygon {i}: {why}"
            elif mtype == mavlink.MAV_MISSION_TYPE_RALLY:
                rally_from_mavlink(_fence_items(records), self.origin, "rally")
        except MissionError as exc:
            return str(exc)
        return None

    def _refresh_fence(self) -> None:
        fence_list = self.missions[mavlink.MAV_MISSION_TYPE_FENCE]
        if fence_list is not self._fence_from:
            self._fence_from = fence_list
            self.fence = fence_from_mavlink(_fence_items(fence_list), self.origin).in_frame("local", self.origin)
            self._fence_breached = False
        rally_list = self.missions[mavlink.MAV_MISSION_TYPE_RALLY]
        if rally_list is not self._rally_from:
            self._rally_from = rally_list
            rally = convert_rally(rally_from_mavlink(_fence_items(rally_list), self.origin), "local", self.origin)
            self.rally_ne_m = [np.array([r.position.north_m, r.position.east_m]) for r in rally]

    # ------------------------------------------------------------------ each tick
    def _fence_violation(self, pos: np.ndarray, vel: np.ndarray) -> tuple[str | None, float]:
        """(why the point checked breaches, or None; how far inside it is, m)."""
        p = pos.copy()
        if int(self.params["GF_PREDICT"]):
            p[:2] = stop_point_ne(pos, vel, BRAKE_M_S2)
        home = self.home_ned_m
        max_h, max_v = self.params["GF_MAX_HOR_DIST"], self.params["GF_MAX_VER_DIST"]
        margins = [math.inf]
        if max_h > 0:
            d = math.hypot(p[0] - home[0], p[1] - home[1])
            if d > max_h:
                return f"more than GF_MAX_HOR_DIST {max_h:g} m from home", max_h - d
            margins.append(max_h - d)
        if max_v > 0:
            h = -(p[2] - home[2])
            if h > max_v:
                return f"more than GF_MAX_VER_DIST {max_v:g} m above home", max_v - h
            margins.append(max_v - h)
        if self.fence.polygons or self.fence.circles:
            why = self.fence.breach(float(p[0]), float(p[1]))
            margins.append(self.fence.margin_m(float(p[0]), float(p[1])))
            if why is not None:
                return why, min(margins)
        return None, min(margins)

    def _geofence_tick(self) -> None:
        self._refresh_fence()
        action = int(self.params["GF_ACTION"])
        if action == GF_ACTION_NONE or not (self.armed and self.airborne):
            self._fence_breached = False
            return
        st, _, _ = self._estimate()
        why, margin = self._fence_violation(np.array(st.pos_ned_m, dtype=float), np.array(st.vel_ned_m_s, dtype=float))
        if why is None:
            if margin >= REARM_M:
                self._fence_breached = False  # back inside, clear of the line
            return
        if self._fence_breached:
            return
        self._fence_breached = True
        returning = self.main_mode == AUTO and self.sub_mode in (LAND, RTL)
        if returning and action != GF_ACTION_WARN:
            action = GF_ACTION_WARN
        text = f"Geofence violated: {why}; {_ACTION_TEXT[action]}"
        self.fence_breaches.append(text)
        self.statustext(mavlink.MAV_SEVERITY_CRITICAL, text)
        if action == GF_ACTION_HOLD:
            self._mode_result(AUTO, LOITER)
        elif action == GF_ACTION_RTL:
            self._rtl_mode()
        elif action in (GF_ACTION_LAND, GF_ACTION_TERMINATE):
            self._land_mode()

    # ------------------------------------------------------------------ where a return goes
    def _return_destination(self, pos_ne: np.ndarray) -> np.ndarray:
        """The nearest (horizontally) of home and the rally points, north/east in m (the origin's frame; home may
        have moved from the origin by DO_SET_HOME): the mission package's rule, from home."""
        home = self.home_ned_m[:2]
        ne, _ = return_destination(pos_ne[:2] - home, [r - home for r in self.rally_ne_m])
        return np.array(ne) + home
