"""The one pose step of the detector and the measured camera model (onboard.vision.pnp): its polish reaches the
least-squares minimum scipy converges to, never ends above OpenCV's solvePnPRefineLM, for each size of OpenCV's
distortion model, and bad input gives no pose (or the IPPE pose), never a NaN."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares

from onboard.vision import pnp
from onboard.vision.camera_files import load_camera
from onboard.vision.pad import PadLayout

CAM_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "openworld" / "cam"
#: a real plumb-bob calibration (5 coefficients) and a real 4-coefficient one (a ROS camera_info file each)
CAM5 = CAM_DIR / "emrll_halipad-detection-in-ROS__ost.yaml"
CAM4 = CAM_DIR / "ros-perception_image_pipeline__camera_calibration_fisheye__fiseye_cal_reference__mono__ost.yaml"
needs_shared = pytest.mark.skipif(not CAM5.is_file() or not CAM4.is_file(),
                                  reason="../shared/data/openworld/cam is absent")
#: the rational model's denominator (k4 k5 k6) and the thin prism (s1..s4) added to the 5-coefficient file:
#: sizes as OpenCV's CALIB_RATIONAL_MODEL / CALIB_THIN_PRISM_MODEL fits give for such a lens
RATIONAL = (0.021, -0.0083, 0.0019)
PRISM = (1.2e-3, -3.0e-4, -8.0e-4, 2.0e-4)


def _camera(n_coeffs: int):
    if n_coeffs == 4:
        cam = load_camera(CAM4)
        return cam.K, cam.dist[:4].copy(), (cam.width, cam.height)
    cam = load_camera(CAM5)
    d = list(cam.dist[:5])
    if n_coeffs >= 8:
        d += RATIONAL
    if n_coeffs >= 12:
        d += PRISM
    return cam.K, np.array(d), (cam.width, cam.height)


def _pad_points() -> np.ndarray:
    """The default pad's outer marker corners and a 4x4 grid of inner points (m, pad frame, z = 0)."""
    corners = PadLayout().outer.object_points_m()
    h = float(np.max(np.abs(corners[:, 0])))
    g = np.linspace(-0.6 * h, 0.6 * h, 4)
    grid = np.array([(x, y, 0.0) for x in g for y in g])
    return np.concatenate([corners, grid])


def _view(K, dist, obj, rng, range_m, tilt_deg, sigma_px):
    """Image points of the pad seen from ``range_m`` with the pad tilted by ``tilt_deg``, with noise; the truth."""
    axis = rng.normal(size=3)
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    R_tilt = cv2.Rodrigues(axis * math.radians(tilt_deg))[0]
    R_yaw = cv2.Rodrigues(np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)]))[0]
    R_flip = np.diag([1.0, -1.0, -1.0])  # pad +z toward the camera
    R = R_flip @ R_tilt @ R_yaw
    t = np.array([rng.uniform(-0.1, 0.1) * range_m, rng.uniform(-0.08, 0.08) * range_m, range_m])
    px, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, K, dist)
    img = px.reshape(-1, 2) + rng.normal(0.0, sigma_px, (len(obj), 2))
    normal = R[:, 2]
    return img, R, t, normal


def _residual(x, obj, img, K, dist):
    px, _ = cv2.projectPoints(obj, x[:3], x[3:], K, dist)
    return (px.reshape(-1, 2) - img).ravel()


def _cost(R, t, obj, img, K, dist) -> float:
    return float(np.sum(_residual(np.concatenate([cv2.Rodrigues(R)[0].ravel(), t]), obj, img, K, dist) ** 2))


def _opencv_lm(obj, img, K, dist, normal):
    _, rv, tv, e = cv2.solvePnPGeneric(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    k = pnp.choose(rv, e, normal)
    r, t = cv2.solvePnPRefineLM(obj, img, K, dist, rv[k].copy(), tv[k].copy())
    return cv2.Rodrigues(r)[0], t.ravel()


CASES = [(1.5, 5.0, 0.3), (4.0, 35.0, 0.5), (9.0, 15.0, 0.3), (18.0, 3.0, 0.2), (3.0, 60.0, 1.0)]


@needs_shared
@pytest.mark.parametrize("n_coeffs", [4, 5, 8, 12])
def test_the_polish_reaches_the_least_squares_minimum_below_opencvs_lm(n_coeffs):
    K, dist, _ = _camera(n_coeffs)
    obj = _pad_points()
    rng = np.random.default_rng(100 + n_coeffs)
    for range_m, tilt, sigma in CASES:
        img, R_true, t_true, normal = _view(K, dist, obj, rng, range_m, tilt, sigma)
        pose = pnp.planar_pose(obj, img, K, dist, normal)
        assert pose is not None and pose.status == pnp.CONVERGED
        assert np.all(np.isfinite(pose.R)) and np.all(np.isfinite(pose.t))
        assert np.abs(pose.R.T @ pose.R - np.eye(3)).max() < 1e-12
        assert pose.R[:, 2] @ normal > 0.9  # the candidate facing the expected normal
        # the converged minimum of the same residual (scipy's LM from the truth, to its tolerances' limit)
        x0 = np.concatenate([cv2.Rodrigues(R_true)[0].ravel(), t_true])
        sol = least_squares(_residual, x0, args=(obj, img, K, dist), method="lm", xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
        ours = _cost(pose.R, pose.t, obj, img, K, dist)
        best = float(np.sum(sol.fun ** 2))
        assert ours <= best * (1 + 1e-9) + 1e-18
        assert np.abs(pose.t - sol.x[3:]).max() < 1e-7 * max(1.0, range_m)
        R_cv, t_cv = _opencv_lm(obj, img, K, dist, normal)
        assert ours <= _cost(R_cv, t_cv, obj, img, K, dist) * (1 + 1e-12) + 1e-18
        assert np.abs(pose.t - t_cv).max() < 1e-3 * range_m  # OpenCV's 20 iterations stop close to it
        # the RMS error comes from the same projection
        assert pose.rms_px == pytest.approx(math.sqrt(ours / len(obj)), rel=1e-9)


@needs_shared
def test_a_single_marker_square_on_and_far_away():
    K, dist, _ = _camera(5)
    corners = PadLayout().outer.object_points_m()
    rng = np.random.default_rng(7)
    for range_m, tilt in [(2.0, 0.0), (30.0, 0.5), (60.0, 0.0)]:
        img, R_true, t_true, normal = _view(K, dist, corners, rng, range_m, tilt, 0.2)
        four = pnp.planar_pose(corners, img, K, dist, normal)  # 4 points: IPPE's pose as before, not polished
        assert four is not None and four.status == pnp.UNPOLISHED and four.iterations == 0
        assert four.rms_px == pytest.approx(math.sqrt(_cost(four.R, four.t, corners, img, K, dist) / 4), rel=1e-9)
        # the polish alone on the 4 corners: a weakly conditioned problem, still at the minimum, finite
        R, t, rms, status, _ = pnp.polish(corners, img, K, dist, four.R, four.t)
        assert status in (pnp.CONVERGED, pnp.KEPT) and np.all(np.isfinite(R)) and np.all(np.isfinite(t))
        assert _cost(R, t, corners, img, K, dist) <= _cost(four.R, four.t, corners, img, K, dist) + 1e-18
        assert abs(t[2] - range_m) < 0.05 * range_m


def test_the_choice_between_the_candidates_is_the_expected_normal_or_the_lower_error():
    rv = np.array([[0.3, 0.0, 0.0], [math.pi - 0.3, 0.0, 0.0]])  # pad +z: about +z of the camera, about -z
    toward = np.array([0.0, 0.0, -1.0])  # the pad's normal toward the camera, which looks along +z
    assert pnp.choose(rv, [0.1, 0.2], toward) == 1
    assert pnp.choose(rv, [0.1, 0.2], -toward) == 0
    assert pnp.choose(rv, [0.5, 0.2], None) == 1
    assert pnp.choose(rv[:1], [0.5], toward) == 0


@needs_shared
def test_bad_input_gives_no_pose_and_never_a_nan():
    K, dist, _ = _camera(5)
    obj = _pad_points()
    img, _, _, normal = _view(K, dist, obj, np.random.default_rng(3), 3.0, 10.0, 0.3)
    assert pnp.planar_pose(obj[:3], img[:3], K, dist, normal) is None  # 3 points
    assert pnp.planar_pose(obj, img[:-1], K, dist, normal) is None  # unequal counts
    for bad in (np.nan, np.inf):
        spoilt = img.copy()
        spoilt[2, 1] = bad
        assert pnp.planar_pose(obj, spoilt, K, dist, normal) is None
        spoilt_obj = obj.copy()
        spoilt_obj[5, 0] = bad
        assert pnp.planar_pose(spoilt_obj, img, K, dist, normal) is None
    # every point at one place: no pose IPPE can give, and none returned with a NaN in it
    same = np.repeat(img[:1], len(img), axis=0)
    pose = pnp.planar_pose(obj, same, K, dist, normal)
    assert pose is None or (np.all(np.isfinite(pose.R)) and np.all(np.isfinite(pose.t))
                            and math.isfinite(pose.rms_px))


@needs_shared
def test_the_fallbacks_keep_the_start():
    K, dist, _ = _camera(5)
    obj = _pad_points()
    img, R_true, t_true, _ = _view(K, dist, obj, np.random.default_rng(5), 2.0, 20.0, 0.3)
    # a start with the pad behind the camera: nothing to project, the start comes back unchanged
    t_behind = t_true * np.array([1.0, 1.0, -1.0])
    R, t, rms, status, iters = pnp.polish(obj, img, K, dist, R_true, t_behind)
    assert status == pnp.KEPT and iters == 0 and rms == math.inf
    assert np.array_equal(R, R_true) and np.array_equal(t, t_behind)
    # every pad point at the pad's centre: the normal matrix is singular at every damping
    centre = np.zeros_like(obj)
    R, t, rms, status, _ = pnp.polish(centre, img, K, dist, R_true, t_true)
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(t)) and math.isfinite(rms)
    # no iteration allowed: the start, and its error from the same projection
    R, t, rms, status, iters = pnp.polish(obj, img, K, dist, R_true, t_true, max_iter=0)
    assert iters == 0 and np.array_equal(t, t_true)
    assert rms == pytest.approx(math.sqrt(_cost(R_true, t_true, obj, img, K, dist) / len(obj)), rel=1e-9)


@needs_shared
def test_the_tilted_sensor_is_polished_by_opencv():
    K, d5, _ = _camera(5)
    dist = np.concatenate([d5, RATIONAL, PRISM, [0.004, -0.003]])  # tauX, tauY (rad)
    obj = _pad_points()
    img, _, _, normal = _view(K, dist, obj, np.random.default_rng(9), 4.0, 20.0, 0.3)
    pose = pnp.planar_pose(obj, img, K, dist, normal)
    assert pose is not None and pose.status == pnp.OPENCV
    R_cv, t_cv = _opencv_lm(obj, img, K, dist, normal)
    assert np.array_equal(pose.t, t_cv) and np.allclose(pose.R, R_cv, atol=1e-15)
    # 14 coefficients with no tilt are the 12-coefficient model, polished here
    flat = np.concatenate([d5, RATIONAL, PRISM, [0.0, 0.0]])
    img, _, _, normal = _view(K, flat, obj, np.random.default_rng(9), 4.0, 20.0, 0.3)
    assert pnp.planar_pose(obj, img, K, flat, normal).status == pnp.CONVERGED


# ------------------------------------------------------------------------------------------------ own IPPE

def _half_turn_gap(rvec) -> float:
    """How far OpenCV's IPPE rotation vector is from a half turn (rad): its rvec (``rot2vec``: acos of the trace,
    then 1 / sin) carries an error of about eps / gap^2 there, so its rotation is compared at that tolerance."""
    return math.pi - float(np.linalg.norm(rvec))


IPPE_CASES = [(1.5, 5.0, 0.3), (4.0, 35.0, 0.5), (9.0, 15.0, 0.3), (18.0, 3.0, 0.2), (3.0, 60.0, 1.0),
              (60.0, 2.0, 0.2), (2.0, 0.5, 0.3), (30.0, 0.5, 0.2), (2.0, 0.05, 0.0)]


@needs_shared
@pytest.mark.parametrize("n_coeffs", [4, 5, 8, 12])
def test_own_ippe_gives_opencvs_candidates_in_opencvs_order(n_coeffs):
    K, dist, _ = _camera(n_coeffs)
    rng = np.random.default_rng(200 + n_coeffs)
    facing_first = set()
    for obj in (_pad_points(), PadLayout().outer.object_points_m()):  # many points; the 4 corners alone
        for range_m, tilt, sigma in IPPE_CASES:
            img, R_true, _, normal = _view(K, dist, obj, rng, range_m, tilt, sigma)
            Rc, tc, errs = pnp.ippe(obj, img, K, dist)
            _, rv, tv, e = cv2.solvePnPGeneric(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
            assert len(rv) == 2
            for k in range(2):  # the same candidate at the same place
                assert np.abs(tc[k] - tv[k].ravel()).max() <= 1e-9 * np.abs(tv[k]).max()
                tol = 1e-9 + 2e-14 / _half_turn_gap(rv[k]) ** 2
                assert np.abs(Rc[k] - cv2.Rodrigues(rv[k])[0]).max() <= tol
                assert errs[k] == pytest.approx(float(e[k, 0]), rel=1e-9, abs=tol * 1e3)
                assert np.abs(Rc[k].T @ Rc[k] - np.eye(3)).max() < 1e-12
            facing_first.add(int(Rc[1][:, 2] @ normal > Rc[0][:, 2] @ normal))
            if sigma == 0.0:  # no noise: the pose itself, to the undistortion's 5 steps
                assert np.abs(Rc[0] - R_true).max() < 1e-6
    assert facing_first == {0, 1}  # the true pose came first and second


@needs_shared
@pytest.mark.parametrize("n_coeffs", [4, 5, 8, 12])
def test_the_undistortion_is_opencvs_to_the_bit(n_coeffs):
    K, dist, (w, h) = _camera(n_coeffs)
    rng = np.random.default_rng(n_coeffs)
    img = np.c_[rng.uniform(-50, w + 50, 500), rng.uniform(-50, h + 50, 500)]
    mine = np.empty_like(img)
    pnp.undistort_kernel(img, np.ascontiguousarray(K), pnp.distortion12(dist), 5, mine)
    assert np.array_equal(mine, cv2.undistortPoints(img.reshape(-1, 1, 2), K, dist).reshape(-1, 2))


@needs_shared
def test_a_pad_off_the_z_plane_and_the_degenerate_points():
    K, dist, _ = _camera(5)
    obj = _pad_points()
    img, _, _, normal = _view(K, dist, obj, np.random.default_rng(11), 3.0, 20.0, 0.3)
    ref = pnp.ippe(obj, img, K, dist)
    # the pad's plane turned and moved in its own frame: the plane's frame from its points, as OpenCV finds it
    Q = cv2.Rodrigues(np.array([0.3, -0.5, 0.2]))[0]
    moved = obj @ Q.T + np.array([0.2, -0.1, 0.4])
    Rc, tc, errs = pnp.ippe(moved, img, K, dist)
    _, rv, tv, _ = cv2.solvePnPGeneric(moved, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    for k in range(2):
        assert np.abs(Rc[k] - cv2.Rodrigues(rv[k])[0]).max() < 1e-9
        assert np.abs(tc[k] - tv[k].ravel()).max() < 1e-9
        assert np.allclose(Rc[k], ref[0][k] @ Q.T, atol=1e-9) and errs[k] == pytest.approx(ref[2][k], rel=1e-9)
    # lifted by 2 mm (beyond OpenCV's 1 mm tolerance) with its normal along -z: the same pose, moved by the lift
    # (OpenCV's half-turn case of rotateVec2ZAxis is a reflection, diag(1, 1, -1), and its poses go wrong there)
    lifted = obj + np.array([0.0, 0.0, 0.002])
    Rc, tc, errs = pnp.ippe(lifted, img, K, dist)
    for k in range(2):
        assert np.allclose(Rc[k], ref[0][k], atol=1e-12)
        assert np.allclose(tc[k], ref[1][k] - 0.002 * ref[0][k][:, 2], atol=1e-12)
    # where it declines, OpenCV's IPPE is asked: no plane, the first three points on a line, one image place
    off = obj.copy()
    off[3, 2] = 0.05
    assert pnp.ippe(off, img, K, dist) is None and pnp.planar_pose(off, img, K, dist, normal) is None
    same3 = moved[[0, 0, 0] + list(range(3, len(obj)))]
    assert pnp.ippe(same3, img, K, dist) is None
    pose = pnp.planar_pose(same3, img, K, dist, normal)  # OpenCV's SVD path gives the candidates
    _, rv, tv, e = cv2.solvePnPGeneric(same3, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    k = pnp.choose(rv, e, normal)
    R, t, rms, _, _ = pnp.polish(same3, img, K, dist, cv2.Rodrigues(rv[k])[0], tv[k].ravel())
    assert pose is not None and np.allclose(pose.R, R, atol=1e-12) and np.allclose(pose.t, t, atol=1e-12)
    one_place = np.repeat(img[:1], len(img), axis=0)
    assert pnp.ippe(obj, one_place, K, dist) is None


@needs_shared
@pytest.mark.parametrize("n_coeffs", [5, 8, 12])
def test_the_polish_jacobian_is_the_projections_derivative(n_coeffs):
    """The normal equations the polish builds (J^T J and J^T r, rotation on the left, then translation) against
    central differences of OpenCV's own projection (``cv2.projectPoints``), with every distortion coefficient at
    twice the size used above and the points out toward the image's corners: a wrong term of the distortion's
    derivative (the polish would still converge, only slower or a little off) shows here."""
    K, dist, (w, h) = _camera(n_coeffs)
    dist = 2.0 * dist
    if dist[4] == 0.0:  # the real file fits no k3: give it one of a lens of its kind, or its derivative goes unchecked
        dist[4] = -0.015
    rng = np.random.default_rng(5)
    # a planar grid filling the image (to 0.45 of its width and height either side of the centre) from 3 m, tilted
    hx, hy = 0.45 * w * 3.0 / K[0, 0], 0.45 * h * 3.0 / K[1, 1]
    obj = np.array([(x, y, 0.0) for x in np.linspace(-hx, hx, 6) for y in np.linspace(-hy, hy, 5)])
    R = np.diag([1.0, -1.0, -1.0]) @ cv2.Rodrigues(np.array([0.15, -0.1, 0.4]))[0]
    t = np.array([0.05, -0.03, 3.0])
    px, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, K, dist)
    img = px.reshape(-1, 2)
    assert np.ptp(img[:, 0]) > 0.4 * w and np.ptp(img[:, 1]) > 0.4 * h  # the points reach out toward the corners
    img = img + rng.normal(0.0, 0.5, img.shape)  # residuals that are not zero
    d12 = pnp.distortion12(dist)
    A, g, J = np.empty((6, 6)), np.empty(6), np.empty((2, 6))
    pnp._normal_equations(np.ascontiguousarray(obj), np.ascontiguousarray(img), np.ascontiguousarray(K), d12,
                          np.ascontiguousarray(R), t.copy(), A, g, J)

    def residuals(p):
        Rp = cv2.Rodrigues(p[:3])[0] @ R  # the left update the polish uses
        return _residual(np.concatenate([cv2.Rodrigues(Rp)[0].ravel(), t + p[3:]]), obj, img, K, dist)

    eps = np.array([1e-7] * 3 + [1e-7 * 3.0] * 3)
    Jn = np.stack([(residuals(np.eye(6)[k] * eps[k]) - residuals(-np.eye(6)[k] * eps[k])) / (2 * eps[k])
                   for k in range(6)], axis=1)
    r = residuals(np.zeros(6))
    np.testing.assert_allclose(g, Jn.T @ r, rtol=1e-5, atol=1e-6 * np.abs(Jn.T @ r).max())
    np.testing.assert_allclose(A, Jn.T @ Jn, rtol=1e-5, atol=1e-6 * np.abs(Jn.T @ Jn).max())
