"""The detector's compiled corner refinement (onboard.vision.edges) on frames of the project's own renderer:
corners against the true projected corners, the paths that decline, bad quads, the robust line fit."""

import math

import cv2
import numpy as np
import pytest

from onboard.flight.rotations import quat_from_euler
from onboard.sim.camera import CLEAN, MILD, Degradation, SimCamera
from onboard.vision import edges
from onboard.vision.camera import sr305_camera
from onboard.vision.detector import PadDetector
from onboard.vision.pad import PadLayout

CAM = sr305_camera()
PAD = PadLayout()
SIM = SimCamera(CAM, PAD)
HEIGHTS_M = (0.3, 0.5, 1.0, 3.0, 8.0, 15.0, 20.0, 30.0)
N = PAD.cell_counts


def refine_cases(seed: int = 7):
    """Rendered frames over height, tilt and degradation, and for each marker wholly in view (a side of at
    least 12 px, 8 px clear of the border) its true corners and a start 0.6 px (sigma) off them, as OpenCV's
    corners are: ``[(height, image, marker id, start quad, true corners)]``."""
    rng = np.random.default_rng(seed)
    cases = []
    for h in HEIGHTS_M:
        for j, degradation in enumerate((CLEAN, MILD, Degradation.random(rng), Degradation.random(rng))):
            tilt = math.radians(10.0) if j >= 2 else math.radians(2.0)
            q = quat_from_euler(tilt, -0.5 * tilt, rng.uniform(-math.pi, math.pi))
            off = rng.uniform(-0.1, 0.1, 2) * min(h, 1.0)
            pos = np.array([off[0], off[1], -h - CAM.t_b_c_m[2]])
            img = SIM.render(pos, q, (0.02, -0.01, 0.01), (0.05, 0.0, 0.0), degradation, rng)
            t, R = SIM.pad_in_camera(pos, q)
            for m in PAD.markers:
                truth = CAM.project((R @ m.corners_pad_m().T).T + t)
                side = np.linalg.norm(truth - np.roll(truth, -1, axis=0), axis=1).mean()
                if (side < 12.0 or truth.min() < 8.0 or truth[:, 0].max() > CAM.width - 9
                        or truth[:, 1].max() > CAM.height - 9):
                    continue
                start = truth + rng.normal(0.0, 0.6, truth.shape)
                cases.append((h, img, m.marker_id, start.astype(np.float32), truth))
    return cases


@pytest.fixture(scope="module")
def detector():
    return PadDetector(PAD, CAM)


@pytest.fixture(scope="module")
def cases():
    return refine_cases()


# The numpy refinement the kernels replaced (cv2.remap, cv2.fitLine; measured on these same cases, 39 markers):
# mean corner error 0.216 px, largest 1.82 px (0.3 m, a random bad-day frame); per height's mean 0.86 (0.3 m),
# 0.121, 0.087, 0.191, 0.184, 0.090, 0.183, 0.231 px (0.5 .. 30 m). The bounds: those, 15 % and 0.02 px more.
_MEAN_ERR_PX = 0.25
_HEIGHT_MEAN_ERR_PX = {0.3: 1.0, 0.5: 0.16, 1.0: 0.12, 3.0: 0.24, 8.0: 0.23, 15.0: 0.12, 20.0: 0.23, 30.0: 0.29}
_MAX_ERR_PX = 2.2


def test_refined_corners_are_at_least_as_good_as_the_numpy_version(detector, cases):
    assert len(cases) >= 35 and {c[0] for c in cases} == set(HEIGHTS_M)
    errs = {}
    for h, img, mid, start, truth in cases:
        side_of, ts = detector._band_samples(mid)
        out = np.empty((4, 2))
        status = edges.refine(img, edges.as_quad(start), N, side_of, ts, out, detector._edge_work)
        assert status in (1, 2)  # every marker here is measured from its edges
        got = detector._refine(img, mid, start)
        np.testing.assert_array_equal(got, out)
        errs.setdefault(h, []).extend(np.linalg.norm(got - truth, axis=1))
    every = np.concatenate([np.asarray(e) for e in errs.values()])
    assert every.mean() < _MEAN_ERR_PX
    assert every.max() < _MAX_ERR_PX
    for h, e in errs.items():
        assert np.mean(e) < _HEIGHT_MEAN_ERR_PX[h], h


@pytest.mark.parametrize("gamma, sign", [(0.6, 1.0), (1.8, -1.0)])
def test_the_band_moves_the_edges_by_the_black_growth(detector, gamma, sign):
    """Under blur, a gamma other than 1 moves every edge's half-way crossing out (the black grows) or in; the
    band's width shows by how much and the corners come back."""
    rng = np.random.default_rng(3)
    q = quat_from_euler(0.03, -0.02, 0.3)
    pos = np.array([0.0, 0.0, -3.0 - CAM.t_b_c_m[2]])
    spoilt = Degradation(defocus_px=1.5, exposure_s=0.0, noise_dn=1.0, jpeg_quality=100, gamma=gamma)
    img = SIM.render(pos, q, degradation=spoilt, rng=rng)
    t, R = SIM.pad_in_camera(pos, q)
    outer = PAD.outer
    truth = CAM.project((R @ outer.corners_pad_m().T).T + t)
    e = detector._edge_corners(img, truth + 0.5)
    band = detector._band_width(img, outer.marker_id, e)
    side = np.linalg.norm(e - np.roll(e, -1, axis=0), axis=1).mean()
    cell = (side - band) / (N - 1)
    assert 0.01 < sign * 0.5 * (band - cell) / cell < 0.3  # grown (shrunk) by a measurable amount
    edge_err = np.linalg.norm(e - truth, axis=1).mean()
    assert edge_err > 0.5  # px: the edges alone are off
    got = detector._refine(img, outer.marker_id, truth + 0.5)
    assert np.linalg.norm(got - truth, axis=1).mean() < 0.2 * edge_err


def test_declined_where_the_edges_cannot_be_measured(detector, cases):
    h, img, mid, start, truth = next(c for c in cases if c[0] == 3.0 and c[2] == PAD.outer.marker_id)
    # at the image's border: no edge fit; the corners too near the border for cornerSubPix come back as given
    at_border = start - start[:, 0].min() + np.float32([2.0, 0.0])
    assert detector._edge_corners(img, at_border) is None
    np.testing.assert_array_equal(detector._refine(img, mid, at_border), at_border.astype(np.float64))
    # a flat grey patch: no contrast anywhere
    grey = np.full_like(img, 128)
    assert detector._edge_corners(grey, start) is None and detector._band_width(grey, mid, start) is None
    got = detector._refine(grey, mid, start)
    assert np.isfinite(got).all() and np.abs(got - start).max() < 5.0  # cv2.cornerSubPix's fallback
    # too small: under 12 px a side (edges), under 4 px a cell (band)
    small = (start - start.mean(axis=0)) * (10.0 / np.linalg.norm(start[1] - start[0])) + start.mean(axis=0)
    assert detector._edge_corners(img, small) is None and detector._band_width(img, mid, small) is None
    # a quad far from the marker: the fit wanders off (or finds no edge) and is refused
    assert detector._edge_corners(img, start + np.float32([0.4, 0.3]) * np.ptp(start, axis=0)) is None
    # the kernels decline a work array too small rather than write past it
    out = np.empty((4, 2))
    assert not edges.edge_corners(img, edges.as_quad(start), N, out, np.empty(10))
    side_of, ts = detector._band_samples(mid)
    assert math.isnan(edges.band_width(img, edges.as_quad(start), N, side_of, ts, np.empty(300)))


@pytest.mark.parametrize("bad", [
    [[np.nan, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]],
    [[np.inf, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]],
    [[400.0, 300.0]] * 4,  # one point
    [[400.0, 300.0], [450.0, 300.0], [500.0, 300.0], [550.0, 300.0]],  # on a line
    [[400.0, 300.0], [400.0, 300.0], [500.0, 400.0], [400.0, 400.0]],  # a side of no length
    [[400.0, 300.0], [500.0, 400.0], [500.0, 300.0], [400.0, 400.0]],  # crossed (a bow tie)
])
def test_degenerate_or_non_finite_quads_give_none_never_nan(detector, cases, bad):
    img = next(c[1] for c in cases if c[0] == 1.0)
    bad = np.array(bad, np.float32)
    corners = detector._edge_corners(img, bad)
    assert corners is None or np.isfinite(corners).all()
    band = detector._band_width(img, PAD.outer.marker_id, bad)
    assert band is None or math.isfinite(band)
    got = detector._refine(img, PAD.outer.marker_id, bad)
    assert got.shape == (4, 2)
    if np.isfinite(bad).all():
        assert np.isfinite(got).all()
    else:
        np.testing.assert_array_equal(got, bad.astype(np.float64))  # nothing to refine: as given
    out = np.empty((4, 2))
    assert not edges.shift_edges(edges.as_quad(bad), 1.0, out, detector._edge_work) or np.isfinite(out).all()


def test_line_fit_is_opencvs_huber_line():
    rng = np.random.default_rng(5)
    work = np.empty(edges.MAX_ALONG)
    for trial in range(20):
        angle = rng.uniform(-math.pi, math.pi)
        d = np.array([math.cos(angle), math.sin(angle)])
        s = np.sort(rng.uniform(-40.0, 40.0, 22))
        pts = np.array([300.0, 200.0]) + s[:, None] * d + rng.normal(0.0, 0.15, 22)[:, None] * [-d[1], d[0]]
        if trial % 2:
            pts[[3, 11]] += 4.0 * np.array([-d[1], d[0]])  # two points far off the edge
        line = np.empty(4)
        assert edges._fit_line(pts, len(pts), work, line)
        ref = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        # OpenCV's line within its own angle tolerance (0.01 rad), and within the points' noise (0.15 px over 22
        # points: 0.03 px) of where it lies: OpenCV keeps, of every line its restarts from random subsets visit,
        # the one of least summed distance, which is neither the least-squares nor the Huber line; with two
        # points far off that pick lies nearer the plain-L1 line than the Huber minimum does
        assert abs(line[0] * ref[1] - line[1] * ref[0]) < 0.01
        offset = (ref[2] - line[2]) * -line[1] + (ref[3] - line[3]) * line[0]
        assert abs(offset) < (0.2 if trial % 2 else 0.06)
        # and the converged Huber M-estimate: no higher a Huber cost than OpenCV's line
        assert _huber_cost(pts, line) <= _huber_cost(pts, ref) * (1.0 + 1e-6)
        assert abs(line[0] * d[1] - line[1] * d[0]) < 0.02  # the true edge


def _huber_cost(pts, line, c=edges.HUBER_C):
    r = np.abs((pts[:, 1] - line[3]) * line[0] - (pts[:, 0] - line[2]) * line[1])
    return float(np.where(r < c, 0.5 * r * r, c * (r - 0.5 * c)).sum())


def test_exact_bilinear_samples():
    img = (np.random.default_rng(1).random((40, 60)) * 255).astype(np.uint8)
    xs = np.array([0.0, 0.25, 17.6, 58.999, 59.0, 31.5])
    ys = np.array([0.0, 38.5, 3.25, 12.0, 39.0, 20.75])
    for x, y in zip(xs, ys):
        x0, y0 = min(int(x), 58), min(int(y), 38)
        fx, fy = x - x0, y - y0
        p = img[y0:y0 + 2, x0:x0 + 2].astype(float)
        want = (1 - fy) * ((1 - fx) * p[0, 0] + fx * p[0, 1]) + fy * ((1 - fx) * p[1, 0] + fx * p[1, 1])
        assert edges._sample(img.ravel(), 60, 40, x, y) == pytest.approx(want, abs=1e-9)


def test_the_band_is_compared_with_its_own_cell_under_close_perspective(detector):
    """Close up (0.25 m) a tilt of 7-9 degrees makes the near sides' cells several pixels wider than the far sides'; the
    border's width is compared with the cell where it is measured, so no black growth is read into it and the
    corners stay on the marker (before: corners 1.5-1.7 px off here, the quad shrunk or grown)."""
    rng = np.random.default_rng(11)
    inner = PAD.inners[0]
    worst = []
    for tilt, yaw, gamma in ((0.15, 0.1, 0.7), (-0.14, 1.65, 1.3), (0.13, -1.5, 1.0)):
        q = quat_from_euler(tilt, 0.5 * tilt, yaw)
        pos = np.array([0.0, 0.0, -0.25 - CAM.t_b_c_m[2]])
        spoilt = Degradation(defocus_px=0.8, exposure_s=0.0, noise_dn=2.0, jpeg_quality=100, gamma=gamma)
        img = SIM.render(pos, q, degradation=spoilt, rng=rng)
        t, R = SIM.pad_in_camera(pos, q)
        truth = CAM.project((R @ inner.corners_pad_m().T).T + t)
        cells = [np.linalg.norm(truth[(i + 1) % 4] - truth[i]) / N for i in range(4)]
        assert max(cells) - min(cells) > 3.5  # px: the perspective this is about
        assert detector._fits(truth - 20.0, img.shape) and detector._fits(truth + 20.0, img.shape)
        got = detector._refine(img, inner.marker_id, truth + 0.5)
        worst.append(float(np.abs(got - truth).max()))
        side_of, ts = detector._band_samples(inner.marker_id)
        out = np.empty((4, 2))
        code = edges.refine(np.ascontiguousarray(img), edges.as_quad(truth + 0.5), N, side_of, ts, out,
                            detector._edge_work)
        assert code == 2  # the band was measured and the edges moved in by the growth it shows
        assert np.array_equal(out, got)
    assert max(worst) < 0.4, worst


def test_the_square_maps_onto_the_quad_by_its_homography():
    """The unit square's corners land on the quad's corners and an inside point where OpenCV's homography puts
    it; a point the homography sends to infinity, and a quad whose sides from corner 2 are parallel, give NaN
    instead of a division by zero."""
    quad = np.array([[10.0, 12.0], [52.5, 9.0], [60.0, 47.0], [7.0, 55.5]])
    for (u, v), want in zip(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)), quad):
        assert edges._square_to_quad(quad, u, v) == pytest.approx(tuple(want), abs=1e-9)
    H = cv2.getPerspectiveTransform(np.float32([[0, 0], [1, 0], [1, 1], [0, 1]]), np.float32(quad))
    want = cv2.perspectiveTransform(np.array([[[0.3, 0.7]]]), H)[0, 0]
    assert edges._square_to_quad(quad, 0.3, 0.7) == pytest.approx(tuple(want), abs=1e-4)
    # (u, v) -> (u, v) / (1 - 2 u) takes the square's corners to these; u = 0.5 goes to infinity
    through_infinity = np.array([[0.0, 0.0], [-1.0, 0.0], [-1.0, -1.0], [0.0, 1.0]])
    assert all(math.isnan(c) for c in edges._square_to_quad(through_infinity, 0.5, 0.3))
    flat = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    assert all(math.isnan(c) for c in edges._square_to_quad(flat, 0.5, 0.5))
