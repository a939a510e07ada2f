"""Camera sources: where the onboard runner's frames come from (DESIGN.md section 9).

:class:`CameraSource` is the interface: :meth:`read` blocks until the next frame
and returns it with its exposure time on the vehicle clock (s), or None when the
source has ended (a video file) or was closed. Implementations: the simulated
camera (:mod:`onboard.sources.sim`) and OpenCV devices and video files
(:mod:`onboard.sources.opencv`).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np


class Frame(NamedTuple):
    image: np.ndarray  # grey, uint8, height x width
    t_s: float  # exposure time, vehicle clock
    index: int  # frame number from the source's start


class CameraSource(Protocol):
    def read(self) -> Frame | None: ...

    def close(self) -> None: ...
