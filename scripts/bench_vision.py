#!/usr/bin/env python3
"""Vision benchmark on rendered 1280x720 frames: speed, detection range, pose accuracy, estimators.

All figures come from the same rendered frames in one run (the simulated camera of
onboard/sim/camera.py, degraded at random: defocus, motion blur, exposure, gamma,
illumination gradient, noise, JPEG), one thread:

- per altitude (0.2 .. 45 m, centre of the camera above the pad), frames with random
  roll/pitch (sigma 6 deg), yaw, offset (the pad in view) and body rates;
- *search*: the detector with no prediction (full frame) — time and detection rate;
- *tracking*: the detector with a predicted region (here from the true pose, standing
  in for the estimator's prediction) plus one Kalman estimator step — time, rate; the
  detector tracks from the frame before (rendered 1/30 s earlier on the same motion and
  degradation, and tracked from its own predicted region); the prediction, exact here,
  moves last frame's corners (in flight the runner gives none: the corners are followed
  where they were, and a fast turn falls back to the region search);
- baseline: OpenCV's ArucoDetector with default parameters on the full frame;
- pose error: |t_cam_pad - truth| / range, median per altitude (tracking);
- a nested pad of another design (``pads/mip36h12-nested/pad.yaml``: DICT_ARUCO_MIP_36H12, inner marker at 0.18 of
  the outer's size over its data cells), read from its pad.yaml and printed by OpenCV's own
  ``generateImageMarker`` (not by this project's generator), against the project's pad on the same
  poses and degradations: search and tracking rates of each marker per height, and the pixels per cell
  of each marker straight below at that height (the other pad's outer cells are 80 mm, ours 107 mm); and the
  project's pad flown where its cells are as many pixels as the other's at 30, 35, 40 m (40, 46.7, 53.3 m),
  which tells a gap of the detector from one of the cell size (``project_at_equal_px_per_cell``);
- false pads: frames of ground without a pad (0.5 .. 50 m), searched, and tracked with a predicted
  pad of the size it would have from 15 to 55 m;
- estimators: a rendered descent from 12 m to 1 m with attitude oscillation and 60 ms
  processing latency, the paper's Algorithm 1 against the Kalman filter, RMS error.

Prints progress on stderr and, as its last line, one JSON object.

    .venv/bin/python scripts/bench_vision.py [--frames 40] [--far-frames 100] [--nested-frames 30]
    .venv/bin/python scripts/bench_vision.py --other-pad-only   # the two-pad comparison alone (a few minutes)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

#: the camera's frame interval (s): the tracker's last frame is this much older
FRAME_DT = 1.0 / 30.0
HEIGHTS = (0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0)
#: heights of the comparison of the two nested pads (m)
NESTED_HEIGHTS = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0)
#: heights (of the other pad) of the comparison at equal pixels per cell: where the other pad is behind by height
EQUAL_PX_HEIGHTS = (30.0, 35.0, 40.0)
#: a nested pad of another design, described only by its layout file (DICT_ARUCO_MIP_36H12, inner at 0.18)
OTHER_PAD_FILE = Path(__file__).resolve().parent.parent / "pads" / "mip36h12-nested" / "pad.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="frames per altitude")
    ap.add_argument("--far-frames", type=int, default=100, help="frames per altitude from 30 m up")
    ap.add_argument("--nested-frames", type=int, default=30, help="frames per height of the two-pad comparison")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--other-pad-only", action="store_true",
                    help="run only the comparison of the other pad with the project's (other_pad_vs_project_pad)")
    args = ap.parse_args()
    if min(args.frames, args.far_frames, args.nested_frames) < 1:
        ap.error("--frames, --far-frames and --nested-frames must be at least 1")
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    if args.other_pad_only:
        from onboard.vision.camera import sr305_camera
        from onboard.vision.pad import PadLayout

        print(json.dumps({"benchmark": "vision", "other_pad_vs_project_pad":
                          _nested_pads(sr305_camera(), PadLayout(), args.nested_frames, args.seed)}))
        return

    from onboard.flight.rotations import quat_from_euler, quat_from_rotvec, quat_mul, quat_to_dcm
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
    rng_prev = np.random.default_rng([args.seed, 30])  # the frames before: their own draws, so the frames are the same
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
        t_here = []
        for _ in range(n):
            q = quat_from_euler(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-math.pi, math.pi))
            off = rng.uniform(-0.15, 0.15, 2) * max(h, 1.0) * (0.4 if h < 1 else 1.0)
            pos = np.array([off[0], off[1], -h - cam.t_b_c_m[2]])
            omega = rng.normal(0, 0.15, 3)
            vel = rng.normal(0, min(0.5, 0.2 * h), 3)
            deg = Degradation.random(rng)
            img = sim.render(pos, q, omega, vel, deg, rng)
            # the frame before, on the same motion: what the tracker saw last
            pos_prev = pos - vel * FRAME_DT
            q_prev = quat_mul(q, quat_from_rotvec(-omega * FRAME_DT))
            img_prev = sim.render(pos_prev, q_prev, omega, vel, deg, rng_prev)
            tc_p, R_p = sim.pad_in_camera(pos_prev, q_prev)
            _, board_prev = in_view(tc_p, R_p, board)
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
            det.reset()
            det.detect(img_prev, -FRAME_DT, predicted_box_px=(board_prev[:, 0].min(), board_prev[:, 1].min(),
                                                              board_prev[:, 0].max(), board_prev[:, 1].max()),
                       expected_normal_cam=R_p[:, 2])
            t0 = time.perf_counter()
            r2 = det.detect(img, 0.0, predicted_box_px=box, expected_normal_cam=normal)
            est.predict(0.0, vel, q)
            if r2.pad is not None:
                est.update(0.0, r2.pad.t_cam_pad_m, cam.R_b_c, cam.t_b_c_m)
            t_track.append((time.perf_counter() - t0) * 1e3)
            t_here.append(t_track[-1])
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
            "tracking_step_ms_median": round(float(np.median(t_here)), 3),
        }
        print(f"{h:5.1f} m: {per_alt[h]}", file=sys.stderr)
        est = KalmanEstimator()

    # false pads: ground only (the pad is far outside the view)
    far = SimCamera(cam, pad, pad_pos_ne_m=(500.0, 500.0))
    false_pads = false_tracked = 0
    n_empty = 100
    for k in range(n_empty):
        h = float(rng.uniform(0.5, 50.0))
        q = quat_from_euler(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-math.pi, math.pi))
        img = far.render((rng.uniform(-50, 50), rng.uniform(-50, 50), -h), q, (0, 0, 0), (0, 0, 0),
                         Degradation.random(rng), rng)
        det.reset()
        false_pads += det.detect(img, 0.0).found
        # and tracked: a predicted pad of the size it would have at a random height (far ones read by picture)
        side = pad.board_size_m * cam.K[0, 0] / float(rng.uniform(15.0, 55.0))
        cx, cy = rng.uniform(side, cam.width - side), rng.uniform(side, cam.height - side)
        det.reset()
        false_tracked += det.detect(img, 0.0, predicted_box_px=(cx - side / 2, cy - side / 2, cx + side / 2,
                                                                cy + side / 2)).found

    estimators = _estimator_comparison(sim, det, cam, rng)
    nested = _nested_pads(cam, pad, args.nested_frames, args.seed)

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
        "outer_rate_track_50m": rate(50.0, "outer_rate_track"),
        "outer_rate_search_35m": rate(35.0, "outer_rate_search"),
        "baseline_outer_rate_30m": rate(30.0, "baseline_outer_rate"),
        "inner_rate_track_0.3m": rate(0.3, "inner_rate_track"),
        "pose_error_pct_max_up_to_10m": max(per_alt[h]["pose_error_pct_median"] for h in HEIGHTS
                                            if h <= 10 and per_alt[h]["pose_error_pct_median"] is not None),
        "false_pads_in_empty_frames": f"{false_pads}/{n_empty}",
        "false_pads_in_empty_frames_tracking": f"{false_tracked}/{n_empty}",
        "by_altitude_m": {str(h): v for h, v in per_alt.items()},
        "estimators": estimators,
        "other_pad_vs_project_pad": nested,
        "targets": {"tracking_step_ms": 2.0, "speedup": 7.0, "search_ms": 8.0, "outer_35m": 0.9, "outer_40m": 0.9,
                    "outer_50m": 0.5, "pose_error_pct_up_to_10m": 0.5, "other_pad_at_least_as_good": True},
    }
    print(json.dumps(out))


def _opencv_printed(layout):
    """``layout`` as another tool prints it: each marker from OpenCV's ``generateImageMarker`` pasted on a
    white board at 0.2 mm a pixel, shrunk by area to what the renderer asks (the renderer calls ``texture``)."""
    import cv2

    from onboard.vision.pad import PadLayout, aruco_dictionary

    px_per_m_hi = 5000.0
    n_hi = int(round(layout.board_size_m * px_per_m_hi))
    board = np.full((n_hi, n_hi), 255, np.uint8)
    d = aruco_dictionary(layout.dictionary)
    for m in layout.markers:  # outer first: the inner markers are printed over it
        side = int(round(m.size_m * px_per_m_hi))
        x0 = int(round((m.center_m[0] - m.size_m / 2 + layout.board_size_m / 2) * px_per_m_hi))
        y0 = int(round((layout.board_size_m / 2 - m.center_m[1] - m.size_m / 2) * px_per_m_hi))
        board[y0:y0 + side, x0:x0 + side] = cv2.aruco.generateImageMarker(d, m.marker_id, side)

    class OpenCVPrinted(PadLayout):
        def texture(self, px_per_m: float) -> np.ndarray:
            n_px = max(8, int(round(self.board_size_m * px_per_m)))
            return cv2.resize(board, (n_px, n_px), interpolation=cv2.INTER_AREA)

    return OpenCVPrinted(layout.dictionary, layout.markers, layout.board_size_m)


def _nested_pads(cam, project_pad, frames: int, seed: int, heights=NESTED_HEIGHTS,
                 equal_px_heights=EQUAL_PX_HEIGHTS) -> dict:
    """The other design's pad (read from its pad.yaml, printed by OpenCV) against the project's, on the
    same poses and degradations: search and tracking rates of each marker per height (tracking from the
    frame before, as in the main table).

    And at equal pixels per cell: the project's pad flown where its outer cells are as many pixels as the
    other pad's at each of ``equal_px_heights`` (higher up, as its cells are larger), on draws of their own,
    so that a gap by height can be told apart into the detector's and the cell size's."""
    from onboard.vision.pad import PadLayout

    other = PadLayout.load(OTHER_PAD_FILE)
    out = {name: _fly_pad(cam, layout, printed, heights, frames, [seed, 18], [seed, 30])
           for name, (layout, printed) in {"project": (project_pad, project_pad),
                                            "other": (other, _opencv_printed(other))}.items()}
    rate_keys = ("_search", "_track")
    worse = [f"{h} m {k}" for h in out["project"] for k, v in out["project"][h].items()
             if k.endswith(rate_keys) and v is not None and (out["other"][h][k] or 0.0) < v]
    # the project's outer cell (m) against the other's: the height at which its cells look as big
    ratio = (project_pad.outer.size_m / project_pad.cell_counts) / (other.outer.size_m / other.cell_counts)
    flown = {str(h): round(h * ratio, 2) for h in equal_px_heights}
    eq_rows = _fly_pad(cam, project_pad, project_pad, tuple(flown.values()), frames, [seed, 18, 1], [seed, 30, 1])
    equal = {h: {"project_height_m": flown[h], **eq_rows[str(flown[h])]} for h in flown}
    worse_eq = [f"{h} m {k}" for h in equal for k, v in equal[h].items()
                if k.endswith(rate_keys) and v is not None and (out["other"][h][k] or 0.0) < v]
    return {"other_pad_file": str(OTHER_PAD_FILE.relative_to(OTHER_PAD_FILE.parents[2])), "heights_m": list(heights),
            "by_height_m": out, "other_worse_at": worse, "other_at_least_as_good": not worse,
            "project_at_equal_px_per_cell": equal, "other_worse_at_equal_px_per_cell": worse_eq,
            "other_at_least_as_good_at_equal_px_per_cell": not worse_eq}


def _fly_pad(cam, layout, printed, heights, frames: int, seed_now, seed_before) -> dict:
    """Rates of one pad (``layout``, rendered as ``printed``) per height: search and tracking of each marker and of the
    pad, on random poses and degradations drawn from ``seed_now`` (the frames before, from ``seed_before``)."""
    from onboard.flight.rotations import quat_from_euler, quat_from_rotvec, quat_mul
    from onboard.sim.camera import Degradation, SimCamera
    from onboard.vision.detector import PadDetector

    sim, det = SimCamera(cam, printed), PadDetector(layout, cam)
    rng = np.random.default_rng(seed_now)
    rng_prev = np.random.default_rng(seed_before)  # the frames before: their own draws
    rows = {}
    for h in heights:
        acc = {"outer_view": 0, "inner_view": 0, "outer_search": 0, "inner_search": 0, "outer_track": 0,
               "inner_track": 0, "pad_search": 0, "pad_track": 0}
        for _ in range(frames):
            q = quat_from_euler(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-math.pi, math.pi))
            off = rng.uniform(-0.15, 0.15, 2) * max(h, 1.0) * (0.4 if h < 1 else 1.0)
            pos = np.array([off[0], off[1], -h - cam.t_b_c_m[2]])
            omega, vel, deg = rng.normal(0, 0.15, 3), rng.normal(0, min(0.5, 0.2 * h), 3), Degradation.random(rng)
            img = sim.render(pos, q, omega, vel, deg, rng)
            # the frame before, on the same motion: what the tracker saw last (as in the main table)
            pos_prev, q_prev = pos - vel * FRAME_DT, quat_mul(q, quat_from_rotvec(-omega * FRAME_DT))
            img_prev = sim.render(pos_prev, q_prev, omega, vel, deg, rng_prev)
            tc, R = sim.pad_in_camera(pos, q)
            tc_p, R_p = sim.pad_in_camera(pos_prev, q_prev)
            b = layout.board_size_m / 2
            board_prev = cam.project((R_p @ np.array([[-b, b, 0], [b, b, 0], [b, -b, 0], [-b, -b, 0]]).T).T + tc_p)
            views = {}
            for role, half in (("outer", layout.outer.size_m / 2), ("inner", layout.inners[0].size_m / 2),
                               ("board", layout.board_size_m / 2)):
                px = cam.project((R @ np.array([[-half, half, 0], [half, half, 0], [half, -half, 0],
                                                [-half, -half, 0]]).T).T + tc)
                views[role] = (bool((px[:, 0] > 1).all() and (px[:, 0] < cam.width - 2).all()
                                    and (px[:, 1] > 1).all() and (px[:, 1] < cam.height - 2).all()), px)
            acc["outer_view"] += views["outer"][0]
            acc["inner_view"] += views["inner"][0]
            bp = views["board"][1]
            det.reset()
            r = det.detect(img, 0.0, expected_normal_cam=R[:, 2])
            det.reset()
            det.detect(img_prev, -FRAME_DT, predicted_box_px=(board_prev[:, 0].min(), board_prev[:, 1].min(),
                                                              board_prev[:, 0].max(), board_prev[:, 1].max()),
                       expected_normal_cam=R_p[:, 2])
            r2 = det.detect(img, 0.0, predicted_box_px=(bp[:, 0].min(), bp[:, 1].min(), bp[:, 0].max(),
                                                        bp[:, 1].max()), expected_normal_cam=R[:, 2])
            for mode, res in (("search", r), ("track", r2)):
                ids = [m.marker_id for m in res.markers]
                acc[f"outer_{mode}"] += views["outer"][0] and layout.outer.marker_id in ids
                acc[f"inner_{mode}"] += views["inner"][0] and layout.inners[0].marker_id in ids
                acc[f"pad_{mode}"] += res.found
        ov, iv = acc["outer_view"], acc["inner_view"]
        n_cells = layout.cell_counts  # pixels per cell straight below, at this height (the camera's focal length)
        rows[str(h)] = {"frames": frames, "outer_in_view": ov, "inner_in_view": iv,
                        "outer_px_per_cell": round(float(cam.K[0, 0]) * layout.outer.size_m / n_cells / h, 2),
                        "inner_px_per_cell": round(float(cam.K[0, 0]) * layout.inners[0].size_m / n_cells / h, 2),
                        **{k: round(acc[k] / ov, 3) if ov else None for k in ("outer_search", "outer_track")},
                        **{k: round(acc[k] / iv, 3) if iv else None for k in ("inner_search", "inner_track")},
                        **{k: round(acc[k] / frames, 3) for k in ("pad_search", "pad_track")}}
        print(f"{layout.dictionary} pad {h:5.1f} m: {rows[str(h)]}", file=sys.stderr)
    return rows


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
