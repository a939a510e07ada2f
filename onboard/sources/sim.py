"""The simulated camera as a camera source: frames rendered from the real-time world's true pose.

Frames come at ``rate_hz`` on the wall clock, stamped with the world's time at
exposure, as the SR305 would deliver them; rendering takes real time, so a
frame is ready a few milliseconds after its exposure, like a real camera's.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from onboard.sim.camera import Degradation, SimCamera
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
            t_s, rb = self.world.truth_snapshot()
            try:
                img = self.sim_camera.render(rb[0:3], rb[6:10], rb[10:13], rb[3:6], self.degradation, self.rng)
            except ValueError:
                continue  # the camera is at the ground: nothing to see
            frame = Frame(img, t_s, self._index)
            self._index += 1
            return frame
        return None

    def close(self) -> None:
        self._closed.set()
