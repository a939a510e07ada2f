"""Vision: a far outer marker whose thin black border no longer closes a quad, found from the white board around it.

At 40 m the other pad's outer marker (8 cells across, pads/mip36h12-nested/pad.yaml) has under 2 px a cell; in a
dim, blurred frame its one-cell black border is too grey for OpenCV's threshold to close it into a quad, while the
white board around the marker still stands out as one on the inverted frame. The detector takes that quad, puts
the outer marker where the layout says it lies on the board, and reads it by its picture (aligned to the image
where the corners so put do not read).
"""

import math

import numpy as np
import pytest

from onboard.flight.rotations import quat_from_euler
from onboard.sim.camera import Degradation, SimCamera
from onboard.vision import detector as D
from onboard.vision.detector import PadDetector
from onboard.vision.pad import MarkerSpec, PadLayout
from padframes import CAM, OTHER_PAD_FILE
from padframes import pad_frame as _frame

#: a dim, blurred frame of the kind the benchmark misses the far outer marker in (defocus, long exposure, dark)
DIM = Degradation(defocus_px=1.4, exposure_s=0.009, gain=0.75, gamma=0.9, gradient=0.2, noise_dn=4.0, jpeg_quality=80)
#: ... and dimmer, more blurred (tracked: the tracked region's own passes find the marker in more of the DIM ones)
DIMMER = Degradation(defocus_px=1.5, exposure_s=0.011, gain=0.7, gamma=0.85, gradient=0.2, noise_dn=5.0,
                     jpeg_quality=75)


@pytest.fixture(scope="module")
def other() -> PadLayout:
    return PadLayout.load(OTHER_PAD_FILE)


def _without_boards(layout: PadLayout) -> PadDetector:
    det = PadDetector(layout, CAM)
    det._boards = None  # the detector as it was before the board's outline was looked for
    return det


@pytest.mark.parametrize("mode", ["search", "track"])
def test_a_far_outer_marker_is_found_from_the_white_board_around_it(other, mode):
    """40 m (search) / 42 m (tracked from a predicted box), dim blurred frames: most frames give the outer marker
    only through the board's outline, with a pose within a few per cent of the range."""
    h, degradation = (40.0, DIM) if mode == "search" else (42.0, DIMMER)
    rng = np.random.default_rng(4 if mode == "search" else 2)
    sim, det, before = SimCamera(CAM, other), PadDetector(other, CAM), _without_boards(other)
    errors, found_before = [], 0
    for _ in range(6):
        img, t, R, box, _ = _frame(sim, h, rng, degradation)
        kw = {"predicted_box_px": box} if mode == "track" else {}
        det.reset()
        before.reset()
        r = det.detect(img, 0.0, expected_normal_cam=R[:, 2], **kw)
        found_before += before.detect(img, 0.0, expected_normal_cam=R[:, 2], **kw).found
        if r.found:
            assert r.mode == mode and r.pad.marker_ids == (other.outer.marker_id,)
            errors.append(np.linalg.norm(np.array(r.pad.t_cam_pad_m) - t) / np.linalg.norm(t))
    assert len(errors) >= 4 and found_before <= 1  # measured: 6 and 1 of 6 (search), 5 and 0 (track)
    # measured: median 1.6 % (search), 2.3 % (track), worst 13.5 %; at 40 m a corner a quarter pixel off is 2 % of range
    assert np.median(errors) < 0.04 and max(errors) < 0.15


def test_the_marker_s_picture_is_aligned_from_corners_more_than_half_a_cell_off(other):
    """From corners as a board's outline puts them (here the truth moved by 0.6 cell and shrunk by 6 %: 1.6 px off at
    38 m), the alignment brings the marker's corners back to within half a pixel; started turned by a quarter, the
    aligned quad does not read as the marker in that orientation (the read picks the orientation, not the
    alignment)."""
    rng = np.random.default_rng(12)
    sim, det = SimCamera(CAM, other), PadDetector(other, CAM)
    clean = Degradation(defocus_px=0.8, exposure_s=0.003, noise_dn=2.0, jpeg_quality=90)
    img, _, _, _, truth = _frame(sim, 38.0, rng, clean)
    cell = det._side(truth) / other.cell_counts
    c = truth.mean(axis=0)
    start = c + 0.94 * (truth - c) + 0.6 * cell * np.array([0.8, -0.6])
    assert np.abs(start - truth).max() > 1.2
    q = det._align_outer(img, start)
    assert q is not None and np.abs(q - truth).max() < 0.5
    turned = det._align_outer(img, np.roll(start, 1, axis=0))
    if turned is not None:
        rho = det._picture_scores(img, other.outer.marker_id, turned)
        assert int(np.argmax(rho)) != 0  # it reads, if at all, as the marker turned back, not as started


@pytest.mark.parametrize("pad_name", ["project", "other"])
def test_board_sized_quads_on_ground_never_read_as_the_marker(other, pad_name, monkeypatch):
    """Ground without a pad, dim and blurred as far frames are: quads of a far board's size anywhere, read through
    the board's path (corners put, edges fitted, and aligned: here every quad, not only those that look somewhat
    like the marker) are never taken as the marker."""
    layout = other if pad_name == "other" else PadLayout()
    rng = np.random.default_rng(31)
    empty = SimCamera(CAM, layout, pad_pos_ne_m=(400.0, 400.0))
    det = PadDetector(layout, CAM)
    n = layout.cell_counts
    aligned = 0
    align = det._align_outer

    def counted(image, quad):
        nonlocal aligned
        aligned += 1
        return align(image, quad)

    det._align_outer = counted
    monkeypatch.setattr(D, "_FAR_GROW_MIN_CORRELATION", -1.0)  # align every quad's best guess
    for _ in range(3):
        img = empty.render((rng.uniform(-20, 20), rng.uniform(-20, 20), -rng.uniform(20, 50)),
                           quat_from_euler(0.03, -0.03, rng.uniform(-3, 3)), degradation=DIM, rng=rng)
        for _ in range(40):
            side = rng.uniform(1.7, 4.0) * n * det._board_ratio
            c = rng.uniform(2 * side, (CAM.width - 2 * side, CAM.height - 2 * side))
            a = rng.uniform(0, math.pi / 2)
            corners = c + side / math.sqrt(2) * np.stack([np.cos(a + np.arange(4) * math.pi / 2),
                                                          np.sin(a + np.arange(4) * math.pi / 2)], axis=1)
            corners += rng.normal(0, 0.05 * side, (4, 2))
            assert det._outer_from_boards(img, [corners.reshape(1, 4, 2).astype(np.float32)], 1.0, (0.0, 0.0),
                                          (D._MIN_CELL_PX_OUTER * n, D._SEARCH_PICTURE_CELL_PX * n)) == {}
        assert not det.detect(img, 0.0).found
    assert aligned >= 3 * 40  # every quad aligned (in up to four orientations), none read


@pytest.mark.parametrize("mid", [1, pytest.param(15, marks=pytest.mark.slow)])
def test_another_marker_of_the_dictionary_on_a_white_board_is_not_taken_as_the_pad(mid):
    """Far away the board's path reads a marker by its picture, where the black border's cells make most of the
    correlation: another marker of the same dictionary a few bits from the pad's outer one (DICT_4X4_50 ids 1 and 15
    against the project pad's), on a white board of the pad's size at 30-53 m, is never taken for it through the
    board's path, searched or tracked (the check against the dictionary's other markers), so no more often than
    by the detector without that path (whose far reading of a tracked box takes id 1 in 2 of 16 such frames); the pad
    itself in the same frames is found."""
    ours = PadLayout()
    impostor = PadLayout("DICT_4X4_50", (MarkerSpec(mid, ours.outer.size_m, (0.0, 0.0), "outer"),),
                         ours.board_size_m)
    sims = {"impostor": SimCamera(CAM, impostor), "pad": SimCamera(CAM, ours)}
    det, before = PadDetector(ours, CAM), _without_boards(ours)
    found = {"impostor": 0, "pad": 0, "impostor before": 0}
    rng = np.random.default_rng(77)
    for _ in range(5):
        h = rng.uniform(30, 53)
        draw = rng.integers(1 << 30)
        for name, sim in sims.items():
            img, _, R, box, _ = _frame(sim, h, np.random.default_rng(draw), DIM)
            for kw in ({}, {"predicted_box_px": box}):
                det.reset()
                r = det.detect(img, 0.0, expected_normal_cam=R[:, 2], **kw)
                found[name] += r.found
                if name == "impostor":
                    assert not (r.found and det._aligned), (mid, h, kw)  # never through the board's path
                    before.reset()
                    found["impostor before"] += before.detect(img, 0.0, expected_normal_cam=R[:, 2], **kw).found
    assert found["impostor"] <= found["impostor before"], (mid, found)
    assert found["pad"] >= 8, (mid, found)  # of 10: the same frames with the pad in them


def test_a_quad_the_board_put_is_not_refined_by_its_edges(other, monkeypatch):
    """Its own edges closed no quad, and refined they stretch it (a few per cent too large becomes as much again):
    the corners the board's path took are the pose's as they are; a marker found by OpenCV is refined as before."""
    rng = np.random.default_rng(4)
    sim, det = SimCamera(CAM, other), PadDetector(other, CAM)
    refined, took = [], 0
    refine = det._refine
    monkeypatch.setattr(det, "_refine", lambda image, mid, q: refined.append(mid) or refine(image, mid, q))
    for _ in range(6):
        img, _, R, _, _ = _frame(sim, 40.0, rng, DIM)
        det.reset()
        refined.clear()
        r = det.detect(img, 0.0, expected_normal_cam=R[:, 2])
        if r.found and det._aligned:
            took += 1
            assert refined == [] and r.pad.marker_ids == (other.outer.marker_id,)
    assert took >= 4
    img, _, R, _, _ = _frame(sim, 8.0, rng, Degradation())
    det.reset()
    refined.clear()
    assert det.detect(img, 0.0, expected_normal_cam=R[:, 2]).found and refined and not det._aligned


def test_a_layout_without_a_white_margin_around_its_outer_marker_skips_the_board():
    """A board no larger than its outer marker has no white outline to find: the board's pass is not built."""
    tight = PadLayout("DICT_4X4_50", (MarkerSpec(16, 0.64, (0.0, 0.0), "outer"),
                                      MarkerSpec(0, 0.108, (0.0, 0.0), "inner")), 0.64)
    det = PadDetector(tight, CAM)
    assert det._boards is None
    img = np.full((CAM.height, CAM.width), 128, np.uint8)
    assert det._far_boards(img, img, 1.0, (0.0, 0.0), (10.0, 60.0)) == {}
    assert PadDetector(PadLayout(), CAM)._boards is not None  # the project's: 80 mm of white around the marker


def test_a_search_that_falls_back_from_a_pad_tracked_close_up_does_not_look_for_a_far_board():
    """The board's pass costs a full-frame pass: a frame that lost a pad tracked close up (a large box) is searched
    without it; one that lost a far pad (a small box), or a search with no box, with it."""
    pad = PadLayout()
    rng = np.random.default_rng(8)
    img = SimCamera(CAM, pad, pad_pos_ne_m=(400.0, 400.0)).render((0.0, 0.0, -3.0), quat_from_euler(0.0, 0.0, 0.4),
                                                                   degradation=DIM, rng=rng)
    det = PadDetector(pad, CAM)
    calls = []
    boards = det._far_boards

    def counted(image, crop, *args, **kw):
        calls.append(crop is image)  # True: the full frame's pass (the search)
        return boards(image, crop, *args, **kw)

    det._far_boards = counted
    for box, full_frame_pass in (((200.0, 100.0, 900.0, 700.0), False), ((600.0, 300.0, 625.0, 325.0), True),
                                 (None, True)):
        det.reset()
        calls.clear()
        assert not det.detect(img, 0.0, predicted_box_px=box).found
        assert (True in calls) == full_frame_pass
