"""Tracking from the last frame's corners (``PadDetector._track_corners``): rendered 30 Hz sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.flight.rotations import quat_from_euler, quat_from_rotvec, quat_mul
from onboard.sim.camera import Degradation, SimCamera
from onboard.vision.camera import sr305_camera
from onboard.vision.detector import PadDetector
from onboard.vision.pad import PadLayout

CAM = sr305_camera()
PAD = PadLayout()
SIM = SimCamera(CAM, PAD)
DT = 1.0 / 30.0
MILD = Degradation(defocus_px=0.7, exposure_s=0.004, noise_dn=3.0, jpeg_quality=85, gamma=1.1, gain=0.9)


def _sequence(h0, vel, omega, frames, rng, tilt=(0.06, -0.04), yaw=0.7, offset=(0.1, -0.05), sim=SIM):
    """Frames of a vehicle moving at ``vel`` (NED m/s) and turning at ``omega`` (body, rad/s): (image, t_cam_pad,
    R_cam_pad, board box) each."""
    pos = np.array([offset[0], offset[1], -h0 - CAM.t_b_c_m[2]])
    q = quat_from_euler(tilt[0], tilt[1], yaw)
    out = []
    b = PAD.board_size_m / 2
    for _ in range(frames):
        img = sim.render(pos, q, omega, vel, MILD, rng)
        t, R = SIM.pad_in_camera(pos, q)
        px = CAM.project((R @ np.array([[-b, b, 0], [b, b, 0], [b, -b, 0], [-b, -b, 0]]).T).T + t)
        out.append((img, t, R, (px[:, 0].min(), px[:, 1].min(), px[:, 0].max(), px[:, 1].max())))
        pos = pos + np.asarray(vel) * DT
        q = quat_mul(q, quat_from_rotvec(np.asarray(omega) * DT))
    return out


def _range_error(r, t):
    return float(np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t))


def test_a_descent_is_tracked_from_the_corners_without_a_search():
    rng = np.random.default_rng(1)
    det = PadDetector(PAD, CAM)
    seq = _sequence(6.0, (0.1, 0.05, 0.5), (0.03, -0.02, 0.05), 12, rng)
    r0 = det.detect(seq[0][0], 0.0, expected_normal_cam=seq[0][2][:, 2])
    assert r0.found and not r0.from_corners  # the first frame is searched
    followed = 0
    for k, (img, t, R, _) in enumerate(seq[1:], 1):
        r = det.detect(img, k * DT, expected_normal_cam=R[:, 2])  # no prediction: last frame's corners as they were
        assert r.found and r.mode == "track"
        assert _range_error(r, t) < 0.01
        assert sorted(r.pad.marker_ids) == sorted([PAD.outer.marker_id, PAD.inners[0].marker_id])
        followed += r.from_corners
    assert followed >= 10  # the corners moved about a pixel a frame: the edge fit follows them


def test_the_prediction_moves_the_corners_when_the_view_turns_fast():
    # 0.6 rad/s of roll moves the pad about 15 px a frame at this height: beyond the edge fit's reach
    seq = _sequence(20.0, (0.0, 0.0, 0.0), (0.6, 0.0, 0.0), 6, np.random.default_rng(2))
    with_box, without = PadDetector(PAD, CAM), PadDetector(PAD, CAM)
    n_with = n_without = 0
    for k, (img, t, R, box) in enumerate(seq):
        a = with_box.detect(img, k * DT, predicted_box_px=box, expected_normal_cam=R[:, 2])
        b = without.detect(img, k * DT, expected_normal_cam=R[:, 2])
        assert a.found and b.found  # the fallback (a region search) still finds it without the prediction
        assert _range_error(a, t) < 0.02 and _range_error(b, t) < 0.05  # the first frame of b: a full search
        n_with += a.from_corners
        n_without += b.from_corners
    assert n_with == len(seq) - 1  # every frame after the first followed the prediction
    assert n_without == 0  # 15 px is too far for the edge fit alone: searched each time


def test_nothing_is_followed_where_the_pad_was_once_it_is_gone():
    rng = np.random.default_rng(3)
    det = PadDetector(PAD, CAM)
    img, t, R, box = _sequence(4.0, (0, 0, 0), (0, 0, 0), 1, rng)[0]
    assert det.detect(img, 0.0, predicted_box_px=box, expected_normal_cam=R[:, 2]).found
    # the same view with the pad far away: only ground where the corners were
    empty = SimCamera(CAM, PAD, pad_pos_ne_m=(300.0, 300.0))
    img2 = _sequence(4.0, (0, 0, 0), (0, 0, 0), 1, rng, sim=empty)[0][0]
    r = det.detect(img2, DT, predicted_box_px=box, expected_normal_cam=R[:, 2])
    assert not r.found and not r.from_corners


def test_another_marker_where_the_pad_was_is_not_taken_for_it():
    """A pad whose markers carry other ids, in the same place: the edges fit, the picture does not."""
    from dataclasses import replace

    ids = {PAD.outer.marker_id: 45, PAD.inners[0].marker_id: 1}  # 45: white cells under inner 1 (PadLayout.validate)
    other = PadLayout(PAD.dictionary, tuple(replace(m, marker_id=ids[m.marker_id]) for m in PAD.markers),
                      PAD.board_size_m)
    rng = np.random.default_rng(4)
    det = PadDetector(PAD, CAM)
    img, t, R, box = _sequence(5.0, (0, 0, 0), (0, 0, 0), 1, rng)[0]
    assert det.detect(img, 0.0, predicted_box_px=box, expected_normal_cam=R[:, 2]).found
    img2 = _sequence(5.0, (0, 0, 0), (0, 0, 0), 1, rng, sim=SimCamera(CAM, other))[0][0]
    r = det.detect(img2, DT, predicted_box_px=box, expected_normal_cam=R[:, 2])
    assert not r.from_corners and not r.found


@pytest.mark.parametrize("yaw, speed, frames", [(0.0, 3.0, 14), (0.785, 0.4, 34)])
def test_a_pad_leaving_the_view_is_not_followed_off_the_edge(yaw, speed, frames):
    """Drifting sideways at 3 m until the outer marker crosses the image's edge, square to it or turned 45 deg (a
    corner then leaves the view first while the middle of every side, where the edges are fitted, is still in it)."""
    rng = np.random.default_rng(5)
    det = PadDetector(PAD, CAM)
    seq = _sequence(3.0, (0.0, speed, 0.0), (0, 0, 0), frames, rng, offset=(0.0, -0.9 if yaw == 0.0 else 0.6),
                    yaw=yaw, tilt=(0.06, -0.04) if yaw == 0.0 else (0.0, 0.0))
    for k, (img, t, R, box) in enumerate(seq):
        r = det.detect(img, k * DT, predicted_box_px=box, expected_normal_cam=R[:, 2])
        for m in r.markers:  # whatever is reported lies wholly in the image and is where the pad is
            c = np.array(m.corners_px)
            assert (c >= 0).all() and (c[:, 0] < CAM.width).all() and (c[:, 1] < CAM.height).all()
        if r.found:
            assert _range_error(r, t) < 0.02


def test_a_markers_pose_is_about_its_own_centre():
    """A pad whose markers are off the board's centre: each marker's reported translation is its own centre."""
    import cv2

    from onboard.vision.pad import MarkerSpec

    layout = PadLayout(markers=(MarkerSpec(16, 0.5, role="outer", center_m=(0.1, 0.1)),
                                MarkerSpec(0, 0.084, role="inner", center_m=(0.1, 0.1))))
    det = PadDetector(layout, CAM)
    R = cv2.Rodrigues(np.array([0.1, -0.05, 0.3]))[0]
    t = np.array([0.05, -0.1, 3.0])
    outer = layout.outer
    px = cv2.projectPoints(outer.corners_pad_m(), cv2.Rodrigues(R)[0], t, CAM.K, CAM.dist)[0].reshape(4, 2)
    m = det._marker_pose(outer.marker_id, px.astype(np.float64), 0.0, R[:, 2])
    np.testing.assert_allclose(m.t_cam_marker_m, t + R @ np.array([0.1, 0.1, 0.0]), atol=1e-6)
