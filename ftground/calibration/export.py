"""A calibration written out as data: its quality figures as extra nodes of the camera file
(:func:`camera_file_extra`, for ``save_opencv``/``save_ros``) and the JSON summary of a run
(:func:`result_to_dict`)."""

from __future__ import annotations

import datetime as _dt
from typing import Any

import numpy as np

from ftground.calibration.pipeline import RunOutcome
from ftground.calibration.solve import CalibrationResult
from ftground.calibration.verdict import REGION_NAMES, _json_num, distortion_fold, judge


def camera_file_extra(result: CalibrationResult) -> dict[str, Any]:
    """The quality figures, as extra nodes of the camera file (:func:`save_opencv` / :func:`save_ros`)."""
    v = result.verdict or judge(result)
    extra: dict[str, Any] = {
        "calibration_time": _dt.datetime.now(_dt.UTC).replace(microsecond=0),
        "calibration_board": result.spec.spec_text(),
        "calibration_verdict": v.level,
        "rms_reprojection_error_px": float(result.rms_px),
        "views_used": len(result.views),
        "per_view_errors_px": np.asarray(result.per_view_px, dtype=float).reshape(1, -1),
        "per_view_sources": [d.source for d in result.views],
        "std_intrinsics": {k: float(s) for k, s in result.std.items()},
        "coverage": float(result.coverage),
        "coverage_regions": np.asarray(result.regions, dtype=float),
        "distortion_coefficients_fitted": int(result.dist_coeffs),
    }
    if result.dropped:
        extra["dropped_views"] = [f"{d.source}: {d.reason}" for d in result.dropped]
    return extra


def result_to_dict(outcome: RunOutcome) -> dict:
    """A JSON-ready summary of a run: camera, figures, per-view errors, dropped views, the verdict."""
    r = outcome.result
    cam = r.camera
    v = r.verdict or judge(r)
    return {
        "verdict": v.level,
        "image_size": [cam.width, cam.height],
        "camera_matrix": cam.K.tolist(),
        "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
        "distortion_coefficients": cam.dist.tolist(),
        "rms_px": round(r.rms_px, 6),
        "std_intrinsics": {k: _json_num(s) for k, s in r.std.items()},
        "rel_std": {k: _json_num(s) for k, s in r.rel_std.items()},
        "views_used": len(r.views),
        "frames": outcome.frames,
        "per_view": [{"source": d.source, "error_px": round(float(e), 4), "corners": d.n,
                      "corners_rejected": d.corners_rejected, "blur_px": _json_num(d.blur_px)}
                     for d, e in zip(r.views, r.per_view_px)],
        "dropped": [{"source": d.source, "kind": d.kind, "reason": d.reason} for d in r.dropped],
        "coverage": round(r.coverage, 4),
        "coverage_regions": {REGION_NAMES[i][j]: round(float(r.regions[i, j]), 3) for i in range(3) for j in range(3)},
        "distortion_fold": _json_num(distortion_fold(cam)) if distortion_fold(cam) is not None else None,
        "board": r.spec.spec_text(),
        "calibration_s": round(r.seconds, 3),
        **{k: val for k, val in v.to_dict().items() if k != "verdict"},
    }
