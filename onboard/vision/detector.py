"""Nested-pad detector and pose: ArUco markers, sub-pixel corners, IPPE pose, one fused pad observation.

Strategy (facts measured with OpenCV 5.1 are in ``shared/notes/vision-facts.md``):

- one ``detectMarkers`` call never returns both markers of a same-dictionary nested
  pad: once the inner marker decodes, the enclosing candidate is skipped. So when
  the inner marker is found, its quad (grown by 10 %) is painted with the image's
  dark level and the region the outer marker must occupy is searched again;
- *searching* (no prediction): the full frame at half resolution first (fast, finds
  the pad from close up to mid range), then, if nothing was found, the full frame at
  full resolution with a small adaptive-threshold window (finds it far away);
- *tracking* (a predicted region, from the last detection or the estimator): only that
  region, upscaled when the pad is small so that a marker cell covers enough pixels
  to decode far away;
- corners refined to sub-pixel; pose per marker with ``SOLVEPNP_IPPE_SQUARE``, the
  planar ambiguity resolved with the pad normal expected from the vehicle's attitude
  when given; the pad's pose from all corners seen together (``SOLVEPNP_IPPE``).

Only the pad's own ids are accepted, so other markers in view are ignored.
Frames: OpenCV camera frame; pad frame in :mod:`onboard.vision.pad`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from onboard.flight.rotations import dcm_to_quat
from onboard.msgs import MarkerObservation, PadObservation
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout, aruco_dictionary


@dataclass(frozen=True)
class DetectorConfig:
    """Tuning of the detector. Pixels are image pixels of the camera model."""

    cell_px: float = 12.0  # tracking rescales the region so that a cell of the largest marker is about this big
    max_upscale: float = 6.0
    min_downscale: float = 0.25
    roi_margin: float = 0.6  # tracking region: the predicted pad box grown by this fraction of its size per side
    roi_min_px: int = 64
    track_frames: int = 5  # frames without a detection before falling back to a full search
    subpix_window_px: int = 5


@dataclass
class PadDetection:
    """What one frame gave: the markers, the fused pad observation (or None), and how it was searched."""

    t_s: float
    markers: list[MarkerObservation] = field(default_factory=list)
    pad: PadObservation | None = None
    mode: str = "search"  # "search" or "track"
    elapsed_ms: float = 0.0

    @property
    def found(self) -> bool:
        return self.pad is not None


def pad_dictionary(layout: PadLayout) -> tuple[cv2.aruco.Dictionary, list[int]]:
    """A dictionary of just the pad's markers, correcting as many bits as their distance allows (at most 2).

    With two codes instead of fifty, a blurred far-away marker can be corrected
    instead of rejected without the risk of reading another id (measured: the outer
    marker found in 100 % of degraded frames at 35 m instead of 48 %). Returns the
    dictionary and the layout ids in its order.
    """
    d = aruco_dictionary(layout.dictionary)
    ids = [m.marker_id for m in layout.markers]
    n = d.markerSize
    bits = [cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[i:i + 1], n).astype(bool) for i in ids]
    dmin = n * n
    for a in range(len(bits)):
        for b in range(len(bits)):
            for r in range(4):
                if a == b and r == 0:
                    continue
                dist = int(np.count_nonzero(bits[a] != np.rot90(bits[b], r)))
                dmin = min(dmin, dist)
    correction = int(max(0, min(2, (dmin - 1) // 2)))
    return cv2.aruco.Dictionary(d.bytesList[ids], n, correction), ids


def _params(win_min: int, win_max: int, win_step: int, per_cell: int, min_perimeter: float) -> cv2.aruco.DetectorParameters:
    p = cv2.aruco.DetectorParameters()
    p.errorCorrectionRate = 1.0  # use all the correction the pad dictionary allows
    p.polygonalApproxAccuracyRate = 0.06  # small blurred quads have rounded corners
    p.perspectiveRemoveIgnoredMarginPerCell = 0.3  # read the middle of each cell, away from the blur
    p.adaptiveThreshWinSizeMin = win_min
    p.adaptiveThreshWinSizeMax = win_max
    p.adaptiveThreshWinSizeStep = win_step
    p.minMarkerPerimeterRate = min_perimeter
    p.perspectiveRemovePixelPerCell = per_cell
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # refined by us, in full-resolution pixels
    return p


class PadDetector:
    """Finds the pad in grey frames of ``camera`` and measures its pose."""

    def __init__(self, layout: PadLayout, camera: CameraModel, config: DetectorConfig = DetectorConfig()):
        self.layout = layout
        self.camera = camera
        self.config = config
        d, self._order = pad_dictionary(layout)
        self._ids = {m.marker_id: m for m in layout.markers}
        # near/mid range on a half-resolution frame; far range on the full frame; tracked regions
        self._coarse = cv2.aruco.ArucoDetector(d, _params(5, 15, 10, 4, 0.03))
        self._fine = cv2.aruco.ArucoDetector(d, _params(5, 5, 10, 4, 0.01))
        self._track = cv2.aruco.ArucoDetector(d, _params(5, 25, 10, 8, 0.02))
        self._last_box: tuple[float, float, float, float] | None = None
        self._misses = 0
        self._crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)

    def reset(self) -> None:
        """Forget the tracked region (the next frame is searched in full)."""
        self._last_box = None
        self._misses = 0

    # ------------------------------------------------------------------ the frame
    def detect(self, image: np.ndarray, t_s: float, predicted_box_px: tuple[float, float, float, float] | None = None,
               expected_normal_cam: np.ndarray | None = None) -> PadDetection:
        """Detect the pad in a grey ``image`` taken at ``t_s`` (the image's timestamp).

        ``predicted_box_px`` (x0, y0, x1, y1) tracks a region given from outside (the
        estimator's prediction); otherwise the last detection's box is tracked for a
        few frames. ``expected_normal_cam`` is the pad's normal (toward the camera side,
        pad +z) in the camera frame from the vehicle's attitude, used to pick between the
        two planar pose solutions.
        """
        t0 = time.perf_counter()
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(f"expected a grey uint8 image, got shape {image.shape} and type {image.dtype}")
        if image.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"image is {image.shape[1]} x {image.shape[0]}, the camera model is "
                             f"{self.camera.width} x {self.camera.height}")
        box = predicted_box_px or (self._last_box if self._misses < self.config.track_frames else None)
        quads: dict[int, np.ndarray] = {}
        mode = "track" if box is not None else "search"
        if box is not None:
            quads = self._detect_region(image, box)
        if not quads:
            mode = "search"
            quads = self._search(image)
        if quads and self.layout.outer.marker_id not in quads:
            quads.update(self._outer_behind_inner(image, quads))
        result = PadDetection(t_s, mode=mode)
        if quads:
            for mid, q in quads.items():
                quads[mid] = self._refine(image, q)
            result.markers = [self._marker_pose(mid, q, t_s, expected_normal_cam) for mid, q in quads.items()]
            result.pad = self._pad_pose(quads, t_s, expected_normal_cam, mode)
            pts = np.concatenate(list(quads.values()))
            self._last_box = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()),
                              float(pts[:, 1].max()))
            self._misses = 0
        else:
            self._misses += 1
        result.elapsed_ms = (time.perf_counter() - t0) * 1e3
        return result

    # ------------------------------------------------------------------ finding quads
    def _keep(self, corners, ids, scale: float = 1.0, offset=(0.0, 0.0)) -> dict[int, np.ndarray]:
        out: dict[int, np.ndarray] = {}
        if ids is None:
            return out
        for c, i in zip(corners, ids.ravel()):
            mid = self._order[int(i)]
            if mid not in out:
                out[mid] = c.reshape(4, 2) / scale + np.asarray(offset, dtype=np.float32)
        return out

    def _search(self, image: np.ndarray) -> dict[int, np.ndarray]:
        small = cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)
        corners, ids, _ = self._coarse.detectMarkers(small)
        found = self._keep(corners, ids, scale=0.5)
        if found:
            return found
        corners, ids, _ = self._fine.detectMarkers(image)
        return self._keep(corners, ids)

    def _crop(self, image: np.ndarray, box, margin: float) -> tuple[np.ndarray, int, int]:
        x0, y0, x1, y1 = box
        w, h = x1 - x0, y1 - y0
        grow = max(margin * max(w, h), self.config.roi_min_px / 2)
        xa, ya = int(max(0, math.floor(x0 - grow))), int(max(0, math.floor(y0 - grow)))
        xb, yb = int(min(image.shape[1], math.ceil(x1 + grow))), int(min(image.shape[0], math.ceil(y1 + grow)))
        return image[ya:yb, xa:xb], xa, ya

    def _detect_region(self, image: np.ndarray, box) -> dict[int, np.ndarray]:
        crop, xa, ya = self._crop(image, box, self.config.roi_margin)
        if crop.shape[0] < 8 or crop.shape[1] < 8:
            return {}
        # the box holds the pad: rescale so that a cell of the outer marker is about cell_px
        side = max(box[2] - box[0], box[3] - box[1], 1.0) * self.layout.outer.size_m / self.layout.board_size_m
        crop, scale = self._rescale(crop, side / self.layout.cell_counts)
        corners, ids, _ = self._track.detectMarkers(crop)
        return self._keep(corners, ids, scale=scale, offset=(xa, ya))

    def _rescale(self, crop: np.ndarray, cell_px: float) -> tuple[np.ndarray, float]:
        c = self.config
        scale = float(np.clip(c.cell_px / max(cell_px, 1e-3), c.min_downscale, c.max_upscale))
        if abs(scale - 1.0) < 0.05:
            return crop, 1.0
        interp = cv2.INTER_CUBIC if scale > 1.0 else cv2.INTER_AREA
        return cv2.resize(crop, None, fx=scale, fy=scale, interpolation=interp), scale

    def _outer_behind_inner(self, image: np.ndarray, quads: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
        """Find the outer marker once an inner one decoded: hide the inner quad, search where the outer must be."""
        outer = self.layout.outer
        for mid, q in quads.items():
            inner = self._ids[mid]
            if inner.role != "inner":
                continue
            centre = q.mean(axis=0)
            grown = centre + 1.1 * (q - centre)
            ratio = outer.size_m / inner.size_m
            span = centre + ratio * 1.15 * (q - centre)
            x0, y0 = span.min(axis=0)
            x1, y1 = span.max(axis=0)
            crop, xa, ya = self._crop(image, (x0, y0, x1, y1), 0.05)
            if crop.size == 0:
                continue
            work = crop.copy()
            dark = int(np.percentile(work, 2))
            cv2.fillConvexPoly(work, np.round(grown - (xa, ya)).astype(np.int32), dark)
            inner_side = float(np.linalg.norm(q[0] - q[2])) / math.sqrt(2.0)
            work, scale = self._rescale(work, inner_side * ratio / self.layout.cell_counts)
            corners, ids, _ = self._track.detectMarkers(work)
            found = self._keep(corners, ids, scale=scale, offset=(xa, ya))
            if outer.marker_id in found:
                return {outer.marker_id: found[outer.marker_id]}
        return {}

    def _refine(self, image: np.ndarray, quad: np.ndarray) -> np.ndarray:
        side = float(np.linalg.norm(quad[0] - quad[2])) / math.sqrt(2.0)
        win = int(np.clip(side / 12.0, 2, self.config.subpix_window_px))
        pts = quad.reshape(-1, 1, 2).astype(np.float32).copy()
        h, w = image.shape
        if (pts[..., 0].min() < win + 1 or pts[..., 1].min() < win + 1 or pts[..., 0].max() > w - win - 2
                or pts[..., 1].max() > h - win - 2):
            return quad.astype(np.float64)
        cv2.cornerSubPix(image, pts, (win, win), (-1, -1), self._crit)
        return pts.reshape(4, 2).astype(np.float64)

    # ------------------------------------------------------------------ pose
    def _choose(self, rvecs, tvecs, errs, normal: np.ndarray | None) -> int:
        if normal is None or len(rvecs) < 2:
            return int(np.argmin(np.ravel(errs))) if len(rvecs) > 1 else 0
        score = [float(cv2.Rodrigues(r)[0][:, 2] @ normal) for r in rvecs]
        return int(np.argmax(score))

    def _marker_pose(self, mid: int, quad: np.ndarray, t_s: float, normal: np.ndarray | None) -> MarkerObservation:
        spec = self._ids[mid]
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(spec.object_points_m(), quad, self.camera.K, self.camera.dist,
                                                    flags=cv2.SOLVEPNP_IPPE_SQUARE)
        k = self._choose(rvecs, tvecs, errs, normal)
        R = cv2.Rodrigues(rvecs[k])[0]
        return MarkerObservation(t_s, mid, spec.size_m, tuple((float(x), float(y)) for x, y in quad),
                                 tuple(float(v) for v in tvecs[k].ravel()), tuple(dcm_to_quat(R).tolist()),
                                 float(np.ravel(errs)[k]))

    def _pad_pose(self, quads: dict[int, np.ndarray], t_s: float, normal: np.ndarray | None,
                  mode: str) -> PadObservation:
        obj = np.concatenate([self._ids[mid].corners_pad_m() for mid in quads])
        img = np.concatenate(list(quads.values()))
        if len(quads) == 1:
            mid = next(iter(quads))
            spec = self._ids[mid]
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(spec.object_points_m(), img, self.camera.K, self.camera.dist,
                                                        flags=cv2.SOLVEPNP_IPPE_SQUARE)
            k = self._choose(rvecs, tvecs, errs, normal)
            R = cv2.Rodrigues(rvecs[k])[0]
            t = tvecs[k].ravel() - R @ np.array([spec.center_m[0], spec.center_m[1], 0.0])
            err = float(np.ravel(errs)[k])
        else:
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, self.camera.K, self.camera.dist,
                                                        flags=cv2.SOLVEPNP_IPPE)
            k = self._choose(rvecs, tvecs, errs, normal)
            R = cv2.Rodrigues(rvecs[k])[0]
            t = tvecs[k].ravel()
            err = float(np.ravel(errs)[k])
        return PadObservation(t_s, tuple(float(v) for v in t), tuple(dcm_to_quat(R).tolist()),
                              tuple(sorted(quads)), float(np.linalg.norm(t)), err, mode)
