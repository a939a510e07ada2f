#!/usr/bin/env python3
"""Vision benchmark on rendered 1280x720 frames: speed, detection range, pose accuracy, estimators.

All figures come from the same rendered frames in one run (the simulated camera of
onboard/sim/camera.py, degraded at random: defocus, motion blur, exposure, gamma,
illumination gradient, noise, JPEG), one thread:

- per altitude (0.2 .. 45 m, centre of the camera above the pad), frames with random
  roll/pitch (sigma 6 deg), yaw, offset (the pad in view) and body rates;
- *search*: the detector with no prediction (full frame) — time and detection rate;
- *tracking*: the detector with a predicted region (here from the true pose, standing
  in for the estimator's prediction) plus one Kalman estimator step — time, rate;
- baseline: OpenCV's ArucoDetector with default parameters on the full frame;
- pose error: |t_cam_pad - truth| / range, median per altitude (tracking);
- false pads: frames of ground without a pad;
- estimators: a rendered descent from 12 m to 1 m with attitude oscillation and 60 ms
  processing latency, the paper's Algorithm 1 against the Kalman filter, RMS error.

Prints progress on stderr and, as its last line, one JSON object.

    .venv/bin/python scripts/bench_vision.py [--frames 40] [--far-frames 100]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import cv2
import numpy as np

HEIGHTS = (0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="frames per altitude")
    ap.add_argument("--far-frames", type=int, default=100, help="frames per altitude from 30 m up")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    from onboard.flight.rotations import quat_from_euler, quat_to_dcm
    from onboard.sim.camera import Degradation, SimCamera
    from onboard.vision.camera import sr305_camera
    from onboard.vision.detector import PadDetector
    from onboard.vision.estimator import KalmanEstimator, PaperEstimator
    from onboard.vision.pad import PadLayout

    cam = sr305_camera()
    pad = PadLayout()
    sim = SimCamera(cam, pad)
    det = PadDetector(pad, cam)
    base = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    rng = np.random.default_rng(args.seed)
    outer_id, inner_id = pad.outer.marker_id, pad.inners[0].marker_id
    board = pad.board_size_m / 2

    def in_view(tc, R, half):
        px = cam.project((R @ np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]]).T).T + tc)
        return bool((px[:, 0] > 1).all() and (px[:, 0] < cam.width - 2).all() and (px[:, 1] > 1).all()
                    and (px[:, 1] < cam.height - 2).all()), px

    per_alt = {}
    t_track, t_search, t_base = [], [], []
    est = KalmanEstimator()
    for h in HEIGHTS:
        n = args.far_frames if h >= 30 else args.frames
        acc = {"outer_view": 0, "inner_view": 0, "outer_search": 0, "inner_search": 0, "outer_track": 0,
               "inner_track": 0, "baseline_outer": 0, "errors_pct": []}
        for _ in range(n):
            q = quat_from_euler(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-math.pi, math.pi))
            off = rng.uniform(-0.15, 0.15, 2) * max(h, 1.0) * (0.4 if h < 1 else 1.0)
            pos = np.array([off[0], off[1], -h - cam.t_b_c_m[2]])
            omega = rng.normal(0, 0.15, 3)
            vel = rng.normal(0, min(0.5, 0.2 * h), 3)
            img = sim.render(pos, q, omega, vel, Degradation.random(rng), rng)
            tc, R = sim.pad_in_camera(pos, q)
            ov, _ = in_view(tc, R, pad.outer.size_m / 2)
            iv, _ = in_view(tc, R, pad.inners[0].size_m / 2)
            _, board_px = in_view(tc, R, board)
            acc["outer_view"] += ov
            acc["inner_view"] += iv
            normal = R[:, 2]
            det.reset()
            r = det.detect(img, 0.0, expected_normal_cam=normal)
            t_search.append(r.elapsed_ms)
            ids = [m.marker_id for m in r.markers]
            acc["outer_search"] += ov and outer_id in ids
            acc["inner_search"] += iv and inner_id in ids
            box = (board_px[:, 0].min(), board_px[:, 1].min(), board_px[:, 0].max(), board_px[:, 1].max())
            t0 = time.perf_counter()
            r2 = det.detect(img, 0.0, predicted_box_px=box, expected_normal_cam=normal)
            est.predict(0.0, vel, q)
            if r2.pad is not None:
                est.update(0.0, r2.pad.t_cam_pad_m, cam.R_b_c, cam.t_b_c_m)
            t_track.append((time.perf_counter() - t0) * 1e3)
            ids2 = [m.marker_id for m in r2.markers]
            acc["outer_track"] += ov and outer_id in ids2
            acc["inner_track"] += iv and inner_id in ids2
            if r2.pad is not None:
                acc["errors_pct"].append(100 * np.linalg.norm(np.array(r2.pad.t_cam_pad_m) - tc) / np.linalg.norm(tc))
            t0 = time.perf_counter()
            _, bids, _ = base.detectMarkers(img)
            t_base.append((time.perf_counter() - t0) * 1e3)
            acc["baseline_outer"] += ov and bids is not None and outer_id in bids.ravel()
        ovn, ivn = max(acc["outer_view"], 1), max(acc["inner_view"], 1)
        per_alt[h] = {
            "frames": n, "outer_in_view": acc["outer_view"], "inner_in_view": acc["inner_view"],
            "outer_rate_track": round(acc["outer_track"] / ovn, 3) if acc["outer_view"] else None,
            "outer_rate_search": round(acc["outer_search"] / ovn, 3) if acc["outer_view"] else None,
            "inner_rate_track": round(acc["inner_track"] / ivn, 3) if acc["inner_view"] else None,
            "inner_rate_search": round(acc["inner_search"] / ivn, 3) if acc["inner_view"] else None,
            "baseline_outer_rate": round(acc["baseline_outer"] / ovn, 3) if acc["outer_view"] else None,
            "pose_error_pct_median": round(float(np.median(acc["errors_pct"])), 3) if acc["errors_pct"] else None,
        }
        print(f"{h:5.1f} m: {per_alt[h]}", file=sys.stderr)
        est = KalmanEstimator()

    # false pads: ground only (the pad is far outside the view)
    far = SimCamera(cam, pad, pad_pos_ne_m=(500.0, 500.0))
    false_pads = 0
    n_empty = 100
    for k in range(n_empty):
        h = float(rng.uniform(0.5, 40.0))
        q = quat_from_euler(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-math.pi, math.pi))
        img = far.render((rng.uniform(-50, 50), rng.uniform(-50, 50), -h), q, (0, 0, 0), (0, 0, 0),
                         Degradation.random(rng), rng)
        det.reset()
        false_pads += det.detect(img, 0.0).found

    estimators = _estimator_comparison(sim, det, cam, rng)

    def tm(x):
        return round(float(np.median(x)), 3)

    def rate(h, key):
        return per_alt[h][key]

    out = {
        "benchmark": "vision",
        "frame_px": [cam.width, cam.height],
        "tracking_step_ms_median": tm(t_track),
        "search_ms_median": tm(t_search),
        "baseline_aruco_default_ms_median": tm(t_base),
        "tracking_speedup_vs_baseline": round(float(np.median(t_base) / np.median(t_track)), 2),
        "outer_rate_track_35m": rate(35.0, "outer_rate_track"),
        "outer_rate_track_40m": rate(40.0, "outer_rate_track"),
        "outer_rate_search_35m": rate(35.0, "outer_rate_search"),
        "baseline_outer_rate_30m": rate(30.0, "baseline_outer_rate"),
        "inner_rate_track_0.3m": rate(0.3, "inner_rate_track"),
        "pose_error_pct_max_up_to_10m": max(per_alt[h]["pose_error_pct_median"] for h in HEIGHTS
                                            if h <= 10 and per_alt[h]["pose_error_pct_median"] is not None),
        "false_pads_in_empty_frames": f"{false_pads}/{n_empty}",
        "by_altitude_m": {str(h): v for h, v in per_alt.items()},
        "estimators": estimators,
        "targets": {"tracking_step_ms": 2.0, "speedup": 5.0, "search_ms": 8.0, "outer_35m": 0.9, "outer_40m": 0.5,
                    "pose_error_pct_up_to_10m": 0.5},
    }
    print(json.dumps(out))


def _estimator_comparison(sim, det, cam, rng) -> dict:
    """A rendered descent with latency: the paper's fixed-gain update against the Kalman filter."""
    from onboard.flight.rotations import quat_from_euler
    from onboard.sim.camera import Degradation
    from onboard.vision.estimator import KalmanEstimator, PaperEstimator

    fps, latency = 20.0, 0.06
    dt = 0.01  # estimator prediction rate (the runner's)
    T = 14.0
    paper, kf = PaperEstimator(), KalmanEstimator()
    err_p, err_k = [], []
    pending = []
    t = 0.0
    next_frame = 0.0
    det.reset()
    while t < T:
        alt = 12.0 - 11.0 * t / T
        roll = 0.12 * math.sin(2 * math.pi * 0.7 * t)
        pitch = 0.10 * math.sin(2 * math.pi * 0.5 * t + 1.0)
        q = quat_from_euler(roll, pitch, 0.3)
        pos = np.array([0.3 * math.sin(0.4 * t), 0.2 * math.cos(0.3 * t), -alt])
        vel = np.array([0.12 * math.cos(0.4 * t), -0.06 * math.sin(0.3 * t), 11.0 / T])
        for e in (paper, kf):
            e.predict(t, vel, q)
        if t >= next_frame - 1e-9:
            img = sim.render(pos, q, (0.0, 0.0, 0.0), vel, Degradation.random(rng), rng)
            r = det.detect(img, t)
            if r.pad is not None:
                pending.append((t + latency, t, r.pad.t_cam_pad_m))
            next_frame += 1.0 / fps
        while pending and pending[0][0] <= t + 1e-9:
            _, t_img, tcp = pending.pop(0)
            for e in (paper, kf):
                e.update(t_img, tcp, cam.R_b_c, cam.t_b_c_m)
        truth = pos - np.array([sim.pad_pos_ne_m[0], sim.pad_pos_ne_m[1], 0.0])
        if t > 2.0:
            for e, errs in ((paper, err_p), (kf, err_k)):
                if e.position_ned_m is not None:
                    errs.append(float(np.linalg.norm(e.position_ned_m - truth)))
        t = round(t + dt, 9)
    return {"descent_m": [12.0, 1.0], "camera_fps": fps, "latency_s": latency,
            "paper_rms_m": round(float(np.sqrt(np.mean(np.square(err_p)))), 4),
            "kalman_rms_m": round(float(np.sqrt(np.mean(np.square(err_k)))), 4),
            "kalman_stats": kf.stats}


if __name__ == "__main__":
    main()
