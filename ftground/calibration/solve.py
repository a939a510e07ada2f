"""The fit: ``cv2.calibrateCameraExtended`` on the views, outlier views and misplaced corners left out and the
fit redone, with the image coverage of the views that were used (:class:`CalibrationResult`)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from ftground.calibration.boards import BoardSpec
from ftground.calibration.detection import MIN_CORNERS, Detection
from ftground.calibration.errors import CalibrationError
from ftground.calibration.selection import Dropped
from onboard.vision.camera import CameraModel

if TYPE_CHECKING:
    from ftground.calibration.verdict import Verdict

#: least number of views :func:`calibrate_views` accepts (the verdict wants many more)
MIN_VIEWS = 4
#: names of the intrinsics in OpenCV's order of ``stdDeviationsIntrinsics``
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


@dataclass
class CalibrationResult:
    """A calibration and its quality figures (pixels unless named otherwise)."""

    camera: CameraModel
    spec: BoardSpec
    rms_px: float
    views: list[Detection]
    per_view_px: np.ndarray
    std: dict[str, float]  # standard deviation of each intrinsic (px; distortion dimensionless)
    dropped: list[Dropped]
    coverage: float  # fraction of the image area under at least one view's board
    regions: np.ndarray  # (3, 3) coverage fraction of each region (REGION_NAMES)
    count_map: np.ndarray  # views covering each cell of a coarse grid (for the heat map)
    cell_px: int
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    dist_coeffs: int
    seconds: float
    outlier_rounds: int = 0
    verdict: Verdict | None = None

    @property
    def image_size(self) -> tuple[int, int]:
        return self.camera.width, self.camera.height

    @property
    def rel_std(self) -> dict[str, float]:
        """Standard deviation over value of fx, fy, cx, cy."""
        vals = {"fx": self.camera.fx, "fy": self.camera.fy, "cx": self.camera.cx, "cy": self.camera.cy}
        return {k: self.std[k] / abs(v) if v else float("inf") for k, v in vals.items()}


def _calib_flags(dist_coeffs: int) -> int:
    if dist_coeffs == 4:
        return cv2.CALIB_FIX_K3
    if dist_coeffs == 5:
        return 0
    if dist_coeffs == 8:
        return cv2.CALIB_RATIONAL_MODEL
    raise CalibrationError(f"--dist-coeffs must be 4 (k1 k2 p1 p2), 5 (and k3) or 8 (rational), got {dist_coeffs}")


def coverage_maps(views: Sequence[Detection], size: tuple[int, int], cell_px: int | None = None
                  ) -> tuple[np.ndarray, int, float, np.ndarray]:
    """Views covering each cell of a coarse grid (the convex hull of each view's corners), the cell size
    (px), the covered fraction of the image and the (3, 3) covered fraction of each region."""
    w, h = size
    cell = cell_px or max(2, int(round(max(w, h) / 320)))
    gw, gh = math.ceil(w / cell), math.ceil(h / cell)
    count = np.zeros((gh, gw), np.int32)
    tmp = np.zeros((gh, gw), np.uint8)
    for v in views:
        hull = cv2.convexHull(((v.image_px + 0.5) / cell * 16).round().astype(np.int32).reshape(-1, 1, 2))
        tmp[:] = 0
        cv2.fillConvexPoly(tmp, hull, 1, lineType=cv2.LINE_8, shift=4)
        count += tmp
    covered = count > 0
    xs = np.linspace(0, gw, 4).round().astype(int)
    ys = np.linspace(0, gh, 4).round().astype(int)
    regions = np.array([[covered[ys[r]:ys[r + 1], xs[c]:xs[c + 1]].mean() for c in range(3)] for r in range(3)])
    return count, cell, float(covered.mean()), regions


def calibrate_views(views: Sequence[Detection], spec: BoardSpec, *, dist_coeffs: int = 5,
                    dropped: Sequence[Dropped] = (), outlier_factor: float = 3.0, outlier_floor_px: float = 0.5,
                    max_outlier_frac: float = 0.2, corner_factor: float = 10.0, corner_floor_px: float = 0.75,
                    corner_fit_px: float = 0.5,
                    name: str = "camera", R_b_c: np.ndarray | None = None,
                    t_b_c_m: np.ndarray | None = None) -> CalibrationResult:
    """``cv2.calibrateCameraExtended`` on the views; outlier views, then outlier corners dropped and the fit redone.

    A view is an outlier when its RMS error exceeds ``max(outlier_factor * median,
    median + outlier_floor_px)``; at most ``max_outlier_frac`` of the views go per round
    (the worst first), never below :data:`MIN_VIEWS`, at most 3 rounds. Then, when the
    fit is good (median corner error at most ``corner_fit_px``), single corners whose
    error exceeds ``max(corner_factor * median corner error, corner_floor_px)`` are left
    out (a corner the detector misplaced on a steep, small board) and the fit redone; a
    view left with fewer than :data:`MIN_CORNERS` goes as an outlier. A poor fit keeps
    its corners: there the model (a flat board), not the detector, is usually what is
    wrong, and leaving corners out would only hide it. :attr:`Detection.corners_rejected`
    counts them per view.
    """
    t0 = time.perf_counter()
    flags = _calib_flags(dist_coeffs)
    views = [v for v in views if v.found]
    dropped = list(dropped)
    if len(views) < MIN_VIEWS:
        raise CalibrationError(f"only {len(views)} usable view{'s' if len(views) != 1 else ''}; at least "
                               f"{MIN_VIEWS} are needed (15 or more for a good calibration)")
    sizes = {v.size for v in views}
    if len(sizes) > 1:
        raise CalibrationError("the views have different image sizes: " + ", ".join(f"{a} x {b}" for a, b in sizes))
    size = views[0].size

    def fit(vs: list[Detection]):
        obj = [v.object_m.astype(np.float32).reshape(-1, 1, 3) for v in vs]
        img = [v.image_px.astype(np.float32).reshape(-1, 1, 2) for v in vs]
        try:
            return cv2.calibrateCameraExtended(obj, img, size, None, None, flags=flags,
                                               criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12))
        except cv2.error as exc:
            raise CalibrationError(f"OpenCV could not calibrate from these views "
                                   f"({str(exc).strip().splitlines()[-1]})") from None

    rounds = 0
    corners_done = False
    while True:
        rms, K, D, rvecs, tvecs, std_in, _, per_view = fit(views)
        per_view = np.asarray(per_view, dtype=float).reshape(-1)
        med = float(np.median(per_view))
        limit = max(outlier_factor * med, med + outlier_floor_px)
        bad = [i for i in np.argsort(-per_view) if per_view[i] > limit]
        room = min(int(max_outlier_frac * len(views)), len(views) - MIN_VIEWS)
        bad = bad[:max(0, room)] if len(bad) > 0 and room > 0 else []
        if bad and rounds < 3 and not corners_done:
            rounds += 1
            for i in bad:
                dropped.append(Dropped(views[i].source, f"outlier (reprojection error {per_view[i]:.2f} px, limit "
                                       f"{limit:.2f} px = max({outlier_factor:g} x median, median + "
                                       f"{outlier_floor_px:g} px))", "outlier"))
            views = [v for i, v in enumerate(views) if i not in set(bad)]
            continue
        if corners_done:
            break
        corners_done = True
        res = [np.linalg.norm(cv2.projectPoints(v.object_m, r, t, K, D)[0].reshape(-1, 2) - v.image_px, axis=1)
               for v, r, t in zip(views, rvecs, tvecs)]
        c_med = float(np.median(np.concatenate(res)))
        c_limit = max(corner_factor * c_med, corner_floor_px)
        if c_med > corner_fit_px or all(float(r.max()) <= c_limit for r in res):
            break
        kept = []
        for v, r in zip(views, res):
            keep = r <= c_limit
            if keep.all():
                kept.append(v)
            elif keep.sum() >= MIN_CORNERS and (spec.kind == "chessboard" or not spec.cv_board()
                                                .checkCharucoCornersCollinear(v.ids[keep].reshape(-1, 1)
                                                                              .astype(np.int32))):
                kept.append(Detection(v.source, v.size, v.ids[keep], v.image_px[keep], v.object_m[keep], v.blur_px,
                                      v.markers, v.reason, v.index, v.motion_px, int((~keep).sum())))
            else:
                dropped.append(Dropped(v.source, f"outlier ({int((~keep).sum())} of {len(keep)} corners off by more "
                                       f"than {c_limit:.2f} px)", "outlier"))
        if len(kept) < MIN_VIEWS:
            break  # keep the fit of all of them: too few views would be left
        views = kept
    D = np.asarray(D, dtype=float).reshape(-1)
    if dist_coeffs == 4:
        D = D[:5]
    D = D[:max(5, dist_coeffs)]
    std_in = np.asarray(std_in, dtype=float).reshape(-1)
    std = {n: float(std_in[i]) for i, n in enumerate(INTRINSIC_NAMES[:4 + len(D)])}
    kwargs: dict[str, Any] = {}
    if R_b_c is not None:
        kwargs["R_b_c"] = R_b_c
    if t_b_c_m is not None:
        kwargs["t_b_c_m"] = t_b_c_m
    K = np.asarray(K, dtype=float)
    K[0, 1] = 0.0
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    K[2, 2] = 1.0
    try:
        camera = CameraModel(size[0], size[1], K, D, name=name, **kwargs)
    except ValueError as exc:
        raise CalibrationError(f"the calibration gave no valid camera ({exc})") from None
    count, cell, cov, regions = coverage_maps(views, size)
    return CalibrationResult(camera, spec, float(rms), list(views), per_view, std, dropped, cov, regions, count, cell,
                             [np.asarray(r).reshape(3) for r in rvecs], [np.asarray(t).reshape(3) for t in tvecs],
                             dist_coeffs, time.perf_counter() - t0, rounds)
