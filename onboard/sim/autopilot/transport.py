"""The simulated autopilot's UDP transport: the socket, its peers and their MAVLink channels.

Links
-----
One UDP socket (bound to ``bind``, by default an ephemeral port on 127.0.0.1) talks to every
peer: it sends to the fixed targets (the offboard API port 14540 and the GCS port 14550, as
PX4 SITL does, whether anyone listens or not) and to whoever else sends it a packet (an
address that has been silent for :data:`PEER_TIMEOUT_S` is forgotten). Each peer is its own
channel, with its own parser and its own outgoing sequence numbers, so that a message meant
for one peer (a command ack, the mission protocol, a parameter list) leaves no gap in the
others' sequence, and its own telemetry profile (``onboard`` for the offboard API target,
``normal`` for the GCS target and learned peers: :mod:`~onboard.sim.autopilot.telemetry`).
Broadcasts (STATUSTEXT, a changed parameter) go to all.

A received message goes to the handler ``_on_<message name>`` of the composed autopilot (each job's
mixin has its own), if it is addressed to this system and component. HEARTBEAT, PING and TIMESYNC
are answered here.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from dataclasses import dataclass, field

from onboard.sim.autopilot.common import COMPONENT_ID, SYSTEM_ID, mavlink

#: a learned peer silent this long is forgotten (the fixed targets never are)
PEER_TIMEOUT_S = 10.0


@dataclass
class _Peer:
    addr: tuple[str, int]
    mav: mavlink.MAVLink
    fixed: bool
    last_rx: float = -math.inf
    profile: str = "normal"  # the telemetry profile (onboard: the offboard API link; normal: ground stations)
    intervals: dict = field(default_factory=dict)  # message id -> stream interval (s, inf: off)
    next_due: dict = field(default_factory=dict)  # message id -> when it is due (time.monotonic)


class Transport:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the socket, the peers, sending and receiving.

    The composed class provides ``_lock`` (held while a packet's messages are handled), ``_stop`` and
    ``errors``; :class:`~onboard.sim.autopilot.telemetry.TelemetryScheduler` provides ``statustext`` and
    ``_init_peer_streams``.
    """

    def _init_transport(self, targets, bind) -> None:
        """The socket, bound to ``bind``, and the fixed ``targets`` (host, port[, profile]) as peers (profile
        ``onboard`` by default)."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self._peers: dict[tuple[str, int], _Peer] = {}
        for host, port, *profile in targets:
            addr = (socket.gethostbyname(host), int(port))
            self._peers[addr] = _Peer(addr, self._new_channel(), fixed=True, profile=(profile or ["onboard"])[0])
        self._send_lock = threading.Lock()

    @staticmethod
    def _new_channel() -> mavlink.MAVLink:
        mav = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        mav.robust_parsing = True
        return mav

    # ------------------------------------------------------------------ sending
    def _live_peers(self, now: float) -> list[_Peer]:
        """Every fixed target and every learned peer heard from in the last :data:`PEER_TIMEOUT_S`."""
        return [p for p in list(self._peers.values()) if p.fixed or now - p.last_rx < PEER_TIMEOUT_S]

    def _send(self, msg, peer: _Peer | None = None) -> None:
        """Send to one peer, or (None) to every fixed target and every live learned peer."""
        now = time.monotonic()
        with self._send_lock:
            peers = [peer] if peer is not None else self._live_peers(now)
            for p in peers:
                buf = msg.pack(p.mav)
                p.mav.seq = (p.mav.seq + 1) % 256
                try:
                    self.sock.sendto(buf, p.addr)
                except OSError:  # nobody listening, or the socket is closing
                    pass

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
                self._init_peer_streams(peer)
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

    # ------------------------------------------------------------------ heartbeat, ping, time
    def _on_heartbeat(self, peer, msg) -> None:
        pass  # the peer is live (its last_rx is set)

    def _on_ping(self, peer, msg) -> None:
        if msg.target_system == 0:
            self._send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()), peer)

    def _on_timesync(self, peer, msg) -> None:
        if msg.tc1 == 0:  # a request: answer with our clock (the dialect's TIMESYNC has no target fields)
            self._send(mavlink.MAVLink_timesync_message(int(self.vehicle.t_s * 1e9), msg.ts1), peer)
