"""The frame stream: camera frames as JPEG over UDP, from ``onboard sitl`` to the onboard runner.

A flight computer on the other side of a MAVLink link does not carry the camera; on the
real vehicle the camera hangs off the companion computer. In simulation the camera is
rendered where the world is, in ``onboard sitl``, and :class:`FrameStreamServer` sends
its frames to whoever asks; :class:`FrameStreamSource` is the runner's camera source
for ``--camera udp://HOST:PORT``. The datagrams are specified in PROTOCOL.md ("Frame
stream"); in short:

- a receiver sends ``HELLO`` (``FTCH`` + version) to the server's port at least every
  :data:`HELLO_PERIOD_S` and ``BYE`` (``FTCB``) when it closes; the server sends to each
  receiver heard within :data:`SUBSCRIBER_TIMEOUT_S`, and renders nothing while nobody
  listens;
- a frame is one JPEG file cut into chunks of at most :data:`CHUNK_BYTES`, each behind a
  42-byte header (magic ``FTCF``, version, frame number, chunk number and count, the
  exposure time on the vehicle clock in microseconds, the frame's age when sent in
  microseconds, width, height, the JPEG's length and the chunk's offset in it);
- the receiver keeps the frame being assembled and drops it when a newer one starts
  (the newest frame wins, as in the runner's acquisition thread), and stamps a
  complete frame on its own clock as the arrival of its last chunk minus its age (so
  that decoding counts as latency): the one-way time on the link is taken as zero,
  which on loopback is a fraction of a millisecond.

Nothing a datagram says is trusted: a wrong magic, version, length or offset, a JPEG
whose CRC-32 does not match or that does not decode, is counted (:class:`StreamStats`)
and dropped, never raised.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
import time
import zlib
from dataclasses import dataclass
from typing import Callable, NamedTuple

import cv2
import numpy as np

from onboard.sources import Frame

log = logging.getLogger(__name__)

VERSION = 1
MAGIC_FRAME, MAGIC_HELLO, MAGIC_BYE = b"FTCF", b"FTCH", b"FTCB"
#: magic, version, flags (0), frame number, chunk number, chunk count, exposure (us, vehicle clock),
#: age when sent (us), width, height, JPEG length, chunk offset, CRC-32 of the whole JPEG
HEADER = struct.Struct("<4sBBIHHQIHHIII")
CHUNK_BYTES = 60_000  # a loopback datagram holds 65 507 bytes
MAX_JPEG_BYTES = 8_000_000
DEFAULT_PORT = 5600  # the port ground stations expect video on
HELLO_PERIOD_S = 0.5
SUBSCRIBER_TIMEOUT_S = 3.0
#: frame numbers that go back after this long without a chunk are a restarted server, not late chunks
RESTART_GAP_S = 1.0


class FrameStreamError(ValueError):
    """A frame-stream address that cannot be used, or frames that do not fit the camera."""


def parse_stream_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> (host, port); FrameStreamError naming what is wrong."""
    if not url.startswith("udp://"):
        raise FrameStreamError(f"frame stream {url!r}: expected udp://HOST:PORT (e.g. udp://127.0.0.1:5600)")
    host, sep, port = url[len("udp://"):].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535:
        raise FrameStreamError(f"frame stream {url!r}: expected udp://HOST:PORT with a port 1..65535")
    return host, int(port)


class EncodedFrame(NamedTuple):
    jpeg: bytes
    t_s: float  # exposure, vehicle clock
    current_wall_s: float  # time.monotonic() when the vehicle clock read t_s
    width: int
    height: int


def pack_frame(index: int, frame: EncodedFrame, age_s: float, chunk_bytes: int = CHUNK_BYTES) -> list[bytes]:
    """The datagrams of one frame (PROTOCOL.md, "Frame stream")."""
    data = frame.jpeg
    if not 0 < len(data) <= MAX_JPEG_BYTES:
        raise ValueError(f"a frame of {len(data)} bytes cannot be streamed (1..{MAX_JPEG_BYTES})")
    n = -(-len(data) // chunk_bytes)
    if n > 0xFFFF:
        raise ValueError(f"{n} chunks: use larger chunks")
    t_us = max(0, round(frame.t_s * 1e6))
    age_us = min(0xFFFFFFFF, max(0, round(age_s * 1e6)))
    crc = zlib.crc32(data)
    return [HEADER.pack(MAGIC_FRAME, VERSION, 0, index & 0xFFFFFFFF, k, n, t_us, age_us, frame.width, frame.height,
                        len(data), k * chunk_bytes, crc) + data[k * chunk_bytes:(k + 1) * chunk_bytes]
            for k in range(n)]


@dataclass
class StreamStats:
    datagrams: int = 0
    bytes: int = 0
    frames: int = 0  # complete and decoded
    incomplete: int = 0  # dropped for a newer frame before all their chunks came
    bad_datagrams: int = 0  # wrong magic, version, sizes or offsets
    bad_frames: int = 0  # all chunks came but the JPEG's CRC-32 did not match or it did not decode
    late: int = 0  # chunks of a frame already delivered or given up (reordered or repeated datagrams)


class FrameStreamServer:
    """Sends the frames ``produce()`` makes, at ``rate_hz`` on the wall clock, to every receiver that asks.

    ``produce()`` returns an :class:`EncodedFrame`, or None when there is nothing to see (the
    camera at the ground). It is called only while a receiver listens.
    """

    def __init__(self, produce: Callable[[], EncodedFrame | None], rate_hz: float,
                 bind: tuple[str, int] = ("127.0.0.1", DEFAULT_PORT), chunk_bytes: int = CHUNK_BYTES):
        if not rate_hz > 0:
            raise ValueError(f"the frame rate must be positive, got {rate_hz} Hz")
        if not 512 <= chunk_bytes <= CHUNK_BYTES:
            raise ValueError(f"chunk size {chunk_bytes} must be within 512..{CHUNK_BYTES} bytes")
        self.produce, self.period_s, self.chunk_bytes = produce, 1.0 / rate_hz, chunk_bytes
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        self.address = self.sock.getsockname()
        self._subscribers: dict[tuple[str, int], float] = {}  # address -> monotonic time of its last hello
        self._lock = threading.Lock()
        self._heard = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.frames_sent = 0
        self.idle_passes = 0  # times the sender found nobody listening and waited (at most 0.5 s each)
        self.produce_errors = 0
        self.send_errors = 0
        self.bad_requests = 0

    def start(self) -> "FrameStreamServer":
        for name, fn in (("rx", self._rx_loop), ("tx", self._tx_loop)):
            th = threading.Thread(target=fn, name=f"frame-stream-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def stop(self) -> None:
        self._stop.set()
        self._heard.set()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        for th in self._threads:
            th.join(timeout=5.0)
        self.sock.close()

    @property
    def subscribers(self) -> list[tuple[str, int]]:
        now = time.monotonic()
        with self._lock:
            return [a for a, t in self._subscribers.items() if now - t <= SUBSCRIBER_TIMEOUT_S]

    def _rx_loop(self) -> None:
        self.sock.settimeout(0.5)
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(64)
            except socket.timeout:
                continue
            except OSError:
                return  # closed
            if len(data) < 5 or data[:4] not in (MAGIC_HELLO, MAGIC_BYE) or data[4] != VERSION:
                self.bad_requests += 1
                continue
            with self._lock:
                if data[:4] == MAGIC_HELLO:
                    self._subscribers[addr] = time.monotonic()
                    self._heard.set()
                else:
                    self._subscribers.pop(addr, None)

    def _tx_loop(self) -> None:
        next_wall = time.monotonic()
        index = 0
        while not self._stop.is_set():
            targets = self.subscribers
            if not targets:
                self._heard.clear()
                self._heard.wait(0.5)
                self.idle_passes += 1
                next_wall = time.monotonic()
                continue
            delay = next_wall - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            next_wall = max(next_wall + self.period_s, time.monotonic())  # a late frame is not made up for
            try:
                frame = self.produce()
            except Exception:  # a renderer bug must not silently end the stream: say it, try the next frame
                self.produce_errors += 1
                log.exception("frame stream: producing a frame failed")
                continue
            if frame is None:
                continue
            datagrams = pack_frame(index, frame, time.monotonic() - frame.current_wall_s, self.chunk_bytes)
            index += 1
            for addr in targets:
                try:
                    for d in datagrams:
                        self.sock.sendto(d, addr)
                except OSError:  # a receiver that went away (ICMP unreachable) or a full buffer: the next frame
                    self.send_errors += 1
            self.frames_sent += 1


class FrameStreamSource:
    """The runner's camera source for a frame stream at ``(host, port)``; frames stamped on ``clock`` (s).

    ``size`` (width, height): the size the camera model expects; frames of another size raise
    :class:`FrameStreamError` from :meth:`read` (a detector fed them would measure wrong poses).
    """

    def __init__(self, host: str, port: int, clock: Callable[[], float], size: tuple[int, int] | None = None):
        self.server = (socket.gethostbyname(host), int(port))
        self._clock = clock
        self.size = size
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if self.server[0].startswith("127.") else "0.0.0.0", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.settimeout(0.1)
        self.stats = StreamStats()
        self.last_age_s: float | None = None  # the newest frame's age when the server sent it
        self._closed = threading.Event()
        self._last_hello = -float("inf")
        self._index = 0
        self._cur: int | None = None  # frame being assembled
        self._parts: dict[int, bytes] = {}
        self._n = 0
        self._length = 0
        self._complete = False
        self._crc = 0
        self._last_s = -float("inf")  # monotonic time of the last chunk taken

    def _hello(self) -> None:
        now = time.monotonic()
        if now - self._last_hello >= HELLO_PERIOD_S:
            self._last_hello = now
            try:
                self.sock.sendto(MAGIC_HELLO + bytes([VERSION]), self.server)
            except OSError:
                pass  # the server is not up yet: asked again

    def read(self) -> Frame | None:
        """The next complete frame; blocks until one comes; None once closed."""
        while not self._closed.is_set():
            self._hello()
            try:
                data = self.sock.recv(65_536)
            except socket.timeout:
                continue
            except OSError:  # closed, or the server's port refused the hello (ICMP): ask again
                if self._closed.is_set():
                    return None
                time.sleep(0.05)
                continue
            frame = self.feed(data)
            if frame is not None:
                return frame
        return None

    def feed(self, data: bytes) -> Frame | None:
        """One datagram; the frame it completes, if it does."""
        arrival_s = self._clock()  # the frame is stamped from its last chunk's arrival, before decoding
        st = self.stats
        st.datagrams += 1
        st.bytes += len(data)
        if len(data) <= HEADER.size:
            st.bad_datagrams += 1
            return None
        magic, version, _flags, idx, k, n, t_us, age_us, w, h, length, offset, crc = HEADER.unpack_from(data)
        chunk = data[HEADER.size:]
        if (magic != MAGIC_FRAME or version != VERSION or not 0 < length <= MAX_JPEG_BYTES or not k < n
                or offset + len(chunk) > length or w == 0 or h == 0):
            st.bad_datagrams += 1
            return None
        now = time.monotonic()
        if self._cur is None or idx != self._cur:
            # an older number: a late chunk, unless the stream was silent a while (a restarted server counts anew)
            if self._cur is not None and not self._newer(idx, self._cur) and now - self._last_s < RESTART_GAP_S:
                st.late += 1  # a chunk of a frame already delivered or given up
                return None
            if self._parts:
                st.incomplete += 1
            self._cur, self._parts, self._n, self._length, self._complete = idx, {}, n, length, False
            self._crc = crc
        elif self._complete:
            st.late += 1  # a repeated chunk of the frame just delivered
            return None
        elif n != self._n or length != self._length or crc != self._crc:
            st.bad_datagrams += 1
            return None
        self._last_s = now
        self._parts[offset] = chunk
        if len(self._parts) < n:
            return None
        jpeg = b"".join(self._parts[o] for o in sorted(self._parts))
        self._parts, self._complete = {}, True
        if len(jpeg) != length or zlib.crc32(jpeg) != self._crc:
            st.bad_frames += 1
            return None
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is None or img.shape != (h, w):
            st.bad_frames += 1
            return None
        if self.size is not None and (w, h) != tuple(self.size):
            raise FrameStreamError(f"the frame stream sends {w}x{h} frames but the camera model is "
                                   f"{self.size[0]}x{self.size[1]}: give the camera file of the streamed camera")
        st.frames += 1
        self.last_age_s = age_us * 1e-6
        frame = Frame(img, arrival_s - self.last_age_s, self._index, now - self.last_age_s)
        self._index += 1
        return frame

    @staticmethod
    def _newer(a: int, b: int) -> bool:
        """Frame number ``a`` comes after ``b`` (32-bit wrap)."""
        return 0 < (a - b) & 0xFFFFFFFF < 0x80000000

    def close(self) -> None:
        if self._closed.is_set():
            return
        self._closed.set()
        try:
            self.sock.sendto(MAGIC_BYE + bytes([VERSION]), self.server)
        except OSError:
            pass
        self.sock.close()
