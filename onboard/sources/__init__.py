"""Camera sources: where the onboard runner's frames come from (DESIGN.md section 9).

:class:`CameraSource` is the interface: :meth:`read` blocks until the next frame
and returns it with its exposure time on the vehicle clock (s), or None when the
source has ended (a video file) or was closed. Implementations: the simulated
camera (:mod:`onboard.sim.camera_source`), OpenCV devices and video files
(:mod:`onboard.sources.opencv`) and the frame stream of ``onboard sitl``
(:mod:`onboard.sources.stream`). :func:`open_source` opens one from the runner's
``--camera`` text.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Protocol

import numpy as np


class Frame(NamedTuple):
    image: np.ndarray  # grey, uint8, height x width
    t_s: float  # exposure time, vehicle clock
    index: int  # frame number from the source's start
    #: time.monotonic() at the exposure, where the source knows it (the simulated camera, the frame stream): for
    #: the runner's latency stages; None where it does not
    exposure_wall_s: float | None = None


class CameraSource(Protocol):
    def read(self) -> Frame | None: ...

    def close(self) -> None: ...


def open_source(spec: str, clock: Callable[[], float], size: tuple[int, int] | None = None) -> CameraSource | None:
    """``none`` -> None; ``udp://HOST:PORT`` -> a frame stream; else an OpenCV device number, /dev/videoN or video.

    ``clock`` stamps the frames (the flight link's clock); ``size`` (width, height) is what the camera
    model expects. Raises :class:`onboard.sources.opencv.CameraSourceError` or
    :class:`onboard.sources.stream.FrameStreamError` (both name what is wrong).
    """
    if spec == "none":
        return None
    if spec.startswith("udp://"):
        from onboard.sources.stream import FrameStreamSource, parse_stream_url

        host, port = parse_stream_url(spec)
        return FrameStreamSource(host, port, clock, size)
    from onboard.sources.opencv import OpenCvSource

    return OpenCvSource(spec, clock=clock)
