"""Nested-pad detector and pose: ArUco markers, sub-pixel corners, IPPE pose, one fused pad observation.

Strategy (facts measured with OpenCV 5.1 are in ``shared/notes/vision-facts.md``):

- one ``detectMarkers`` call never returns both markers of a same-dictionary nested
  pad: once the inner marker decodes, the enclosing candidate is skipped. So when
  the inner marker is found, its quad (grown by 10 %) is painted with the image's
  white level (it sits on white cells of the outer marker, which the pad layout
  guarantees) and the region the outer marker must occupy is searched again;
- *searching* (no prediction): the full frame at half resolution first (fast, finds
  the pad from close up to mid range), then, if nothing was found, the full frame at
  full resolution with a small adaptive-threshold window (finds it far away);
- *tracking from the corners* (the last frame found the pad): no marker search at all;
  each marker's edges are fitted again where last frame's corners were (moved as the
  prediction moved, when one is given), and the marker is kept only if it then reads
  as itself by its picture (:meth:`PadDetector._track_corners`); otherwise
- *tracking* (a predicted region, from the last detection or the estimator): only that
  region, upscaled when the pad is small so that a marker cell covers enough pixels
  to decode far away;
- far away (tracking, outer cells under 7 px; and the full-resolution search), a quad OpenCV found but
  could not read is compared with the outer marker as printed, blurred by a few amounts
  (:meth:`PadDetector._far_outer`); a far tracked pad that gave no such quad is searched again with a
  fainter threshold (:meth:`PadDetector._far_faint`);
- far away, an outer marker whose thin black border closed no quad at all (dim, blurred frames; the full-resolution
  search and a far tracked pad), from the white board's outline around it: a quad of the inverted frame puts the
  marker where the layout says it lies, read by its picture as above and more like it than like any other marker of
  its dictionary; its corners are the marker's picture aligned there (ECC), left unrefined by its edges
  (:meth:`PadDetector._outer_from_boards`);
- tracking from the corners, an inner marker too small to decode bit by bit (1.6 to 2 px a cell) is read
  by its picture where the outer marker puts it, once its own edges fit there
  (:meth:`PadDetector._inners_by_picture`); it is reported among the frame's markers but left out of the
  pad's pose and of its ``marker_ids`` (:meth:`PadDetector._consistent` decides which those are);
- the outer marker's data cells an inner marker hides (:meth:`PadLayout.hidden_cells`) are left
  out of its code (:func:`pad_dictionary`), so a pad whose inner marker lies over the outer's
  data cells is read while the inner is too small to decode;
- corners refined to sub-pixel from the marker's edges (compiled: :mod:`onboard.vision.edges`); pose per marker from its four corners and
  the pad's from the four corners and the grid's X-junctions of every marker in its pose together, by one
  pose step; the
  planar ambiguity resolved with the pad normal expected from the vehicle's attitude
  when given (IPPE, compiled: OpenCV's ``SOLVEPNP_IPPE`` candidates; polished on all points:
  :func:`onboard.vision.pnp.planar_pose`, the pose step the measured camera model shares).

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
from onboard.vision import edges as _edges
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout, aruco_dictionary, marker_cells
from onboard.vision.pnp import choose, planar_pose


@dataclass(frozen=True)
class DetectorConfig:
    """Tuning of the detector. Pixels are image pixels of the camera model."""

    cell_px: float = 12.0  # tracking rescales the region so that a cell of the largest marker is about this big
    far_cell_px: float = 9.0  # ... or this big when the outer marker's cells are under far_below_cell_px (far away)
    far_below_cell_px: float = 7.0
    max_upscale: float = 6.0
    min_downscale: float = 0.25
    roi_margin: float = 0.6  # tracking region: the predicted pad box grown by this fraction of its size per side
    roi_min_px: int = 64  # least growth (px, both sides together) of a crop around a marker...
    track_min_px: int = 24  # ... and of the tracking region around the predicted pad (a far pad: a small crop)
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
    from_corners: bool = False  # tracked from last frame's corners, without a marker search

    @property
    def found(self) -> bool:
        return self.pad is not None


#: a marker seen with fewer pixels per cell than this is not taken: the outer marker, read against its
#: picture when far (1.6 px per cell: 63 m for the default pad), and the inner ones, read bit by bit
_MIN_CELL_PX_OUTER = 1.6
_MIN_CELL_PX_INNER = 2.0
#: ... or, where the outer marker puts it and its edges fit, read by its picture from this many
_MIN_CELL_PX_INNER_PICTURE = 1.6
#: reading a marker by its picture (:meth:`PadDetector._picture_scores`; far away, the outer marker among the quads
#: OpenCV could not read: :meth:`PadDetector._far_outer`): template pixels per cell; blurs tried (sigma, cells);
#: least correlation; least lead over the marker's other orientations; growths of OpenCV's quad tried
_TEMPLATE_PX_PER_CELL = 6
_TEMPLATE_BLUR_CELLS = (0.2, 0.4, 0.6, 0.8)
_FAR_MIN_CORRELATION = 0.8
_FAR_MIN_MARGIN = 0.15
_FAR_GROWTH = (1.0, 1.08, 1.16)
#: the search reads the full frame's unread quads by their picture up to this many pixels per cell, at most this
#: many of them (the largest: textured ground gives many, and every one read is a chance of a false pad)
_SEARCH_PICTURE_CELL_PX = 8.0
_SEARCH_PICTURE_MAX_QUADS = 8
#: searching, a quad whose best correlation as found is under this is not tried grown (:meth:`PadDetector._far_outer`)
_FAR_GROW_MIN_CORRELATION = 0.5
#: far away, the outer marker from the white board around it (:meth:`PadDetector._outer_from_boards`): the board's
#: bright outline is a quad of the inverted frame where the marker's thin black border closes none in the frame;
#: the layout's white margin between the outer marker and the board's edge must be at least this many outer cells
_BOARD_MIN_MARGIN_CELLS = 0.5
#: ... the outer marker's corners the board's quad puts, tried grown by these (the outline of a blurred white board
#: runs inside its edge)
_BOARD_GROWTH = (1.0, 1.05, 1.1)
#: ... where neither those corners nor the edges fitted from them read, the marker's picture aligned (ECC homography:
#: :meth:`PadDetector._align_outer`) from the best of them: template pixels per cell, blur (cells), iterations; an
#: alignment that moves a corner further than this many cells is not taken
_ALIGN_PX_PER_CELL = 3
_ALIGN_BLUR_CELLS = 0.5
_ALIGN_ITERATIONS = 20
_ALIGN_MAX_MOVE_CELLS = 2.0
#: ... the marker's edges fitted from the corners the board put are tried only where no corner moved further than
#: this many cells (fitted in a grey blur they may follow the board's edge instead: 13 % large, 15 % out of square)
_BOARD_EDGES_MAX_MOVE_CELLS = 0.5
#: ... and it must read more like the marker than like any other of its dictionary by this much in correlation
#: (:meth:`PadDetector._beats_rivals`): measured at 40-53 m, the true marker's lead 0.07-0.25 in 23 of 24 reads
#: (0.001 in one), another marker of DICT_4X4_50 on a white board read as the project's -0.12 to 0.01 (3 reads)
_RIVAL_MIN_MARGIN = 0.04
#: searching, the board's outline is looked for in the inverted frame shrunk by this, with this threshold constant
#: (OpenCV's default 7): measured on bench_vision's frames, the other pad's outer marker at 40 m found in 0.97 of the
#: frames (0.93 at full resolution and 7) for the same time (a frame without a pad: 1.35x the search before, 1.46x)
_BOARD_SEARCH_SCALE = 0.75
_BOARD_THRESHOLD_CONSTANT = 9.0


def _reads_clearly(rho: float, rho_other: float) -> bool:
    """Whether a quad reads as a marker by its picture: the correlation ``rho`` of its cells with the marker as
    printed in one orientation at least :data:`_FAR_MIN_CORRELATION`, and that much clearer than the best of the
    other three (``rho_other``) by :data:`_FAR_MIN_MARGIN` (:meth:`PadDetector._picture_scores`)."""
    return rho >= _FAR_MIN_CORRELATION and rho - rho_other >= _FAR_MIN_MARGIN


#: an inner marker is looked for bit by bit in a crop where the outer one puts it from this many pixels per cell
#: (:meth:`PadDetector._inners_where_outer_says`); and, read by its picture where its own edges do not fit,
#: taken where the outer puts it only from this many (:meth:`PadDetector._inners_by_picture`)
_MIN_READ_CELLS_PX = 2.5

#: corner i's next corner
_NEXT = np.array([1, 2, 3, 0])

#: at most this many hidden cells are decoded around (2**k codes stand for the outer marker)
MAX_HIDDEN_CELLS = 10


def pad_dictionary(layout: PadLayout) -> tuple[cv2.aruco.Dictionary, list[int]]:
    """A dictionary of just the pad's markers, correcting as many bits as their distance allows (at most 2).

    With two codes instead of fifty, a blurred far-away marker can be corrected
    instead of rejected without the risk of reading another id (measured: the outer
    marker found in 100 % of degraded frames at 35 m instead of 48 %).

    The outer marker's cells that an inner marker hides (:meth:`PadLayout.hidden_cells`)
    are left out of its code: the outer marker stands in the dictionary once for every
    value of those cells, so a frame where the inner marker is too small to decode but
    still covers them reads as the outer marker; distances (and so the correction) are
    counted on the cells both codes show. Returns the dictionary and, for each of its
    codes, the layout id it stands for.
    """
    d = aruco_dictionary(layout.dictionary)
    n = d.markerSize
    hidden = layout.hidden_cells()
    if hidden.sum() > MAX_HIDDEN_CELLS:  # keep the most central ones
        rr, cc = np.nonzero(hidden)
        far = np.hypot(rr - (n - 1) / 2, cc - (n - 1) / 2)
        keep = np.argsort(far, kind="stable")[:MAX_HIDDEN_CELLS]
        hidden = np.zeros_like(hidden)
        hidden[rr[keep], cc[keep]] = True
    outer_id = layout.outer.marker_id
    ids = [m.marker_id for m in layout.markers]
    bits = [cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[i:i + 1], n).astype(bool) for i in ids]
    masks = [hidden if i == outer_id else np.zeros_like(hidden) for i in ids]
    dmin = n * n
    for a in range(len(bits)):
        for b in range(len(bits)):
            for r in range(4):
                if a == b and r == 0:
                    continue
                shown = ~masks[a] & ~np.rot90(masks[b], r)
                dist = int(np.count_nonzero((bits[a] != np.rot90(bits[b], r)) & shown))
                dmin = min(dmin, dist)
    correction = int(max(0, min(2, (dmin - 1) // 2)))
    rows, order = [], []
    cells = np.argwhere(hidden)
    for i, b in zip(ids, bits):
        variants = 2 ** len(cells) if i == outer_id else 1
        for v in range(variants):
            code = b.copy()
            for k, (r, c) in enumerate(cells):
                code[r, c] = bool((v >> k) & 1)
            rows.append(d.bytesList[i] if variants == 1 else
                        cv2.aruco.Dictionary.getByteListFromBits(code.astype(np.uint8))[0])
            order.append(i)
    return cv2.aruco.Dictionary(np.stack(rows), n, correction), order


def _bright_level(sample: np.ndarray) -> int:
    """The white level of a grey uint8 ``sample``: its 98th percentile, as ``int(np.percentile(sample, 98))``
    gives it (linear interpolation between order statistics), counted from a histogram instead of a sort."""
    n = sample.size
    cum = np.cumsum(np.bincount(sample.ravel(), minlength=256))
    v = (n - 1) * 0.98
    lo = math.floor(v)
    g = v - lo
    a, b = np.searchsorted(cum, [lo, min(lo + 1, n - 1)], side="right").tolist()
    return int(b - (b - a) * (1 - g) if g >= 0.5 else a + (b - a) * g)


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
    # a marker whose corner lies 1 to 3 px from the image's edge is wholly in view (OpenCV's default skips it)
    p.minDistanceToBorder = 1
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
        fine = _params(5, 5, 10, 4, 0.03)
        # what the half-resolution pass can miss: small markers only, those under _SEARCH_PICTURE_CELL_PX a cell
        # (4 at half resolution); OpenCV's perimeter rate is relative to the image's larger side: 0.3 of it
        # around for a 6-cell marker on 640 x 480, 0.4 for an 8-cell one
        fine.maxMarkerPerimeterRate = 4 * _SEARCH_PICTURE_CELL_PX * layout.cell_counts / max(camera.width, camera.height)
        self._fine = cv2.aruco.ArucoDetector(d, fine)
        self._track_params = _params(5, 25, 10, 8, 0.02)
        self._track = cv2.aruco.ArucoDetector(d, self._track_params)
        # a far tracked pad the first pass missed: a lower threshold constant over wider windows (a dim, blurred
        # frame leaves the thin black border too grey for the default one)
        self._faint_params = _params(9, 45, 12, 8, 0.02)
        self._faint_params.adaptiveThreshConstant = 4.0
        self._faint = cv2.aruco.ArucoDetector(d, self._faint_params)
        # the white board's outline, searched on the inverted frame (_outer_from_boards): the quads of the board
        # around an outer marker of the sizes the far reading takes, when the layout leaves a white margin for it
        outer = layout.outer
        half, cell = layout.board_size_m / 2, outer.size_m / layout.cell_counts
        margin = min(half - abs(outer.center_m[0]) - outer.size_m / 2, half - abs(outer.center_m[1]) - outer.size_m / 2)
        self._board_ratio = layout.board_size_m / outer.size_m
        self._board_align_margin = min(1.0, margin / cell)  # cells of white around the marker in its aligned picture
        self._boards: cv2.aruco.ArucoDetector | None = None
        if margin >= _BOARD_MIN_MARGIN_CELLS * cell:
            boards = _params(5, 5, 10, 4, 0.03)
            boards.maxMarkerPerimeterRate = fine.maxMarkerPerimeterRate * self._board_ratio
            boards.adaptiveThreshConstant = _BOARD_THRESHOLD_CONSTANT
            self._boards = cv2.aruco.ArucoDetector(d, boards)
        self._align_template: tuple[np.ndarray, np.ndarray] | None = None
        self._inner_ratio = min((m.size_m for m in layout.inners), default=layout.outer.size_m) / layout.outer.size_m
        self._last_box: tuple[float, float, float, float] | None = None
        self._last_quads: dict[int, np.ndarray] = {}
        self._last_predicted: tuple[float, float, float, float] | None = None  # last frame's predicted box
        self._misses = 0
        self._crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
        self._grid_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._templates: dict[int, np.ndarray] = {}
        self._hides_cells = bool(layout.hidden_cells().any())
        self._pictured: dict[int, np.ndarray] = {}  # this frame: marker id -> the quad that read by its picture
        self._picture_only: set[int] = set()  # this frame: inner markers taken by their picture, not in the pose
        self._aligned: dict[int, np.ndarray] = {}  # this frame: marker id -> the quad the board's outline gave
        self._boards_tracked = False  # this frame: the tracked region's board pass has run
        self._rivals: np.ndarray | None = None  # the dictionary's other markers' pictures (_beats_rivals)
        self._band_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # the edge kernels' scratch (onboard.vision.edges): at most 4 band profiles per cell along each side
        self._edge_work = np.empty(_edges.work_size(camera.width, camera.height, 16 * layout.cell_counts))

    def reset(self) -> None:
        """Forget the tracked region (the next frame is searched in full)."""
        self._last_box = None
        self._last_quads = {}
        self._last_predicted = None
        self._misses = 0

    # ------------------------------------------------------------------ the frame
    def detect(self, image: np.ndarray, t_s: float, predicted_box_px: tuple[float, float, float, float] | None = None,
               expected_normal_cam: np.ndarray | None = None) -> PadDetection:
        """Detect the pad in a grey ``image`` taken at ``t_s`` (the image's timestamp).

        ``predicted_box_px`` (x0, y0, x1, y1), the whole board's box in the image, tracks a region
        given from outside (the estimator's prediction); otherwise the last detection's box is tracked for a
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
        self._pictured = {}  # markers this frame read by their picture, with the quad that read
        self._picture_only = set()
        self._aligned = {}
        self._boards_tracked = False
        mode = "track" if box is not None else "search"
        if box is not None and self._misses == 0 and self._last_quads:
            quads = self._track_corners(image, predicted_box_px)
        from_corners = bool(quads)
        if box is not None and not quads and self._misses == 0 and self.layout.outer.marker_id in self._last_quads:
            quads = self._track_nested(image, box)
        # the box is the whole pad's (a prediction, or last frame's with the outer marker), not an inner marker's
        whole_pad = predicted_box_px is not None or self.layout.outer.marker_id in self._last_quads
        if box is not None and not quads:
            quads = self._detect_region(image, box, whole_pad)
        if not quads:
            mode = "search"
            quads = self._search(image, box is None or (whole_pad and self._far(box)))
        if quads and self.layout.outer.marker_id not in quads:
            quads.update(self._outer_behind_inner(image, quads))
        elif quads and self._hides_cells and len(quads) < len(self.layout.markers):
            # the outer marker decodes over its hidden cells, so OpenCV left the inner one inside it unread
            quads = self._inners_where_outer_says(image, quads)
        quads = self._consistent(image, quads)
        result = PadDetection(t_s, mode=mode)
        for mid, q in quads.items():
            if mid in self._aligned and np.array_equal(q, self._aligned[mid]):
                continue  # aligned with its picture where its edges closed no quad: they cannot refine it
            quads[mid] = self._refine(image, mid, q)
        if quads:
            result.markers = [self._marker_pose(mid, q, t_s, expected_normal_cam) for mid, q in quads.items()]
            result.pad = self._pad_pose(image, quads, t_s, expected_normal_cam, mode)
            if result.pad is None or result.pad.t_cam_pad_m[2] <= 0.0:  # none, or behind the camera: not a real pose
                result.pad = None
                result.markers = []
                quads = {}
        result.from_corners = from_corners and bool(quads)
        self._last_quads = dict(quads)
        self._last_predicted = predicted_box_px
        if quads:
            pts = np.concatenate(list(quads.values()))
            self._last_box = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()),
                              float(pts[:, 1].max()))
            self._misses = 0
        else:
            self._misses += 1
        result.elapsed_ms = (time.perf_counter() - t0) * 1e3
        return result

    def _consistent(self, image: np.ndarray, quads: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
        """Drop decodes that cannot be the pad: too small to have been read, or an inner marker
        that is not where (and as big as) the outer marker says it must be. An inner marker under
        :data:`_MIN_CELL_PX_INNER` pixels per cell (down to :data:`_MIN_CELL_PX_INNER_PICTURE`) is kept only
        beside the outer marker and if it reads as itself by its picture; such markers are recorded in
        ``self._picture_only`` and left out of the pad's pose (:meth:`_pad_pose`) and its ``marker_ids``."""
        outer = self.layout.outer
        n = self.layout.cell_counts
        with_outer = outer.marker_id in quads and self._side(quads[outer.marker_id]) >= _MIN_CELL_PX_OUTER * n
        picture_only: set[int] = set()

        def big_enough(mid: int, q: np.ndarray) -> bool:
            side = self._side(q)
            if mid == outer.marker_id:
                return side >= _MIN_CELL_PX_OUTER * n
            if side >= _MIN_CELL_PX_INNER * n:
                return True
            if side < _MIN_CELL_PX_INNER_PICTURE * n or not with_outer or not self._fits(q, image.shape):
                return False
            pictured = self._pictured.get(mid)
            if pictured is None or not np.array_equal(pictured, q):  # read by its picture as this very quad
                scores = self._picture_scores(image, mid, q)
                if scores is None or not _reads_clearly(scores[0], max(scores[1:])):
                    return False
            picture_only.add(mid)
            return True

        out = {mid: q for mid, q in quads.items() if big_enough(mid, q)}
        if outer.marker_id in out:
            q_out = out[outer.marker_id]
            n = outer.size_m / 2.0
            src = np.array([[-n, n], [n, n], [n, -n], [-n, -n]], dtype=np.float32)
            src += np.array(outer.center_m, dtype=np.float32)
            H = cv2.getPerspectiveTransform(src, q_out.astype(np.float32))
            for mid in [m for m in out if m != outer.marker_id]:
                spec = self._ids[mid]
                expect = cv2.perspectiveTransform(spec.corners_pad_m()[:, :2].reshape(-1, 1, 2).astype(np.float32),
                                                  H).reshape(4, 2)
                side = self._side(expect)
                if (np.linalg.norm(out[mid].mean(axis=0) - expect.mean(axis=0)) > 0.5 * side
                        or not 0.65 < self._side(out[mid]) / side < 1.5):
                    del out[mid]
        self._picture_only = {mid for mid in picture_only if mid in out}
        return out

    @staticmethod
    def _side(quad: np.ndarray) -> float:
        """The mean length of a quad's four sides (px)."""
        (ax, ay), (bx, by), (cx, cy), (dx, dy) = quad.tolist()
        return (math.hypot(bx - ax, by - ay) + math.hypot(cx - bx, cy - by) + math.hypot(dx - cx, dy - cy)
                + math.hypot(ax - dx, ay - dy)) / 4.0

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

    def _search(self, image: np.ndarray, far_board: bool = True) -> dict[int, np.ndarray]:
        """The full frame searched; ``far_board``: the outer marker may be looked for from a far board's outline
        (not when the search falls back from a pad tracked close up, or from a box of an inner marker alone)."""
        small = cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)
        corners, ids, _ = self._coarse.detectMarkers(small)
        found = self._keep(corners, ids, scale=0.5)
        if found:
            return found
        corners, ids, rejected = self._fine.detectMarkers(image)
        found = self._keep(corners, ids)
        if not found:  # far away: the quads it found but could not read, read by their picture
            n = self.layout.cell_counts
            sides = (_MIN_CELL_PX_OUTER * n, _SEARCH_PICTURE_CELL_PX * n)
            found = self._far_outer(image, rejected, 1.0, (0.0, 0.0), sides, _SEARCH_PICTURE_MAX_QUADS)
            if not found and far_board:  # nor as a quad: the board's outline around it
                found = self._far_boards(image, image, 1.0, (0.0, 0.0), sides, _SEARCH_PICTURE_MAX_QUADS)
        return found

    def _crop(self, image: np.ndarray, box, margin: float, min_px: int | None = None) -> tuple[np.ndarray, int, int]:
        x0, y0, x1, y1 = box
        w, h = x1 - x0, y1 - y0
        grow = max(margin * max(w, h), (self.config.roi_min_px if min_px is None else min_px) / 2)
        xa, ya = int(max(0, math.floor(x0 - grow))), int(max(0, math.floor(y0 - grow)))
        xb, yb = int(min(image.shape[1], math.ceil(x1 + grow))), int(min(image.shape[0], math.ceil(y1 + grow)))
        return image[ya:yb, xa:xb], xa, ya

    def _far(self, box) -> bool:
        """Whether a tracked box of the whole pad holds a far-away outer marker (cells under
        ``far_below_cell_px``): it is searched in a tighter crop at ``far_cell_px``."""
        side = max(box[2] - box[0], box[3] - box[1], 1.0) * self.layout.outer.size_m / self.layout.board_size_m
        return side / self.layout.cell_counts < self.config.far_below_cell_px

    def _detect_region(self, image: np.ndarray, box, whole_pad: bool = True) -> dict[int, np.ndarray]:
        """Detect in the tracked ``box``; ``whole_pad``: the box is the pad's (a prediction, or last
        frame's with the outer marker), not only an inner marker's."""
        far = whole_pad and self._far(box)
        crop, xa, ya = self._crop(image, box, self.config.roi_margin, self.config.track_min_px if far else None)
        if crop.shape[0] < 8 or crop.shape[1] < 8:
            return {}
        # the box holds the pad: rescale so that a cell of the outer marker is about cell_px
        side = max(box[2] - box[0], box[3] - box[1], 1.0) * self.layout.outer.size_m / self.layout.board_size_m
        crop, scale = self._rescale(crop, side / self.layout.cell_counts, far=far)
        inner = side * scale * self._inner_ratio
        smallest = inner if inner >= 12.0 else side * scale  # the inner marker only once it can decode
        corners, ids, rejected = self._detect_sized(crop, smallest)
        found = self._keep(corners, ids, scale=scale, offset=(xa, ya))
        if far and self.layout.outer.marker_id not in found:
            found.update(self._far_outer(image, rejected, scale, (xa, ya), side))
        if far and self.layout.outer.marker_id not in found:
            found.update(self._far_faint(image, crop, side * scale, scale, (xa, ya), side))
        if far and self.layout.outer.marker_id not in found:
            found.update(self._far_boards(image, crop, scale, (xa, ya), side, _SEARCH_PICTURE_MAX_QUADS))
        return found

    def _far_faint(self, image: np.ndarray, crop: np.ndarray, side_scaled: float, scale: float, offset,
                   side: float) -> dict[int, np.ndarray]:
        """A far tracked pad's outer marker the first pass missed, from a second pass with a fainter threshold
        (its quads read bit by bit, else by their picture: :meth:`_far_outer`)."""
        corners, ids, rejected = self._detect_sized(crop, side_scaled, faint=True)
        found = self._keep(corners, ids, scale=scale, offset=offset)
        if self.layout.outer.marker_id in found:
            return {self.layout.outer.marker_id: found[self.layout.outer.marker_id]}
        return self._far_outer(image, rejected, scale, offset, side)

    def _detect_sized(self, crop: np.ndarray, smallest_side_px: float, faint: bool = False):
        """Detect in a tracked crop, ignoring quads much smaller than the smallest marker expected there.

        The ground's texture makes hundreds of tiny candidate quads; skipping them is
        what makes tracking cheap (measured 5.6 ms -> 0.8 ms on a 200 px crop at 3 m).
        """
        rate = 4.0 * 0.5 * smallest_side_px / max(crop.shape)
        params, detector = (self._faint_params, self._faint) if faint else (self._track_params, self._track)
        params.minMarkerPerimeterRate = float(np.clip(rate, 0.01, 2.0))
        detector.setDetectorParameters(params)
        corners, ids, rejected = detector.detectMarkers(crop)
        return corners, ids, rejected

    def _rescale(self, crop: np.ndarray, cell_px: float, far: bool = False) -> tuple[np.ndarray, float]:
        """The crop scaled so that a marker cell of ``cell_px`` becomes about ``config.cell_px`` (a far
        pad: ``far_cell_px``, cheaper to search and read as well), and the scale."""
        c = self.config
        target = c.far_cell_px if far else c.cell_px
        scale = float(np.clip(target / max(cell_px, 1e-3), c.min_downscale, c.max_upscale))
        if abs(scale - 1.0) < 0.05:
            return crop, 1.0
        interp = cv2.INTER_CUBIC if scale > 1.0 else cv2.INTER_AREA
        return cv2.resize(crop, None, fx=scale, fy=scale, interpolation=interp), scale

    def _pad_to_image(self, outer_quad: np.ndarray) -> np.ndarray:
        """Homography from pad-frame (x, y) in metres to image pixels, from the outer marker's corners."""
        outer = self.layout.outer
        return cv2.getPerspectiveTransform(outer.corners_pad_m()[:, :2].astype(np.float32),
                                           outer_quad.astype(np.float32))

    def _track_corners(self, image: np.ndarray, predicted_box_px) -> dict[int, np.ndarray]:
        """Tracking from last frame's corners, without a marker search: each marker seen last frame has its
        edges fitted again where it was (moved with the prediction, when one is given), and is kept only
        if it then reads as that marker by its picture (:meth:`_picture_scores`); {} unless every one
        does (the caller then searches the region as before).

        The prediction (when this frame and the last had one) moves the corners by as much as its box
        moved. The edge fit reaches about half a cell (at least 1.5 px) from where a side was; a pad that moved
        further between frames, one leaving the view, or a marker too small to fit edges to
        (:data:`onboard.vision.edges.MIN_SIDE_PX`) falls back to the search. An inner marker that does not read
        while the outer marker does is looked for where the outer puts it instead.
        """
        last = self._last_quads
        if any(self._side(q) < _edges.MIN_SIDE_PX for q in last.values()):  # too small to fit edges to
            return {}
        shift = np.zeros(2)
        before = self._last_predicted
        if predicted_box_px is not None and before is not None:  # move last frame's corners as the prediction moved
            x0, y0, x1, y1 = predicted_box_px
            shift = np.array([x0 + x1 - before[0] - before[2], y0 + y1 - before[1] - before[3]]) / 2
            if not np.isfinite(shift).all() or np.hypot(*shift) > 0.5 * max(x1 - x0, y1 - y0):
                return {}  # the prediction jumped: search
        outer = self.layout.outer.marker_id
        out: dict[int, np.ndarray] = {}
        for mid, q in last.items():
            edges = self._edge_corners(image, q + shift)
            if edges is not None and not self._fits(edges, image.shape):
                edges = None  # a corner left the view (the edges are fitted on their middle part): not followed
            scores = None if edges is None else self._picture_scores(image, mid, edges)
            if scores is None or not _reads_clearly(scores[0], max(scores[1:])):
                if mid == outer or outer not in last:
                    return {}
                continue  # an inner marker lost while the outer holds: looked for where the outer puts it
            out[mid] = edges.astype(np.float32)
            self._pictured[mid] = out[mid]
        if outer in out and len(out) < len(self.layout.markers):
            out = self._inners_by_picture(image, out)  # lost this frame, or grown big enough to read
            if len(out) < len(self.layout.markers):
                out = self._inners_where_outer_says(image, out)
        return out

    def _inners_by_picture(self, image: np.ndarray, quads: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
        """``quads`` with each missing inner marker of at least :data:`_MIN_CELL_PX_INNER_PICTURE` px a cell and
        wholly in view where the outer marker's corners put it, taken if it reads as itself by its picture
        there: as its edges fitted there put it, or, where they cannot be fitted (or leave the view), as the outer
        puts it when it has at least :data:`_MIN_READ_CELLS_PX` px a cell. Each marker taken is recorded with its
        quad in ``self._pictured`` (:meth:`_consistent` takes that read for this quad only)."""
        out = dict(quads)
        n = self.layout.cell_counts
        H = self._pad_to_image(out[self.layout.outer.marker_id])
        for inner in self.layout.inners:
            if inner.marker_id in out:
                continue
            q = cv2.perspectiveTransform(inner.corners_pad_m()[:, :2].reshape(-1, 1, 2).astype(np.float32),
                                         H).reshape(4, 2).astype(np.float64)
            if self._side(q) < _MIN_CELL_PX_INNER_PICTURE * n or not self._fits(q, image.shape):
                continue
            edges = self._edge_corners(image, q)
            if edges is None or not self._fits(edges, image.shape):
                if self._side(q) < _MIN_READ_CELLS_PX * n:
                    continue  # too small to be taken where the outer puts it: its own edges must fit
            else:
                q = edges
            scores = self._picture_scores(image, inner.marker_id, q)
            if scores is not None and _reads_clearly(scores[0], max(scores[1:])):
                out[inner.marker_id] = q.astype(np.float32)
                self._pictured[inner.marker_id] = out[inner.marker_id]
        return out

    def _track_nested(self, image: np.ndarray, box) -> dict[int, np.ndarray]:
        """Tracking with last frame's outer marker: hide the inner markers where they were, find the
        outer in one pass, then each inner marker in a small crop where the outer puts it."""
        outer = self.layout.outer
        H_last = self._pad_to_image(self._last_quads[outer.marker_id])
        far = self._far(box)
        crop, xa, ya = self._crop(image, box, self.config.roi_margin, self.config.track_min_px if far else None)
        if crop.shape[0] < 8 or crop.shape[1] < 8:
            return {}
        work = crop.copy()
        bright = _bright_level(work[::4, ::4])  # a sparse sample is enough for a level
        for inner in self.layout.inners:
            q = cv2.perspectiveTransform(inner.corners_pad_m()[:, :2].reshape(-1, 1, 2).astype(np.float32),
                                         H_last).reshape(4, 2)
            c = q.mean(axis=0)
            cv2.fillConvexPoly(work, np.round(c + 1.2 * (q - c) - (xa, ya)).astype(np.int32), bright)
        side = max(box[2] - box[0], box[3] - box[1], 1.0) * outer.size_m / self.layout.board_size_m
        work, scale = self._rescale(work, side / self.layout.cell_counts, far=far)
        corners, ids, rejected = self._detect_sized(work, side * scale)
        found = self._keep(corners, ids, scale=scale, offset=(xa, ya))
        if far and outer.marker_id not in found:
            found = self._far_outer(image, rejected, scale, (xa, ya), side)
        if far and outer.marker_id not in found:
            found = self._far_faint(image, work, side * scale, scale, (xa, ya), side)
        if far and outer.marker_id not in found:
            found = self._far_boards(image, work, scale, (xa, ya), side, _SEARCH_PICTURE_MAX_QUADS)
        if outer.marker_id not in found:
            return {}
        out = {outer.marker_id: found[outer.marker_id]}
        return self._inners_where_outer_says(image, out)

    def _inners_where_outer_says(self, image: np.ndarray, quads: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
        """``quads`` with each inner marker that was missing looked for in a small crop where the outer
        marker puts it (when it is big enough to decode and wholly in view)."""
        out = dict(quads)
        outer = self.layout.outer
        # an inner marker's side in the image is within 1.5x of the outer's side times their ratio (short of
        # extreme perspective): markers that are surely too small to decode are not projected
        outer_side = self._side(out[outer.marker_id]) / outer.size_m
        todo = [m for m in self.layout.inners if m.marker_id not in out
                and 1.5 * outer_side * m.size_m >= _MIN_READ_CELLS_PX * self.layout.cell_counts]
        if not todo:
            return out
        H = self._pad_to_image(out[outer.marker_id])
        for inner in todo:
            q = cv2.perspectiveTransform(inner.corners_pad_m()[:, :2].reshape(-1, 1, 2).astype(np.float32),
                                         H).reshape(4, 2)
            inner_side = self._side(q)
            if inner_side < _MIN_READ_CELLS_PX * self.layout.cell_counts or not self._fits(q, image.shape):
                continue  # too small to decode, or not wholly in view
            sub, xb, yb = self._crop(image, (q[:, 0].min(), q[:, 1].min(), q[:, 0].max(), q[:, 1].max()), 0.5)
            sub, s2 = self._rescale(sub, inner_side / self.layout.cell_counts)
            corners, ids, rejected = self._detect_sized(sub, inner_side * s2)
            got = self._keep(corners, ids, scale=s2, offset=(xb, yb))
            if inner.marker_id in got:
                out[inner.marker_id] = got[inner.marker_id]
        return out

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
            if outer.marker_id in self._ids and not self._fits(centre + ratio * (q - centre), image.shape):
                continue  # the outer marker is not wholly in the frame: it cannot decode
            span = centre + ratio * 1.15 * (q - centre)
            x0, y0 = span.min(axis=0)
            x1, y1 = span.max(axis=0)
            crop, xa, ya = self._crop(image, (x0, y0, x1, y1), 0.15)
            if crop.size == 0:
                continue
            # the pad puts the inner marker on white cells of the outer one (PadLayout.validate), so
            # painting it white restores the outer marker's own pattern for its second pass
            work = crop.copy()
            bright = _bright_level(work[::4, ::4])  # a sparse sample is enough for a level
            cv2.fillConvexPoly(work, np.round(grown - (xa, ya)).astype(np.int32), bright)
            inner_side = float(np.linalg.norm(q[0] - q[2])) / math.sqrt(2.0)
            outer_cell = inner_side * ratio / self.layout.cell_counts
            # OpenCV's candidate selection is sensitive to the scale of a tight crop (measured: a
            # marker found at 0.6x and 1.0x but not at 0.8x); a few scales make it dependable
            for cell_px in (self.config.cell_px, 0.6 * self.config.cell_px, 1.4 * self.config.cell_px):
                scale = float(np.clip(cell_px / max(outer_cell, 1e-3), self.config.min_downscale,
                                      self.config.max_upscale))
                interp = cv2.INTER_CUBIC if scale > 1.0 else cv2.INTER_AREA
                scaled = work if abs(scale - 1.0) < 0.05 else cv2.resize(work, None, fx=scale, fy=scale,
                                                                         interpolation=interp)
                if scaled is work:
                    scale = 1.0
                corners, ids, rejected = self._detect_sized(scaled, inner_side * ratio * scale)
                found = self._keep(corners, ids, scale=scale, offset=(xa, ya))
                if outer.marker_id in found:
                    return {outer.marker_id: found[outer.marker_id]}
        return {}

    # ------------------------------------------------------------------ far away: decode by the picture
    def _templates_of(self, mid: int) -> np.ndarray:
        """Marker ``mid`` as printed (any marker printed over it included), blurred by a few amounts, each
        version's cell means less their mean, normalised, in the four orientations: ``(4, n_blur, n * n)``,
        orientation r the template turned back by r quarter turns (cells row by row, top to bottom)."""
        if mid not in self._templates:
            spec, n, k = self._ids[mid], self.layout.cell_counts, _TEMPLATE_PX_PER_CELL
            tex = self.layout.texture(k * n / spec.size_m).astype(np.float32) / 255.0
            scale = tex.shape[0] / self.layout.board_size_m
            half = self.layout.board_size_m / 2
            x0 = int(round((spec.center_m[0] - spec.size_m / 2 + half) * scale))
            y0 = int(round((half - spec.center_m[1] - spec.size_m / 2) * scale))
            tz = self._blurred_cells([tex], x0, y0)[0]
            # orientation r: the cells turned by r quarter turns against the template, i.e. the template turned back
            self._templates[mid] = np.stack([np.rot90(tz, -r, axes=(1, 2)).reshape(len(tz), -1)
                                             for r in range(4)]).astype(np.float64)
        return self._templates[mid]

    def _blurred_cells(self, texs: list[np.ndarray], x0: int, y0: int) -> np.ndarray:
        """For each picture of ``texs`` (float32 on a 0..1 scale, :data:`_TEMPLATE_PX_PER_CELL` pixels a cell,
        white beyond its edges), the marker whose top-left corner lies at its pixel (``x0``, ``y0``), blurred by
        each of :data:`_TEMPLATE_BLUR_CELLS`: its cell means less their mean, normalised, ``(len(texs), n_blur, n,
        n)``."""
        n, k = self.layout.cell_counts, _TEMPLATE_PX_PER_CELL
        bigs = [cv2.copyMakeBorder(tex, k, k, k, k, cv2.BORDER_CONSTANT, value=1.0) for tex in texs]
        blurred = np.stack([np.stack([cv2.GaussianBlur(big, (0, 0), sigma * k) for sigma in _TEMPLATE_BLUR_CELLS])
                            for big in bigs])[:, :, y0 + k:y0 + k + n * k, x0 + k:x0 + k + n * k]
        tz = blurred.reshape(*blurred.shape[:2], n, k, n, k)[:, :, :, 1:k - 1, :, 1:k - 1].mean(axis=(3, 5))
        tz = tz - tz.mean(axis=(2, 3), keepdims=True)
        tz /= np.linalg.norm(tz.reshape(*tz.shape[:2], -1), axis=2)[:, :, None, None]
        return tz

    def _picture_scores(self, image: np.ndarray, mid: int, quad: np.ndarray) -> list[float] | None:
        """How well the image inside ``quad`` looks like marker ``mid`` as printed, in its four orientations:
        the best correlation over the blurs (:meth:`_templates_of`) of its cell means with the quad's
        corners started at corner 0, 1, 2, 3; None for a flat patch."""
        cells = self._quad_cells(image, quad)
        if cells is None:
            return None
        # the cells turned by r quarter turns are those of the quad's corners started at corner r
        return ((self._templates_of(mid) @ cells).max(axis=1) / math.sqrt(float(cells @ cells))).tolist()

    def _quad_cells(self, image: np.ndarray, quad: np.ndarray) -> np.ndarray | None:
        """The image's cell means inside ``quad`` (corner 0 first, rows top to bottom) less their mean: ``(n * n,)``;
        None for a flat patch."""
        n, k = self.layout.cell_counts, _TEMPLATE_PX_PER_CELL
        N = n * k
        dst = np.array([[-0.5, -0.5], [N - 0.5, -0.5], [N - 0.5, N - 0.5], [-0.5, N - 0.5]], np.float32)
        H = cv2.getPerspectiveTransform(dst, quad.astype(np.float32))
        patch = cv2.warpPerspective(image, H, (N, N), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        cells = self._cell_means(patch.astype(np.float64)).ravel()
        cells -= cells.mean()
        return None if float(cells @ cells) == 0.0 else cells

    def _cell_means(self, patch: np.ndarray) -> np.ndarray:
        n, k = self.layout.cell_counts, _TEMPLATE_PX_PER_CELL
        return patch.reshape(n, k, n, k)[:, 1:k - 1, :, 1:k - 1].mean(axis=(1, 3))

    def _far_outer(self, image: np.ndarray, rejected, scale: float, offset, side_px,
                   most: int | None = None) -> dict[int, np.ndarray]:
        """The outer marker among the quads OpenCV found but could not read, when it is far away.

        At two or three pixels per cell, blur leaves the cells too grey for a bit-by-bit
        reading while the quad is still found. Each quad of about the expected size is
        sampled cell by cell and compared with the outer marker as printed (its inner
        markers too), blurred by a few amounts, in its four orientations: a quad is
        taken when one orientation explains the cells' brightness (correlation at least
        :data:`_FAR_MIN_CORRELATION`) clearly better than the other three. A growth is tried only while its
        corners stay in the image. ``most`` (the search): only that many quads are read, the largest, and a
        quad is tried grown only when it correlates at least :data:`_FAR_GROW_MIN_CORRELATION` as found.
        """
        if not rejected:
            return {}
        outer = self.layout.outer.marker_id
        # side_px is the box's: up to 1.4x the marker's side when the pad is turned 45 degrees; or (searching)
        # the range of sides (px) taken
        lo, hi = (0.45 * side_px, 1.3 * side_px) if np.isscalar(side_px) else side_px
        quads = []
        for cand in rejected:
            # pixel centres of the rescaled crop back to the image's
            quad = (cand.reshape(4, 2).astype(np.float64) + 0.5) / scale - 0.5 + np.asarray(offset, dtype=np.float64)
            s = self._side(quad)
            if lo < s < hi and self._fits(quad, image.shape):
                quads.append((s, quad))
        if most is not None and len(quads) > most:
            quads = sorted(quads, key=lambda sq: -sq[0])[:most]
        best = (-1.0, None, -1.0)  # correlation, quad, next best orientation's correlation
        for _, quad in quads:
            # the candidate's contour runs inside the blurred border, so it is tried grown by a few amounts too
            centre = quad.mean(axis=0)
            for grow in _FAR_GROWTH:
                q_grown = centre + grow * (quad - centre)
                if not self._fits(q_grown, image.shape):
                    continue  # a corner out of the image: the picture would be sampled from outside it
                rho = self._picture_scores(image, outer, q_grown)
                if rho is None:
                    continue
                if most is not None and grow == _FAR_GROWTH[0] and max(rho) < _FAR_GROW_MIN_CORRELATION:
                    break  # searching: nothing like the marker as found, not tried grown
                r = int(np.argmax(rho))
                if rho[r] > best[0]:
                    best = (rho[r], np.roll(q_grown, -r, axis=0), max(rho[j] for j in range(4) if j != r))
        if best[1] is None or not _reads_clearly(best[0], best[2]):
            return {}
        return {self.layout.outer.marker_id: best[1].astype(np.float32)}

    def _far_boards(self, image: np.ndarray, crop: np.ndarray, scale: float, offset, side_px,
                    most: int | None = None) -> dict[int, np.ndarray]:
        """A far outer marker that no pass found as a quad, from the white board's outline around it
        (:meth:`_outer_from_boards`) in ``crop`` (the image, or a tracked crop rescaled by ``scale`` from
        ``offset``); ``side_px`` as for :meth:`_far_outer`. {} when the layout leaves no white margin for it."""
        if self._boards is None:
            return {}
        if crop is not image:  # a tracked region: once a frame (the nested and the plain tracking crop the same box)
            if self._boards_tracked:
                return {}
            self._boards_tracked = True
        inverted = cv2.bitwise_not(crop)
        if crop is image:
            # shrunk: the board's outline comes out whole more often, its corners are only where reading starts
            inverted = cv2.resize(inverted, None, fx=_BOARD_SEARCH_SCALE, fy=_BOARD_SEARCH_SCALE,
                                  interpolation=cv2.INTER_AREA)
            scale = _BOARD_SEARCH_SCALE
            corners, _, rejected = self._boards.detectMarkers(inverted)
        else:
            corners, _, rejected = self._detect_sized(inverted, (side_px if np.isscalar(side_px) else side_px[0])
                                                      * scale * self._board_ratio * 0.45)
        return self._outer_from_boards(image, list(corners) + list(rejected), scale, offset, side_px, most)

    def _outer_from_boards(self, image: np.ndarray, boards, scale: float, offset, side_px,
                           most: int | None = None) -> dict[int, np.ndarray]:
        """The outer marker within quads of the board's outline (OpenCV's quads of the inverted frame).

        Far away in a dim, blurred frame the outer marker's black border (one cell) is too grey to close
        a quad, while the white board around it still stands out as one on the inverted frame. Each such
        quad of about the board's size puts the outer marker's corners (the layout's place of the marker on
        the board; off its centre, in the board's four turns); those are read by the marker's picture as
        :meth:`_far_outer` does, grown by each of :data:`_BOARD_GROWTH` and as the marker's own edges fitted
        from there put them (where those stay within :data:`_BOARD_EDGES_MAX_MOVE_CELLS`); the read that looks
        most like the marker, if it reads clearly, is aligned with the marker's picture (:meth:`_align_outer`) and
        taken there, or as read where the alignment does not converge, once it reads more like the marker than
        like any other of its dictionary (:meth:`_beats_rivals`). Where none reads clearly, the one that looked
        most like the marker is aligned in its four turns and read again. The quad taken is not refined by its
        edges (:meth:`_taken_from_board`). ``side_px`` and ``most`` as for :meth:`_far_outer` (the outer
        marker's side, not the board's)."""
        outer = self.layout.outer
        lo, hi = (0.45 * side_px, 1.3 * side_px) if np.isscalar(side_px) else side_px
        h = self.layout.board_size_m / 2
        board_pad = np.array([[-h, h], [h, h], [h, -h], [-h, -h]], np.float32)
        outer_pad = outer.corners_pad_m()[:, :2].reshape(-1, 1, 2).astype(np.float32)
        turns = 1 if outer.center_m == (0.0, 0.0) else 4  # a centred marker: the board's turns put the same quad
        n_cells = self.layout.cell_counts
        quads = []
        for cand in boards:
            quad = (cand.reshape(4, 2).astype(np.float64) + 0.5) / scale - 0.5 + np.asarray(offset, dtype=np.float64)
            s = self._side(quad) / self._board_ratio
            if lo < s < hi and np.isfinite(quad).all():
                quads.append((s, quad))
        if most is not None and len(quads) > most:
            quads = sorted(quads, key=lambda sq: -sq[0])[:most]
        best = (-1.0, None)  # correlation, quad turned to the marker's orientation
        for _, quad in quads:
            for r in range(turns):
                H = cv2.getPerspectiveTransform(board_pad, np.roll(quad, -r, axis=0).astype(np.float32))
                guess = cv2.perspectiveTransform(outer_pad, H).reshape(4, 2).astype(np.float64)
                centre = guess.mean(axis=0)
                here = (-1.0, None, -1.0)  # this guess's best read over the growths: correlation, quad, runner-up
                for grow in _BOARD_GROWTH:
                    q0 = centre + grow * (guess - centre)
                    if not self._fits(q0, image.shape):
                        continue
                    edges = self._edge_corners(image, q0)
                    # edges fitted in a blur this grey may run off the marker: taken only near where the board put it
                    near = (edges is not None and self._fits(edges, image.shape) and np.linalg.norm(
                        edges - q0, axis=1).max() <= _BOARD_EDGES_MAX_MOVE_CELLS * self._side(q0) / n_cells)
                    for q in (edges, q0) if near else (q0,):
                        rho = self._picture_scores(image, outer.marker_id, q)
                        if rho is None:
                            continue
                        k = int(np.argmax(rho))
                        if rho[k] > here[0]:
                            here = (rho[k], np.roll(q, -k, axis=0), max(rho[j] for j in range(4) if j != k))
                # a read tells which marker and which way round, hardly its size (at 2 px a cell a quad 10-20 % too
                # large still reads clearly): the corners are the marker's picture aligned from there where the
                # alignment converges, else the read's (the board's, grown, or edges fitted near them)
                if here[1] is not None and _reads_clearly(here[0], here[2]):
                    q = self._aligned_read(image, here[1], 1)
                    if q is None and self._beats_rivals(image, here[1], here[0]):
                        q = self._taken_from_board(here[1])
                    if q is not None:
                        return {outer.marker_id: q}
                if here[0] > best[0]:
                    best = here[:2]
        if best[1] is None or best[0] < _FAR_GROW_MIN_CORRELATION:
            return {}
        # the orientation it looked most like first: a blurred far marker may look turned
        q = self._aligned_read(image, best[1], 4)
        return {} if q is None else {outer.marker_id: q}

    def _aligned_read(self, image: np.ndarray, quad: np.ndarray, turns: int) -> np.ndarray | None:
        """The outer marker's quad aligned with its picture (:meth:`_align_outer`) from ``quad`` turned by 0 to
        ``turns`` - 1 quarters, the first one that then reads clearly and more like the marker than like any other
        of its dictionary (:meth:`_beats_rivals`), its corners in the marker's orientation (float32, recorded as
        this frame's aligned quad: :meth:`detect` does not refine it)."""
        mid = self.layout.outer.marker_id
        for r in range(turns):
            q = self._align_outer(image, np.roll(quad, -r, axis=0))
            rho = None if q is None else self._picture_scores(image, mid, q)
            if rho is None:
                continue
            k = int(np.argmax(rho))
            if _reads_clearly(rho[k], max(rho[j] for j in range(4) if j != k)) and self._beats_rivals(image, q, rho[k]):
                return self._taken_from_board(np.roll(q, -k, axis=0))
        return None

    def _taken_from_board(self, quad: np.ndarray) -> np.ndarray:
        """``quad`` as the outer marker's this frame (float32), recorded as put by the board's outline: its own edges
        closed no quad, so :meth:`detect` does not refine it (measured: the edge refinement stretches such a quad a
        few per cent too large by as much again)."""
        out = quad.astype(np.float32)
        self._aligned[self.layout.outer.marker_id] = out
        return out

    def _beats_rivals(self, image: np.ndarray, quad: np.ndarray, rho: float) -> bool:
        """Whether the picture in ``quad``, read as the outer marker with correlation ``rho``, is that much
        (:data:`_RIVAL_MIN_MARGIN`) more like it than like any other marker of its dictionary in any orientation: far
        from its border's own quad, another marker on a white board a few bits away would otherwise read as it (the
        black border's cells they share make most of the correlation). The dictionary's pictures are made on first
        use (about 15 ms for DICT_4X4_50's 49 others, 140-210 ms for DICT_ARUCO_MIP_36H12's 249)."""
        if self._rivals is None:
            self._rivals = self._rival_templates()
        cells = self._quad_cells(image, quad)
        if cells is None or not len(self._rivals):
            return cells is not None
        return rho - float((self._rivals @ cells).max()) / math.sqrt(float(cells @ cells)) >= _RIVAL_MIN_MARGIN

    def _rival_templates(self) -> np.ndarray:
        """Every other marker of the outer marker's dictionary as :meth:`_templates_of` makes the outer's (on
        white, blurred by the same amounts, cell means less their mean, normalised), in its four orientations:
        ``(k, n * n)``."""
        outer, n, k = self.layout.outer, self.layout.cell_counts, _TEMPLATE_PX_PER_CELL
        d = aruco_dictionary(self.layout.dictionary)
        texs = [cv2.aruco.generateImageMarker(d, mid, n * k).astype(np.float32) / 255.0
                for mid in range(d.bytesList.shape[0]) if mid != outer.marker_id]
        if not texs:
            return np.zeros((0, n * n))
        tz = self._blurred_cells(texs, 0, 0)
        return np.concatenate([np.rot90(tz, r, axes=(2, 3)).reshape(-1, n * n) for r in range(4)]).astype(np.float64)

    def _align_outer(self, image: np.ndarray, quad: np.ndarray) -> np.ndarray | None:
        """``quad`` (the outer marker, corner 0 its top-left) moved to where the marker's picture fits the image
        best: ``cv2.findTransformECC`` (a homography) of the marker as printed, with the white margin the board
        leaves around it (up to a cell), blurred by :data:`_ALIGN_BLUR_CELLS`, started at ``quad``. None where
        it does not converge, moves a corner more than :data:`_ALIGN_MAX_MOVE_CELLS` or leaves the image."""
        n, k = self.layout.cell_counts, _ALIGN_PX_PER_CELL
        if self._align_template is None:
            outer = self.layout.outer
            px_per_m = k * n / outer.size_m
            tex = self.layout.texture(px_per_m).astype(np.float32)
            scale = tex.shape[0] / self.layout.board_size_m
            half = self.layout.board_size_m / 2
            m = int(math.floor(self._board_align_margin * k))
            x0 = int(round((outer.center_m[0] - outer.size_m / 2 + half) * scale)) - m
            y0 = int(round((half - outer.center_m[1] - outer.size_m / 2) * scale)) - m
            big = cv2.copyMakeBorder(tex, k, k, k, k, cv2.BORDER_CONSTANT, value=255.0)
            big = cv2.GaussianBlur(big, (0, 0), _ALIGN_BLUR_CELLS * k)
            tpl = np.ascontiguousarray(big[y0 + k:y0 + k + n * k + 2 * m, x0 + k:x0 + k + n * k + 2 * m])
            # the marker's corners where the texture (a whole number of pixels: its scale is not quite k cells a
            # pixel) has them, in the crop's pixels (centres at whole numbers)
            S = outer.size_m * scale
            L = (outer.center_m[0] - outer.size_m / 2 + half) * scale - x0 - 0.5
            T = (half - outer.center_m[1] - outer.size_m / 2) * scale - y0 - 0.5
            corners = np.array([[L, T], [L + S, T], [L + S, T + S], [L, T + S]], np.float32)
            self._align_template = (tpl, corners)
        tpl, corners = self._align_template
        if not np.isfinite(quad).all():
            return None
        side = self._side(quad)
        centre = quad.mean(axis=0)
        xa, ya = (int(max(0, math.floor(v - side))) for v in centre)
        xb = int(min(image.shape[1], math.ceil(centre[0] + side)))
        yb = int(min(image.shape[0], math.ceil(centre[1] + side)))
        if xb - xa < 8 or yb - ya < 8:
            return None
        crop = image[ya:yb, xa:xb].astype(np.float32)
        H = cv2.getPerspectiveTransform(corners, (quad - (xa, ya)).astype(np.float32))
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, _ALIGN_ITERATIONS, 1e-4)
        try:
            _, H = cv2.findTransformECC(tpl, crop, H.astype(np.float32), cv2.MOTION_HOMOGRAPHY, criteria, None, 1)
        except cv2.error:  # did not converge (OpenCV raises)
            return None
        q = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), H).reshape(4, 2).astype(np.float64) + (xa, ya)
        if (not np.isfinite(q).all() or not self._fits(q, image.shape)
                or np.linalg.norm(q - quad, axis=1).max() > _ALIGN_MAX_MOVE_CELLS * side / n):
            return None
        return q

    def _grid_points(self, mid: int) -> tuple[np.ndarray, np.ndarray]:
        """Cell-grid vertices of a marker that are real corners: (k, 2) in cell units and (k, 3) in the pad frame.

        Only X-junctions (two cells of each colour, diagonally) are used: a gradient
        corner detector finds them without bias under blur, unlike L-corners. The
        marker's four outer corners come from the edge fit instead.
        """
        if mid in self._grid_cache:
            return self._grid_cache[mid]
        spec = self._ids[mid]
        cells = marker_cells(self.layout.dictionary, mid)
        n = cells.shape[0]
        pad = np.ones((n + 2, n + 2), bool)
        pad[1:-1, 1:-1] = cells
        uv, xyz = [], []
        corners = spec.corners_pad_m()
        for r in range(n + 1):
            for c in range(n + 1):
                q = pad[r:r + 2, c:c + 2]  # cells around vertex (row r, column c) of the marker grid
                if not (q[0, 0] == q[1, 1] and q[0, 1] == q[1, 0] and q[0, 0] != q[0, 1]):
                    continue
                uv.append((c, r))
                # bilinear in the marker's square: top-left corner + column/row fractions
                fx, fy = c / n, r / n
                xyz.append(corners[0] + fx * (corners[1] - corners[0]) + fy * (corners[3] - corners[0]))
        out = (np.array(uv, dtype=np.float64), np.array(xyz, dtype=np.float64))
        self._grid_cache[mid] = out
        return out

    def _grid_correspondences(self, image: np.ndarray, mid: int, quad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Refined image positions of the marker's grid corners, and their pad-frame coordinates."""
        uv, xyz = self._grid_points(mid)
        n = self.layout.cell_counts
        src = np.array([[0, 0], [n, 0], [n, n], [0, n]], dtype=np.float64)
        H = cv2.getPerspectiveTransform(src.astype(np.float32), quad.astype(np.float32))
        pred = cv2.perspectiveTransform(uv.reshape(-1, 1, 2), H).reshape(-1, 2)
        cell = float(np.linalg.norm(quad[0] - quad[2])) / math.sqrt(2.0) / n
        win = int(np.clip(cell * 0.35, 2, 12))
        h, w = image.shape
        inside = ((pred[:, 0] > win + 1) & (pred[:, 1] > win + 1) & (pred[:, 0] < w - win - 2)
                  & (pred[:, 1] < h - win - 2))
        four = (quad.astype(np.float64), self._ids[mid].corners_pad_m())
        if cell < 6.0 or not inside.any():
            return four
        pts = pred[inside].reshape(-1, 1, 2).astype(np.float32).copy()
        cv2.cornerSubPix(image, pts, (win, win), (-1, -1), self._crit)
        pts = pts.reshape(-1, 2).astype(np.float64)
        moved = np.linalg.norm(pts - pred[inside], axis=1)
        good = moved < 0.3 * cell
        return np.concatenate([four[0], pts[good]]), np.concatenate([four[1], xyz[inside][good]])

    def _edge_corners(self, image: np.ndarray, quad: np.ndarray) -> np.ndarray | None:
        """Corners as intersections of lines fitted to the marker's four outer edges
        (:func:`onboard.vision.edges.edge_corners`).

        Each edge is sampled across its normal at many points; the edge sits where the
        profile crosses half-way between the dark border and the white outside, which
        a symmetric blur does not move (a gradient corner detector pulls a blurred
        L-corner inward, which shrinks the marker and biases the range: 4 % at 30 m).
        Returns None when the edges cannot be measured (too small, out of the image, the fit wandered off,
        a quad not finite).
        """
        out = np.empty((4, 2))
        ok = _edges.edge_corners(np.ascontiguousarray(image), _edges.as_quad(quad), self.layout.cell_counts, out,
                                 self._edge_work)
        return out if ok else None

    def _band_width(self, image: np.ndarray, mid: int, quad: np.ndarray) -> float | None:
        """Width (px) of the marker's black border band, measured where a white data cell lies behind it
        (:func:`onboard.vision.edges.band_width`).

        A profile across the border there crosses white-black-white. Gamma, exposure and
        blur move both crossings away from the black by the same amount, so the band
        looks ``2 d`` too wide while each outer edge looks ``d`` too far out; with the
        marker's side this gives ``d`` (see :meth:`_refine`). None when no side has a
        white cell behind its border or nothing could be measured.
        """
        side_of, t = self._band_samples(mid)
        band = _edges.band_width(np.ascontiguousarray(image), _edges.as_quad(quad), self.layout.cell_counts, side_of, t,
                                 self._edge_work)
        return float(band) if math.isfinite(band) else None

    def _band_samples(self, mid: int) -> tuple[np.ndarray, np.ndarray]:
        """Where along the sides (per side TL->TR, TR->BR, BR->BL, BL->TL) a white data cell lies behind the
        border: the side of each sample and its place along it (a fraction), four places per such cell."""
        if mid not in self._band_cache:
            cells = marker_cells(self.layout.dictionary, mid)
            n = cells.shape[0]
            behind = [cells[1, 1:n - 1], cells[1:n - 1, n - 2], cells[n - 2, 1:n - 1][::-1], cells[1:n - 1, 1][::-1]]
            side_of, ts = [], []
            for i, row in enumerate(behind):
                for k, white in enumerate(row):
                    if white:
                        ts.extend(np.linspace((k + 1.25) / n, (k + 1.75) / n, 4))
                        side_of.extend([i] * 4)
            self._band_cache[mid] = (np.array(side_of, dtype=np.intp), np.array(ts, dtype=np.float64))
        return self._band_cache[mid]

    @staticmethod
    def _fits(quad: np.ndarray, shape) -> bool:
        h, w = shape
        return bool((quad[:, 0] >= 0).all() and (quad[:, 1] >= 0).all() and (quad[:, 0] < w).all()
                    and (quad[:, 1] < h).all())

    def _refine(self, image: np.ndarray, mid: int, quad: np.ndarray) -> np.ndarray:
        """Sub-pixel corners: edge-line intersections, corrected for the black growth the band width shows
        (:func:`onboard.vision.edges.refine`: :meth:`_edge_corners` and :meth:`_band_width` in one compiled
        call); where the edges cannot be measured, ``cv2.cornerSubPix`` on the detector's corners, and a quad
        too near the image's border (or not finite) as it is."""
        q = _edges.as_quad(quad)
        out = np.empty((4, 2))
        side_of, t = self._band_samples(mid)
        if _edges.refine(np.ascontiguousarray(image), q, self.layout.cell_counts, side_of, t, out, self._edge_work):
            return out
        if not np.isfinite(q).all():
            return q.copy()
        side = float(np.linalg.norm(q[0] - q[2])) / math.sqrt(2.0)
        win = int(np.clip(side / 12.0, 2, self.config.subpix_window_px))
        pts = q.reshape(-1, 1, 2).astype(np.float32)
        h, w = image.shape
        if (pts[..., 0].min() < win + 1 or pts[..., 1].min() < win + 1 or pts[..., 0].max() > w - win - 2
                or pts[..., 1].max() > h - win - 2):
            return q.copy()
        cv2.cornerSubPix(image, pts, (win, win), (-1, -1), self._crit)
        return pts.reshape(4, 2).astype(np.float64)

    # ------------------------------------------------------------------ pose
    def _marker_pose(self, mid: int, quad: np.ndarray, t_s: float, normal: np.ndarray | None) -> MarkerObservation:
        """One marker's pose from its four corners: the pad's pose step on them (IPPE, the solution facing
        ``normal``; four points leave nothing to polish), OpenCV's IPPE_SQUARE where that gives none."""
        spec = self._ids[mid]
        pose = planar_pose(spec.object_points_m(), quad, self.camera.K, self.camera.dist, normal)  # about its centre
        if pose is not None:
            t, R, err = pose.t, pose.R, pose.rms_px
        else:
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(spec.object_points_m(), quad, self.camera.K, self.camera.dist,
                                                        flags=cv2.SOLVEPNP_IPPE_SQUARE)
            k = choose(rvecs, errs, normal)
            t, R, err = tvecs[k].ravel(), cv2.Rodrigues(rvecs[k])[0], float(np.ravel(errs)[k])
        return MarkerObservation(t_s, mid, spec.size_m, tuple((float(x), float(y)) for x, y in quad),
                                 tuple(float(v) for v in t), tuple(dcm_to_quat(R).tolist()), float(err))

    def _pad_pose(self, image: np.ndarray, quads: dict[int, np.ndarray], t_s: float, normal: np.ndarray | None,
                  mode: str) -> PadObservation | None:
        """Pose of the pad from every refined grid corner of every marker seen (:func:`onboard.vision.pnp.planar_pose`:
        IPPE, the solution facing ``normal``, polished on all points); None where no pose follows.

        The four outer corners alone give the pose too (IPPE_SQUARE), but the marker's
        inner cell corners are many more points at known places: using them all cuts
        the depth error, which dominates at range.
        """
        img_pts, obj_pts = [], []
        # an inner marker read by its picture only (:meth:`_consistent`): too small for its corners to help
        used = [mid for mid in quads if mid not in self._picture_only]
        for mid in used:
            q = quads[mid]
            px, xyz = self._grid_correspondences(image, mid, q)
            img_pts.append(px)
            obj_pts.append(xyz)
        img = np.concatenate(img_pts)
        obj = np.concatenate(obj_pts)
        pose = planar_pose(obj, img, self.camera.K, self.camera.dist, normal)  # the one pose step
        if pose is None:
            return None
        t = pose.t
        return PadObservation(t_s, tuple(float(v) for v in t), tuple(dcm_to_quat(pose.R).tolist()),
                              tuple(sorted(used)), float(np.linalg.norm(t)), pose.rms_px, mode)
