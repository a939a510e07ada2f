"""The simulated camera as a camera source: frames rendered from the real-time world's true pose.

Frames come at ``rate_hz`` on the wall clock, stamped with the world's time at
exposure, as the SR305 would deliver them; rendering takes real time, so a
frame is ready a few milliseconds after its exposure, like a real camera's.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from onboard.sim.camera import MILD, Degradation, SimCamera
from onboard.sources import Frame


class SimCameraSource:
    """Renders :class:`SimCamera` frames of ``world`` (a :class:`onboard.sim.realtime.PacedWorld`)."""

    def __init__(self, world, sim_camera: SimCamera, rate_hz: float, degradation: Degradation,
                 rng: np.random.Generator):
        if not rate_hz > 0:
            raise ValueError(f"camera rate must be positive, got {rate_hz} Hz")
        self.world, self.sim_camera, self.degradation, self.rng = world, sim_camera, degradation, rng
        self._period_s = 1.0 / rate_hz
        self._next_wall = time.monotonic()
        self._index = 0
        self._closed = threading.Event()

    def read(self) -> Frame | None:
        while not self._closed.is_set():
            delay = self._next_wall - time.monotonic()
            if delay > 0 and self._closed.wait(delay):
                return None
            # a late frame is not made up for: the next one is due a period from now
            self._next_wall = max(self._next_wall + self._period_s, time.monotonic())
            t_s, rb, wall_s = self.world.truth_snapshot_wall()
            img = _render(self.sim_camera, rb, self.degradation, self.rng)
            if img is None:
                continue  # the camera is at the ground: nothing to see
            frame = Frame(img, t_s, self._index, wall_s)
            self._index += 1
            return frame
        return None

    def close(self) -> None:
        self._closed.set()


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
