#!/usr/bin/env python3
"""Calibration benchmark: detection time per view, calibration time for 40 views at 1280x720, errors.

The views are rendered by BoardRenderer of tests/calib_views.py through the synthetic
camera (calib_views.synthetic_camera: SR305-like 1280 x 720, fx != fy, an
off-centre principal point, k1 -0.14 k2 0.09 p1 p2 k3), random seeded board poses
aimed at the image's corners, edges and centre, defocus 0.4-1.2 px, noise 1-4 DN.
One thread, one core (as scripts/bench_vision.py).

- detection: ``BoardDetector.detect`` per view (ms: mean, median, max) for the default
  ChArUco board (7 x 5 squares of 30 mm, DICT_5X5_100) and a 9 x 6 chessboard;
- calibration: ``run_calibration`` on the 40 frames (detection, selection, the fit with
  outlier rejection, the verdict) and ``calibrate_views`` alone (the fit);
- errors against the truth: fx, fy (relative), cx, cy (px), the distortion's largest and
  RMS reprojection difference across the image with the true camera matrix, the whole
  model's largest difference (px);
- with ../shared/data/calibration/uiuc_chessboard present: the 11 real photos, their
  calibration against the published intrinsics and the verdict.

Prints progress on stderr and, as its last line, one JSON object.

    .venv/bin/python scripts/bench_calibration.py [--views 40] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
UIUC = ROOT / ".." / "shared" / "data" / "calibration" / "uiuc_chessboard"


def _ms(xs: list[float]) -> dict:
    a = np.asarray(xs) * 1e3
    return {"mean": round(float(a.mean()), 2), "median": round(float(np.median(a)), 2), "max": round(float(a.max()), 2)}


def _errors(e: dict) -> dict:
    return {"fx_rel_pct": round(100 * e["fx_rel"], 4), "fy_rel_pct": round(100 * e["fy_rel"], 4),
            "cx_px": round(e["cx_px"], 3), "cy_px": round(e["cy_px"], 3),
            "distortion_max_px": round(e["dist_max_px"], 3), "distortion_rms_px": round(e["dist_rms_px"], 3),
            "model_max_px": round(e["model_max_px"], 3)}


def bench_board(cal, synth, truth, spec, n: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    rend = synth.BoardRenderer(truth, spec)
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    views = synth.render_board_views(truth, spec, n, rng, renderer=rend)
    t_render = time.perf_counter() - t0
    print(f"{spec.describe()}: rendered {n} views in {t_render:.1f} s", file=sys.stderr)
    det = cal.BoardDetector(spec)
    times, corners = [], []
    for v in views:
        t0 = time.perf_counter()
        d = det.detect(v.image)
        times.append(time.perf_counter() - t0)
        corners.append(d.n)
    frames = [cal.Frame(f"view{i:02d}", v.image, i) for i, v in enumerate(views)]
    t0 = time.perf_counter()
    out = cal.run_calibration(frames, spec)
    t_run = time.perf_counter() - t0
    t0 = time.perf_counter()
    fit = cal.calibrate_views(out.result.views, spec)
    t_fit = time.perf_counter() - t0
    r = out.result
    return {
        "board": spec.spec_text(),
        "views": n, "image_size": [truth.width, truth.height],
        "detection_ms_per_view": _ms(times),
        "corners_per_view": round(float(np.mean(corners)), 1),
        "calibration_total_s": round(t_run, 3),
        "calibration_fit_s": round(t_fit, 3),
        "render_s_per_view": round(t_render / n, 3), "renderer_setup_s": round(t_setup, 3),
        "views_used": len(r.views), "dropped": len(r.dropped), "outlier_rounds": fit.outlier_rounds,
        "rms_px": round(r.rms_px, 4), "coverage": round(r.coverage, 3), "verdict": r.verdict.level,
        "errors": _errors(synth.intrinsic_errors(r.camera, truth)),
        "rel_std_pct": {k: round(100 * v, 4) for k, v in r.rel_std.items()},
    }


def bench_real(cal) -> dict | None:
    if not (UIUC / "images").is_dir():
        return None
    from onboard.vision.camera_files import load_camera
    published = load_camera(UIUC / "published_calibration.yaml", image_size=(1440, 960))
    spec = cal.parse_board("chessboard:9x6:25")
    paths = cal.expand_images([UIUC / "images" / "*.jpg"])
    det = cal.BoardDetector(spec)
    times = []
    for p in paths:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        t0 = time.perf_counter()
        det.detect(img)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    out = cal.run_calibration(cal.frames_from_files(paths), spec)
    t_run = time.perf_counter() - t0
    cam = out.result.camera
    return {"images": len(paths), "image_size": [1440, 960], "detection_ms_per_view": _ms(times),
            "calibration_total_s": round(t_run, 3), "rms_px": round(out.result.rms_px, 4),
            "verdict": out.result.verdict.level,
            "vs_published": {"fx_rel_pct": round(100 * (cam.fx - published.fx) / published.fx, 4),
                             "fy_rel_pct": round(100 * (cam.fy - published.fy) / published.fy, 4),
                             "cx_px": round(cam.cx - published.cx, 3), "cy_px": round(cam.cy - published.cy, 3)},
            "rel_std_pct": {k: round(100 * v, 3) for k, v in out.result.rel_std.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))  # the synthetic views: tests/calib_views.py
    import calib_views as synth

    from ftground import calibration as cal

    truth = synth.synthetic_camera(1280, 720)
    t0 = time.perf_counter()
    charuco = bench_board(cal, synth, truth, cal.charuco_spec(), args.views, args.seed)
    chess = bench_board(cal, synth, truth, cal.parse_board("chessboard:9x6:25"), args.views, args.seed + 1)
    real = bench_real(cal)
    result = {
        "truth": {"fx": round(truth.fx, 3), "fy": round(truth.fy, 3), "cx": round(truth.cx, 3),
                  "cy": round(truth.cy, 3), "dist": truth.dist.tolist()},
        "threads": 1,
        "detection_ms_per_view": charuco["detection_ms_per_view"]["mean"],
        "calibration_total_s_40_views_1280x720": charuco["calibration_total_s"] if args.views == 40 else None,
        "intrinsic_errors": charuco["errors"],
        "charuco": charuco,
        "chessboard": chess,
        "real_uiuc": real,
        "bench_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
