"""The measured camera model of the fast camera mode (issue 15 item 6): its projection against the renderer and
the detector, its dropout against range, its pose step, its parameter file, and a flight flown with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.core.vision import PadVision
from onboard.flight.rotations import quat_from_euler
from onboard.sim import camera_model as cm
from onboard.sim.camera import MILD, SimCamera
from onboard.vision.camera import sr305_camera
from onboard.vision.pad import PadLayout


def _rb(north: float, east: float, height: float, roll_deg: float = 0.0, pitch_deg: float = 0.0,
        yaw_deg: float = 0.0) -> np.ndarray:
    rb = np.zeros(13)
    rb[0:3] = [north, east, -(height + 0.05)]  # the camera sits 5 cm below the centre of mass
    rb[6:10] = quat_from_euler(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    return rb


@pytest.fixture(scope="module")
def renderer():
    camera, pad = sr305_camera(), PadLayout()
    return camera, pad, SimCamera(camera, pad)


@pytest.mark.parametrize("pose", [(0.1, -0.05, 1.6, 2.0, -1.0, 30.0), (0.3, 0.2, 3.0, -3.0, 2.0, -80.0),
                                  (-0.6, 0.4, 5.5, 1.0, 4.0, 150.0)])
def test_the_projected_corners_are_where_the_renderer_and_the_detector_put_them(renderer, pose):
    camera, pad, sim = renderer
    table = cm.load_noise().table("mild")
    rb = _rb(*pose)
    t_cp, R_cp = cm.pad_in_camera(camera, (0.0, 0.0), rb)
    rng_m, angle = cm.view_geometry(t_cp, R_cp)
    vis = cm.ModelVision(pad, camera, table, np.random.default_rng(0))
    seen = vis.visible_markers(t_cp, R_cp)
    det = PadVision(pad, camera).detect(sim.render(rb[0:3], rb[6:10], degradation=MILD, rng=np.random.default_rng(1)),
                                        0.0, rb[6:10])
    found = {m.marker_id: np.array(m.corners_px) for m in det.markers}
    assert found and set(found) <= set(seen)  # the detector finds no marker the model calls out of view
    for mid, corners in found.items():
        true = seen[mid][0][:4]
        worst = min(np.abs(np.roll(corners, k, axis=0) - true).max() for k in range(4))
        sigma, shift, grow_bias, grow = table.noise(pad.marker(mid).role, rng_m, angle)
        # within the measured corner noise: the marker's growth, and 4 standard deviations of the rest
        assert worst <= abs(grow_bias) + 4.0 * math.sqrt(sigma ** 2 + shift ** 2 + grow ** 2) + 0.05, (mid, worst)


def test_dropout_grows_with_range_and_the_pose_step_recovers_a_noise_free_pose():
    camera, pad = sr305_camera(), PadLayout()
    noise = cm.load_noise()
    t = noise.table("mild")
    # the measured tables: the small inner marker (108 mm) is found close up, and less often far away
    assert t.found_probability("inner", 1.0, 5.0) >= 0.9
    assert t.found_probability("inner", 6.5, 5.0) < t.found_probability("inner", 1.0, 5.0)
    # and the model flown on them: the inner marker drops out with range (past about 8.5 m it is too small to
    # decode at all), the outer one stays
    rng = np.random.default_rng(3)
    vis = cm.ModelVision(pad, camera, t, rng)
    inner, outer = [], []
    for h in (1.0, 6.5, 9.0):
        rb = _rb(0.0, 0.0, h)
        frame = cm.ModelFrame(0.0, *cm.pad_in_camera(camera, (0.0, 0.0), rb))
        dets = [vis.detect(frame, 0.0, rb[6:10]).pad for _ in range(80)]
        inner.append(np.mean([d is not None and pad.inners[0].marker_id in d.marker_ids for d in dets]))
        outer.append(np.mean([d is not None and pad.outer.marker_id in d.marker_ids for d in dets]))
    assert inner[0] > inner[1] > inner[2] == 0.0 and inner[0] >= 0.9
    assert min(outer[1:]) >= 0.9
    # the detector's pose step on exact points gives the true pose
    rb = _rb(0.2, -0.1, 2.5, 3.0, -2.0, 40.0)
    t_cp, R_cp = cm.pad_in_camera(camera, (0.0, 0.0), rb)
    pts = vis.visible_markers(t_cp, R_cp)
    img = np.concatenate([p for p, _ in pts.values()])
    obj = np.concatenate([o for _, o in pts.values()])
    obs = vis.pose(img, obj, tuple(sorted(pts)), 0.0, R_cp[:, 2], "search")
    assert np.allclose(obs.t_cam_pad_m, t_cp, atol=1e-6) and obs.reprojection_error_px < 1e-6


def test_a_bad_noise_file_is_one_line_naming_what_is_wrong(tmp_path):
    p = tmp_path / "noise.yaml"
    p.write_text("range_edges_m: [0, 1]\nangle_edges_deg: [0, 90]\ndegradations:\n  mild:\n"
                 "    p_found: {outer: [[1.5]], inner: [[1.0]]}\n    sigma_px: {outer: [[0.1]], inner: [[0.1]]}\n")
    with pytest.raises(ValueError, match=r"mild\.p_found\.outer must be a 1 x 1 table of numbers in \[0, 1\]"):
        cm.load_noise(p)
    p.write_text("range_edges_m: [0, 1]\n")
    with pytest.raises(ValueError, match="needs range_edges_m, angle_edges_deg and degradations"):
        cm.load_noise(p)
    with pytest.raises(ValueError, match="camera mode must be one of rendered, model, got 'fast'"):
        cm.check_camera_mode("fast")


def test_the_shipped_model_says_where_it_came_from():
    prov = cm.load_noise().provenance
    assert prov["written_by"] == "scripts/measure_camera_model.py"
    assert set(prov["degradations"]) == {"clean", "mild", "random"}
    assert prov["pad"]["markers"] and prov["camera"]["name"] == sr305_camera().name
    assert all(v["markers_in_view"] > 100 for v in prov["samples"].values())


def test_the_compiled_projection_sees_what_opencvs_projection_sees():
    """visible_markers projects every pad point in one compiled call: the same markers, the same pad points and
    OpenCV's pixels (to rounding) as projecting marker by marker through cv2.projectPoints."""
    cam, pad = sr305_camera(), PadLayout()
    vis = cm.ModelVision(pad, cam, cm.load_noise().table("mild"), np.random.default_rng(0))
    rng = np.random.default_rng(3)
    seen_any = with_grid = 0
    for _ in range(150):
        rb = _rb(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0.5, 15), rng.normal(0, 8), rng.normal(0, 8),
                 rng.uniform(-180, 180))
        t_cp, R_cp = cm.pad_in_camera(cam, (0.0, 0.0), rb)
        got, want = vis.visible_markers(t_cp, R_cp), vis._visible_opencv(t_cp, R_cp)
        assert got.keys() == want.keys()
        for mid, (px, obj) in got.items():
            assert np.array_equal(obj, want[mid][1])
            assert np.abs(px - want[mid][0]).max() < 1e-9
            with_grid += len(obj) > 4
        seen_any += bool(got)
    assert seen_any > 50 and with_grid > 20
