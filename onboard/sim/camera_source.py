"""The simulated camera as a camera source: frames rendered from the real-time world's true pose.

Frames come at ``rate_hz`` on the wall clock, stamped with the world's time at
exposure, as the SR305 would deliver them; rendering takes real time, so a
frame is ready a few milliseconds after its exposure, like a real camera's.

A camera is a device of its own: by default (``in_process=False``) the frames are rendered in a child
process (:class:`_RenderProcess`), so that the 18-25 ms of CPU a 720p frame costs are not spent in the
runner's interpreter, where they held the GIL against the vision and control threads (the detection
waited for it: issue 18). The runner's acquisition thread takes the pose at the frame's exposure as
before, hands it to the child, and waits (without the GIL) for the frame, which comes back through
shared memory: the same frames, from the same random generator, with the same timestamps.
"""

from __future__ import annotations

import mmap
import os
import pickle
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from multiprocessing.connection import Connection

import numpy as np

from onboard.sim.camera import MILD, Degradation, SimCamera
from onboard.sources import Frame

#: how long the rendering process may take to start (s: it imports OpenCV and builds its textures)
RENDER_START_TIMEOUT_S = 60.0
#: the rendering process runs this much nicer than the runner: on the vehicle the camera is hardware of its own and
#: takes no CPU from the flight software, so on a shared (loaded) computer the simulated camera yields to the runner
#: (its frames come later and fewer, as the status's exposure_to_ready and frame counts show), not the other way round;
#: on an idle computer it changes nothing
RENDER_NICE = 10


class SimCameraSource:
    """Renders :class:`SimCamera` frames of ``world`` (a :class:`onboard.sim.realtime.PacedWorld`).

    ``in_process``: render on the calling thread (the runner's acquisition thread) instead of in a child
    process (module docstring); the frames are the same either way."""

    def __init__(self, world, sim_camera: SimCamera, rate_hz: float, degradation: Degradation,
                 rng: np.random.Generator, in_process: bool = False, render_nice: int = RENDER_NICE):
        if not rate_hz > 0:
            raise ValueError(f"camera rate must be positive, got {rate_hz} Hz")
        self.world, self.sim_camera, self.degradation, self.rng = world, sim_camera, degradation, rng
        self._period_s = 1.0 / rate_hz
        self._next_wall = time.monotonic()
        self._index = 0
        self._closed = threading.Event()
        self._renderer = None if in_process else _RenderProcess(sim_camera, degradation, rng, render_nice)

    def read(self) -> Frame | None:
        while not self._closed.is_set():
            delay = self._next_wall - time.monotonic()
            if delay > 0 and self._closed.wait(delay):
                return None
            # a late frame is not made up for: the next one is due a period from now
            self._next_wall = max(self._next_wall + self._period_s, time.monotonic())
            t_s, rb, wall_s = self.world.truth_snapshot_wall()
            if self._renderer is None:
                img = _render(self.sim_camera, rb, self.degradation, self.rng)
            else:
                img = self._renderer.render(rb, self.sim_camera.pad_pos_ne_m)
                if img is None and self._closed.is_set():
                    return None
            if img is None:
                continue  # the camera is at the ground: nothing to see
            frame = Frame(img, t_s, self._index, wall_s)
            self._index += 1
            return frame
        return None

    def close(self) -> None:
        self._closed.set()
        if self._renderer is not None:
            self._renderer.close()


class _RenderProcess:
    """A child process that renders the frames of a copy of ``sim_camera`` (the pad where the parent's copy says,
    at each frame), drawing on ``rng`` as the parent would (the generator travels to the child). One frame at a
    time: :meth:`render` sends the rigid-body state and the pad's place through a socket pair and blocks (the GIL
    let go) until the child has written the frame into a shared mapping, then copies it out."""

    def __init__(self, sim_camera: SimCamera, degradation: Degradation, rng: np.random.Generator,
                 nice: int = RENDER_NICE):
        cam = sim_camera.camera
        self.shape = (cam.height, cam.width)
        self._lock = threading.Lock()  # render() and close() from different threads
        self._closed = False
        shm_dir = "/dev/shm" if os.path.isdir("/dev/shm") else None
        fd, path = tempfile.mkstemp(prefix="onboard-camera-", dir=shm_dir)
        os.unlink(path)  # the child maps it through the descriptor it inherits: nothing is ever left behind
        parent_sock, child_sock = socket.socketpair()
        try:
            os.ftruncate(fd, cam.height * cam.width)
            self._map = mmap.mmap(fd, cam.height * cam.width)
            root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(x for x in (root, os.environ.get("PYTHONPATH")) if x))
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "import sys; from onboard.sim.camera_source import _render_child; "
                 "_render_child(int(sys.argv[1]), int(sys.argv[2]))", str(child_sock.fileno()), str(fd)],
                pass_fds=(child_sock.fileno(), fd), env=env, stdin=subprocess.DEVNULL)
            child_sock.close()
            self._sock = parent_sock  # shut down by close(): that wakes a render() blocked on the child
            self._conn = Connection(os.dup(parent_sock.fileno()))
            self._conn.send_bytes(pickle.dumps({
                "camera": cam, "pad": sim_camera.pad, "pad_yaw_rad": sim_camera.pad_yaw_rad,
                "ground_seed": sim_camera.ground_seed, "degradation": degradation, "rng": rng, "nice": nice}))
        except BaseException:
            self._kill()
            raise
        finally:
            os.close(fd)
        try:  # the camera is on before the flight: its first frame comes at once, as a powered-up camera's
            self._await_ready()
        except BaseException:
            self._kill()
            raise

    def _await_ready(self) -> None:
        try:
            if not self._conn.poll(RENDER_START_TIMEOUT_S):
                raise RuntimeError(f"the simulated camera's rendering process did not start within "
                                   f"{RENDER_START_TIMEOUT_S:g} s")
            reply = self._conn.recv_bytes()
        except (EOFError, OSError) as exc:
            raise RuntimeError(f"the simulated camera's rendering process ended as it started "
                               f"(exit status {self._proc.poll()})") from exc
        if reply != b"ready":
            raise RuntimeError(f"the simulated camera's rendering process failed: {reply.decode(errors='replace')}")

    def render(self, rb: np.ndarray, pad_ne_m) -> np.ndarray | None:
        """The frame of rigid-body state ``rb`` with the pad at ``pad_ne_m``; None with the camera at the ground
        (or once closed). RuntimeError when the child fails or has gone."""
        with self._lock:
            if self._closed:
                return None
            req = np.concatenate([np.asarray(rb, float)[:13], np.asarray(pad_ne_m, float)[:2]])
            try:
                self._conn.send_bytes(req.tobytes())
                reply = self._conn.recv_bytes()
            except (EOFError, OSError) as exc:
                if self._closed:
                    return None
                raise RuntimeError(f"the simulated camera's rendering process ended "
                                   f"(exit status {self._proc.poll()})") from exc
            if reply == b"frame":
                return np.frombuffer(self._map, np.uint8).reshape(self.shape).copy()
            if reply == b"none":
                return None
            raise RuntimeError(f"the simulated camera's rendering failed: {reply.decode(errors='replace')}")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:  # a render() blocked on the child returns; the child sees the end of its socket and exits
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        with self._lock:  # a render under way has returned
            self._conn.close()
            self._sock.close()
            try:  # it ends at once; a starved one (RENDER_NICE on a loaded computer) is not waited for long
                self._proc.wait(1.0)
            except subprocess.TimeoutExpired:
                self._kill()
            self._map.close()

    def _kill(self) -> None:
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()


def _render_child(fd: int, frame_fd: int) -> None:
    """The rendering process (:class:`_RenderProcess`): its setup, then one frame per request until the socket
    ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C: the parent ends this process
    conn = Connection(fd)
    try:
        init = pickle.loads(conn.recv_bytes())
        cam = init["camera"]
        shared = mmap.mmap(frame_fd, cam.height * cam.width)
        os.close(frame_fd)
        image = np.ndarray((cam.height, cam.width), np.uint8, buffer=shared)
        sim_camera = SimCamera(cam, init["pad"], pad_yaw_rad=init["pad_yaw_rad"], ground_seed=init["ground_seed"])
        degradation, rng = init["degradation"], init["rng"]
        # the first frame builds the tiled ground (about 50 MB): done here, at the parent's priority and before
        # "ready", on a generator of its own (the frames' generator is not drawn on), so the flight's first frame
        # costs what every other frame does
        warm = np.zeros(13)
        warm[2], warm[6] = -10.0, 1.0  # 10 m above the origin, level
        _render(sim_camera, warm, degradation, np.random.default_rng(0))
        os.nice(init["nice"])
    except Exception as exc:  # noqa: BLE001 (said to the parent, which raises it)
        conn.send_bytes(f"{type(exc).__name__}: {exc}".encode())
        return
    conn.send_bytes(b"ready")
    while True:
        try:
            req = np.frombuffer(conn.recv_bytes(), float)
        except (EOFError, OSError):
            return
        sim_camera.pad_pos_ne_m = req[13:15].copy()
        try:
            img = _render(sim_camera, req[:13], degradation, rng)
        except Exception as exc:  # noqa: BLE001 (said to the parent, which raises it)
            conn.send_bytes(f"{type(exc).__name__}: {exc}".encode())
            continue
        if img is None:
            conn.send_bytes(b"none")
        else:
            image[...] = img
            conn.send_bytes(b"frame")


def _render(sim_camera: SimCamera, rb: np.ndarray, degradation: Degradation, rng: np.random.Generator,
            encode: bool = False):
    """The frame of rigid-body state ``rb``; None with the camera at the ground."""
    try:
        return sim_camera.render(rb[0:3], rb[6:10], rb[10:13], rb[3:6], degradation, rng, encode=encode)
    except ValueError:
        return None


def sim_camera_stream(world, camera, pad_ne_m, rate_hz: float, bind: tuple[str, int], seed: int):
    """The simulated downward camera of ``world`` as a frame stream (not started), the pad at ``pad_ne_m``.

    ``world`` is anything with ``truth_snapshot_wall()`` (a :class:`onboard.sim.realtime.PacedWorld`, the
    UART flight computer); frames are degraded as the runner's simulated camera's ("mild") and seeded from
    ``seed`` as it is. Raises OSError when ``bind`` cannot be had.
    """
    from onboard.sources.stream import EncodedFrame, FrameStreamServer
    from onboard.vision.pad import PadLayout

    sim_camera = SimCamera(camera, PadLayout(), pad_pos_ne_m=pad_ne_m)
    rng = np.random.default_rng([seed, 1])

    def produce() -> EncodedFrame | None:
        t_s, rb, wall_s = world.truth_snapshot_wall()
        jpeg = _render(sim_camera, rb, MILD, rng, encode=True)
        return None if jpeg is None else EncodedFrame(jpeg, t_s, wall_s, camera.width, camera.height)
    return FrameStreamServer(produce, rate_hz, bind=bind)
