"""The runner's geofence: the uploaded mission's fence checked on every vehicle state, and the action on a breach.

:class:`FenceGuard` belongs to a :class:`~onboard.core.flight.FlightCore`, which calls :meth:`FenceGuard.check`
with each new vehicle state. The fence is the mission's (:attr:`onboard.mission.Mission.geofence`), in the
local frame of the flight (m from the take-off point, the frame the core flies the mission in; a global
mission's fence is placed from the mission's home, as its waypoints are); rally points come with it for a return.

A breach is the vehicle outside every inclusion fence or inside an exclusion fence (PX4's rule, see
:mod:`onboard.mission.fence`), checked while the mission flies (take-off, waypoints), holds or climbs after an
abort, armed and in the air; a landing and a vehicle on the ground are not interrupted, and a return in
progress (its legs) only gets the event. With the landing parameter ``fence_predict`` the point checked is
where the vehicle would stop (:func:`onboard.mission.fence.stop_point_ne`, braking at the controller's
``max_acc_xy_m_s2``), so that the vehicle stops before the fence line rather than past it.

On a breach, once until the vehicle is back inside by :data:`REARM_M`, the core publishes an event (kind
``fence``: which fence, where, what is done) and does the landing parameter ``fence_action``: ``hold`` (hold
where it is, until the operator commands; the mission stops), ``return`` (:meth:`FlightCore.return_to_launch`:
home or the nearest rally point, then land) or ``land`` (a plain landing where it is). A mission without a
fence costs nothing: no state changes, nothing is published. :meth:`FenceGuard.upload` hands the fence and
rally points to a flight computer that takes them (``capabilities.fc_geofence``: MAVLink), which enforces
the fence too.
"""

from __future__ import annotations

import numpy as np

from onboard.commands import CommandError
from onboard.mission import MissionFrame
from onboard.mission.fence import REARM_M, Geofence, stop_point_ne
from onboard.msgs import VehicleState

#: the states of the core in which a breach is acted on
GUARDED_STATES = ("takeoff", "waypoint", "holding", "aborted")
FENCE_ACTIONS = ("hold", "return", "land")


class FenceGuard:
    """The geofence of the core's uploaded mission and its breach check (module doc)."""

    def __init__(self, core, brake_m_s2: float):
        self.core = core
        self.brake_m_s2 = float(brake_m_s2)
        self.fence = Geofence()  # local positions
        self.breached = False
        #: the event text of each breach, in order (the runner's report)
        self.breaches: list[str] = []
        self._mission = None
        self._handed_over = False  # a non-empty fence or rally list is on the flight computer

    def _load(self, mission) -> None:
        self._mission = mission
        self.breached = False
        fence = Geofence() if mission is None else mission.geofence
        if not fence.is_empty:
            fence = mission.in_frame(MissionFrame.LOCAL).geofence
        self.fence = fence

    def upload(self, mission) -> None:
        """Hand the mission's geofence and rally points to a flight computer that takes them
        (``capabilities.fc_geofence``); an empty one clears a fence handed over before. CommandError (502)
        when the flight computer refuses."""
        link = self.core.link
        if not link.capabilities.fc_geofence:
            return
        local = mission.in_frame(MissionFrame.LOCAL) if (not mission.geofence.is_empty or mission.rally) else None
        if local is None and not self._handed_over:
            return
        try:
            link.upload_geofence(local.geofence if local else Geofence(), local.rally if local else ())
        except ValueError as exc:
            raise CommandError(f"the flight computer refused the geofence or rally points: {exc}", 502) from None
        self._handed_over = local is not None

    def stop_point_ne(self, st: VehicleState) -> np.ndarray:
        """Where the vehicle would stop horizontally (north, east, m) if it began braking now."""
        return np.array(stop_point_ne(st.pos_ned_m, st.vel_ned_m_s, self.brake_m_s2))

    def check(self, st: VehicleState) -> None:
        """One vehicle state: act on a new breach (module doc)."""
        core = self.core
        if core.mission is not self._mission:
            self._load(core.mission)
        if not (self.fence.polygons or self.fence.circles):
            return
        if core.state not in GUARDED_STATES or not st.armed or st.on_ground:
            self.breached = False
            return
        predict = bool(core.landing_params["fence_predict"])
        p = self.stop_point_ne(st) if predict else np.array(st.pos_ned_m[:2], dtype=float)
        why = self.fence.breach(float(p[0]), float(p[1]))
        if why is None:
            if self.breached and self.fence.margin_m(float(p[0]), float(p[1])) >= REARM_M:
                self.breached = False  # back inside, clear of the line: the next breach is acted on
            return
        if self.breached:
            return
        self.breached = True
        action = core.landing_params["fence_action"]
        if core.state == "waypoint" and core.legs and core.legs[core.leg_i].kind.startswith("return"):
            action = "warn"  # already returning (a fence action, the mission's end, an operator): fly on
        here = np.round(np.array(st.pos_ned_m[:2], dtype=float), 1).tolist()
        where = f"the vehicle's stop point {np.round(p, 1).tolist()} is" if predict else "the vehicle is"
        text = f"geofence breach: {where} {why} (vehicle at {here} m north/east); {_DOING[action]}"
        self.breaches.append(text)
        core.event("fence", text)
        if action == "hold":
            core.loop.active = False
            core.link.hold()
            core.state = "holding"
        elif action == "land":
            core.loop.active = False
            core.link.land()
            core.state = "landing"
        elif action == "return":
            core.return_to_launch(f"geofence breach: {why}")


_DOING = {"hold": "holding where it is", "return": "returning", "land": "landing where it is",
          "warn": "already returning: flying on"}
