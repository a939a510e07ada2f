"""Finding the board in a frame: its corners (sub-pixel), their ids, an edge-blur figure; and, when the board is
in no frame, the likely reason (:func:`diagnose_no_board`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from ftground.calibration.boards import BoardSpec

#: least number of corners a ChArUco view needs (and not all on one line)
MIN_CORNERS = 6


@dataclass
class Detection:
    """What one frame gave: the board's corners or the reason there are none.

    ``ids`` index :meth:`BoardSpec.corner_points_m`; ``image_px`` (n, 2) are pixel
    coordinates (pixel centres at integers); ``blur_px`` is the edge blur (the sigma of
    a Gaussian edge, px) measured at the corners; ``markers`` the ArUco markers seen.
    """

    source: str
    size: tuple[int, int] | None = None
    ids: np.ndarray | None = None
    image_px: np.ndarray | None = None
    object_m: np.ndarray | None = None
    blur_px: float = float("nan")
    markers: int = 0
    reason: str | None = None
    index: int = 0  # frame number (video) or file order
    motion_px: float | None = None  # corner motion since the previous examined frame (video)
    corners_rejected: int = 0  # corners the calibration left out as misplaced

    @property
    def found(self) -> bool:
        return self.image_px is not None

    @property
    def n(self) -> int:
        return 0 if self.image_px is None else len(self.image_px)


def _corner_spacing_px(det_px: np.ndarray, ids: np.ndarray, spec: BoardSpec) -> float:
    """Median image distance (px) between corners that are neighbours on the board."""
    cols = spec.inner[0]
    pos = {int(i): p for i, p in zip(ids, det_px)}
    d = [np.linalg.norm(pos[i + 1] - p) for i, p in pos.items() if (i % cols) < cols - 1 and (i + 1) in pos]
    d += [np.linalg.norm(pos[i + cols] - p) for i, p in pos.items() if (i + cols) in pos]
    return float(np.median(d)) if d else 10.0


def edge_blur_px(gray: np.ndarray, corners_px: np.ndarray, spacing_px: float, max_corners: int = 40) -> float:
    """Edge blur (px, the sigma of a Gaussian-blurred step) around the corners, median over corners.

    For a step of contrast C blurred with sigma s the steepest grey slope is C / (s sqrt(2 pi)),
    so s = C / (sqrt(2 pi) max|grad|), measured in a window of about a third of a square
    around each corner, separately for the board's two edge directions (the two peaks of the
    gradients' orientations) and the worse one taken: motion blur smears the edges across
    the motion and leaves the others sharp. A sharp edge sampled by pixels reads about 0.8 px;
    the window caps the figure near a third of a square.
    """
    h, w = gray.shape[:2]
    r = int(np.clip(0.35 * spacing_px, 3, 15))
    pts = np.asarray(corners_px, dtype=float).reshape(-1, 2)
    if len(pts) > max_corners:
        pts = pts[np.linspace(0, len(pts) - 1, max_corners).round().astype(int)]
    sig = []
    for x, y in pts:
        xi, yi = int(round(x)), int(round(y))
        if xi - r - 1 < 0 or yi - r - 1 < 0 or xi + r + 2 > w or yi + r + 2 > h:
            continue
        p = gray[yi - r - 1:yi + r + 2, xi - r - 1:xi + r + 2].astype(np.float32)
        gx = 0.5 * (p[1:-1, 2:] - p[1:-1, :-2])
        gy = 0.5 * (p[2:, 1:-1] - p[:-2, 1:-1])
        mag = np.hypot(gx, gy)
        q = p[1:-1, 1:-1]
        contrast = float(np.percentile(q, 95) - np.percentile(q, 5))
        if contrast <= 20.0:
            continue
        theta = np.arctan2(gy, gx) % math.pi
        # the two edge directions: the two peaks of the gradient orientations (perspective makes them
        # other than 90 degrees apart)
        hist = np.bincount((theta / math.pi * 36).astype(int).ravel() % 36, weights=mag.ravel(), minlength=36)
        hist = hist + np.roll(hist, 1) + np.roll(hist, -1)
        first = int(np.argmax(hist))
        masked = hist.copy()
        for k in range(-5, 6):  # 25 degrees either side
            masked[(first + k) % 36] = -1.0
        second = int(np.argmax(masked))
        worst = 0.0
        for b in (first, second):
            d = (b + 0.5) * math.pi / 36
            off = np.abs((theta - d + 0.5 * math.pi) % math.pi - 0.5 * math.pi)
            sel = mag[off < math.radians(12.5)]
            if sel.size < 4:
                continue
            g = float(np.percentile(sel, 95))
            if g > 0.0:
                worst = max(worst, contrast / (math.sqrt(2 * math.pi) * g))
        if worst > 0.0:
            sig.append(worst)
    return float(np.median(sig)) if sig else float("nan")


class BoardDetector:
    """Finds one board in grey frames: ChArUco through ``cv2.aruco.CharucoDetector`` +
    ``matchImagePoints``; a chessboard through ``findChessboardCorners`` (+ ``cornerSubPix``), with
    ``findChessboardCornersSB`` as the fallback where ``checkChessboard`` sees a board. Frames larger than 2000 px are searched at a lower
    resolution and refined at full resolution."""

    def __init__(self, spec: BoardSpec):
        self.spec = spec
        self._points = spec.corner_points_m()
        if spec.kind == "charuco":
            params = cv2.aruco.DetectorParameters()
            cparams = cv2.aruco.CharucoParameters()
            cparams.tryRefineMarkers = True
            cparams.minMarkers = 1
            self._charuco = cv2.aruco.CharucoDetector(spec.cv_board(), cparams, params)

    def detect(self, gray: np.ndarray, source: str = "", index: int = 0) -> Detection:
        if gray.ndim == 3:
            gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
        h, w = gray.shape[:2]
        det = Detection(source, (w, h), index=index)
        if self.spec.kind == "charuco":
            ok = self._detect_charuco(gray, det)
        else:
            ok = self._detect_chessboard(gray, det)
        if ok:
            det.object_m = self._points[det.ids]
            det.blur_px = edge_blur_px(gray, det.image_px, _corner_spacing_px(det.image_px, det.ids, self.spec))
        return det

    def _detect_charuco(self, gray: np.ndarray, det: Detection) -> bool:
        corners, ids, _, m_ids = self._charuco.detectBoard(gray)
        det.markers = 0 if m_ids is None else len(m_ids)
        n = 0 if ids is None else len(ids)
        if det.markers == 0:
            det.reason = f"no board: no {self.spec.dictionary} markers seen"
            return False
        if n == 0:
            det.reason = f"no board: {det.markers} markers seen but no ChArUco corners"
            det.reason += (" (the board may have the other layout: --legacy)" if self.spec.squares_y % 2 == 0
                           else " (the board seen at a steep angle, or another board)")
            return False
        if n < MIN_CORNERS:
            det.reason = f"no board: only {n} corners seen (at least {MIN_CORNERS} needed)"
            return False
        ids = ids.reshape(-1).astype(int)
        if ids.max() >= self.spec.n_corners:
            det.reason = "no board: corner ids beyond this board (wrong board size?)"
            return False
        if self.spec.cv_board().checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
            det.reason = f"no board: the {n} corners seen lie on one line"
            return False
        order = np.argsort(ids)
        ids = ids[order]
        px = corners.reshape(-1, 2).astype(np.float32)[order]
        # refine in a window that stays clear of the markers (they sit (square - marker) / 2 from each corner):
        # OpenCV's own window reaches them at some poses and pulls corners by up to 1-2 px
        spacing = _corner_spacing_px(px.astype(np.float64), ids, self.spec)
        margin = (self.spec.square_m - self.spec.marker_m) / (2.0 * self.spec.square_m) * spacing
        half = int(np.clip(round(0.5 * margin), 2, 10))
        px = cv2.cornerSubPix(gray, px.reshape(-1, 1, 2), (half, half), (-1, -1),
                              (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4))
        det.ids = ids
        det.image_px = px.reshape(-1, 2).astype(np.float64)
        return True

    def _detect_chessboard(self, gray: np.ndarray, det: Detection) -> bool:
        pattern = self.spec.inner
        h, w = gray.shape[:2]
        scale = 1.0
        small = gray
        if max(w, h) > 2000:
            scale = 1600.0 / max(w, h)
            small = cv2.resize(gray, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
        ok, c = cv2.findChessboardCorners(small, pattern, flags=flags)
        refined = False
        if not ok and cv2.checkChessboard(small, pattern):  # the slow detector only where a board may be
            ok, c = cv2.findChessboardCornersSB(small, pattern, flags=cv2.CALIB_CB_NORMALIZE_IMAGE
                                                | cv2.CALIB_CB_ACCURACY)
            refined = ok and scale == 1.0
        if not ok or c is None or len(c) != self.spec.n_corners:
            det.reason = f"no board: no {pattern[0]} x {pattern[1]} inner-corner chessboard found"
            return False
        c = c.reshape(-1, 1, 2).astype(np.float32)
        if scale != 1.0:
            c = ((c + 0.5) / scale - 0.5).astype(np.float32)
        if not refined:
            ids = np.arange(self.spec.n_corners)
            spacing = _corner_spacing_px(c.reshape(-1, 2).astype(float), ids, self.spec)
            half = int(np.clip(round(0.3 * spacing), 2, 11))
            c = cv2.cornerSubPix(gray, c, (half, half), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3))
        det.ids = np.arange(self.spec.n_corners)
        det.image_px = c.reshape(-1, 2).astype(np.float64)
        return True


def detect_board(gray: np.ndarray, spec: BoardSpec, source: str = "") -> Detection:
    """:class:`BoardDetector` on one frame (make one detector for many frames)."""
    return BoardDetector(spec).detect(gray, source)


def diagnose_no_board(frames: Sequence[np.ndarray], spec: BoardSpec) -> str:
    """Why a board is in none of ``frames`` (a few grey frames), as advice: another dictionary's
    markers, the other ChArUco layout, a chessboard of another size, or nothing board-like."""
    from onboard.vision.pad import DICTIONARIES, aruco_dictionary
    if spec.kind == "charuco":
        if spec.squares_y % 2 == 0:
            other = BoardSpec(spec.kind, spec.squares_x, spec.squares_y, spec.square_m, spec.marker_m,
                              spec.dictionary, not spec.legacy_pattern)
            d = BoardDetector(other)
            if any(d.detect(f).found for f in frames):
                return ("the images show this board with the " + ("OpenCV >= 4.6" if spec.legacy_pattern else
                        "legacy (pre-4.6)") + " layout: " + ("drop --legacy" if spec.legacy_pattern else
                                                             "add --legacy") + " (or set legacy_pattern in board.yaml)")
        det = cv2.aruco.ArucoDetector(aruco_dictionary(spec.dictionary))
        ids_seen: set[int] = set()
        for f in frames:
            _, ids, _ = det.detectMarkers(f)
            if ids is not None:
                ids_seen |= {int(i) for i in ids.ravel()}
        if ids_seen:
            beyond = sorted(i for i in ids_seen if i >= spec.n_markers)
            if beyond:
                return (f"markers of {spec.dictionary} with ids up to {max(ids_seen)} are seen but this board has ids "
                        f"0..{spec.n_markers - 1}: the board has more squares than {spec.squares_x} x {spec.squares_y}")
            return (f"markers of {spec.dictionary} are seen but the board's corners are not: check the squares "
                    f"({spec.squares_x} x {spec.squares_y}) and the layout (--legacy)")
    # markers of another dictionary (or of any, for a chessboard board file): another board
    for name in ("DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_7X7_250", "DICT_ARUCO_ORIGINAL",
                 "DICT_APRILTAG_36h11"):
        if (spec.kind == "charuco" and name == spec.dictionary) or name not in DICTIONARIES:
            continue
        other_det = cv2.aruco.ArucoDetector(aruco_dictionary(name))
        n = 0
        for f in frames[:2]:
            ids = other_det.detectMarkers(f)[1]
            n += 0 if ids is None else len(ids)
        if n >= 3:
            if spec.kind == "chessboard":
                return (f"markers of {name} are seen: the images show a ChArUco board, not a plain chessboard; give "
                        "its board.yaml or charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT")
            return f"markers of {name} are seen, not of {spec.dictionary}: the board file is for another board"
    # a chessboard of another size (or a plain chessboard photographed for a ChArUco board file)
    for f in frames[:3]:
        try:
            ok, _, meta = cv2.findChessboardCornersSBWithMeta(f, (3, 3), cv2.CALIB_CB_LARGER
                                                              | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE)
        except cv2.error:
            ok = False
        if ok and meta is not None:
            rows, cols = meta.shape[:2]
            if min(rows, cols) < 3 or not cv2.findChessboardCorners(f, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                                                    | cv2.CALIB_CB_NORMALIZE_IMAGE)[0]:
                continue  # not confirmed by the classic detector: texture, not a board
            want = spec.inner if spec.kind == "chessboard" else (spec.squares_x, spec.squares_y)
            if (cols >= rows) != (want[0] >= want[1]):  # the board was seen turned: name it as the spec does
                rows, cols = cols, rows
            if spec.kind == "chessboard":
                return (f"a chessboard of {cols} x {rows} inner corners is seen, not {spec.inner[0]} x "
                        f"{spec.inner[1]}: use --board chessboard:{cols}x{rows}:SQUARE_MM (count the inner corners, "
                        "where four squares meet)")
            return (f"a plain chessboard ({cols} x {rows} inner corners) is seen, not the ChArUco board: use "
                    f"--board chessboard:{cols}x{rows}:SQUARE_MM")
    return "nothing like the board is seen: check that the images show it whole, lit and in focus"
