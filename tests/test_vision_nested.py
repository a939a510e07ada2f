"""Vision: a nested pad of another design read from its pad.yaml alone, and the outer marker far away.

The other design (scripts/bench_vision.py compares it with the project's pad at every height): a
6x6-bit outer marker of DICT_ARUCO_MIP_36H12 with an inner marker of 0.18 of its size over its
four central data cells. Once the inner marker is too small to decode it still darkens those
cells; the detector reads the outer marker without them.
"""

import cv2
import numpy as np
import pytest

from onboard.flight.rotations import quat_from_euler
from onboard.sim.camera import Degradation, SimCamera
from onboard.vision.detector import PadDetector, pad_dictionary
from onboard.vision.pad import PadLayout
from padframes import CAM, OTHER_PAD_FILE, pad_frame


@pytest.fixture(scope="module")
def other() -> PadLayout:
    return PadLayout.load(OTHER_PAD_FILE)


def _frame(sim: SimCamera, h: float, rng, degradation):
    return pad_frame(sim, h, rng, degradation)[:4]


def test_the_layout_says_which_outer_cells_the_inner_marker_hides(other):
    hidden = other.hidden_cells()
    assert hidden.shape == (6, 6) and hidden.sum() == 4 and hidden[2:4, 2:4].all()
    assert not PadLayout().hidden_cells().any()  # the project's inner marker covers a quarter of each cell
    # the project's dictionary is unchanged: one code per marker
    d, order = pad_dictionary(PadLayout())
    assert order == [16, 0] and d.bytesList.shape[0] == 2
    d, order = pad_dictionary(other)
    assert order.count(15) == 16 and order.count(0) == 1  # every value of the four hidden cells


def test_outer_marker_reads_whatever_its_hidden_cells_show(other):
    """Synthetic: the outer marker with its four central cells dark, as a small blurred inner marker
    leaves them. Stock OpenCV cannot read it (4 wrong bits); the pad's detector does."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_ARUCO_MIP_36H12)
    marker = cv2.aruco.generateImageMarker(d, 15, 8 * 30)
    marker[3 * 30:5 * 30, 3 * 30:5 * 30] = 0
    img = np.full((CAM.height, CAM.width), 255, np.uint8)
    img[240:480, 520:760] = marker
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    _, ids, _ = cv2.aruco.ArucoDetector(d).detectMarkers(img)
    assert ids is None or 15 not in ids.ravel()
    r = PadDetector(other, CAM).detect(img, 0.0)
    assert [m.marker_id for m in r.markers] == [15]
    np.testing.assert_allclose(np.array(r.markers[0].corners_px), [[520, 240], [760, 240], [760, 480], [520, 480]],
                               atol=1.5)


@pytest.mark.parametrize("h, mode", [(8.0, "search"), (8.0, "track"), (3.0, "search")])
def test_other_pad_is_found_where_its_inner_marker_is_too_small(other, h, mode):
    rng = np.random.default_rng(int(h * 10))
    sim, det = SimCamera(CAM, other), PadDetector(other, CAM)
    found = inner = 0
    for _ in range(4):
        img, t, R, box = _frame(sim, h, rng, Degradation.random(rng))
        det.reset()
        r = det.detect(img, 0.0, predicted_box_px=box if mode == "track" else None, expected_normal_cam=R[:, 2])
        if 15 in [m.marker_id for m in r.markers]:
            found += 1
            assert np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t) < 0.01
        inner += 0 in [m.marker_id for m in r.markers]
    assert found == 4  # before the layout told the detector about the hidden cells: about 1 in 2 at 8 m
    assert inner >= 3 if h <= 3.0 else inner == 0  # at 8 m the inner marker is 15 px: too small to read


def test_outer_marker_far_away_is_read_by_its_picture_and_ground_is_not():
    pad = PadLayout()
    rng = np.random.default_rng(50)
    sim, det = SimCamera(CAM, pad), PadDetector(pad, CAM)
    found = 0
    for _ in range(6):
        img, t, R, box = _frame(sim, 48.0, rng, Degradation.random(rng))
        det.reset()
        r = det.detect(img, 0.0, predicted_box_px=box, expected_normal_cam=R[:, 2])
        if r.found:
            found += 1
            assert r.pad.marker_ids == (16,)
            assert np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t) < 0.06
    assert found >= 3  # the benchmark measures the rate at 40 and 50 m
    # tracked boxes on ground without a pad, of the size a far pad would have: nothing is taken
    empty = SimCamera(CAM, pad, pad_pos_ne_m=(400.0, 400.0))
    for _ in range(6):
        img = empty.render((rng.uniform(-20, 20), rng.uniform(-20, 20), -rng.uniform(10, 50)),
                           quat_from_euler(0.03, -0.03, rng.uniform(-3, 3)), degradation=Degradation.random(rng),
                           rng=rng)
        for _ in range(3):
            side = pad.board_size_m * CAM.K[0, 0] / rng.uniform(20.0, 55.0)
            cx, cy = rng.uniform(side, CAM.width - side), rng.uniform(side, CAM.height - side)
            det.reset()
            assert not det.detect(img, 0.0, predicted_box_px=(cx - side / 2, cy - side / 2, cx + side / 2,
                                                              cy + side / 2)).found


def test_other_pad_detector_reports_nothing_in_frames_without_a_pad(other):
    """A frame without the pad, searched and tracked: no detection (this raised KeyError once: the
    hidden-cell step looked for the inner marker where an outer marker that was never found put it)."""
    rng = np.random.default_rng(5)
    empty = SimCamera(CAM, other, pad_pos_ne_m=(400.0, 400.0))
    det = PadDetector(other, CAM)
    for k in range(4):
        img = empty.render((rng.uniform(-20, 20), rng.uniform(-20, 20), -rng.uniform(1.0, 30.0)),
                           quat_from_euler(0.03, -0.03, rng.uniform(-3, 3)), degradation=Degradation.random(rng),
                           rng=rng)
        det.reset()
        assert not det.detect(img, 0.0).found
        assert not det.detect(img, 0.1, predicted_box_px=(500.0, 250.0, 700.0, 450.0)).found
    blank = np.full((CAM.height, CAM.width), 128, np.uint8)
    assert not det.detect(blank, 0.2).found and det.detect(blank, 0.3).pad is None


def test_white_level_is_the_98th_percentile():
    from onboard.vision.detector import _bright_level
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 50, 331, 4000):
        for sample in (rng.integers(0, 256, n, dtype=np.uint8),
                       np.clip(rng.normal(200, 30, (n, 1)), 0, 255).astype(np.uint8)):
            assert _bright_level(sample) == int(np.percentile(sample, 98))


def test_a_marker_a_pixel_or_two_from_the_frames_edge_is_found():
    """A marker wholly in view whose corner is 2 px from the frame's edge (OpenCV's default skips any quad
    within 3 px of it: the bench lost such frames at 0.5 and 3 m)."""
    pad = PadLayout()
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    side = 300
    marker = np.full((side + 120, side + 120), 255, np.uint8)
    marker[60:60 + side, 60:60 + side] = cv2.aruco.generateImageMarker(d, pad.inners[0].marker_id, side)
    M = cv2.getRotationMatrix2D(((side + 120) / 2, (side + 120) / 2), 20.0, 1.0)
    turned = cv2.warpAffine(marker, M, marker.shape[::-1], flags=cv2.INTER_AREA, borderValue=255)
    square = np.float32([[60, 60], [60 + side, 60], [60 + side, 60 + side], [60, 60 + side]])
    corners = cv2.transform(square[None], M)[0]
    img = np.full((CAM.height, CAM.width), 255, np.uint8)
    x0, y0 = 400, int(-np.floor(corners[:, 1].min())) + 2  # the top corner 2 px below the frame's top
    rows = slice(max(y0, 0), y0 + turned.shape[0])
    img[rows, x0:x0 + turned.shape[1]] = turned[max(-y0, 0):]
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    truth = corners + np.float32([x0 - 0.5, y0 - 0.5])
    assert 1.0 < truth[:, 1].min() < 3.0
    r = PadDetector(pad, CAM).detect(img, 0.0)
    assert [m.marker_id for m in r.markers] == [pad.inners[0].marker_id]
    assert np.abs(np.array(r.markers[0].corners_px) - truth).max() < 1.5


def test_the_other_pads_inner_marker_is_read_by_its_picture_where_the_outer_puts_it():
    """At 8 m the other pad's inner marker has 1.7 px a cell: too few for OpenCV to decode it bit by bit, enough
    to read it by its picture where the outer marker puts it once its edges fit (tracking). It is reported (and
    left out of the pad's pose, so not among the pad's marker_ids: its corners are too coarse to help)."""
    other = PadLayout.load(OTHER_PAD_FILE)
    rng = np.random.default_rng(81)
    sim, det = SimCamera(CAM, other), PadDetector(other, CAM)
    got = 0
    for _ in range(3):
        img, t, R, box = _frame(sim, 8.0, rng, Degradation.random(rng))
        det.reset()
        first = det.detect(img, 0.0, predicted_box_px=box, expected_normal_cam=R[:, 2])
        assert [m.marker_id for m in first.markers] == [15]  # searched: the outer marker only
        r = det.detect(img, 0.1, predicted_box_px=box, expected_normal_cam=R[:, 2])
        assert r.from_corners and r.found
        if sorted(m.marker_id for m in r.markers) == [0, 15]:
            got += 1
            assert r.pad.marker_ids == (15,)  # the pose is the outer marker's alone
            assert np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t) < 0.01
    assert got >= 2


def test_the_search_reads_a_far_outer_marker_by_its_picture():
    """Searching (no prediction) at 44 m: OpenCV finds the outer marker's quad but reads it wrongly or not at
    all in most blurred frames; read by its picture it is taken (bench_vision's search at 40 m: 0.58 of the
    frames before, 0.86 after)."""
    pad = PadLayout()
    rng = np.random.default_rng(38)
    sim, det = SimCamera(CAM, pad), PadDetector(pad, CAM)
    found = 0
    for _ in range(8):
        img, t, R, _ = _frame(sim, 44.0, rng, Degradation.random(rng))
        det.reset()
        r = det.detect(img, 0.0, expected_normal_cam=R[:, 2])
        if r.found:
            found += 1
            assert r.pad.marker_ids == (16,)
            assert np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t) < 0.06
    assert found >= 6  # read bit by bit only: 4 of these 8


def _picture_only_case(other):
    """A white frame, the other pad's outer marker's quad, and the quad where it puts the inner marker at 1.8 px
    a cell (between the picture-only floor and the bit-by-bit one)."""
    det = PadDetector(other, CAM)
    n, inner = other.cell_counts, other.inners[0]
    side = 1.8 * n * other.outer.size_m / inner.size_m  # px: the outer's side
    c = np.array([320.0, 240.0])
    outer_q = (c + side / 2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])).astype(np.float32)
    H = det._pad_to_image(outer_q)
    inner_q = cv2.perspectiveTransform(inner.corners_pad_m()[:, :2].reshape(-1, 1, 2).astype(np.float32),
                                       H).reshape(4, 2)
    return det, np.full((CAM.height, CAM.width), 200, np.uint8), outer_q, inner_q


def test_a_picture_read_vouches_only_for_its_own_quad(other):
    """An inner marker under 2 px a cell is kept only if it read by its picture: a read of that marker as another
    quad (an earlier step of the frame) does not vouch for this one (on a flat frame nothing reads)."""
    det, img, outer_q, inner_q = _picture_only_case(other)
    outer_id, inner_id = other.outer.marker_id, other.inners[0].marker_id
    det._pictured = {inner_id: inner_q + 1.0}
    assert sorted(det._consistent(img, {outer_id: outer_q, inner_id: inner_q})) == [outer_id]
    det._pictured = {inner_id: inner_q}  # this very quad read: kept, and recorded as left out of the pose
    assert sorted(det._consistent(img, {outer_id: outer_q, inner_id: inner_q})) == sorted([outer_id, inner_id])
    assert det._picture_only == {inner_id}


def test_the_far_outer_reading_samples_only_inside_the_image():
    """A quad found half a pixel from the frame's edge is read as found, never grown past the edge (the warp would fill
    the outside black, which looks like the marker's border); and the search reads at most its bound of quads."""
    from onboard.vision import detector as D
    pad = PadLayout()
    det = PadDetector(pad, CAM)
    seen = []
    scores = det._picture_scores

    def spy(image, mid, q):
        seen.append(np.array(q, dtype=np.float64))
        return scores(image, mid, q)

    det._picture_scores = spy
    img = np.random.default_rng(3).integers(0, 255, (CAM.height, CAM.width), dtype=np.uint8)
    side = 4.0 * pad.cell_counts
    edge = np.array([[0.5, 0.5], [0.5 + side, 0.5], [0.5 + side, 0.5 + side], [0.5, 0.5 + side]], np.float32)
    middle = edge + 200.0
    det._far_outer(img, [edge.reshape(1, 4, 2), middle.reshape(1, 4, 2)], 1.0, (0.0, 0.0), side)
    assert seen and all(det._fits(q, img.shape) for q in seen)
    assert len(seen) == 1 + len(D._FAR_GROWTH)  # the one at the edge as found, the middle one grown too
    seen.clear()
    many = [(middle + (7 * k, 5 * k)).reshape(1, 4, 2) for k in range(30)]
    det._far_outer(img, many, 1.0, (0.0, 0.0), (0.5 * side, 2 * side), D._SEARCH_PICTURE_MAX_QUADS)
    assert 0 < len(seen) <= len(D._FAR_GROWTH) * D._SEARCH_PICTURE_MAX_QUADS
