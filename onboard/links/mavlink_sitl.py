"""MAVLink SITL: the simulated vehicle as a PX4-like MAVLink autopilot (``onboard sitl``).

:class:`MavlinkSitl` puts a MAVLink 2 endpoint in front of a :class:`~onboard.sim.realtime.PacedWorld`
(the simulated vehicle and its flight-computer model, stepped in real time), with the FDI
observer bank and the reconfiguration running as in the onboard runner
(:func:`onboard.fdi.handling.fdi_update`). Ground stations and offboard programs connect to it as they
connect to PX4 SITL: MAVSDK (``udpin://127.0.0.1:14540``), QGroundControl, MAVProxy and
pymavlink (``udpin:127.0.0.1:14550``).

Links
-----
One UDP socket (bound to ``bind``, by default an ephemeral port on 127.0.0.1) talks to every
peer: it sends to the fixed targets (the offboard API port 14540 and the GCS port 14550, as
PX4 SITL does, whether anyone listens or not) and to whoever else sends it a packet (an
address that has been silent for :data:`PEER_TIMEOUT_S` is forgotten). Each peer is its own
channel, with its own parser and its own outgoing sequence numbers, so that a message meant
for one peer (a command ack, the mission protocol, a parameter list) leaves no gap in the
others' sequence. Broadcasts (telemetry, STATUSTEXT, a changed parameter) go to all.

Identity and modes
------------------
System 1, component 1 (MAV_COMP_ID_AUTOPILOT1); HEARTBEAT type MAV_TYPE_HEXAROTOR, autopilot
MAV_AUTOPILOT_PX4, PX4 custom modes ``custom_mode = main << 16 | sub << 24``
(:data:`MAIN_MODES`, :data:`AUTO_SUB_MODES`). DO_SET_MODE takes p1 with
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p2 the main mode, p3 the sub mode (SET_MODE too). POSCTL and
ALTCTL hold the position (no sticks); MANUAL, STABILIZED and ACRO are refused (no RC).

Commands (COMMAND_LONG and COMMAND_INT; the ack comes from component 1 at once, targeted at the
sender): COMPONENT_ARM_DISARM (disarm in the air only with the force code 21196), NAV_TAKEOFF
(p7 is an altitude above sea level as for PX4; NaN: the ``MIS_TAKEOFF_ALT`` parameter),
NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_UNLIM (hold), DO_SET_MODE, MISSION_START,
DO_SET_MISSION_CURRENT, DO_CHANGE_SPEED, DO_REPOSITION, DO_SET_HOME, SET_MESSAGE_INTERVAL,
GET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES and INJECT_FAILURE
(unit SYSTEM_MOTOR 101; type OFF 1 = total loss of motor ``instance`` 1..6, OK 0 = recovery,
instance 0 = all motors for OK only; refused with DENIED while ``SYS_FAILURE_EN`` is 0 and
UNSUPPORTED for other units or types) and MAV_CMD_RECONFIGURE (31010, MAV_CMD_USER_1: p1 failed
rotor, p2 tilted rotor, 0 = none, p3 tilt in rad; switches the allocation, idempotent). Others: UNSUPPORTED.

Missions: the MAVLink mission protocol (upload MISSION_COUNT -> MISSION_REQUEST_INT ->
MISSION_ITEM_INT (or MISSION_ITEM) -> MISSION_ACK, download from MISSION_REQUEST_LIST,
MISSION_CLEAR_ALL, MISSION_SET_CURRENT; fence and rally lists are stored, not used). AUTO.MISSION
flies NAV_TAKEOFF, NAV_WAYPOINT (hold p1, acceptance radius p2), DO_CHANGE_SPEED, NAV_LAND (a
plain landing at the item's position), NAV_RETURN_TO_LAUNCH, NAV_LOITER_TIME and
NAV_LOITER_UNLIM, reporting MISSION_CURRENT and MISSION_ITEM_REACHED; other DO commands are
skipped. From the ground it takes off to ``MIS_TAKEOFF_ALT`` first if the mission does not
begin with a take-off.

Offboard: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED (velocity or position) or
MAV_FRAME_BODY_NED (velocity, rotated by the heading), yaw rate honoured, a yaw angle not. The
OFFBOARD mode needs a setpoint younger than ``COM_OF_LOSS_T``; older than that in OFFBOARD, the
vehicle holds (AUTO.LOITER) as PX4 does.

Telemetry (default rates, changed by SET_MESSAGE_INTERVAL up to the 50 Hz loop): HEARTBEAT 1 Hz,
SYS_STATUS 2 Hz, ATTITUDE, ATTITUDE_QUATERNION, HIGHRES_IMU and LOCAL_POSITION_NED 50 Hz,
GLOBAL_POSITION_INT 25 Hz, POSITION_TARGET_LOCAL_NED 10 Hz (the offboard setpoint in force, else the
position target), GPS_RAW_INT and VFR_HUD 5 Hz, EXTENDED_SYS_STATE 2 Hz, MISSION_CURRENT 1 Hz,
HOME_POSITION 0.5 Hz. Positions are the flight computer's estimates; times are the
vehicle clock. STATUSTEXT reports arming, take-off and landing, failsafes, injected faults and
the FDI events (detection, withdrawal, identification: CRITICAL; reconfiguration: WARNING),
split into MAVLink 2 chunks beyond 50 characters.

FDI residuals: NAMED_VALUE_FLOAT ``FDI_R0`` (nominal hypothesis) .. ``FDI_R6`` ("rotor i
failed"), rad/s, and ``FDI_THR`` (the detection threshold now), all with the same
``time_boot_ms``, 50 Hz (SET_MESSAGE_INTERVAL on id 251). NAMED_VALUE_FLOAT is what MAVLink
plotters chart by name: QGroundControl's MAVLink Inspector, MAVProxy's ``graph
NAMED_VALUE_FLOAT[FDI_R0].value``, MAVExplorer/mavgraph on a tlog, PlotJuggler.

Camera: :func:`build_sitl` with ``camera_bind`` also serves the simulated downward camera (the pad lying at
``pad_ne_m``) as a frame stream, JPEG over UDP (:mod:`onboard.sources.stream`, PROTOCOL.md), which the
runner reads with ``--camera udp://HOST:PORT``; :meth:`MavlinkSitl.report` gives the truth of the flight
(touchdown, landing error from the pad).

Parameters (PX4 names; integers travel bytewise in the float field, as PX4 sends them):
:data:`PARAMS`. Coordinates: NED from the take-off point (CONVENTIONS.md) with ``home`` as the
latitude/longitude/altitude of that point (:mod:`onboard.landing.mission` conversions).
"""

from __future__ import annotations

import math
import os
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402  (MAVLink 2, the common dialect)

from onboard.fdi.bank import FdiBank  # noqa: E402
from onboard.flight.geometry import N_ROTORS, FailureState  # noqa: E402
from onboard.flight.rotations import quat_to_dcm, quat_to_euler  # noqa: E402
from onboard.landing.mission import Home, global_to_local, local_to_global  # noqa: E402
from onboard.msgs import FaultKind, FlightMode  # noqa: E402

SYSTEM_ID, COMPONENT_ID = 1, mavlink.MAV_COMP_ID_AUTOPILOT1
#: PX4 SITL's default home (Zurich), latitude and longitude in degrees, altitude in m above sea level
DEFAULT_HOME = Home(47.397742, 8.545594, 488.0)
#: a learned peer silent this long is forgotten (the fixed targets never are)
PEER_TIMEOUT_S = 10.0
LOOP_RATE_HZ = 50.0
FORCE_DISARM = 21196  # COMPONENT_ARM_DISARM p2: disarm in the air
#: MAV_CMD_USER_1 from a companion computer (onboard.links.mavsdk_link): switch the allocation
MAV_CMD_RECONFIGURE = 31010

MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7}
AUTO_SUB_MODES = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
AUTO, OFFBOARD, POSCTL, ALTCTL = MAIN_MODES["AUTO"], MAIN_MODES["OFFBOARD"], MAIN_MODES["POSCTL"], MAIN_MODES["ALTCTL"]
TAKEOFF, LOITER, MISSION, RTL, LAND = (AUTO_SUB_MODES[k] for k in ("TAKEOFF", "LOITER", "MISSION", "RTL", "LAND"))

REAL32, INT32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
#: name: (type, default, minimum, maximum, meaning)
PARAMS = {
    "MIS_TAKEOFF_ALT": (REAL32, 2.5, 0.5, 100.0, "take-off altitude above home, m"),
    "MPC_XY_CRUISE": (REAL32, 5.0, 0.1, 30.0, "mission speed without DO_CHANGE_SPEED, m/s"),
    "NAV_ACC_RAD": (REAL32, 1.0, 0.05, 50.0, "waypoint acceptance radius without item param2, m"),
    "RTL_RETURN_ALT": (REAL32, 10.0, 1.0, 150.0, "return altitude above home, m"),
    "COM_OF_LOSS_T": (REAL32, 0.5, 0.05, 60.0, "offboard setpoint age that makes the vehicle hold, s"),
    "COM_DISARM_PRFLT": (REAL32, 10.0, 0.0, 60.0, "armed on the ground this long without take-off: disarm, s"),
    "MAV_SYS_ID": (INT32, 1, 1, 255, "MAVLink system id (fixed here)"),
    "MAV_TYPE": (INT32, mavlink.MAV_TYPE_HEXAROTOR, 0, 255, "MAVLink vehicle type"),
    "SYS_AUTOSTART": (INT32, 6001, 0, 9_999_999, "airframe (6001: generic hexarotor x)"),
    "SYS_FAILURE_EN": (INT32, 1, 0, 1, "1: MAV_CMD_INJECT_FAILURE is accepted"),
    "FDI_EN": (INT32, 1, 0, 1, "1: the FDI observer bank runs (reconfiguration on identification)"),
}

POS_IGNORE, VEL_IGNORE, ACC_IGNORE = 0b111, 0b111000, 0b111000000
YAW_RATE_IGNORE = 2048
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reported as PX4 1.15.0 release
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS
           | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
#: the telemetry streams: message id -> default rate (Hz)
DEFAULT_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 25.0, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 5.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 50.0, mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
}
GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL: "amsl", mavlink.MAV_FRAME_GLOBAL_INT: "amsl",
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: "rel", mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "rel"}
NAV_COMMANDS = {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME,
                mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_TAKEOFF}
MISSION_TYPES = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY)


def int_as_float(value: int) -> float:
    """An int32 parameter as PX4 sends it: its bits copied into the float field."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def float_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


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
class _Peer:
    addr: tuple[str, int]
    mav: mavlink.MAVLink
    fixed: bool
    last_rx: float = -math.inf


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


@dataclass
class _Step:
    """One primitive of the navigator: takeoff, goto, wait, land, speed, reached, forever."""

    kind: str
    target: np.ndarray | None = None
    value: float = 0.0
    speed_m_s: float | None = None
    started: bool = False
    t0: float = 0.0


class MavlinkSitl:
    """The MAVLink autopilot in front of a started or not yet started ``world`` (module docstring).

    ``targets``: (host, port) pairs always sent to; ``bind``: the local address of the socket.
    ``airframe``/``fdi``: the parameter sets of the FDI bank (``fdi_enabled`` False: no bank).
    """

    def __init__(self, world, *, airframe, fdi, home: Home = DEFAULT_HOME,
                 targets=(("127.0.0.1", 14540), ("127.0.0.1", 14550)), bind=("127.0.0.1", 0),
                 fdi_enabled: bool = True):
        from onboard.fdi.handling import fdi_update  # the FDI step shared with the runner and lockstep

        self._fdi_update = fdi_update
        self.world = world
        self.link = world.link()
        self.vehicle = world.vehicle
        self.origin = Home(*home)
        self.home = Home(*home)
        self.home_ned_m = np.zeros(3)
        self.bank = FdiBank(airframe, fdi) if fdi_enabled else None
        self.params = {name: spec[1] for name, spec in PARAMS.items()}
        self.params["FDI_EN"] = int(fdi_enabled)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self._peers: dict[tuple[str, int], _Peer] = {}
        for host, port in targets:
            addr = (socket.gethostbyname(host), int(port))
            self._peers[addr] = _Peer(addr, self._new_channel(), fixed=True)
        self._lock = threading.RLock()
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._intervals_s = {mid: 1.0 / hz for mid, hz in DEFAULT_RATES_HZ.items()}
        self._next_due = {mid: 0.0 for mid in DEFAULT_RATES_HZ}
        # flight state
        self.main_mode, self.sub_mode = AUTO, LOITER
        self.armed_idle = False  # armed on the ground, motors idling, before a take-off
        self._armed_at = 0.0
        self._was_armed = False
        self._was_airborne = False
        self._steps: list[_Step] = []
        self._on_steps_done = None
        self._sp: tuple | None = None  # ("vel" | "pos", ned vector, yaw rate)
        self._sp_wall = -math.inf
        self.setpoints_received = 0
        # missions, by type
        self.missions: dict[int, list[MissionItemRecord]] = {t: [] for t in MISSION_TYPES}
        self.current_seq = 0
        self.mission_state = mavlink.MISSION_STATE_NO_MISSION
        self._upload: _Upload | None = None
        self._speed_m_s: float | None = None
        # faults and FDI
        self.injected = []
        self._fdi_status = self.bank.status() if self.bank is not None else None
        self._crash_reported = False
        self._statustext_id = 0
        self.events: list[tuple[float, str, str]] = []
        self.errors = 0
        self.items_reached: list[int] = []  # mission items reached in AUTO.MISSION, in order (for the report)
        self.frames = None  # the camera's frame stream (onboard.sources.stream.FrameStreamServer), if served
        self.pad_ne_m = (0.0, 0.0)  # where the simulated pad lies (north, east, m), for the camera and the report

    @staticmethod
    def _new_channel() -> mavlink.MAVLink:
        mav = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        mav.robust_parsing = True
        return mav

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        if not self.world.running:
            self.world.start()
        for name, target in (("rx", self._rx_loop), ("autopilot", self._autopilot_loop)):
            th = threading.Thread(target=target, name=f"sitl-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        if self.frames is not None:
            self.frames.start()

    def stop(self) -> None:
        self._stop.set()
        if self.frames is not None:
            self.frames.stop()
        for th in self._threads:
            th.join(timeout=5.0)
        self.sock.close()

    def report(self) -> dict:
        """What happened, from the simulated world's truth: touchdown, landing error from the pad, faults, FDI."""
        v = self.vehicle
        out = {"t_s": v.t_s, "crash": self.world.crashed, "armed": self.armed,
               "pad_ne_m": list(self.pad_ne_m), "faults_injected": len(self.injected),
               "setpoints_received": self.setpoints_received, "errors": self.errors,
               "mission_items": len(self.missions[mavlink.MAV_MISSION_TYPE_MISSION]),
               "mission_items_reached": list(self.items_reached),
               "frames_sent": None if self.frames is None else self.frames.frames_sent}
        out.update(v.touchdown_report(self.pad_ne_m))
        if self.bank is not None:
            d = self.bank.decision
            out["fdi"] = {"detected_t_s": d.detected_t_s, "identified_rotor": d.identified_rotor,
                          "handled_rotor": d.handled_rotor}
        return out

    # ------------------------------------------------------------------ sending
    def _send(self, msg, peer: _Peer | None = None) -> None:
        """Send to one peer, or (None) to every fixed target and every live learned peer."""
        now = time.monotonic()
        with self._send_lock:
            peers = [peer] if peer is not None else [p for p in list(self._peers.values())
                                                    if p.fixed or now - p.last_rx < PEER_TIMEOUT_S]
            for p in peers:
                buf = msg.pack(p.mav)
                p.mav.seq = (p.mav.seq + 1) % 256
                try:
                    self.sock.sendto(buf, p.addr)
                except OSError:  # nobody listening, or the socket is closing
                    pass

    def statustext(self, severity: int, text: str) -> None:
        """A STATUSTEXT to every peer, in 50-character chunks (MAVLink 2 ``id`` / ``chunk_seq``) when longer."""
        self.events.append((self.vehicle.t_s, mavlink.enums["MAV_SEVERITY"][severity].name, text))
        data = text.encode("utf-8", "replace")
        if len(data) <= 50:
            self._send(mavlink.MAVLink_statustext_message(severity, data, 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")  # a chunk shorter than 50 ends the text
        for k, chunk in enumerate(chunks):
            self._send(mavlink.MAVLink_statustext_message(severity, chunk, self._statustext_id, k))

    def _ack(self, peer: _Peer, msg, command: int, result: int) -> None:
        self._send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), peer)

    # ------------------------------------------------------------------ receiving
    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.2)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            while True:
                try:
                    data, addr = self.sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break  # ICMP errors of an earlier send, or closing
                self._receive(data, addr)

    def _receive(self, data: bytes, addr: tuple[str, int]) -> None:
        with self._lock:
            peer = self._peers.get(addr)
            if peer is None:
                peer = self._peers[addr] = _Peer(addr, self._new_channel(), fixed=False)
            peer.last_rx = time.monotonic()
            try:
                msgs = peer.mav.parse_buffer(data) or []
            except mavlink.MAVError:
                self.errors += 1
                return
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    continue
                handler = getattr(self, "_on_" + msg.get_type().lower(), None)
                if handler is None or not self._for_me(msg):
                    continue
                try:
                    handler(peer, msg)
                except Exception as exc:  # a malformed request must not kill the link
                    self.errors += 1
                    self.statustext(mavlink.MAV_SEVERITY_ERROR, f"{msg.get_type()}: {exc.__class__.__name__}: {exc}")

    @staticmethod
    def _for_me(msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, SYSTEM_ID) and tc in (0, COMPONENT_ID)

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

    def _heartbeat_soon(self) -> None:
        """A HEARTBEAT on the next tick (after the command's ack) to show a new mode or arming state."""
        self._next_due[mavlink.MAVLINK_MSG_ID_HEARTBEAT] = 0.0

    def mode_name(self) -> str:
        main = next((k for k, v in MAIN_MODES.items() if v == self.main_mode), str(self.main_mode))
        if self.main_mode != AUTO:
            return main
        return "AUTO." + next((k for k, v in AUTO_SUB_MODES.items() if v == self.sub_mode), str(self.sub_mode))

    def _estimate(self):
        with self.world.lock:
            return self.vehicle.estimate(), self.vehicle.imu.copy(), float(self.vehicle.fs.collective_n[0])

    # ------------------------------------------------------------------ heartbeat, ping, time
    def _heartbeat(self):
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.main_mode in (AUTO, OFFBOARD):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.world.crashed:
            status = mavlink.MAV_STATE_EMERGENCY
        elif self.bank is not None and self.bank.decision.detected_t_s is not None \
                and self.bank.decision.handled_rotor is None and not self.bank.decision.withdrawn:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        custom = (self.main_mode << 16) | (self.sub_mode << 24)
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_AUTOPILOT_PX4, base, custom,
                                                 status, 3)

    def _on_heartbeat(self, peer, msg) -> None:
        pass  # the peer is live (its last_rx is set)

    def _on_ping(self, peer, msg) -> None:
        if msg.target_system == 0:
            self._send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()), peer)

    def _on_timesync(self, peer, msg) -> None:
        if msg.tc1 == 0:
            self._send(mavlink.MAVLink_timesync_message(int(self.vehicle.t_s * 1e9), msg.ts1,
                                                        msg.get_srcSystem(), msg.get_srcComponent()), peer)

    # ------------------------------------------------------------------ parameters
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

    # ------------------------------------------------------------------ commands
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
            result, after = handler(self, peer, msg, p, frame)
        self._ack(peer, msg, command, result)
        if after is not None:
            after()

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

    def _disarm(self, why: str) -> None:
        self.armed_idle = False
        self._steps = []
        if self.vehicle.mode != FlightMode.DISARMED:
            self.link.disarm(after_landing=not self.airborne)
        self._was_armed = False
        self.statustext(mavlink.MAV_SEVERITY_INFO, why)
        self._heartbeat_soon()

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

    def _takeoff_mode(self, alt: float) -> None:
        self._set_mode(AUTO, TAKEOFF)
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m above home")
        self._run_steps([_Step("takeoff", value=alt)], lambda: self._set_mode(AUTO, LOITER))

    def _cmd_land(self, peer, msg, p, frame):
        if not self.armed:
            return mavlink.MAV_RESULT_DENIED, None
        target = None
        if math.isfinite(p[4]) and math.isfinite(p[5]) and (p[4], p[5]) != (0.0, 0.0):
            target = self._global_ne(p[4], p[5])
        self._land_mode(target)
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _land_mode(self, target_ne=None) -> None:
        self._set_mode(AUTO, LAND)
        self._run_steps([_Step("land", target=target_ne)], lambda: None)

    def _cmd_rtl(self, peer, msg, p, frame):
        if not self.armed:
            return mavlink.MAV_RESULT_DENIED, None
        self._rtl_mode()
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _rtl_mode(self) -> None:
        self._set_mode(AUTO, RTL)
        self.statustext(mavlink.MAV_SEVERITY_INFO, "RTL: return to home")
        self._run_steps(self._rtl_steps(), lambda: None)

    def _rtl_steps(self) -> list[_Step]:
        st, _, _ = self._estimate()
        pos = np.array(st.pos_ned_m)
        up = -max(-pos[2], self.params["RTL_RETURN_ALT"])
        home = self.home_ned_m
        return [_Step("goto", target=np.array([pos[0], pos[1], up]), value=1.0),
                _Step("goto", target=np.array([home[0], home[1], up]), value=1.0),
                _Step("land", target=home[:2].copy())]

    def _cmd_loiter(self, peer, msg, p, frame):
        return self._mode_result(AUTO, LOITER), None

    def _cmd_set_mode(self, peer, msg, p, frame):
        if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED, None
        main = int(p[1])
        sub = int(p[2]) if math.isfinite(p[2]) else 0
        return self._mode_result(main, sub), None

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

    def _cmd_set_interval(self, peer, msg, p, frame):
        mid = int(p[0])
        if mid not in DEFAULT_RATES_HZ:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        us = p[1]
        if us == 0:
            self._intervals_s[mid] = 1.0 / DEFAULT_RATES_HZ[mid]
        elif us < 0:
            self._intervals_s[mid] = math.inf
        else:
            self._intervals_s[mid] = max(us * 1e-6, 1.0 / LOOP_RATE_HZ)
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _cmd_get_interval(self, peer, msg, p, frame):
        mid = int(p[0])
        if mid not in DEFAULT_RATES_HZ:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        iv = self._intervals_s[mid]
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

    def _cmd_inject_failure(self, peer, msg, p, frame):
        if self.params["SYS_FAILURE_EN"] != 1:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Failure injection disabled (SYS_FAILURE_EN 0)")
            return mavlink.MAV_RESULT_DENIED, None
        unit, kind = int(p[0]), int(p[1])
        instance = int(p[2]) if math.isfinite(p[2]) else 0
        if unit != mavlink.FAILURE_UNIT_SYSTEM_MOTOR or kind not in (mavlink.FAILURE_TYPE_OK, mavlink.FAILURE_TYPE_OFF):
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        if not 0 <= instance <= N_ROTORS or (kind == mavlink.FAILURE_TYPE_OFF and instance == 0):
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Failure injection: motor {instance} refused "
                            f"(one motor 1..{N_ROTORS} at a time)")
            return mavlink.MAV_RESULT_DENIED, None
        if kind == mavlink.FAILURE_TYPE_OFF:
            ev = self.link.inject_fault(instance, FaultKind.LOSS)
            self.injected.append(ev)
            text = f"Failure injected: motor {instance} off (total loss)"
        else:
            ev = self.link.clear_fault(instance or None)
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
        self._store_mission(mtype, up.items)
        self._mission_ack(peer, msg, mavlink.MAV_MISSION_ACCEPTED, mtype)

    @staticmethod
    def _check_item(msg) -> tuple[int, str] | None:
        if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            return None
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

    # ------------------------------------------------------------------ the navigator
    def _run_steps(self, steps: list[_Step], done) -> None:
        self._steps = steps
        self._on_steps_done = done
        self._step_nav()

    def _step_nav(self) -> None:
        """Start and finish the navigator's steps (each tick and on every new plan)."""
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
            self.link.goto(s.target, speed_m_s=s.speed_m_s or self._speed_m_s or self.params["MPC_XY_CRUISE"])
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
        return s.kind != "forever"

    # ------------------------------------------------------------------ coordinates
    def _global_ne(self, lat_deg: float, lon_deg: float) -> np.ndarray:
        return np.array(global_to_local(lat_deg, lon_deg, self.origin))

    def _alt_above_home(self, frame: int, z: float) -> float:
        """Metres above the take-off point of an altitude in ``frame`` (relative frames: above home)."""
        if GLOBAL_FRAMES.get(frame) == "rel":
            return float(z) - float(self.home_ned_m[2])
        return float(z) - self.origin.alt_amsl_m

    # ------------------------------------------------------------------ the autopilot loop
    def _autopilot_loop(self) -> None:
        period = 1.0 / LOOP_RATE_HZ
        next_wall = time.monotonic()
        while not self._stop.is_set():
            try:
                with self._lock:
                    self._tick()
            except Exception as exc:  # keep flying; say what went wrong
                self.errors += 1
                self.statustext(mavlink.MAV_SEVERITY_ERROR, f"autopilot: {exc.__class__.__name__}: {exc}")
            next_wall += period
            delay = next_wall - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_wall = time.monotonic()

    def _event(self, kind: str, text: str) -> None:
        sev = mavlink.MAV_SEVERITY_WARNING if kind == "reconfigure" else mavlink.MAV_SEVERITY_CRITICAL
        self.statustext(sev, text)

    def _tick(self) -> None:
        if self.bank is not None and self.params["FDI_EN"]:
            for s in self.link.fdi_samples():
                self._fdi_update(self.bank, self.link, s, self._event)
            self._fdi_status = self.bank.status()
        else:
            self.link.fdi_samples()  # keep the queue short
        self._flight_logic()
        self._step_nav()
        self._upload_timeout()
        self._telemetry()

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
            self._set_mode(AUTO, LOITER)

    def _upload_timeout(self) -> None:
        up = self._upload
        if up is not None and time.monotonic() - up.last_request > 0.5:
            if up.tries >= 5:
                self._upload = None
                self.statustext(mavlink.MAV_SEVERITY_WARNING, "Mission upload timed out")
            else:
                self._request_next()

    # ------------------------------------------------------------------ telemetry
    def _telemetry(self) -> None:
        now = time.monotonic()
        due = []
        for mid, iv in self._intervals_s.items():
            if math.isinf(iv) or now + 0.25 / LOOP_RATE_HZ < self._next_due[mid]:
                continue
            nxt = self._next_due[mid] + iv
            self._next_due[mid] = nxt if nxt > now - iv else now + iv
            due.append(mid)
        if not due:
            return
        snap = self._estimate()
        for mid in due:
            for msg in self._stream_messages(mid, snap):
                self._send(msg)

    def _one_shot(self, mid: int):
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version
        if mid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position
        if mid in DEFAULT_RATES_HZ and mid != mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            return lambda: self._stream_messages(mid, self._estimate())[0]
        return None

    def _stream_messages(self, mid: int, snap) -> list:
        st, imu, collective = snap
        t_ms = int(st.t_s * 1000.0)
        pos, vel = st.pos_ned_m, st.vel_ned_m_s
        roll, pitch, yaw = quat_to_euler(np.array(st.q_ned_frd))
        w = st.omega_frd_rad_s
        M = mavlink
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return [self._heartbeat()]
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return [M.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0)]
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            return [M.MAVLink_attitude_message(t_ms, roll, pitch, yaw, *w)]
        if mid == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return [M.MAVLink_attitude_quaternion_message(t_ms, *st.q_ned_frd, *w, [0.0] * 4)]
        if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return [M.MAVLink_local_position_ned_message(t_ms, *pos, *vel)]
        if mid == M.MAVLINK_MSG_ID_HIGHRES_IMU:
            alt_amsl = self.origin.alt_amsl_m - pos[2]
            pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt_amsl) ** 5.25588
            mag = _magnetometer_frd(st.q_ned_frd)
            return [M.MAVLink_highres_imu_message(int(st.t_s * 1e6), *imu[3:], *imu[:3], *mag, pressure_hpa, 0.0,
                                                  alt_amsl, 25.0, 0x1FFF, 0)]
        lat, lon = local_to_global(pos[0], pos[1], self.origin)
        alt_mm = int(round((self.origin.alt_amsl_m - pos[2]) * 1000))
        hdg = math.degrees(yaw) % 360.0
        if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            rel_mm = int(round((-pos[2] + self.home_ned_m[2]) * 1000))
            return [M.MAVLink_global_position_int_message(t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm,
                                                          rel_mm, *(int(round(v * 100)) for v in vel),
                                                          int(round(hdg * 100)) % 36000)]
        ground_speed = math.hypot(vel[0], vel[1])
        if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            cog = int(round(math.degrees(math.atan2(vel[1], vel[0])) % 360.0 * 100)) % 36000
            return [M.MAVLink_gps_raw_int_message(int(st.t_s * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                                  int(round(lon * 1e7)), alt_mm, 80, 120, int(ground_speed * 100),
                                                  cog, 14)]
        if mid == M.MAVLINK_MSG_ID_VFR_HUD:
            hover = self.vehicle.K.mass_kg * self.vehicle.K.gravity_m_s2
            throttle = int(min(100.0, max(0.0, 50.0 * collective / hover))) if self.armed else 0
            return [M.MAVLink_vfr_hud_message(ground_speed, ground_speed, int(hdg) % 360, throttle,
                                              self.origin.alt_amsl_m - pos[2], -vel[2])]
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return [M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, self._landed_state(st))]
        if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return [self._mission_current()]
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return [self._home_position()]
        if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            return [self._position_target(t_ms)]
        if mid == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            fs = self._fdi_status
            if fs is None:
                return []
            out = [M.MAVLink_named_value_float_message(t_ms, f"FDI_R{i}".encode(), float(r))
                   for i, r in enumerate(fs.residuals)]
            out.append(M.MAVLink_named_value_float_message(t_ms, b"FDI_THR", float(fs.thresholds[0])))
            return out
        return []

    def _position_target(self, t_ms: int):
        """The target in force: the offboard setpoint in OFFBOARD, else the flight computer's position target."""
        frame = mavlink.MAV_FRAME_LOCAL_NED
        if self.main_mode == OFFBOARD and self._sp is not None and self._sp[0] == "vel":
            mask = POS_IGNORE | ACC_IGNORE | 1024
            return mavlink.MAVLink_position_target_local_ned_message(t_ms, frame, mask, 0, 0, 0, *self._sp[1], 0, 0, 0,
                                                                     0, self._sp[2])
        with self.world.lock:
            pos = self.vehicle.sp.pos_ned_m.tolist()
        mask = VEL_IGNORE | ACC_IGNORE | 1024 | YAW_RATE_IGNORE
        return mavlink.MAVLink_position_target_local_ned_message(t_ms, frame, mask, *pos, 0, 0, 0, 0, 0, 0, 0, 0)

    def _landed_state(self, st) -> int:
        M = mavlink
        if self.vehicle.mode == FlightMode.TAKEOFF:
            return M.MAV_LANDED_STATE_TAKEOFF if self.armed else M.MAV_LANDED_STATE_ON_GROUND
        if not self.airborne:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.vehicle.mode == FlightMode.LAND:
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def _mission_current(self):
        in_mission = self.main_mode == AUTO and self.sub_mode == MISSION
        return mavlink.MAVLink_mission_current_message(self.current_seq, len(self.missions[0]), self.mission_state,
                                                       1 if in_mission else 2)

    def _home_position(self):
        h = self.home
        return mavlink.MAVLink_home_position_message(
            int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), int(round(h.alt_amsl_m * 1000)),
            *(float(x) for x in self.home_ned_m), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.vehicle.t_s * 1e6))

    def _autopilot_version(self):
        uid = 0x5F1700000000 + SYSTEM_ID
        return mavlink.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, uid)


#: the simulated Earth field (gauss, NED): 0.5 G pointing north, 60 deg down
MAG_FIELD_NED_G = 0.5 * np.array([math.cos(math.radians(60.0)), 0.0, math.sin(math.radians(60.0))])


def _magnetometer_frd(q_ned_frd) -> tuple[float, float, float]:
    """What a magnetometer (gauss, FRD) reads of :data:`MAG_FIELD_NED_G` at this attitude."""
    return tuple(float(x) for x in quat_to_dcm(np.array(q_ned_frd)).T @ MAG_FIELD_NED_G)


def _text(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


_COMMANDS = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: MavlinkSitl._cmd_arm,
    mavlink.MAV_CMD_NAV_TAKEOFF: MavlinkSitl._cmd_takeoff,
    mavlink.MAV_CMD_NAV_LAND: MavlinkSitl._cmd_land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: MavlinkSitl._cmd_rtl,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: MavlinkSitl._cmd_loiter,
    mavlink.MAV_CMD_DO_SET_MODE: MavlinkSitl._cmd_set_mode,
    mavlink.MAV_CMD_MISSION_START: MavlinkSitl._cmd_mission_start,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: MavlinkSitl._cmd_set_current,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: MavlinkSitl._cmd_change_speed,
    mavlink.MAV_CMD_DO_REPOSITION: MavlinkSitl._cmd_reposition,
    mavlink.MAV_CMD_DO_SET_HOME: MavlinkSitl._cmd_set_home,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: MavlinkSitl._cmd_set_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: MavlinkSitl._cmd_get_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: MavlinkSitl._cmd_request_message,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: MavlinkSitl._cmd_capabilities,
    mavlink.MAV_CMD_INJECT_FAILURE: MavlinkSitl._cmd_inject_failure,
    MAV_CMD_RECONFIGURE: MavlinkSitl._cmd_reconfigure,
}


def parse_home(text: str) -> Home:
    """``LAT,LON,ALT`` (degrees, degrees, m above sea level) as a :class:`Home`; ValueError when malformed."""
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--home must be LAT,LON,ALT (degrees, degrees, m above sea level), got {text!r}") from None
    if not (-89.0 <= lat <= 89.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise ValueError(f"--home {text!r}: latitude must be within -89..89 deg, longitude -180..180 deg")
    return Home(lat, lon, alt)


def build_sitl(*, seed: int = 0, home: Home = DEFAULT_HOME, mavlink_port: int = 14540, gcs_port: int = 14550,
               bind=("127.0.0.1", 0), fdi_enabled: bool = True, wind_m_s: float | None = None,
               params: dict | None = None, camera_bind: tuple[str, int] | None = None, camera_fps: float = 30.0,
               camera=None, pad_ne_m: tuple[float, float] = (0.0, 0.0)) -> MavlinkSitl:
    """A :class:`MavlinkSitl` in front of a new :class:`PacedWorld` (neither started).

    ``camera_bind`` (host, port; port 0 picks one): serve the simulated downward camera (``camera``,
    default the shipped SR305 model) as a frame stream (:mod:`onboard.sources.stream`) at
    ``camera_fps``, with the pad lying at ``pad_ne_m`` (north, east in m from the take-off point).
    """
    from onboard import params as params_mod
    from onboard.sim.realtime import PacedWorld

    ps = {kind: (params or {}).get(kind) or params_mod.load(kind) for kind in ("airframe", "controller", "sim", "fdi")}
    world = PacedWorld(seed, ps["airframe"], ps["controller"], ps["sim"], fdi_rate_hz=ps["fdi"]["fdi_rate_hz"],
                       wind_m_s=wind_m_s)
    targets = [("127.0.0.1", port) for port in (mavlink_port, gcs_port) if port]
    node = MavlinkSitl(world, airframe=ps["airframe"], fdi=ps["fdi"], home=home, targets=targets, bind=bind,
                       fdi_enabled=fdi_enabled)
    node.pad_ne_m = (float(pad_ne_m[0]), float(pad_ne_m[1]))
    if camera_bind is not None:
        from onboard.sources.sim import sim_camera_stream
        from onboard.vision.camera_files import default_camera_path, load_camera

        try:
            node.frames = sim_camera_stream(world, camera or load_camera(default_camera_path()), node.pad_ne_m,
                                            camera_fps, camera_bind, seed)
        except OSError:
            node.sock.close()
            raise
    return node
