"""Frames from OpenCV: a V4L2 camera (``/dev/videoN`` or its number) or a video file.

A video file is played at its own frame rate (or ``fps``) on the wall clock, so
that the runner sees it as it would see the camera that recorded it. Colour
frames are converted to grey, the detector's input.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

import cv2

from onboard.sources import Frame


class CameraSourceError(RuntimeError):
    """A camera or video that cannot be opened or read."""


class OpenCvSource:
    """``target``: a device number (``"0"``), a device path (``/dev/video0``) or a video file."""

    def __init__(self, target: str, clock: Callable[[], float], fps: float | None = None,
                 size: tuple[int, int] | None = None):
        self.target = target
        self._clock = clock
        device = int(target) if target.isdigit() else target
        is_file = isinstance(device, str) and not device.startswith("/dev/")
        if is_file and not Path(device).is_file():
            raise CameraSourceError(f"{target}: no such video file or camera")
        self._cap = cv2.VideoCapture(device)
        if not self._cap.isOpened():
            raise CameraSourceError(f"{target}: OpenCV cannot open it as a camera or a video")
        if size is not None and not is_file:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
        rate = fps or (self._cap.get(cv2.CAP_PROP_FPS) if is_file else 0.0) or 30.0
        self._period_s = 1.0 / rate if is_file else 0.0  # a live camera paces itself
        self._next_wall = time.monotonic()
        self._index = 0
        self._closed = threading.Event()

    @property
    def frame_size(self) -> tuple[int, int]:
        """(width, height) px of the frames, as the camera or video reports it when opened."""
        return int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))

    def read(self) -> Frame | None:
        if self._closed.is_set():
            return None
        if self._period_s:
            delay = self._next_wall - time.monotonic()
            if delay > 0 and self._closed.wait(delay):
                return None
            self._next_wall = max(self._next_wall + self._period_s, time.monotonic() - self._period_s)
        ok, img = self._cap.read()
        if not ok or img is None:
            return None
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        frame = Frame(img, self._clock(), self._index)
        self._index += 1
        return frame

    def close(self) -> None:
        self._closed.set()
        self._cap.release()
