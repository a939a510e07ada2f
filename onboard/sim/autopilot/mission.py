"""The simulated autopilot's mission protocol: upload, download, clear and the current item.

Missions: the MAVLink mission protocol (upload MISSION_COUNT -> MISSION_REQUEST_INT ->
MISSION_ITEM_INT (or MISSION_ITEM) -> MISSION_ACK, download from MISSION_REQUEST_LIST,
MISSION_CLEAR_ALL, MISSION_SET_CURRENT), for the mission, fence and rally lists (``mission_type`` 0, 1, 2,
each stored apart; a fence or rally list is checked item by item and as a whole, and enforced or flown to by
:mod:`onboard.sim.autopilot.geofence`). An upload
that stalls is asked again every 0.5 s, five times at most. Flying the stored mission is
:mod:`onboard.sim.autopilot.executor`'s job.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from onboard.sim.autopilot.common import GLOBAL_FRAMES, mavlink
from onboard.sim.autopilot.modes import AUTO, LOITER, MISSION
from onboard.sim.autopilot.transport import _Peer

NAV_COMMANDS = {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME,
                mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_TAKEOFF,
                mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT, mavlink.MAV_CMD_NAV_DELAY}
MISSION_TYPES = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY)


@dataclass
class MissionItemRecord:
    """One stored mission item, as MISSION_ITEM_INT carries it (x, y: degrees * 1e7 in global frames)."""

    seq: int
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    mission_type: int = 0


@dataclass
class _Upload:
    """A mission upload in progress from one peer."""

    peer: _Peer
    sysid: int
    compid: int
    mission_type: int
    count: int
    items: list[MissionItemRecord] = field(default_factory=list)
    last_request: float = 0.0
    tries: int = 0


class MissionProtocol:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the stored lists (``missions``, by type), their
    protocol and the current item."""

    def _init_missions(self) -> None:
        # missions, by type
        self.missions: dict[int, list[MissionItemRecord]] = {t: [] for t in MISSION_TYPES}
        self.current_seq = 0
        self.mission_state = mavlink.MISSION_STATE_NO_MISSION
        self._upload: _Upload | None = None

    # ------------------------------------------------------------------ mission protocol
    def _on_mission_count(self, peer, msg) -> None:
        mtype = getattr(msg, "mission_type", 0)
        if mtype not in MISSION_TYPES:
            self._mission_ack(peer, msg, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if msg.count == 0:
            self._store_mission(mtype, [])
            self._mission_ack(peer, msg, mavlink.MAV_MISSION_ACCEPTED, mtype)
            return
        self._upload = _Upload(peer, msg.get_srcSystem(), msg.get_srcComponent(), mtype, msg.count)
        self._request_next()

    def _request_next(self) -> None:
        up = self._upload
        up.last_request = time.monotonic()
        up.tries += 1
        self._send(mavlink.MAVLink_mission_request_int_message(up.sysid, up.compid, len(up.items), up.mission_type),
                   up.peer)

    def _on_mission_item_int(self, peer, msg) -> None:
        self._item_received(peer, msg, msg.x, msg.y)

    def _on_mission_item(self, peer, msg) -> None:
        glob = msg.frame in GLOBAL_FRAMES
        scale = 1e7 if glob else 1e4 if msg.frame == mavlink.MAV_FRAME_LOCAL_NED else 1.0
        for value, code, name in ((msg.x * scale, mavlink.MAV_MISSION_INVALID_PARAM5_X, "x"),
                                  (msg.y * scale, mavlink.MAV_MISSION_INVALID_PARAM6_Y, "y")):
            if not (math.isfinite(value) and abs(value) < 2**31):  # not a number an int32 item can hold
                mtype = getattr(msg, "mission_type", 0)
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"Mission item {msg.seq}: {name} is not a "
                                "finite coordinate")
                self._mission_ack(peer, msg, code, mtype)
                up = self._upload
                if up is not None and up.peer is peer and up.mission_type == mtype:
                    self._upload = None
                return
        self._item_received(peer, msg, int(round(msg.x * scale)), int(round(msg.y * scale)))

    def _item_received(self, peer, msg, x: int, y: int) -> None:
        up = self._upload
        mtype = getattr(msg, "mission_type", 0)
        if up is None or up.peer is not peer or mtype != up.mission_type:
            self._mission_ack(peer, msg, mavlink.MAV_MISSION_DENIED, mtype)
            return
        if msg.seq != len(up.items):
            if msg.seq < len(up.items):
                self._request_next()  # a repeated item: ask again for the one we need
            else:
                self._mission_ack(peer, msg, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
                self._upload = None
            return
        error = self._check_item(msg)
        if error is not None:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"Mission item {msg.seq}: {error[1]}")
            self._mission_ack(peer, msg, error[0], mtype)
            self._upload = None
            return
        up.items.append(MissionItemRecord(msg.seq, msg.frame, msg.command, msg.autocontinue,
                                          (msg.param1, msg.param2, msg.param3, msg.param4), x, y, msg.z, mtype))
        up.tries = 0
        if len(up.items) < up.count:
            self._request_next()
            return
        self._upload = None
        problem = self._fence_list_problem(mtype, up.items)  # a fence or rally list as a whole
        if problem is not None:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"{'Geofence' if mtype == 1 else 'Rally'} upload refused: "
                                                           f"{problem}")
            self._mission_ack(peer, msg, mavlink.MAV_MISSION_INVALID, mtype)
            return
        self._store_mission(mtype, up.items)
        self._mission_ack(peer, msg, mavlink.MAV_MISSION_ACCEPTED, mtype)

    def _check_item(self, msg) -> tuple[int, str] | None:
        if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            return self._fence_item_problem(msg)  # onboard.sim.autopilot.geofence
        if msg.command in NAV_COMMANDS:
            if msg.frame not in GLOBAL_FRAMES and msg.frame != mavlink.MAV_FRAME_MISSION:
                return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {msg.frame} not supported"
        elif msg.command < 80:  # another navigation command
            return mavlink.MAV_MISSION_UNSUPPORTED, f"command {msg.command} not supported"
        return None

    def _store_mission(self, mtype: int, items: list[MissionItemRecord]) -> None:
        self.missions[mtype] = list(items)
        if mtype != mavlink.MAV_MISSION_TYPE_MISSION:
            return
        self.current_seq = 0
        self.mission_state = mavlink.MISSION_STATE_NOT_STARTED if items else mavlink.MISSION_STATE_NO_MISSION
        if self.main_mode == AUTO and self.sub_mode == MISSION:
            if items and self.armed:
                self._start_mission()
            else:
                self._mode_result(AUTO, LOITER)
        self._send(self._mission_current())

    def _mission_ack(self, peer, msg, result: int, mtype: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result, mtype),
                   peer)

    def _on_mission_request_list(self, peer, msg) -> None:
        mtype = getattr(msg, "mission_type", 0)
        n = len(self.missions.get(mtype, []))
        self._send(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), n, mtype), peer)

    def _on_mission_request_int(self, peer, msg) -> None:
        self._send_item(peer, msg, as_int=True)

    def _on_mission_request(self, peer, msg) -> None:
        self._send_item(peer, msg, as_int=False)

    def _send_item(self, peer, msg, as_int: bool) -> None:
        mtype = getattr(msg, "mission_type", 0)
        items = self.missions.get(mtype, [])
        if not 0 <= msg.seq < len(items):
            self._mission_ack(peer, msg, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[msg.seq]
        cur = int(mtype == 0 and it.seq == self.current_seq)
        ts, tc = msg.get_srcSystem(), msg.get_srcComponent()
        if as_int:
            out = mavlink.MAVLink_mission_item_int_message(ts, tc, it.seq, it.frame, it.command, cur, it.autocontinue,
                                                           *it.params, it.x, it.y, it.z, mtype)
        else:
            scale = 1e7 if it.frame in GLOBAL_FRAMES else 1e4 if it.frame == mavlink.MAV_FRAME_LOCAL_NED else 1.0
            out = mavlink.MAVLink_mission_item_message(ts, tc, it.seq, it.frame, it.command, cur, it.autocontinue,
                                                       *it.params, it.x / scale, it.y / scale, it.z, mtype)
        self._send(out, peer)

    def _on_mission_ack(self, peer, msg) -> None:
        pass  # the end of a download

    def _on_mission_clear_all(self, peer, msg) -> None:
        mtype = getattr(msg, "mission_type", 0)
        if mtype == mavlink.MAV_MISSION_TYPE_ALL:
            for t in MISSION_TYPES:
                self._store_mission(t, [])
        elif mtype in MISSION_TYPES:
            self._store_mission(mtype, [])
        else:
            self._mission_ack(peer, msg, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self._mission_ack(peer, msg, mavlink.MAV_MISSION_ACCEPTED, mtype)

    def _on_mission_set_current(self, peer, msg) -> None:
        self._set_current(msg.seq)

    def _set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.missions[0]):
            return False
        self.current_seq = seq
        if self.main_mode == AUTO and self.sub_mode == MISSION and self.armed:
            self._start_item()
        elif self.mission_state == mavlink.MISSION_STATE_COMPLETE:
            self.mission_state = mavlink.MISSION_STATE_NOT_STARTED
        self._send(self._mission_current())
        return True

    # ------------------------------------------------------------------ each tick: a stalled upload
    def _upload_timeout(self) -> None:
        up = self._upload
        if up is not None and time.monotonic() - up.last_request > 0.5:
            if up.tries >= 5:
                self._upload = None
                self.statustext(mavlink.MAV_SEVERITY_WARNING, "Mission upload timed out")
            else:
                self._request_next()

    # ------------------------------------------------------------------ MISSION_CURRENT (also streamed)
    def _mission_current(self):
        in_mission = self.main_mode == AUTO and self.sub_mode == MISSION
        return mavlink.MAVLink_mission_current_message(self.current_seq, len(self.missions[0]), self.mission_state,
                                                       1 if in_mission else 2)
