"""Vision: simulated camera geometry, nested-pad detection over altitude, pose accuracy, the CLI."""

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.flight.rotations import quat_from_euler
from onboard.sim.camera import CLEAN, Degradation, SimCamera
from onboard.vision.camera import sr305_camera
from onboard.vision.detector import PadDetector
from onboard.vision.pad import PadLayout

BIN = Path(sys.executable).parent
CAM = sr305_camera()
PAD = PadLayout()
SIM = SimCamera(CAM, PAD)
OUTER, INNER = PAD.outer.marker_id, PAD.inners[0].marker_id
MILD = Degradation(defocus_px=0.7, exposure_s=0.004, noise_dn=3.0, jpeg_quality=85, gamma=1.1, gain=0.9)


def _frame(h, rng, tilt_deg=4.0, yaw=0.4, offset=(0.0, 0.0), degradation=MILD):
    q = quat_from_euler(math.radians(tilt_deg), math.radians(-0.5 * tilt_deg), yaw)
    pos = np.array([offset[0], offset[1], -h - CAM.t_b_c_m[2]])
    img = SIM.render(pos, q, (0.05, -0.03, 0.02), (0.1, 0.0, 0.0), degradation, rng)
    t_cam_pad, R_cam_pad = SIM.pad_in_camera(pos, q)
    return img, t_cam_pad, R_cam_pad


def _board_box(t_cam_pad, R_cam_pad):
    b = PAD.board_size_m / 2
    px = CAM.project((R_cam_pad @ np.array([[-b, b, 0], [b, b, 0], [b, -b, 0], [-b, -b, 0]]).T).T + t_cam_pad)
    return (px[:, 0].min(), px[:, 1].min(), px[:, 0].max(), px[:, 1].max())


def test_rendered_corners_are_where_the_pinhole_puts_them():
    rng = np.random.default_rng(0)
    img, t, R = _frame(3.0, rng, degradation=CLEAN)
    r = PadDetector(PAD, CAM).detect(img, 1.25)
    outer = next(m for m in r.markers if m.marker_id == OUTER)
    truth = CAM.project((R @ PAD.outer.corners_pad_m().T).T + t)
    np.testing.assert_allclose(np.array(outer.corners_px), truth, atol=0.25)  # px, clean frame
    assert r.pad.t_s == 1.25 and outer.t_s == 1.25  # observations carry the image's timestamp


def test_renderer_is_seeded_and_degradations_change_the_image():
    a = _frame(5.0, np.random.default_rng(3))[0]
    b = _frame(5.0, np.random.default_rng(3))[0]
    c = _frame(5.0, np.random.default_rng(4))[0]
    clean = _frame(5.0, np.random.default_rng(3), degradation=CLEAN)[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.abs(a.astype(int) - clean.astype(int)).mean() > 1.0
    assert a.shape == (720, 1280) and a.dtype == np.uint8
    with pytest.raises(ValueError, match="below the ground"):
        SIM.render((0, 0, 0.5), quat_from_euler(0, 0, 0))


def test_ground_from_the_tiled_texture_matches_the_wrapped_one(monkeypatch):
    """The fast ground path (a view moved into the tiled texture) gives the wrapped texture's image."""
    import onboard.sim.camera as sim_camera

    rng = np.random.default_rng(7)
    for _ in range(12):
        h = float(rng.uniform(0.3, 40.0))
        pos = np.array([*rng.uniform(-60.0, 60.0, 2), -h])
        q = quat_from_euler(*rng.uniform(-0.4, 0.4, 2), float(rng.uniform(-3.0, 3.0)))
        SIM._ground_tiled = None
        fast = SIM.render(pos, q, degradation=CLEAN)
        assert SIM._ground_tiled is not None  # the fast path was taken (it makes the tiled copy)
        with monkeypatch.context() as m:
            m.setattr(sim_camera, "_GROUND_TILES", 0)  # no view fits: the wrapped warp
            wrapped = SIM.render(pos, q, degradation=CLEAN)
        assert np.abs(fast.astype(int) - wrapped).max() <= 1  # fixed-point rounding only


def test_outer_marker_is_found_far_away_while_tracking():
    rng = np.random.default_rng(7)
    det = PadDetector(PAD, CAM)
    found = 0
    for _ in range(10):
        img, t, R = _frame(30.0, rng, tilt_deg=3.0, yaw=rng.uniform(-3, 3), degradation=Degradation.random(rng))
        r = det.detect(img, 0.0, predicted_box_px=_board_box(t, R), expected_normal_cam=R[:, 2])
        found += OUTER in [m.marker_id for m in r.markers]
    assert found >= 8  # the benchmark measures 95 % at 35 m on degraded frames


def test_outer_marker_is_found_by_a_full_search_at_25_m():
    rng = np.random.default_rng(8)
    det = PadDetector(PAD, CAM)
    found = sum(OUTER in [m.marker_id for m in det.detect(_frame(25.0, rng)[0], 0.0).markers] or det.reset()
                for _ in range(5))
    assert found >= 4


@pytest.mark.parametrize("h", [0.3, 0.5])
def test_inner_marker_is_found_near_touchdown(h):
    rng = np.random.default_rng(9)
    det = PadDetector(PAD, CAM)
    for _ in range(3):
        img, t, R = _frame(h, rng, tilt_deg=2.0)
        r = det.detect(img, 0.0)
        assert [m.marker_id for m in r.markers] == [INNER]  # the outer does not fit the frame
        assert np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t) < 0.01


def test_both_markers_at_the_hand_over_height():
    rng = np.random.default_rng(10)
    det = PadDetector(PAD, CAM)
    for _ in range(4):
        det.reset()
        img, t, R = _frame(2.0, rng, tilt_deg=3.0, yaw=rng.uniform(-3, 3))
        r = det.detect(img, 0.0, expected_normal_cam=R[:, 2])
        assert sorted(m.marker_id for m in r.markers) == sorted([OUTER, INNER])
        assert r.pad.marker_ids == tuple(sorted([OUTER, INNER]))


def test_no_pad_in_frames_without_one():
    rng = np.random.default_rng(11)
    empty = SimCamera(CAM, PAD, pad_pos_ne_m=(400.0, 400.0))
    det = PadDetector(PAD, CAM)
    for _ in range(20):
        det.reset()
        h = float(rng.uniform(0.5, 35.0))
        img = empty.render((rng.uniform(-20, 20), rng.uniform(-20, 20), -h),
                           quat_from_euler(0.05, -0.05, rng.uniform(-3, 3)), degradation=Degradation.random(rng),
                           rng=rng)
        assert not det.detect(img, 0.0).found


@pytest.mark.parametrize("h", [2.0, 5.0, 10.0])
@pytest.mark.parametrize("tilt_deg", [0.0, 10.0, 20.0])
def test_pose_accuracy_against_ground_truth(h, tilt_deg):
    # bound: 0.5 % of range for the median of a few frames (the target up to 10 m;
    # the benchmark measures at most 0.33 %), 1.5 % for any single frame
    rng = np.random.default_rng(int(h * 10 + tilt_deg))
    det = PadDetector(PAD, CAM)
    errors = []
    while len(errors) < 5:
        det.reset()
        img, t, R = _frame(h, rng, tilt_deg=tilt_deg, yaw=rng.uniform(-3, 3),
                           offset=rng.uniform(-0.1, 0.1, 2) * h)
        b = PAD.inners[0].size_m / 2 + 0.01
        px = CAM.project((R @ np.array([[-b, b, 0], [b, b, 0], [b, -b, 0], [-b, -b, 0]]).T).T + t)
        if px.min() < 0 or px[:, 0].max() > CAM.width - 1 or px[:, 1].max() > CAM.height - 1:
            continue  # tilted away: the pad is (partly) out of the frame, nothing to measure
        r = det.detect(img, 0.0, expected_normal_cam=R[:, 2])
        assert r.pad is not None
        errors.append(np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t))
        # the orientation of a small planar target is poorly conditioned (that is why the
        # estimator uses the position and the vehicle's attitude): only the planar
        # ambiguity must be resolved, i.e. the normal on the right side, within 15 degrees
        from onboard.flight.rotations import quat_to_dcm

        n_est = quat_to_dcm(np.array(r.pad.q_cam_pad))[:, 2]
        assert math.degrees(math.acos(min(1.0, float(n_est @ R[:, 2])))) < 15.0
    assert np.median(errors) < 0.005 and max(errors) < 0.015


def test_detector_refuses_images_it_cannot_use():
    det = PadDetector(PAD, CAM)
    with pytest.raises(ValueError, match="grey uint8"):
        det.detect(np.zeros((720, 1280, 3), np.uint8), 0.0)
    with pytest.raises(ValueError, match="camera model is 1280 x 720"):
        det.detect(np.zeros((480, 640), np.uint8), 0.0)


def _cli(*args, cwd):
    return subprocess.run([str(BIN / "ftground"), *args], capture_output=True, text=True, timeout=120, cwd=cwd)


def test_cli_vision_detect_on_rendered_and_real_images(tmp_path):
    rng = np.random.default_rng(12)
    img, t, _ = _frame(4.0, rng)
    cv2.imwrite(str(tmp_path / "pad.png"), img)
    real = Path("/work/shared/data/calibration/uiuc_chessboard/images/image1.jpg")
    images = [str(tmp_path / "pad.png")] + ([str(real)] if real.exists() else [])
    p = _cli("vision", "detect", *images, "--json", cwd=tmp_path)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    first = out["results"][0]
    assert first["found"] and OUTER in [m["id"] for m in first["markers"]]
    assert np.linalg.norm(np.array(first["t_cam_pad_m"]) - t) < 0.02
    if real.exists():  # a real photo (a chessboard, no pad): read, searched, nothing found
        assert p.returncode == 1 and not out["results"][1]["found"] and out["results"][1]["camera_scaled"]
    bad = _cli("vision", "detect", str(tmp_path / "missing.png"), cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.startswith("error:") and "Traceback" not in bad.stderr
    (tmp_path / "broken.yaml").write_text("dictionary: DICT_4X4_50\nmarkers: 3\n")
    bad = _cli("vision", "detect", str(tmp_path / "pad.png"), "--pad", str(tmp_path / "broken.yaml"), cwd=tmp_path)
    assert bad.returncode == 2 and "broken.yaml" in bad.stderr and "Traceback" not in bad.stderr
