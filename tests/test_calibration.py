"""Camera calibration (`ftground calibrate`): boards and their print files, synthetic views with known
intrinsics and distortion, the real UIUC chessboard photos, video input, bad input, the verdict.

Synthetic views are rendered by BoardRenderer of tests/calib_views.py (board texture, exact inverse lens
distortion per pixel, defocus, noise), seeded. Sizes in mm on the printed page, metres in board.yaml,
pixels in images.
"""

from __future__ import annotations

import itertools
import re
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

from ftground import calibration as cal
from onboard.vision.camera_files import load_camera, load_camera_with_extra

from calib_views import BoardRenderer, intrinsic_errors, random_board_poses, render_board_views, synthetic_camera
from cliproc import ftground, one_error_line, last_json

UIUC = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "calibration" / "uiuc_chessboard"
PT_PER_MM = 72.0 / 25.4
N_VIEWS = 20


# --------------------------------------------------------------------------- shared synthetic set

@pytest.fixture(scope="module")
def truth():
    return synthetic_camera()


@pytest.fixture(scope="module")
def synth(tmp_path_factory, truth) -> dict:
    """20 views of a 12 x 8 ChArUco board (20 mm squares, A4) at 1280 x 720 (random poses, defocus 0.4-1.2 px,
    noise 1-4 DN), plus a heavily blurred view and a near-duplicate of view 3, written as PNG files with the
    board files. (The default 7 x 5 board's 24 corners a view reach the 0.3 px distortion bar in the image
    corners only in about half of random 20-view sets: see the report of issue 5.)"""
    spec = cal.parse_board("charuco:12x8:20:15")
    rng = np.random.default_rng(20240605)
    rend = BoardRenderer(truth, spec)
    views = render_board_views(truth, spec, N_VIEWS, rng, renderer=rend)
    (near_r, near_t), = random_board_poses(truth, spec, 1, np.random.default_rng(99), fill=(0.9, 1.0),
                                               tilt_deg=(5, 15))
    blurred = rend.render(near_r, near_t, rng, blur_px=3.5, noise_dn=2.0)  # close: the markers still decode
    duplicate = rend.render(views[3].rvec, views[3].tvec, rng, blur_px=views[3].blur_px + 0.1, noise_dn=3.0)
    folder = tmp_path_factory.mktemp("synth")
    imgs = folder / "images"
    imgs.mkdir()
    for i, v in enumerate(views):
        cv2.imwrite(str(imgs / f"view{i:02d}.png"), v.image)
    cv2.imwrite(str(imgs / "blurred.png"), blurred)
    cv2.imwrite(str(imgs / "duplicate.png"), duplicate)
    files = cal.write_board_files(spec, folder / "board")
    return {"spec": spec, "views": views, "dir": folder, "images": imgs, "board_yaml": files.files["yaml"],
            "blurred": blurred, "duplicate": duplicate, "renderer": rend}


@pytest.fixture(scope="module")
def synth_outcome(synth) -> cal.RunOutcome:
    frames = [cal.Frame(f"view{i:02d}.png", v.image, i) for i, v in enumerate(synth["views"])]
    frames += [cal.Frame("blurred.png", synth["blurred"], 100), cal.Frame("duplicate.png", synth["duplicate"], 101)]
    return cal.run_calibration(frames, synth["spec"])


# --------------------------------------------------------------------------- boards

def test_board_specs_parse_and_refuse(tmp_path: Path) -> None:
    b = cal.parse_board("chessboard:9x6:25")
    assert (b.kind, b.squares_x, b.squares_y, b.inner, b.square_m) == ("chessboard", 10, 7, (9, 6), 0.025)
    assert b.spec_text() == "chessboard:9x6:25" and "9 x 6 inner corners" in b.describe()
    c = cal.parse_board("charuco:6x4:40:30:dict_4x4_50:legacy")
    assert (c.squares_x, c.squares_y, c.square_m, c.marker_m, c.dictionary, c.legacy_pattern) == \
        (6, 4, 0.04, 0.03, "DICT_4X4_50", True)
    assert cal.parse_board(c.spec_text()) == c
    assert cal.parse_board(c.spec_text(), legacy=False).legacy_pattern is False
    # the object points: inner corner (i, j) at ((i + 1) s, (j + 1) s), ids row by row
    pts = b.corner_points_m()
    assert pts.shape == (54, 3) and pts[0].tolist() == [0.025, 0.025, 0.0] and pts[9].tolist() == [0.025, 0.05, 0.0]
    np.testing.assert_allclose(cal.charuco_spec().corner_points_m(),
                               cal.charuco_spec().cv_board().getChessboardCorners(), atol=1e-7)
    for text, words in [("chessboard:9x6", "chessboard:COLSxROWS:SQUARE_MM"), ("chessboard:9by6:25", "COLSxROWS"),
                        ("chessboard:9x6:-3", "positive"), ("chessboard:1x6:25", "inner corners"),
                        ("charuco:7x5:30:30", "at most 95 %"), ("charuco:7x5:30:22:DICT_NOPE", "unknown ArUco"),
                        ("charuco:20x20:10:7:DICT_4X4_50", "larger dictionary"),
                        (str(tmp_path / "none.yaml"), "no such board file")]:
        with pytest.raises(cal.CalibrationError, match=re.escape(words)):
            cal.parse_board(text)
    with pytest.raises(cal.CalibrationError, match="ChArUco boards only"):
        cal.parse_board("chessboard:9x6:25", legacy=True)
    bad = tmp_path / "bad.yaml"
    bad.write_text("kind: charuco\nsquares_x: 7\n")
    with pytest.raises(cal.CalibrationError, match="missing squares_y, square_m, marker_m, dictionary"):
        cal.parse_board(bad)
    bad.write_text("[1, 2")
    with pytest.raises(cal.CalibrationError, match="not valid YAML"):
        cal.parse_board(bad)
    good = c.save(tmp_path / "board.yaml")
    assert cal.BoardSpec.load(good) == c


@pytest.mark.parametrize("text", ["charuco:7x6:25:18:DICT_4X4_50", "charuco:6x4:30:21:DICT_5X5_100:legacy",
                                  "charuco:6x4:30:21:DICT_5X5_100", "charuco:5x5:30:21:DICT_5X5_100"])
def test_drawing_is_opencvs_board(text: str) -> None:
    """Rasterised from the same rectangles as the PDF, the board is OpenCV's own image pixel for pixel
    (marker cells on whole pixels here), legacy layout included."""
    spec = cal.parse_board(text)
    tex, m = cal.board_texture(spec, 100, margin_squares=1.0)
    ref = spec.cv_board().generateImage(tex.shape[::-1], marginSize=int(m), borderBits=1)
    assert np.array_equal(tex, ref)


def test_legacy_layout_differs_and_is_diagnosed(truth) -> None:
    new, old = cal.parse_board("charuco:6x4:30:22"), cal.parse_board("charuco:6x4:30:22:legacy")
    assert not np.array_equal(new.black_squares(), old.black_squares())
    assert np.array_equal(cal.parse_board("charuco:7x5:30:22").black_squares(),
                          cal.parse_board("charuco:7x5:30:22:legacy").black_squares())  # odd rows: the same
    cam = truth.scaled(640, 360)
    rng = np.random.default_rng(3)
    (view,) = render_board_views(cam, old, 1, rng, fill=(0.6, 0.7), tilt_deg=(5, 15))
    det = cal.BoardDetector(new).detect(view.image)
    assert not det.found and "--legacy" in det.reason
    assert "add --legacy" in cal.diagnose_no_board([view.image], new)
    assert cal.BoardDetector(old).detect(view.image).n >= 10


def _pdf_rects(pdf: bytes) -> tuple[tuple[float, float], dict[str, list]]:
    """Page size (mm) and the filled black rectangles (mm, y down from the top) of each marked group."""
    text = pdf.decode("latin-1")
    box = [float(v) for v in re.search(r"/MediaBox \[([^\]]*)\]", text).group(1).split()]
    w, h = box[2] / PT_PER_MM, box[3] / PT_PER_MM
    groups: dict[str, list] = {}
    tag, grey = "", 0.0
    for line in text.splitlines():
        if m := re.fullmatch(r"/(\w+) BMC", line):
            tag = m.group(1)
        elif m := re.fullmatch(r"([\d.]+) g", line):
            grey = float(m.group(1))
        elif (m := re.fullmatch(r"([-\d.]+) ([-\d.]+) ([-\d.]+) ([-\d.]+) re", line)) and grey == 0.0:
            x, y, rw, rh = (float(v) / PT_PER_MM for v in m.groups())
            groups.setdefault(tag, []).append((x, h - y - rh, rw, rh))
    return (w, h), groups


def test_board_files_are_true_scale_and_detect(tmp_path: Path) -> None:
    proc = ftground("calibrate", "board", "--out", "b", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    r = last_json(proc)
    spec = cal.charuco_spec()
    assert r["paper"] == "A4 landscape" and r["page_mm"] == [297.0, 210.0]
    assert cal.BoardSpec.load(tmp_path / "b" / "board.yaml") == spec
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["board.pdf", "board.png", "board.svg", "board.yaml"]
    pdf = (tmp_path / "b" / "board.pdf").read_bytes()
    (w, h), groups = _pdf_rects(pdf)
    assert (w, h) == pytest.approx((297.0, 210.0), abs=0.01)
    squares = groups["Squares"]
    assert len(squares) == int(spec.black_squares().sum()) == 18
    assert all(abs(q[2] - 30.0) < 1e-3 and abs(q[3] - 30.0) < 1e-3 for q in squares)
    (bar,) = groups["ScaleBar"]
    assert bar[2] == pytest.approx(100.0, abs=1e-3)
    for words in ("PRINT AT 100 %", "DICT_5X5_100", "7 x 5 squares of 30 mm", "markers 22 mm", "board.yaml"):
        assert words.encode() in pdf, words
    # rasterise the PDF's black rectangles at 4 px/mm: OpenCV finds every corner, 30 mm apart
    s = 4.0
    img = np.full((round(h * s), round(w * s)), 255, np.uint8)
    for tag, rects in groups.items():
        if tag == "Squares" or tag.startswith("Marker"):
            for x, y, rw, rh in rects:
                img[round(y * s):round((y + rh) * s), round(x * s):round((x + rw) * s)] = 0
    det = cal.BoardDetector(spec).detect(img)
    assert det.found and det.n == spec.n_corners == 24
    step = np.linalg.norm(det.image_px[1] - det.image_px[0])
    assert step == pytest.approx(30.0 * s, abs=0.5)
    # the SVG: millimetre units, the same squares
    root = ET.parse(tmp_path / "b" / "board.svg").getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert root.get("width") == "297mm" and root.get("height") == "210mm"
    assert [float(v) for v in root.get("viewBox").split()] == [0, 0, 297, 210]
    sq = [(float(e.get("width")), float(e.get("height"))) for e in root.findall("s:g[@id='squares']/s:rect", ns)]
    assert len(sq) == 18 and all(v == (30.0, 30.0) for v in sq)
    assert "Calibration board" in root.find("s:title", ns).text and "print at 100 %" in root.find("s:title", ns).text
    # a chessboard from --board, and a refused option
    proc = ftground("calibrate", "board", "--out", "c", "--board", "chessboard:9x6:25", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert cal.BoardSpec.load(tmp_path / "c" / "board.yaml") == cal.parse_board("chessboard:9x6:25")
    _, groups = _pdf_rects((tmp_path / "c" / "board.pdf").read_bytes())
    assert len(groups["Squares"]) == 35 and not any(t.startswith("Marker") for t in groups)
    bad = ftground("calibrate", "board", "--out", "d", "--marker-mm", "31", cwd=tmp_path)
    assert bad.returncode == 2 and "marker" in one_error_line(bad)


# --------------------------------------------------------------------------- synthetic calibration

def test_synthetic_views_calibrate_to_the_truth(synth_outcome, truth) -> None:
    r = synth_outcome.result
    e = intrinsic_errors(r.camera, truth)
    assert abs(e["fx_rel"]) < 0.005 and abs(e["fy_rel"]) < 0.005
    assert abs(e["cx_px"]) < 2.0 and abs(e["cy_px"]) < 2.0
    assert e["dist_max_px"] < 0.3  # the distortion reprojects within 0.3 px of the truth across the image
    assert r.rms_px < 0.3
    assert len(r.views) >= N_VIEWS - 2 and r.camera.dist.size == 5
    assert (r.camera.width, r.camera.height) == (1280, 720)
    reasons = {d.source: d for d in r.dropped}
    assert reasons["blurred.png"].kind == "blurred" and "edge blur" in reasons["blurred.png"].reason
    assert reasons["duplicate.png"].kind == "duplicate" and "view03.png" in reasons["duplicate.png"].reason
    others = [d for s, d in reasons.items() if s not in ("blurred.png", "duplicate.png")]
    assert all(d.kind == "outlier" and "reprojection error" in d.reason for d in others) and len(others) <= 2
    # the standard deviations are honest: the true errors lie within a few of them
    assert abs(r.camera.fx - truth.fx) < 5 * r.std["fx"] + 0.05 and abs(r.camera.cx - truth.cx) < 5 * r.std["cx"] + 0.05
    v = r.verdict
    assert v.level == "good", [(c.name, c.text) for c in v.checks]
    assert {c.name for c in v.checks} == {"rms_px", "rel_std", "views", "coverage", "corner_reach",
                                          "distortion_monotonic"}
    assert r.coverage > 0.6 and cal.distortion_fold(r.camera) is None


def test_outlier_views_are_dropped(synth_outcome) -> None:
    views = [v for v in synth_outcome.result.views]
    rng = np.random.default_rng(1)
    bad = views[4]
    spoiled = cal.Detection(bad.source, bad.size, bad.ids, bad.image_px + rng.normal(0, 3.0, bad.image_px.shape),
                            bad.object_m, bad.blur_px, index=bad.index)
    r = cal.calibrate_views(views[:4] + [spoiled] + views[5:], synth_outcome.result.spec)
    (d,) = r.dropped
    assert d.source == bad.source and d.kind == "outlier" and "reprojection error" in d.reason
    assert len(r.views) == len(views) - 1 and r.rms_px < 0.3


def test_blur_figure_follows_the_blur(truth) -> None:
    cam, spec = truth.scaled(640, 360), cal.charuco_spec()
    rend, det = BoardRenderer(cam, spec), cal.BoardDetector(spec)
    (rv, tv), = random_board_poses(cam, spec, 1, np.random.default_rng(8), fill=(0.8, 0.9), tilt_deg=(10, 20))
    rng = np.random.default_rng(2)
    figs = [det.detect(rend.render(rv, tv, rng, blur_px=b, noise_dn=2.0)).blur_px for b in (0.0, 1.0, 2.0, 3.0)]
    assert figs[0] < 1.0 and all(b > a + 0.4 for a, b in itertools.pairwise(figs))
    assert figs[2] == pytest.approx(2.0, abs=0.4)
    # motion blur (a 7 px smear across the image) reads as blur, though edges along the motion stay sharp
    img = rend.render(rv, tv, rng, blur_px=0.5, noise_dn=0.0).astype(np.float32)
    smeared = cv2.filter2D(img, -1, np.full((1, 7), 1 / 7, np.float32))
    moved = det.detect(np.clip(smeared + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))
    assert moved.blur_px > 2.5 > figs[1]


def test_chessboard_synthetic(truth) -> None:
    spec = cal.parse_board("chessboard:9x6:25")
    cam = truth.scaled(960, 540)
    views = render_board_views(cam, spec, 14, np.random.default_rng(7))
    out = cal.run_calibration([cal.Frame(f"c{i}", v.image, i) for i, v in enumerate(views)], spec)
    e = intrinsic_errors(out.result.camera, cam)
    assert len(out.result.views) == 14 and out.result.rms_px < 0.3
    assert abs(e["fx_rel"]) < 0.005 and abs(e["fy_rel"]) < 0.005 and abs(e["cx_px"]) < 2 and abs(e["cy_px"]) < 2
    assert e["dist_max_px"] < 0.5


# --------------------------------------------------------------------------- the command on files

def test_cli_run_on_images(synth, truth, tmp_path: Path) -> None:
    proc = ftground("calibrate", "run", "--images", str(synth["images"] / "*.png"), "--board",
                    str(synth["board_yaml"]), "--out", "cam.yaml", "--ros-yaml", "ros.yaml", "--report", "rep",
                    "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    r = last_json(proc)
    assert r["verdict"] == "good" and r["views_used"] >= N_VIEWS - 2 and r["frames"] == N_VIEWS + 2
    kinds = {d["source"]: d["kind"] for d in r["dropped"]}
    assert kinds["blurred.png"] == "blurred" and kinds["duplicate.png"] == "duplicate"
    assert set(kinds.values()) <= {"blurred", "duplicate", "outlier"}
    assert len(r["per_view"]) == r["views_used"] and all(p["error_px"] < 0.5 for p in r["per_view"])
    cam, extra = load_camera_with_extra(tmp_path / "cam.yaml")
    assert cam.fx == pytest.approx(truth.fx, rel=0.005) and cam.cy == pytest.approx(truth.cy, abs=2.0)
    assert extra["rms_reprojection_error_px"] == pytest.approx(r["rms_px"], abs=1e-6)
    assert extra["views_used"] == r["views_used"] and extra["per_view_errors_px"].shape == (1, r["views_used"])
    assert set(extra["std_intrinsics"]) >= {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"}
    assert extra["calibration_verdict"] == "good" and 0.6 < extra["coverage"] <= 1.0
    assert extra["coverage_regions"].shape == (3, 3) and len(extra["dropped_views"]) == len(r["dropped"])
    ros = load_camera(tmp_path / "ros.yaml")
    np.testing.assert_allclose(ros.K, cam.K) and np.testing.assert_allclose(ros.dist, cam.dist)
    assert "distortion_model: plumb_bob" in (tmp_path / "ros.yaml").read_text()
    for name in ("per_view_errors", "coverage", "undistorted"):
        img = cv2.imread(str(tmp_path / r["files"][name]))
        assert img is not None and min(img.shape[:2]) > 200, name
    # the same without --json: a table, the bars and the verdict in words
    proc = ftground("calibrate", "run", str(synth["images"] / "view00.png"), str(synth["images"] / "view01.png"),
                    "--images", str(synth["images"] / "view1*.png"), "--board", synth["spec"].spec_text(),
                    "--out", "cam2.yaml", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    assert "verdict: " in proc.stdout and "RMS reprojection error" in proc.stdout and "good <= 0.5 px" in proc.stdout


def test_a_poorer_calibration_does_not_replace_a_better_one(synth, tmp_path: Path) -> None:
    """Five views make a POOR calibration (fewer than the usable bar of 8): over a GOOD camera file it goes to
    FILE.new.yaml and the good file stays byte for byte, unless --force, which keeps the old one as FILE.bak."""
    good = ftground("calibrate", "run", "--images", str(synth["images"] / "*.png"), "--board",
                    str(synth["board_yaml"]), "--out", "cam.yaml", cwd=tmp_path)
    assert good.returncode == 0, good.stderr
    before = (tmp_path / "cam.yaml").read_bytes()
    few = [str(synth["images"] / f"view{i:02d}.png") for i in range(5)]
    poor = ftground("calibrate", "run", *few, "--board", str(synth["board_yaml"]), "--out", "cam.yaml", "--json",
                    cwd=tmp_path)
    assert poor.returncode == 1 and last_json(poor)["verdict"] == "poor", poor.stderr
    assert (tmp_path / "cam.yaml").read_bytes() == before
    assert "cam.yaml holds a better calibration (good, RMS" in poor.stderr and "cam.new.yaml" in poor.stderr
    assert last_json(poor)["files"]["camera"] == "cam.new.yaml"
    assert load_camera_with_extra(tmp_path / "cam.new.yaml")[1]["calibration_verdict"] == "poor"
    forced = ftground("calibrate", "run", *few, "--board", str(synth["board_yaml"]), "--out", "cam.yaml", "--force",
                      cwd=tmp_path)
    assert forced.returncode == 1 and "kept as cam.yaml.bak" in forced.stderr, forced.stderr
    assert (tmp_path / "cam.yaml.bak").read_bytes() == before
    assert load_camera_with_extra(tmp_path / "cam.yaml")[1]["calibration_verdict"] == "poor"


def test_a_report_that_cannot_be_written_leaves_no_new_camera_file(synth, tmp_path: Path) -> None:
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "per_view_errors.png").mkdir()  # the report cannot put its first picture there
    proc = ftground("calibrate", "run", "--images", str(synth["images"] / "*.png"), "--board",
                    str(synth["board_yaml"]), "--out", "cam.yaml", "--report", "rep", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "cam.yaml").exists()


def test_cli_run_on_a_video(truth, tmp_path: Path) -> None:
    """A synthetic MJPG video: 8 poses, each held for 4 frames with fresh noise, 2 moving frames between."""
    cam = truth.scaled(640, 360)
    spec = cal.charuco_spec()
    rng = np.random.default_rng(11)
    rend = BoardRenderer(cam, spec)
    poses = random_board_poses(cam, spec, 8, rng)
    path = tmp_path / "board.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 360), False)
    assert writer.isOpened(), "this OpenCV cannot write MJPG .avi"
    for k, (rv, tv) in enumerate(poses):
        if k:
            for a in (0.33, 0.67):  # the board on its way from the last pose, smeared by motion
                mid = rend.render(rv * a + poses[k - 1][0] * (1 - a), tv * a + poses[k - 1][1] * (1 - a), rng,
                                  blur_px=2.5, noise_dn=2.0)
                writer.write(mid)
        for _ in range(4):
            writer.write(rend.render(rv, tv, rng, blur_px=0.6, noise_dn=2.0))
    writer.release()
    proc = ftground("calibrate", "run", "--video", str(path), "--board", spec.spec_text(), "--out", "cam.yaml",
                    "--json", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    r = last_json(proc)
    assert r["frames"] == 8 * 4 + 7 * 2
    used = [int(p["source"].split()[-1]) for p in r["per_view"]]
    pose_of = {6 * k + j: k for k in range(8) for j in range(4)}  # pose k is held in frames 6k .. 6k + 3
    assert 6 <= len(used) <= 8 and all(f in pose_of for f in used)  # still frames only
    assert len({pose_of[f] for f in used}) == len(used)  # one per pose: the others are near-duplicates
    kinds = {d["kind"] for d in r["dropped"]}
    assert "duplicate" in kinds and ("moving" in kinds or "blurred" in kinds)
    assert abs(r["fx"] - cam.fx) / cam.fx < 0.02


# --------------------------------------------------------------------------- the real photos

@pytest.mark.skipif(not (UIUC / "images").is_dir(), reason="../shared/data/calibration/uiuc_chessboard is absent")
def test_real_photos_match_the_published_calibration(tmp_path: Path) -> None:
    published = load_camera(UIUC / "published_calibration.yaml", image_size=(1440, 960))
    proc = ftground("calibrate", "run", "--images", str(UIUC / "images" / "*.jpg"), "--board", "chessboard:9x6:25",
                    "--out", "cam.yaml", "--json", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr  # poor
    r = last_json(proc)
    assert r["image_size"] == [1440, 960] and r["views_used"] == 11 and r["dropped"] == []
    assert r["fx"] == pytest.approx(published.fx, rel=0.01) and r["fy"] == pytest.approx(published.fy, rel=0.01)
    assert r["cx"] == pytest.approx(published.cx, abs=5.0) and r["cy"] == pytest.approx(published.cy, abs=5.0)
    # honest about the small, hand-held, centred set: poor, and why
    assert r["verdict"] == "poor" and 2.0 < r["rms_px"] < 4.0
    levels = {c["name"]: c["level"] for c in r["checks"]}
    assert levels["rms_px"] == "poor" and levels["corner_reach"] == "poor" and levels["views"] != "good"
    assert levels["distortion_monotonic"] == "poor"  # the published k1..k3 fold before the image corners
    assert any("not flat" in a for a in r["advice"]) and any("corner" in a for a in r["advice"])
    cam, extra = load_camera_with_extra(tmp_path / "cam.yaml")
    assert extra["calibration_verdict"] == "poor" and cam.width == 1440


# --------------------------------------------------------------------------- bad input

@pytest.fixture(scope="module")
def small_views(truth, tmp_path_factory) -> Path:
    """Six small views (640 x 360) of the default ChArUco board, as JPG files."""
    cam = truth.scaled(640, 360)
    folder = tmp_path_factory.mktemp("small")
    for i, v in enumerate(render_board_views(cam, cal.charuco_spec(), 6, np.random.default_rng(5))):
        cv2.imwrite(str(folder / f"s{i}.jpg"), v.image)
    return folder


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, small_views: Path) -> None:
    noise = tmp_path / "noise"
    noise.mkdir()
    rng = np.random.default_rng(0)
    for i in range(3):
        cv2.imwrite(str(noise / f"n{i}.png"), cv2.GaussianBlur((rng.random((360, 640)) * 255).astype(np.uint8),
                                                               (0, 0), 2.0))
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "a.jpg").write_text("not an image")
    (junk / "b.png").write_bytes(b"")
    chess = tmp_path / "chess"
    chess.mkdir()
    cam = synthetic_camera(640, 360)
    for i, v in enumerate(render_board_views(cam, cal.parse_board("chessboard:9x6:25"), 2,
                                                 np.random.default_rng(4), tilt_deg=(5, 20), fill=(0.6, 0.8))):
        cv2.imwrite(str(chess / f"c{i}.png"), v.image)
    board4 = cal.parse_board("charuco:7x5:30:22:DICT_4X4_50").save(tmp_path / "board4.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("kind: charuco\nsquares_x: [\n")
    charuco = "charuco:7x5:30:22"
    cases = [
        (["--images", str(tmp_path / "none" / "*.jpg"), "--board", charuco], "no files match"),
        (["--images", str(noise / "*.png"), "--board", charuco], "is in none of the 3 readable images"),
        (["--images", str(junk / "*"), "--board", charuco], "none of the 2 files can be read"),
        (["--images", str(small_views / "*.jpg"), "--board", "chessboard:9x6:25"], "show a ChArUco board"),
        (["--images", str(chess / "*.png"), "--board", "chessboard:8x6:25"], "a chessboard of 9 x 6 inner corners"),
        (["--images", str(chess / "*.png"), "--board", charuco], "a plain chessboard (9 x 6 inner corners)"),
        (["--images", str(small_views / "*.jpg"), "--board", str(board4)], "markers of DICT_5X5_100 are seen"),
        (["--images", str(small_views / "*.jpg"), "--board", "charuco:9x7:30:22"], "ChArUco"),
        (["--images", str(small_views / "*.jpg"), "--board", str(broken)], "not valid YAML"),
        (["--images", str(small_views / "*.jpg"), "--board", str(tmp_path / "nope.yaml")], "no such board file"),
        (["--images", str(small_views / "s0.jpg"), "--board", charuco], "only 1 usable view"),
        (["--board", charuco], "give exactly one source"),
        (["--video", str(tmp_path / "none.avi"), "--board", charuco], "no such video file"),
        (["--video", str(junk / "a.jpg"), "--board", charuco], "cannot open it as a video"),
        (["--images", str(small_views / "*.jpg"), "--board", charuco, "--dist-coeffs", "6"], "--dist-coeffs"),
    ]
    with ThreadPoolExecutor(max_workers=4) as pool:  # separate processes, a few at a time
        procs = list(pool.map(lambda a: ftground("calibrate", "run", *a, "--out", "cam.yaml", cwd=tmp_path),
                              [args for args, _ in cases]))
    for (args, words), proc in zip(cases, procs):
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        line = one_error_line(proc)
        assert words in line, (words, line)
    assert not (tmp_path / "cam.yaml").exists()
    proc = ftground("calibrate", "run", "--images", str(small_views / "*.jpg"), "--board", charuco,
                    "--out", str(tmp_path / "missing" / "cam.yaml"), cwd=tmp_path)
    assert proc.returncode == 2 and "no such folder" in one_error_line(proc)


def test_unreadable_files_among_good_ones_are_dropped_with_a_reason(tmp_path: Path, small_views: Path) -> None:
    (tmp_path / "broken.jpg").write_text("not an image")
    proc = ftground("calibrate", "run", str(small_views / "*.jpg"), str(tmp_path / "broken.jpg"), "--images",
                    str(small_views), "--board", "charuco:7x5:30:22", "--out", "cam.yaml", "--json", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    r = last_json(proc)
    assert r["frames"] == 7  # the folder and the glob name the same six files once
    (d,) = [d for d in r["dropped"] if d["kind"] == "unreadable"]
    assert d["source"] == "broken.jpg" and "cannot read" in d["reason"]


def test_help_states_the_exit_codes(tmp_path: Path) -> None:
    proc = ftground("calibrate", "run", "--help", cwd=tmp_path)
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "Exit status: 0 good or usable, 1 poor" in text and "2 bad input" in text
    for opt in ("--images", "--video", "--device", "--board", "--out", "--ros-yaml", "--report", "--json",
                "--legacy"):
        assert opt in text
    proc = ftground("calibrate", "board", "--help", cwd=tmp_path)
    assert proc.returncode == 0 and "--legacy" in proc.stdout and "--squares" in proc.stdout


def test_verdict_bars_and_advice(synth_outcome) -> None:
    """The same calibration judged against stricter bars: every failing figure comes with advice."""
    r = synth_outcome.result
    strict = cal.Bars(rms_px=(0.01, 0.02), rel_std=(1e-5, 2e-5), views=(100, 50), coverage=(0.99, 0.98),
                      corner_reach=(0.001, 0.002))
    v = cal.judge(r, strict)
    assert v.level == "poor" and all(c.level == "poor" for c in v.checks if c.name != "distortion_monotonic")
    text = " ".join(v.advice)
    for words in ("reprojection error is high", "not pinned down", "take at least 100", "corner"):
        assert words in text, words
    assert v.retake  # the views with the largest errors
    lenient = cal.judge(r, cal.Bars(views=(10, 5)))
    assert lenient.level == "good" and [a for a in lenient.advice if "blurred" not in a] == []
