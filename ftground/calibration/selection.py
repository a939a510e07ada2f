"""Choosing the views to calibrate from: blurred, moving and near-duplicate views dropped (each with its
reason, a :class:`Dropped`), the rest spread over the image."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from ftground.calibration.boards import BoardSpec
from ftground.calibration.detection import Detection


@dataclass
class Dropped:
    source: str
    reason: str
    kind: str  # unreadable | no_board | blurred | moving | duplicate | outlier | size


def _signature(det: Detection, spec: BoardSpec) -> np.ndarray | None:
    """Where the board's four outer corners land (px, 8 numbers) by the board-to-image homography."""
    obj = det.object_m[:, :2]
    H, _ = cv2.findHomography(obj, det.image_px, 0)
    if H is None:
        return None
    bw, bh = spec.size_m
    quad = np.array([[0, 0], [bw, 0], [bw, bh], [0, bh]], float).reshape(-1, 1, 2)
    return cv2.perspectiveTransform(quad, H).reshape(-1)


def view_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance (px) between the board corners of two signatures; 180 degrees of in-plane turn
    are ignored (a chessboard's corners may come in either order)."""
    a4, b4 = a.reshape(4, 2), b.reshape(4, 2)
    return float(min(np.linalg.norm(a4 - np.roll(b4, k, axis=0), axis=1).mean() for k in (0, 2)))


def select_views(detections: Sequence[Detection], spec: BoardSpec, *, max_blur_px: float = 2.5,
                 duplicate_frac: float = 0.02, max_views: int | None = None, still_px: float | None = None
                 ) -> tuple[list[Detection], list[Dropped]]:
    """Keep well-spread, sharp (and, for video, still) views; every other view gets a reason.

    - blurred: :attr:`Detection.blur_px` above ``max_blur_px``;
    - moving (video, ``still_px`` given): corners moved more than ``still_px`` px per frame;
    - near-duplicate: its board lies within ``duplicate_frac`` of the image diagonal
      (mean over the board's four corners) of a view kept before it; views are taken
      sharpest and fullest first;
    - with ``max_views``: farthest-point sampling over the kept views' board positions.
    """
    dropped: list[Dropped] = []
    cand: list[tuple[Detection, np.ndarray]] = []
    for d in detections:
        if not d.found:
            continue
        if not (d.blur_px <= max_blur_px):  # NaN (no measurable edge) counts as blurred
            dropped.append(Dropped(d.source, f"blurred (edge blur {d.blur_px:.1f} px, limit {max_blur_px:g} px)"
                                   if math.isfinite(d.blur_px) else "blurred (no sharp edge found)", "blurred"))
            continue
        if still_px is not None and (d.motion_px is None or d.motion_px > still_px):
            dropped.append(Dropped(d.source, "moving (no still frame before it)" if d.motion_px is None else
                                   f"moving (corners moved {d.motion_px:.1f} px/frame, limit {still_px:g})", "moving"))
            continue
        sig = _signature(d, spec)
        if sig is None:
            dropped.append(Dropped(d.source, "degenerate corner layout", "no_board"))
            continue
        cand.append((d, sig))
    if not cand:
        return [], dropped
    diag = math.hypot(*cand[0][0].size)
    thresh = duplicate_frac * diag
    order = sorted(range(len(cand)), key=lambda k: (-cand[k][0].n, cand[k][0].blur_px, cand[k][0].index))
    kept: list[int] = []
    for k in order:
        near = [(view_distance(cand[k][1], cand[j][1]), j) for j in kept]
        if near and min(near)[0] < thresh:
            dist, j = min(near)
            dropped.append(Dropped(cand[k][0].source, f"near-duplicate of {cand[j][0].source} (board "
                                   f"{dist:.0f} px from it)", "duplicate"))
        else:
            kept.append(k)
    if max_views is not None and len(kept) > max_views:
        chosen = [kept[0]]
        dmin = np.array([view_distance(cand[k][1], cand[chosen[0]][1]) for k in kept])
        while len(chosen) < max_views:
            nxt = int(np.argmax(dmin))
            chosen.append(kept[nxt])
            dmin = np.minimum(dmin, [view_distance(cand[k][1], cand[kept[nxt]][1]) for k in kept])
        for k in kept:
            if k not in chosen:
                dropped.append(Dropped(cand[k][0].source, f"not needed (the {max_views} best-spread views were "
                                       "kept)", "duplicate"))
        kept = chosen
    views = sorted((cand[k][0] for k in kept), key=lambda d: d.index)
    return views, dropped
