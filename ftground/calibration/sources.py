"""Where the views come from: image files (globs, folders, paths), a video file or a live camera, as grey
:class:`Frame` s."""

from __future__ import annotations

import glob as _glob
import re
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ftground.calibration.errors import CalibrationError

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm")


@dataclass
class Frame:
    """One input frame: grey image or why it could not be read."""

    source: str
    image: np.ndarray | None
    index: int = 0
    error: str | None = None


def _natural_key(p: str) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p)]


def expand_images(patterns: Iterable[str | Path]) -> list[Path]:
    """Files of glob patterns, folders (their image files) and plain paths, naturally sorted
    (image2 before image10), duplicates removed. Raises :class:`CalibrationError` when nothing matches."""
    out: list[Path] = []
    seen: set[str] = set()
    for pat in patterns:
        s = str(pat)
        p = Path(s).expanduser()
        if p.is_dir():
            found = [str(q) for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS]
            if not found:
                raise CalibrationError(f"{s}: the folder holds no image files ({', '.join(IMAGE_EXTENSIONS[:4])}, ...)")
        elif any(ch in s for ch in "*?["):
            found = [q for q in _glob.glob(str(p), recursive=True) if Path(q).is_file()]
            if not found:
                raise CalibrationError(f"no files match '{s}'")
        elif p.exists():
            if not p.is_file():
                raise CalibrationError(f"{s}: not a file")
            found = [str(p)]
        else:
            raise CalibrationError(f"{s}: no such file")
        for q in sorted(found, key=_natural_key):
            if q not in seen:
                seen.add(q)
                out.append(Path(q))
    if not out:
        raise CalibrationError("no images given (--images 'DIR/*.jpg', --video FILE or --device N)")
    return out


def frames_from_files(paths: Sequence[Path]) -> Iterator[Frame]:
    """Grey frames of image files, named by file name (by path where two files share a name)."""
    unique = len({Path(p).name for p in paths}) == len(paths)
    for i, p in enumerate(paths):
        p = Path(p)
        name = p.name if unique else str(p)
        try:
            size = p.stat().st_size
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) if size else None
        except (OSError, cv2.error) as exc:
            yield Frame(name, None, i, f"cannot read: {getattr(exc, 'strerror', None) or exc}")
            continue
        if img is None:
            yield Frame(name, None, i, "cannot read: not an image OpenCV can read" if size else
                        "cannot read: empty file")
        else:
            yield Frame(name, img, i)


def open_capture(video: str | Path | None = None, device: int | None = None) -> cv2.VideoCapture:
    """A ``cv2.VideoCapture`` of a video file or a camera number; :class:`CalibrationError` if it does not
    open or gives no frame. FFmpeg's own log lines are silenced (``OPENCV_FFMPEG_LOGLEVEL``, unless set)."""
    import os
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # read when OpenCV first opens a video
    if video is not None:
        p = Path(video)
        if not p.is_file():
            raise CalibrationError(f"{p}: no such video file")
        probe = cv2.VideoCapture(str(p))
        ok = probe.isOpened() and probe.read()[0]
        probe.release()
        if not ok:
            raise CalibrationError(f"{p}: OpenCV cannot open it as a video (not a video, or a codec it lacks)")
        return cv2.VideoCapture(str(p))
    cap = cv2.VideoCapture(int(device))  # type: ignore[arg-type]
    if not cap.isOpened():
        raise CalibrationError(f"camera {device}: cannot open it (no such device, busy, or no permission)")
    return cap


def frames_from_capture(cap: cv2.VideoCapture, name: str, step: int = 1, duration_s: float | None = None,
                        max_frames: int | None = None) -> Iterator[Frame]:
    """Every ``step``-th frame of a capture (grey), until it ends, ``duration_s`` of wall time passed
    (live cameras) or ``max_frames`` frames were yielded."""
    t0 = time.monotonic()
    i = n = 0
    try:
        while True:
            if duration_s is not None and time.monotonic() - t0 > duration_s:
                break
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            if i % step == 0:
                gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
                yield Frame(f"{name} frame {i}", gray, i)
                n += 1
                if max_frames is not None and n >= max_frames:
                    break
            i += 1
    finally:
        cap.release()
