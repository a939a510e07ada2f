"""The whole run: detect the board in every frame, select the views, calibrate, judge (:func:`run_calibration`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ftground.calibration.boards import BoardSpec
from ftground.calibration.detection import BoardDetector, Detection, diagnose_no_board
from ftground.calibration.errors import CalibrationError
from ftground.calibration.selection import Dropped, select_views
from ftground.calibration.solve import MIN_VIEWS, CalibrationResult, _calib_flags, calibrate_views
from ftground.calibration.sources import Frame
from ftground.calibration.verdict import BARS, Bars, judge


@dataclass
class RunOutcome:
    detections: list[Detection]
    result: CalibrationResult
    sample: np.ndarray | None  # one used frame (grey), for the report's undistorted picture
    frames: int


def collect(frames: Iterable[Frame], spec: BoardSpec, *, video: bool = False,
            progress: Callable[[int, Detection], None] | None = None, keep_frames: int = 3,
            stop_on_interrupt: bool = False
            ) -> tuple[list[Detection], list[Dropped], dict[str, np.ndarray], list[np.ndarray]]:
    """Detect the board in every frame. Returns the detections, the unreadable frames, the grey images of
    the ``keep_frames`` views with the most corners (by source, fullest first) and up to 3 frames without
    a board (for :func:`diagnose_no_board`). ``stop_on_interrupt``: Ctrl-C ends the frames (a live
    camera) instead of the run."""
    detector = BoardDetector(spec)
    detections: list[Detection] = []
    unreadable: list[Dropped] = []
    best: list[tuple[int, int, str, np.ndarray]] = []  # (corners, -order, source, image): the fullest views
    misses: list[np.ndarray] = []
    prev: Detection | None = None
    first_size: tuple[int, int] | None = None
    try:
        for k, fr in enumerate(frames):
            if fr.image is None:
                unreadable.append(Dropped(fr.source, fr.error or "cannot read", "unreadable"))
                d = Detection(fr.source, None, reason=fr.error, index=fr.index)
            else:
                h, w = fr.image.shape[:2]
                if first_size is None:
                    first_size = (w, h)
                if (w, h) != first_size:
                    d = Detection(fr.source, (w, h), reason=f"image size {w} x {h} differs from the first image's "
                                  f"{first_size[0]} x {first_size[1]}", index=fr.index)
                    unreadable.append(Dropped(fr.source, d.reason, "size"))
                else:
                    d = detector.detect(fr.image, fr.source, fr.index)
                    if d.found:
                        if video and prev is not None and prev.found and fr.index > prev.index:
                            common, ia, ib = np.intersect1d(prev.ids, d.ids, return_indices=True)
                            if len(common) >= 4:
                                move = np.linalg.norm(prev.image_px[ia] - d.image_px[ib], axis=1)
                                d.motion_px = float(np.median(move)) / (fr.index - prev.index)
                        if len(best) < keep_frames or d.n > best[-1][0]:
                            best.append((d.n, -k, fr.source, fr.image))
                            best.sort(key=lambda b: (b[0], b[1]), reverse=True)
                            del best[keep_frames:]
                    elif len(misses) < 3:
                        misses.append(fr.image)
            detections.append(d)
            prev = d
            if progress is not None:
                progress(k, d)
    except KeyboardInterrupt:
        if not stop_on_interrupt:
            raise
    samples = {src: img for _, _, src, img in best}
    return detections, unreadable, samples, misses


def run_calibration(frames: Iterable[Frame], spec: BoardSpec, *, video: bool = False, max_views: int | None = None,
                    max_blur_px: float = 2.5, still_px: float | None = None, dist_coeffs: int = 5,
                    duplicate_frac: float = 0.02, name: str = "camera", R_b_c: np.ndarray | None = None,
                    t_b_c_m: np.ndarray | None = None, bars: Bars = BARS,
                    progress: Callable[[int, Detection], None] | None = None,
                    stop_on_interrupt: bool = False) -> RunOutcome:
    """Detect, select, calibrate and judge. Raises :class:`CalibrationError` for input that cannot give a
    calibration (nothing readable, the board in no frame, too few views), naming why."""
    _calib_flags(dist_coeffs)
    detections, unreadable, samples, misses = collect(frames, spec, video=video, progress=progress,
                                                      stop_on_interrupt=stop_on_interrupt)
    n_frames = len(detections)
    if n_frames == 0:
        raise CalibrationError("no frames to calibrate from (the video is empty or unreadable)")
    if len(unreadable) == n_frames:
        first = unreadable[0]
        raise CalibrationError(f"none of the {n_frames} files can be read as an image ({first.source}: {first.reason})"
                               if n_frames > 1 else f"{first.source}: {first.reason}")
    found = [d for d in detections if d.found]
    if not found:
        what = "frames" if video else "images"
        raise CalibrationError(f"the board ({spec.describe()}) is in none of the {n_frames - len(unreadable)} "
                               f"readable {what}: {diagnose_no_board(misses, spec)}")
    views, dropped = select_views(found, spec, max_blur_px=max_blur_px, duplicate_frac=duplicate_frac,
                                  max_views=max_views, still_px=still_px if video else None)
    no_board = [Dropped(d.source, d.reason or "no board", "no_board") for d in detections
                if not d.found and d.image_px is None and d.reason and d.size is not None
                and not d.reason.startswith("image size")]
    all_dropped = unreadable + no_board + dropped
    if len(views) < MIN_VIEWS:
        why = _summary_of_drops(all_dropped)
        raise CalibrationError(f"only {len(views)} usable view{'s' if len(views) != 1 else ''} of the board in "
                               f"{n_frames} {'frames' if video else 'images'} (at least {MIN_VIEWS} needed, 15 for a "
                               f"good calibration){': ' + why if why else ''}")
    result = calibrate_views(views, spec, dist_coeffs=dist_coeffs, dropped=all_dropped, name=name, R_b_c=R_b_c,
                             t_b_c_m=t_b_c_m)
    result.verdict = judge(result, bars)
    used = {v.source for v in result.views}
    sample = next((img for src, img in samples.items() if src in used), next(iter(samples.values()), None))
    return RunOutcome(detections, result, sample, n_frames)


def _summary_of_drops(dropped: Sequence[Dropped]) -> str:
    counts: dict[str, int] = {}
    for d in dropped:
        counts[d.kind] = counts.get(d.kind, 0) + 1
    words = {"unreadable": "unreadable", "no_board": "without the board", "blurred": "blurred", "moving": "moving",
             "duplicate": "near-duplicates", "outlier": "outliers", "size": "of another size"}
    return ", ".join(f"{n} {words.get(k, k)}" for k, n in counts.items())
