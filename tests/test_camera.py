"""Camera model and camera files (onboard.vision.camera, onboard.vision.camera_files):
OpenCV FileStorage and ROS camera_info round trips, files other tools write, the
shipped default camera, and the one-line errors for malformed files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.vision.camera import R_B_C_DOWN, CameraModel, sr305_camera
from onboard.vision.camera_files import (
    CameraFileError,
    default_camera_path,
    load_camera,
    load_camera_with_extra,
    save_opencv,
    save_ros,
)

UIUC = Path(__file__).resolve().parents[2] / "shared" / "data" / "calibration" / "uiuc_chessboard"


def _tilted_camera(dist_size: int = 5) -> CameraModel:
    """A calibrated-looking camera: skew-free K, real distortion, camera pitched 20 deg on the body."""
    K = np.array([[612.3456789012345, 0.0, 321.987654321],
                  [0.0, 610.1234567890123, 243.0000000001],
                  [0.0, 0.0, 1.0]])
    dist = np.array([-0.2873, 0.0912, 1.3e-4, -7.1e-5, -0.0123, 0.01, -0.002, 3e-4, 0, 0, 0, 0, 0, 0])[:dist_size]
    a = math.radians(20.0)
    pitch = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    return CameraModel(640, 480, K, dist, pitch @ R_B_C_DOWN, np.array([0.012, -0.03, 0.061]), name="test cam #1")


def _assert_same(a: CameraModel, b: CameraModel) -> None:
    assert (a.width, a.height, a.name) == (b.width, b.height, b.name)
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(a.dist, b.dist)
    np.testing.assert_array_equal(a.R_b_c, b.R_b_c)
    np.testing.assert_array_equal(a.t_b_c_m, b.t_b_c_m)
    assert a == b


def _write(tmp_path: Path, text: str, name: str = "cam.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("n_dist", [4, 5, 8, 14])
def test_opencv_round_trip_is_exact(tmp_path: Path, n_dist: int) -> None:
    cam = _tilted_camera(n_dist)
    path = save_opencv(cam, tmp_path / "cam.yaml")
    _assert_same(load_camera(path), cam)
    assert path.read_text().startswith("%YAML")


@pytest.mark.parametrize("n_dist", [5, 8])
def test_ros_round_trip_is_exact(tmp_path: Path, n_dist: int) -> None:
    cam = _tilted_camera(n_dist)
    path = save_ros(cam, tmp_path / "cam.yaml")
    _assert_same(load_camera(path), cam)
    text = path.read_text()
    assert ("distortion_model: plumb_bob" if n_dist == 5 else "distortion_model: rational_polynomial") in text
    assert text.startswith("image_width: 640\nimage_height: 480\n")


def test_ros_pads_four_coefficients_and_refuses_fourteen(tmp_path: Path) -> None:
    cam = _tilted_camera(4)
    back = load_camera(save_ros(cam, tmp_path / "cam.yaml"))
    np.testing.assert_array_equal(back.dist, np.append(cam.dist, 0.0))
    with pytest.raises(ValueError, match="14 coefficients"):
        save_ros(_tilted_camera(14), tmp_path / "c14.yaml")


def test_ros_file_reads_as_plain_yaml_like_ros_python_tools(tmp_path: Path) -> None:
    """ROS's Python tools read camera files with yaml.safe_load: every number must be a float."""
    import yaml
    cam = CameraModel(640, 480, np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]),
                      np.array([1e-5, -2e-7, 0.0, 0.0, 0.0]))
    data = yaml.safe_load(save_ros(cam, tmp_path / "cam.yaml").read_text())
    assert data["distortion_coefficients"]["data"][:2] == [1e-5, -2e-7]
    assert data["projection_matrix"] == {"rows": 3, "cols": 4,
                                         "data": [500.0, 0.0, 320.0, 0.0, 0.0, 500.0, 240.0, 0.0,
                                                  0.0, 0.0, 1.0, 0.0]}
    assert data["rectification_matrix"]["data"] == np.eye(3).reshape(-1).tolist()


def test_opencv_file_is_read_by_plain_filestorage(tmp_path: Path) -> None:
    cam = _tilted_camera()
    path = save_opencv(cam, tmp_path / "cam.yaml", extra={"rms_reprojection_error_px": 0.31})
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    assert int(fs.getNode("image_width").real()) == 640
    assert int(fs.getNode("image_height").real()) == 480
    assert fs.getNode("camera_name").string() == "test cam #1"
    np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), cam.K)
    dist = fs.getNode("distortion_coefficients").mat()
    assert dist.shape == (1, 5)
    np.testing.assert_array_equal(dist.ravel(), cam.dist)
    np.testing.assert_array_equal(fs.getNode("R_b_c").mat(), cam.R_b_c)
    assert fs.getNode("t_b_c_m").mat().shape == (3, 1)
    assert fs.getNode("rms_reprojection_error_px").real() == 0.31
    fs.release()


def test_extra_nodes_round_trip(tmp_path: Path) -> None:
    import datetime
    extra = {
        "rms_reprojection_error_px": 0.4123,
        "per_view_errors_px": [0.3, 0.5, 0.41],
        "std_intrinsics": np.arange(18, dtype=float).reshape(18, 1) * 0.01,
        "views_used": 23,
        "coverage": {"x_fraction": 0.8, "y_fraction": 0.7, "cells": np.ones((3, 4))},
        "calibration_time": datetime.datetime(2025, 3, 14, 15, 9, 26),
        "image_files": ["a.png", "b.png"],
        "refined": True,
    }
    cam = _tilted_camera()
    for save in (save_opencv, save_ros):
        back, got = load_camera_with_extra(save(cam, tmp_path / f"{save.__name__}.yaml", extra=extra))
        _assert_same(back, cam)
        assert got["rms_reprojection_error_px"] == 0.4123
        np.testing.assert_array_equal(got["per_view_errors_px"], [[0.3, 0.5, 0.41]])  # 1-D: 1 x N
        np.testing.assert_array_equal(got["std_intrinsics"], extra["std_intrinsics"])
        assert got["views_used"] == 23 and isinstance(got["views_used"], int)
        assert got["coverage"]["x_fraction"] == 0.8
        np.testing.assert_array_equal(got["coverage"]["cells"], np.ones((3, 4)))
        assert got["calibration_time"] == "2025-03-14T15:09:26"
        assert got["image_files"] == ["a.png", "b.png"]
        assert got["refined"] == 1
        assert set(got) == set(extra)


def test_bad_extra_nodes_are_refused(tmp_path: Path) -> None:
    cam = sr305_camera()
    with pytest.raises(ValueError, match="would overwrite"):
        save_opencv(cam, tmp_path / "a.yaml", extra={"camera_matrix": np.eye(3)})
    with pytest.raises(ValueError, match="must start with a letter"):
        save_opencv(cam, tmp_path / "a.yaml", extra={"9lives": 1})
    with pytest.raises(TypeError, match="cannot be written"):
        save_opencv(cam, tmp_path / "a.yaml", extra={"thing": object()})
    assert not (tmp_path / "a.yaml").exists()


# --------------------------------------------------------------------------- files of other tools

ROS1_CAMERA_CALIBRATION = """\
image_width: 752
image_height: 480
camera_name: mv_25001234
camera_matrix:
  rows: 3
  cols: 3
  data: [ 452.71839,    0.     ,  371.40562,
            0.     ,  453.96121,  238.22954,
            0.     ,    0.     ,    1.     ]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.294571, 0.083218, 0.000473, -0.000219, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [ 1.,  0.,  0.,
          0.,  1.,  0.,
          0.,  0.,  1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [ 351.50674,    0.     ,  368.82110,    0.     ,
            0.     ,  398.88235,  236.93015,    0.     ,
            0.     ,    0.     ,    1.     ,    0.     ]
"""

#: yaml-cpp's emitter (camera_calibration_parsers C++ writer): integers and 1e-05 style numbers
ROS_YAML_CPP = """\
image_width: 640
image_height: 480
camera_name: head_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [520.5, 0, 319, 0, 521.25, 241, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.105, -0.25, 1e-05, -2.5e-06, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [520.5, 0, 319, 0, 0, 521.25, 241, 0, 0, 0, 1, 0]
"""

ROS2_TOPIC_ECHO = """\
header:
  stamp:
    sec: 1718000000
    nanosec: 250000000
  frame_id: camera_color_optical_frame
height: 720
width: 1280
distortion_model: plumb_bob
d:
- 0.0412
- -0.0375
- 0.00021
- -0.00043
- 0.0
k:
- 905.5
- 0.0
- 641.25
- 0.0
- 904.75
- 362.5
- 0.0
- 0.0
- 1.0
r:
- 1.0
- 0.0
- 0.0
- 0.0
- 1.0
- 0.0
- 0.0
- 0.0
- 1.0
p:
- 905.5
- 0.0
- 641.25
- 0.0
- 0.0
- 904.75
- 362.5
- 0.0
- 0.0
- 0.0
- 1.0
- 0.0
binning_x: 0
binning_y: 0
roi:
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: false
---
"""

ROS1_ROSTOPIC_ECHO = """\
header:
  seq: 1742
  stamp:
    secs: 1718000000
    nsecs: 250000000
  frame_id: "camera_rgb_optical_frame"
height: 480
width: 640
distortion_model: "plumb_bob"
D: [0.0, 0.0, 0.0, 0.0, 0.0]
K: [570.3422241210938, 0.0, 319.5, 0.0, 570.3422241210938, 239.5, 0.0, 0.0, 1.0]
R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
P: [570.3422241210938, 0.0, 319.5, 0.0, 0.0, 570.3422241210938, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
binning_y: 0
roi:
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: False
---
"""

#: what OpenCV's calibration sample (samples/cpp/calibration.cpp) writes, OpenCV 3/4 header
OPENCV_SAMPLE = """\
%YAML:1.0
---
calibration_time: "Fri 14 Mar 2025 15:09:26 CET"
nframes: 12
image_width: 1024
image_height: 768
board_width: 9
board_height: 6
square_size: 2.5e-02
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 8.1234567890123452e+02, 0., 5.1150000000000000e+02, 0.,
       8.1100000000000000e+02, 3.8350000000000000e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.2e-01, 4.5e-02, 0., 0., -3.0e-03 ]
avg_reprojection_error: 2.7e-01
per_view_reprojection_errors: !!opencv-matrix
   rows: 2
   cols: 1
   dt: f
   data: [ 2.5e-01, 2.9e-01 ]
image_points: !!opencv-matrix
   rows: 1
   cols: 2
   dt: "2f"
   data: [ 1., 2., 3., 4. ]
"""


def test_ros1_camera_calibration_file_loads(tmp_path: Path) -> None:
    cam, extra = load_camera_with_extra(_write(tmp_path, ROS1_CAMERA_CALIBRATION))
    np.testing.assert_array_equal(cam.K, [[452.71839, 0, 371.40562], [0, 453.96121, 238.22954], [0, 0, 1]])
    np.testing.assert_array_equal(cam.dist, [-0.294571, 0.083218, 0.000473, -0.000219, 0.0])
    assert (cam.width, cam.height, cam.name) == (752, 480, "mv_25001234")
    np.testing.assert_array_equal(cam.R_b_c, R_B_C_DOWN)  # no mounting in the file: looking down
    np.testing.assert_array_equal(cam.t_b_c_m, np.zeros(3))
    assert extra == {}  # rectification and projection are ROS fields, not extras


def test_ros_yaml_cpp_file_loads(tmp_path: Path) -> None:
    cam = load_camera(_write(tmp_path, ROS_YAML_CPP))
    np.testing.assert_array_equal(cam.K, [[520.5, 0, 319], [0, 521.25, 241], [0, 0, 1]])
    np.testing.assert_array_equal(cam.dist, [0.105, -0.25, 1e-05, -2.5e-06, 0.0])


def test_ros2_topic_echo_dump_loads(tmp_path: Path) -> None:
    cam, extra = load_camera_with_extra(_write(tmp_path, ROS2_TOPIC_ECHO))
    assert (cam.width, cam.height, cam.name) == (1280, 720, "camera")
    np.testing.assert_array_equal(cam.K, [[905.5, 0, 641.25], [0, 904.75, 362.5], [0, 0, 1]])
    np.testing.assert_array_equal(cam.dist, [0.0412, -0.0375, 0.00021, -0.00043, 0.0])
    assert extra == {}


def test_ros1_rostopic_echo_dump_loads(tmp_path: Path) -> None:
    cam = load_camera(_write(tmp_path, ROS1_ROSTOPIC_ECHO))
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fx == 570.3422241210938 and cam.cy == 239.5
    np.testing.assert_array_equal(cam.dist, np.zeros(5))


def test_opencv_calibration_sample_file_loads(tmp_path: Path) -> None:
    cam, extra = load_camera_with_extra(_write(tmp_path, OPENCV_SAMPLE))
    assert (cam.width, cam.height) == (1024, 768)
    assert cam.fx == 812.34567890123452 and cam.cx == 511.5
    np.testing.assert_array_equal(cam.dist, [-0.12, 0.045, 0.0, 0.0, -0.003])  # a 5 x 1 matrix
    assert extra["nframes"] == 12 and extra["avg_reprojection_error"] == 0.27
    assert extra["calibration_time"].startswith("Fri")
    assert extra["per_view_reprojection_errors"].shape == (2, 1)
    assert extra["image_points"].shape == (1, 2, 2)


@pytest.mark.parametrize("k_key, d_key", [("cameraMatrix", "distCoeffs"), ("K", "D")])
def test_opencv_node_name_variants_load(tmp_path: Path, k_key: str, d_key: str) -> None:
    fs = cv2.FileStorage(str(tmp_path / "cam.yaml"), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 800)
    fs.write("image_height", 600)
    fs.write(k_key, np.array([[700.0, 0, 400], [0, 700.0, 300], [0, 0, 1]]))
    fs.write(d_key, np.array([[0.1, -0.05, 0.0, 0.0, 0.0]]))
    fs.release()
    cam = load_camera(tmp_path / "cam.yaml")
    assert (cam.width, cam.height, cam.fx, cam.cy) == (800, 600, 700.0, 300.0)
    np.testing.assert_array_equal(cam.dist, [0.1, -0.05, 0.0, 0.0, 0.0])


@pytest.mark.skipif(not UIUC.is_dir(), reason="shared calibration data set not present")
def test_published_uiuc_calibration_loads() -> None:
    """The UIUC file is OpenCV FileStorage with nodes K and D and no image size (README: 1440 x 960)."""
    path = UIUC / "published_calibration.yaml"
    with pytest.raises(CameraFileError, match="no image size in the file"):
        load_camera(path)
    cam = load_camera(path, image_size=(1440, 960))
    assert cam.fx == pytest.approx(1112.19, abs=0.01) and cam.fy == pytest.approx(1103.20, abs=0.01)
    assert cam.cx == pytest.approx(738.18, abs=0.01) and cam.cy == pytest.approx(497.25, abs=0.01)
    np.testing.assert_allclose(cam.dist, [-0.295, 1.269, 0.0145, 0.00355, -2.999], atol=6e-4)


def test_stated_size_must_agree_with_asked_size(tmp_path: Path) -> None:
    path = save_opencv(sr305_camera(), tmp_path / "cam.yaml")
    assert load_camera(path, image_size=(1280, 720)) == sr305_camera()
    with pytest.raises(CameraFileError, match=r"1280 x 720 px, not the 640 x 480"):
        load_camera(path, image_size=(640, 480))


def test_mounting_of_a_hand_written_file_is_snapped_or_refused(tmp_path: Path) -> None:
    text = save_opencv(sr305_camera(), tmp_path / "cam.yaml").read_text()
    four_decimals = "[ 0.8660, 0., 0.5000, 0., 1., 0., -0.5000, 0., 0.8660 ]"
    near = text.replace("[ 0., -1., 0., 1., 0., 0., 0., 0., 1. ]", four_decimals)
    cam = load_camera(_write(tmp_path, near, "near.yaml"))
    np.testing.assert_allclose(cam.R_b_c @ cam.R_b_c.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(cam.R_b_c, [[0.866, 0, 0.5], [0, 1, 0], [-0.5, 0, 0.866]], atol=1e-3)
    bad = _write(tmp_path, text.replace("[ 0., -1., 0., 1., 0., 0., 0., 0., 1. ]",
                                        "[ 1., 0., 0., 0., 1., 0., 0., 0., -1. ]"), "mirror.yaml")
    with pytest.raises(CameraFileError, match=r"mirror\.yaml: 'R_b_c' is not a rotation matrix"):
        load_camera(bad)


# --------------------------------------------------------------------------- the shipped camera

def test_default_camera_file_is_the_sr305() -> None:
    path = default_camera_path()
    assert path.is_file() and path.parent.name == "params"
    cam = load_camera(path)
    _assert_same(cam, sr305_camera())
    h, v = cam.fov_deg
    assert h == pytest.approx(68.0, abs=0.05) and v == pytest.approx(41.5, abs=0.1)
    np.testing.assert_array_equal(cam.t_b_c_m, [0.0, 0.0, 0.05])  # 5 cm below the centre of mass


def test_default_camera_file_is_up_to_date(tmp_path: Path) -> None:
    """The shipped file is exactly what `python -m onboard.vision.camera_files` writes now."""
    from onboard.vision import camera_files
    fresh = save_opencv(sr305_camera(), tmp_path / "cam.yaml", comment=camera_files._SR305_COMMENT)
    assert default_camera_path().read_text() == fresh.read_text()
    assert default_camera_path().read_text().splitlines()[2].startswith("# Default camera")


def test_project_then_undistort_round_trips_with_distortion() -> None:
    cam = _tilted_camera(8)
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(-0.4, 0.4, 50), rng.uniform(-0.3, 0.3, 50), rng.uniform(1.0, 3.0, 50)])
    px = cam.project(pts)
    assert np.all((px >= 0) & (px <= [cam.width, cam.height]))
    ideal = (cam.K @ (pts / pts[:, 2:]).T).T[:, :2]
    assert np.max(np.abs(px - ideal)) > 5.0  # the distortion is not negligible
    np.testing.assert_allclose(cam.undistort_px(px), pts[:, :2] / pts[:, 2:], atol=1e-6)


# --------------------------------------------------------------------------- malformed files

GOOD_ROS = ROS_YAML_CPP


@pytest.mark.parametrize("text, problem", [
    (GOOD_ROS.replace("camera_matrix:", "camera_matrx:"), "missing camera matrix"),
    (GOOD_ROS.replace("rows: 3\n  cols: 3\n  data: [520.5, 0, 319, 0, 521.25, 241, 0, 0, 1]",
                      "rows: 2\n  cols: 3\n  data: [520.5, 0, 319, 0, 521.25, 241]"),
     "'camera_matrix' must be 3 x 3, got 2 x 3"),
    (GOOD_ROS.replace("data: [520.5, 0, 319, 0, 521.25, 241, 0, 0, 1]", "data: [520.5, 0, 319, 0, 521.25, 241]"),
     "'camera_matrix' declares 3 x 3 but holds 6 numbers"),
    (GOOD_ROS.replace("521.25, 241, 0, 0, 1]", "521.25, two-forty-one, 0, 0, 1]"),
     "entry 6 of 'camera_matrix' is 'two-forty-one', not a number"),
    (GOOD_ROS.replace("image_width: 640\nimage_height: 480\n", ""), "no image size in the file"),
    (GOOD_ROS.replace("image_height: 480\n", ""), "image height is missing"),
    (GOOD_ROS.replace("image_width: 640", "image_width: -640"), "'image_width' must be a positive whole number"),
    (GOOD_ROS.replace("cols: 5\n  data: [0.105, -0.25, 1e-05, -2.5e-06, 0]", "cols: 3\n  data: [0.105, -0.25, 1]"),
     "3 coefficients"),
    (GOOD_ROS.replace("plumb_bob", "equidistant"), "distortion_model 'equidistant' is not supported"),
    (GOOD_ROS.replace("data: [520.5, 0, 319, 0, 521.25, 241, 0, 0, 1]", "data: [520.5, 0, 319, 0, 521.25, 241, 0, 0, 2]"),
     "not a camera matrix"),
    (GOOD_ROS + "R_b_c:\n  rows: 3\n  cols: 3\n  data: [1, 2, 3, 4, 5, 6, 7, 8, 9]\n", "'R_b_c' is not a rotation"),
    (GOOD_ROS + "t_b_c_m: [0.1, 0.2]\n", "'t_b_c_m' must hold 3 numbers, got 2"),
    ("this is just : some : text [with unbalanced brackets\n", "not valid YAML"),
    ("just a sentence, no camera here\n", "not a camera file"),
    ("", "empty file"),
    ("   \n\n", "empty file"),
    ("# only a comment\n", "no YAML content"),
    ("%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 0.,\n",
     "not valid OpenCV FileStorage data"),
    ("%YAML:1.0\n", "no nodes after the header"),
    (("%YAML:1.0\n---\nimage_width: 10\nimage_height: 10\nK: !!opencv-matrix\n   rows: 3\n   cols: 3\n"
      "   dt: d\n   data: [ 1., 0., 5., 0., 1., abc, 0., 0., 1. ]\nD: [ 0., 0., 0., 0. ]\n"),
     "entry 6 of 'K' is 'abc', not a number"),
    (("%YAML:1.0\n---\nimage_width: 10\nimage_height: 10\nK: !!opencv-matrix\n   rows: 2\n   cols: 3\n"
      "   dt: d\n   data: [ 1., 0., 5., 0., 1., 5. ]\nD: [ 0., 0., 0., 0. ]\n"), "'K' must be 3 x 3, got 2 x 3"),
])
def test_malformed_files_raise_camera_file_error(tmp_path: Path, text: str, problem: str) -> None:
    path = _write(tmp_path, text, "broken_camera.yaml")
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert problem in message
    assert "\n" not in message and "Traceback" not in message
    assert "OpenCV(" not in message and ".cpp" not in message and "yaml." not in message  # no raw library errors


def test_binary_and_missing_files_raise_camera_file_error(tmp_path: Path) -> None:
    blob = tmp_path / "image.png"
    blob.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(CameraFileError, match=r"image\.png: not a camera file"):
        load_camera(blob)
    with pytest.raises(CameraFileError, match=r"nothere\.yaml: no such camera file"):
        load_camera(tmp_path / "nothere.yaml")
    with pytest.raises(CameraFileError, match="is a directory"):
        load_camera(tmp_path)
    assert issubclass(CameraFileError, ValueError)
