"""Camera files users already have (issue 13, item 2): the real files of ../shared/data/openworld/cam/, each
with what it must give, variants made from them (CRLF, BOM, truncated, other letter case, XML and YAML written by
cv2.FileStorage itself), stereo and multi-camera files with the FILE#CAMERA choice, files without an image size
through commands that have images, and the bounds every value is checked against."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.vision.camera import R_B_C_DOWN, sr305_camera
from onboard.vision.camera_files import (
    LIMITS,
    CameraFileError,
    CameraFileWarning,
    load_camera,
    load_camera_with_extra,
    load_mounting,
    parse_camera_ref,
    read_camera_file,
    save_opencv,
)

CAM_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "openworld" / "cam"
BIN = Path(sys.executable).parent

needs_shared = pytest.mark.skipif(not CAM_DIR.is_dir(), reason="../shared/data/openworld/cam is absent")

# what each real file must give: (width, height) or None (the file states none), fx, fy, cx, cy, the number of
# distortion coefficients; a selector for the stereo file
LOADED = {
    "Forestry-Robotics-UC_flir_ax8_simple_driver__config__camera_info.yaml":
        ((640, 480), 709.12702, 707.48923, 344.26071, 189.98788, 5),  # camera_model: plumb_bob
    "SBPL-Cruz_Deep_Object_Pose__config__camera_info.yaml":
        ((960, 540), 768.16058349609375, 768.16058349609375, 480.0, 270.0, 5),  # the commented-out block ignored
    "aliyasineser_ArUcoBasedLanding__out_camera_data.HEAD.xml":
        ((640, 480), 870.30170819798286, 870.30170819798286, 320.0, 240.0, 5),  # Camera_Matrix, image_Width
    "andreruas_scratch_slam__mav0__cam0__sensor.yaml":
        ((752, 480), 458.654, 457.296, 367.215, 248.375, 4),  # EuRoC: intrinsics, resolution
    "banne2266_UAV-autopilot-NCTU-2021__calibration.xml":
        (None, 948.13176589161026, 950.24106474564383, 504.81531267856798, 316.74679000326017, 5),
    "emrll_halipad-detection-in-ROS__ost.yaml":
        ((1280, 720), 582.163858, 580.887639, 666.220192, 369.628243, 5),
    "mcclainrt_bluerov_ros_playground__config__camera_info.yaml":
        ((2448, 2050), 4827.94, 4835.62, 1223.5, 1024.5, 5),
    "opencv__samples__cpp__tutorial_code__calib3d__camera_calibration__out_camera_data.HEAD.yml":
        ((640, 480), 657.46697810243404, 657.46697810243404, 319.5, 239.5, 5),
    "opencv__samples__cpp__tutorial_code__objectDetection__tutorial_camera_params.yml":
        (None, 628.158, 628.156, 324.099, 260.908, 5),
    "opencv__samples__data__aruco__tutorial_camera_charuco.yml":
        ((640, 480), 452.51072219637672, 456.76707935146891, 317.70297317353277, 277.75155919135995, 5),
    "opencv__samples__data__intrinsics.yml#1":
        (None, 534.80326845051309, 534.80326845051309, 335.68643204394891, 240.66183054066337, 5),
    "opencv__samples__data__intrinsics.yml#2":
        (None, 534.80326845051309, 534.80326845051309, 334.55744527912015, 242.05324573376600, 5),
    "opencv__samples__data__left_intrinsics.yml":
        ((640, 480), 535.91573396163199, 535.91573396163199, 342.28315473308373, 235.57082909788173, 5),
    "ros-drivers_usb_cam__config__camera_info.yaml":
        ((640, 480), 438.783367, 437.302876, 305.593336, 243.738352, 5),
    "ros-perception_image_common__camera_info_manager__tests__test_calibration.yaml":
        ((640, 480), 1168.68, 1169.01, 295.015, 252.247, 5),
    "ros-perception_image_pipeline__camera_calibration_fisheye__fiseye_cal_reference__mono__ost.yaml":
        ((800, 503), 290.050152, 289.392837, 399.938345, 273.885669, 4),  # says plumb_bob: read as it says
}


def _shared(name: str) -> Path:
    return CAM_DIR / name


def _write(tmp_path: Path, name: str, data: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def _warnings_of(ref) -> tuple[object, list[str]]:
    seen: list[str] = []
    cam = read_camera_file(ref, on_warning=seen.append)
    return cam, seen


# --------------------------------------------------------------------------- the real files

@needs_shared
def test_every_real_camera_file_is_accounted_for() -> None:
    files = sorted(p.name for p in CAM_DIR.iterdir())
    assert len(files) == 15
    assert sorted({name.split("#")[0] for name in LOADED}) == files


@needs_shared
@pytest.mark.parametrize("name", sorted(LOADED))
def test_real_camera_file_loads(name: str) -> None:
    size, fx, fy, cx, cy, n_dist = LOADED[name]
    cam, notes = _warnings_of(f"{CAM_DIR}/{name}")
    assert cam.size == size
    model = cam.model(size or (int(round(2 * cx)) + 8, int(round(2 * cy)) + 8))
    assert (model.fx, model.fy, model.cx, model.cy) == (fx, fy, cx, cy)
    assert model.dist.size == n_dist
    np.testing.assert_array_equal(model.R_b_c, R_B_C_DOWN)  # no file of another tool has our mounting
    assert notes == []  # each states its distortion and is complete


@needs_shared
def test_real_file_values_are_those_written() -> None:
    cam = load_camera(_shared("andreruas_scratch_slam__mav0__cam0__sensor.yaml"))
    np.testing.assert_array_equal(cam.dist, [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05])
    _, extra = load_camera_with_extra(_shared("andreruas_scratch_slam__mav0__cam0__sensor.yaml"))
    assert extra["T_BS"].shape == (4, 4) and extra["rate_hz"] == 20  # IMU-relative: kept, not our mounting
    cam = load_camera(_shared("aliyasineser_ArUcoBasedLanding__out_camera_data.HEAD.xml"))
    np.testing.assert_array_equal(cam.dist, [-4.7851541557875366e-01, 1.0494014645561520e+00, 0.0, 0.0,
                                             -3.0666278646347642e+00])
    cam, extra = load_camera_with_extra(
        _shared("opencv__samples__cpp__tutorial_code__calib3d__camera_calibration__out_camera_data.HEAD.yml"))
    assert extra["nrOfFrames"] == 8 and extra["Per_View_Reprojection_Errors"].shape == (8, 1)


@needs_shared
def test_real_files_without_a_size_say_how_to_give_one() -> None:
    path = _shared("banne2266_UAV-autopilot-NCTU-2021__calibration.xml")
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    msg = str(info.value)
    assert "no image size in the file" in msg and "intrinsic, distortion" in msg and "@640x480" in msg
    assert "image_size=" not in msg  # no Python argument named to a command-line user
    cam = load_camera(f"{path}@1024x640")
    assert (cam.width, cam.height) == (1024, 640)
    assert load_camera(path, image_size=(1024, 640)) == cam


@needs_shared
def test_stereo_file_needs_a_choice_and_lists_the_cameras() -> None:
    path = _shared("opencv__samples__data__intrinsics.yml")
    with pytest.raises(CameraFileError) as info:
        read_camera_file(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: holds 2 cameras: #1 (M1/D1), #2 (M2/D2)") and f"{path}#1" in msg
    one, two = read_camera_file(f"{path}#1"), read_camera_file(f"{path}#M2")
    assert (one.camera, two.camera) == ("1", "2")
    assert one.dist[0] == 2.9589439552724328e-01 and two.dist[0] == -1.6916358306948096e-01
    with pytest.raises(CameraFileError, match=r"no camera '#3' in the file \(it holds #1, #2\)"):
        read_camera_file(f"{path}#3")
    with pytest.raises(CameraFileError, match="holds one camera, not several: leave out '#1'"):
        read_camera_file(f"{_shared('ros-drivers_usb_cam__config__camera_info.yaml')}#1")


@needs_shared
def test_real_files_and_their_windows_and_truncated_variants(tmp_path: Path) -> None:
    for name in ("opencv__samples__cpp__tutorial_code__calib3d__camera_calibration__out_camera_data.HEAD.yml",
                 "aliyasineser_ArUcoBasedLanding__out_camera_data.HEAD.xml", "emrll_halipad-detection-in-ROS__ost.yaml",
                 "andreruas_scratch_slam__mav0__cam0__sensor.yaml"):
        raw = _shared(name).read_bytes()
        want = load_camera(_shared(name))
        text = raw.decode("utf-8")
        for label, data in (("crlf", raw.replace(b"\n", b"\r\n")), ("bom", b"\xef\xbb\xbf" + raw),
                            ("bom-crlf", b"\xef\xbb\xbf" + raw.replace(b"\n", b"\r\n")),
                            ("utf16", ("\ufeff" + text).encode("utf-16-le"))):
            got = load_camera(_write(tmp_path, f"{label}-{name}", data))
            assert got == want, (label, name)


@needs_shared
def test_truncated_opencv_files_load_when_what_is_needed_is_complete(tmp_path: Path) -> None:
    yml = _shared("opencv__samples__cpp__tutorial_code__calib3d__camera_calibration__out_camera_data.HEAD.yml")
    xml = _shared("aliyasineser_ArUcoBasedLanding__out_camera_data.HEAD.xml")
    for src, tail_node, needed_node in ((yml, "Per_View_Reprojection_Errors", "Distortion_Coefficients"),
                                        (xml, "Avg_Reprojection_Error", "Distortion_Coefficients")):
        text = src.read_text()
        want = load_camera(src)
        # cut inside the last node, which the camera does not need: read, with a warning naming it
        cut = _write(tmp_path, "tail" + src.suffix, text[:text.index(tail_node) + len(tail_node) + 12])
        cam, notes = _warnings_of(cut)
        assert cam.model() == want
        assert len(notes) == 1 and f"ends early (truncated?) inside '{tail_node}'" in notes[0]
        with pytest.warns(CameraFileWarning, match="ends early"):
            load_camera(cut)
        # cut inside the distortion: refused, never read as "no distortion"
        at = text.index(needed_node) + len(needed_node) + 60
        for k in (at, at + 25):
            bad = _write(tmp_path, f"needed{k}" + src.suffix, text[:k])
            with pytest.raises(CameraFileError, match=f"ends early \\(truncated\\?\\) inside '{needed_node}' at "
                                                      "line \\d+, which the camera needs"):
                read_camera_file(bad)
        # cut inside the camera matrix: refused before any camera matrix
        bad = _write(tmp_path, "k" + src.suffix, text[:text.index("Camera_Matrix") + 90])
        with pytest.raises(CameraFileError, match="inside 'Camera_Matrix' at line \\d+, before any camera matrix"):
            read_camera_file(bad)
    # cut just after "data:": complete YAML, but the matrix is empty
    bad = _write(tmp_path, "empty.yml", yml.read_text()[:yml.read_text().index("Camera_Matrix") + 70])
    with pytest.raises(CameraFileError, match="'Camera_Matrix' declares 3 x 3 but its data is empty"):
        read_camera_file(bad)


@needs_shared
def test_truncated_ros_file(tmp_path: Path) -> None:
    text = _shared("emrll_halipad-detection-in-ROS__ost.yaml").read_text()
    cam, notes = _warnings_of(_write(tmp_path, "a.yaml", text[:-40]))  # inside projection_matrix: not used
    assert cam.model().fx == 582.163858 and "inside 'projection_matrix'" in notes[0]
    with pytest.raises(CameraFileError, match="inside 'distortion_coefficients' at line 9, which the camera"):
        read_camera_file(_write(tmp_path, "b.yaml", text[:text.index("distortion_coefficients") + 60]))


@needs_shared
def test_keys_in_other_letter_case(tmp_path: Path) -> None:
    src = _shared("opencv__samples__cpp__tutorial_code__calib3d__camera_calibration__out_camera_data.HEAD.yml")
    text = src.read_text()
    for old, new in (("Camera_Matrix", "CAMERA_MATRIX"), ("Camera_Matrix", "cameramatrix"),
                     ("Distortion_Coefficients", "DISTORTION-COEFFICIENTS"), ("image_Width", "IMAGE_WIDTH"),
                     ("image_Height", "ImageHeight")):
        text = text.replace(old, new)
        assert load_camera(_write(tmp_path, "case.yml", text)) == load_camera(src)


# --------------------------------------------------------------------------- OpenCV FileStorage itself

def _fs_write(path: Path, nodes: dict) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in nodes.items():
        fs.write(k, v)
    fs.release()
    return path


K = np.array([[612.5, 0.0, 318.25], [0.0, 611.75, 242.5], [0.0, 0.0, 1.0]])
DIST = np.array([[-0.2873, 0.0912, 1.3e-4, -7.1e-5, -0.0123]])


@pytest.mark.parametrize("k_key, d_key, w_key, h_key", [
    ("camera_matrix", "distortion_coefficients", "image_width", "image_height"),  # calibration.cpp, the app
    ("Camera_Matrix", "Distortion_Coefficients", "image_Width", "image_Height"),  # the calibration tutorial
    ("cameraMatrix", "distCoeffs", "width", "height"),
    ("K", "D", "imageWidth", "imageHeight"),
    ("intrinsic", "distortion", "image_width", "image_height"),
    ("intrinsics", "dist_coeffs", "Width", "Height"),
    ("M", "distortion_coeffs", "IMAGE_WIDTH", "IMAGE_HEIGHT"),
    ("mtx", "dist", "img_width", "img_height"),
])
def test_filestorage_yaml_and_xml_of_the_same_data_load_the_same(tmp_path: Path, k_key, d_key, w_key, h_key):
    nodes = {w_key: 640, h_key: 480, k_key: K, d_key: DIST}
    got = [load_camera(_fs_write(tmp_path / f"cam{ext}", nodes)) for ext in (".yml", ".xml", ".yaml")]
    assert (tmp_path / "cam.xml").read_text().lstrip().startswith("<?xml")
    for cam in got:
        assert (cam.width, cam.height) == (640, 480)
        np.testing.assert_array_equal(cam.K, K)
        np.testing.assert_array_equal(cam.dist, DIST.ravel())


def test_filestorage_image_size_node_and_stereo_calibration_output(tmp_path: Path) -> None:
    # what cv::stereoCalibrate's users write: cameraMatrix1/distCoeffs1 ..., and imageSize as [w, h]
    path = _fs_write(tmp_path / "stereo.xml", {"imageSize": (640, 480), "cameraMatrix1": K, "distCoeffs1": DIST,
                                               "cameraMatrix2": K * [[1.01], [1.01], [1]], "distCoeffs2": DIST * 0,
                                               "R": np.eye(3), "T": np.array([[-0.06], [0], [0]])})
    one, two = load_camera(f"{path}#1"), load_camera(f"{path}#2")
    assert (one.width, one.height) == (640, 480) and one.fx == 612.5 and two.fx == 612.5 * 1.01
    assert one.name == "stereo#1"
    np.testing.assert_array_equal(two.dist, np.zeros(5))


def test_file_of_another_size_refused_where_a_size_is_given(tmp_path: Path) -> None:
    path = save_opencv(sr305_camera(), tmp_path / "cam.yaml")
    with pytest.raises(CameraFileError, match="the file is for 1280 x 720 px, not the 640 x 480 px given"):
        load_camera(f"{path}@640x480")


# --------------------------------------------------------------------------- other tools' formats

KALIBR = """\
cam0:
  camera_model: pinhole
  intrinsics: [461.629, 460.152, 362.680, 246.049]
  distortion_model: radtan
  distortion_coeffs: [-0.27695497, 0.06712482, 0.00087538, 0.00011556]
  T_cam_imu:
  - [0.0148655429818, -0.999880929698, 0.00414029679422, -0.021640145497]
  - [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768]
  - [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.009810730590]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  camera_model: pinhole
  intrinsics: [460.731, 459.576, 364.868, 248.446]
  distortion_model: equidistant
  distortion_coeffs: [-0.013, 0.02, -0.01, 0.002]
  cam_overlaps: [0]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


def test_kalibr_camchain(tmp_path: Path) -> None:
    path = _write(tmp_path, "camchain.yaml", KALIBR)
    with pytest.raises(CameraFileError, match=r"holds 2 cameras: #cam0, #cam1; choose one"):
        read_camera_file(path)
    for ref in (f"{path}#cam0", f"{path}#0", f"{path}#CAM0"):
        cam = load_camera(ref)
        assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (752, 480, 461.629, 460.152, 362.68,
                                                                           246.049)
        np.testing.assert_array_equal(cam.dist, [-0.27695497, 0.06712482, 0.00087538, 0.00011556])
    _, extra = load_camera_with_extra(f"{path}#cam0")
    assert extra["rostopic"] == "/cam0/image_raw" and len(extra["T_cam_imu"]) == 4
    with pytest.raises(CameraFileError) as info:  # cam1 is a fisheye: refused with the reason
        read_camera_file(f"{path}#cam1")
    msg = str(info.value)
    assert "distortion_model 'equidistant' is not supported" in msg and "solvePnP" in msg and "\n" not in msg
    # truncated inside cam1: cam0 still loads when chosen; without a choice the file is refused
    cut = _write(tmp_path, "cut.yaml", KALIBR[:KALIBR.index("cam1:") + 70])
    cam, notes = _warnings_of(f"{cut}#cam0")
    assert cam.model().fx == 461.629 and "inside 'cam1'" in notes[0]
    with pytest.raises(CameraFileError, match="inside 'cam1' at line 14, which the camera needs"):
        read_camera_file(cut)


def test_vins_and_orbslam_settings(tmp_path: Path) -> None:
    vins = ("%YAML:1.0\n---\nmodel_type: PINHOLE\ncamera_name: camera\nimage_width: 752\nimage_height: 480\n"
            "distortion_parameters:\n   k1: -2.917e-01\n   k2: 8.228e-02\n   p1: 5.333e-05\n   p2: -1.578e-04\n"
            "projection_parameters:\n   fx: 4.616e+02\n   fy: 4.603e+02\n   cx: 3.630e+02\n   cy: 2.481e+02\n")
    cam = load_camera(_write(tmp_path, "vins.yaml", vins))
    assert (cam.width, cam.fx, cam.cy) == (752, 461.6, 248.1)
    np.testing.assert_array_equal(cam.dist, [-0.2917, 0.08228, 5.333e-05, -1.578e-04])
    for model, why in (("KANNALA_BRANDT", "fisheye"), ("MEI", "pinhole only")):
        with pytest.raises(CameraFileError, match=f"model_type '{model}' is not supported.*{why}"):
            read_camera_file(_write(tmp_path, "v.yaml", vins.replace("PINHOLE", model)))
    orb3 = ("%YAML:1.0\nCamera.type: \"PinHole\"\nCamera1.fx: 458.654\nCamera1.fy: 457.296\nCamera1.cx: 367.215\n"
            "Camera1.cy: 248.375\nCamera1.k1: -0.28340811\nCamera1.k2: 0.07395907\nCamera1.p1: 0.00019359\n"
            "Camera1.p2: 1.76187114e-05\nCamera2.fx: 457.587\nCamera2.fy: 456.134\nCamera2.cx: 379.999\n"
            "Camera2.cy: 255.238\nCamera.width: 752\nCamera.height: 480\nORBextractor.nFeatures: 1200\n")
    path = _write(tmp_path, "orb3.yaml", orb3)
    with pytest.raises(CameraFileError, match="holds 2 cameras: #Camera1, #Camera2"):
        read_camera_file(path)
    one = load_camera(f"{path}#1")
    assert (one.width, one.height, one.fx, one.cx) == (752, 480, 458.654, 367.215) and one.dist[3] == 1.76187114e-05
    two, notes = _warnings_of(f"{path}#2")  # no coefficients for Camera2: zero, with a warning
    assert two.model().fx == 457.587 and np.all(two.dist == 0) and "taken as zero" in notes[0]
    with pytest.raises(CameraFileError, match="'KannalaBrandt8' is not supported"):
        read_camera_file(f"{_write(tmp_path, 'kb.yaml', orb3.replace('PinHole', 'KannalaBrandt8'))}#1")


def test_left_right_mappings_and_ros_fisheye(tmp_path: Path) -> None:
    text = ("left:\n  camera_matrix: [[500, 0, 320], [0, 500, 240], [0, 0, 1]]\n  distortion_coefficients: [0.1, 0, 0, 0]\n"
            "right:\n  camera_matrix: [[501, 0, 321], [0, 501, 241], [0, 0, 1]]\n  D: [0.2, 0, 0, 0, 0]\n"
            "image_width: 640\nimage_height: 480\n")
    path = _write(tmp_path, "lr.yaml", text)
    assert load_camera(f"{path}#left").fx == 500 and load_camera(f"{path}#RIGHT").cx == 321
    ros = ("image_width: 800\nimage_height: 503\ncamera_matrix: {rows: 3, cols: 3, data: [290, 0, 400, 0, 289, 274, 0, "
           "0, 1]}\ndistortion_model: equidistant\ndistortion_coefficients: {rows: 1, cols: 4, data: [-0.03, -0.02, "
           "0.002, 0.001]}\n")
    with pytest.raises(CameraFileError, match="distortion_model 'equidistant' is not supported: fisheye"):
        read_camera_file(_write(tmp_path, "fish.yaml", ros))


def test_camera_matrix_without_distortion_loads_with_zero_and_a_warning(tmp_path: Path) -> None:
    path = _fs_write(tmp_path / "k_only.yml", {"image_width": 640, "image_height": 480, "camera_matrix": K})
    with pytest.warns(CameraFileWarning, match=r"k_only\.yml: no distortion coefficients .*taken as zero"):
        cam = load_camera(path)
    np.testing.assert_array_equal(cam.dist, np.zeros(5))
    seen: list[str] = []
    load_camera(path, on_warning=seen.append)
    assert len(seen) == 1


def test_a_file_without_a_camera_matrix_lists_its_keys(tmp_path: Path) -> None:
    path = _write(tmp_path, "odd.yaml", "focal_length_mm: 4.2\nsensor: imx219\nimage_width: 640\nimage_height: 480\n")
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: missing camera matrix (looked for camera_matrix, Camera_Matrix")
    assert msg.endswith("the file has keys focal_length_mm, sensor, image_width, image_height)")


# --------------------------------------------------------------------------- bounds

ROS = ("image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [520.5, 0, 319, 0, 521.25, "
       "241, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.105, "
       "-0.25, 1e-05, -2.5e-06, 0]\n")


@pytest.mark.parametrize("old, new, problem", [
    ("data: [520.5,", "data: [1e308,", "has fx = 1e+308 px, beyond 1e+06 px"),
    ("data: [520.5,", "data: [1e400,", "is inf, not a finite number"),
    ("data: [520.5,", "data: [.nan,", "is nan, not a finite number"),
    ("data: [520.5, 0,", "data: [520.5, 1e300,", "skew 1e+300 px"),
    ("319, 0, 521.25", "-319, 0, 521.25", "cx = -319 px, outside 0 to 65535 px"),
    ("319, 0, 521.25", "1319, 0, 521.25", "principal point (1319, 241) px lies outside the 640 x 480 px image"),
    ("image_width: 640", "image_width: 1e20", "'image_width' must be a positive whole number of pixels (1 to 65535)"),
    ("image_width: 640", "image_width: 70000", "(1 to 65535), got 70000"),
    ("image_width: 640", "image_width: 640.5", "got 640.5"),
    ("data: [0.105,", "data: [1e300,", "coefficient 1 of 'distortion_coefficients' is 1e+300, beyond +-10000"),
    ("cols: 5\n  data: [0.105, -0.25, 1e-05, -2.5e-06, 0]", "cols: 6\n  data: [0.1, 0, 0, 0, 0, 0]", "6 coefficients"),
    ("plumb_bob", "plumb_bob\nt_b_c_m: [0, 0, 1e9]", "1e+09 m from the centre of mass, beyond 10 m"),
    ("plumb_bob", "rational_polynomial", "rational_polynomial takes 8 or 12 or 14 coefficients, the file has 5"),
    ("plumb_bob", "omni", "'omni' is not supported"),
])
def test_values_out_of_range_are_refused_in_one_line(tmp_path: Path, old: str, new: str, problem: str) -> None:
    assert old in ROS
    path = _write(tmp_path, "cam.yaml", ROS.replace(old, new))
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and problem in msg and "\n" not in msg


def test_limits_are_stated_once() -> None:
    assert LIMITS.image_px == (1, 65535) and LIMITS.focal_px_max == 1e6 and LIMITS.file_bytes == 2 << 20


def test_hostile_files_are_refused_quickly(tmp_path: Path) -> None:
    bomb = "a: &a [1,1,1,1,1,1,1,1,1,1]\n" + "".join(
        f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdef", "bcdefg"))
    with pytest.raises(CameraFileError, match="more than 1000000 values"):
        load_camera(_write(tmp_path, "bomb.yaml", bomb))
    with pytest.raises(CameraFileError, match="not valid YAML"):
        load_camera(_write(tmp_path, "deep.yaml", "a: " + "[" * 5000 + "]" * 5000 + "\n"))
    with pytest.raises(CameraFileError, match="not valid OpenCV FileStorage data"):
        load_camera(_write(tmp_path, "deep.yml", "%YAML:1.0\na: " + "[" * 5000 + "]" * 5000 + "\n"))
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(LIMITS.file_bytes + 1)
    with pytest.raises(CameraFileError, match="more than the limit of 2.0 MiB; refused before reading"):
        load_camera(big)


def test_camera_refs() -> None:
    ref = parse_camera_ref("dir/cam.yml#cam1@640x480")
    assert (str(ref.path), ref.camera, ref.size) == ("dir/cam.yml", "cam1", (640, 480))
    assert parse_camera_ref("a.yaml@1280X720").size == (1280, 720)
    for bad, problem in (("a.yaml@640", "must be WIDTHxHEIGHT"), ("a.yaml@0x480", "positive whole number"),
                         ("a.yaml@99999999x1", "(1 to 65535)"), ("a.yaml#", "name the camera after '#'")):
        with pytest.raises(CameraFileError, match=problem.replace("(", r"\(").replace(")", r"\)")):
            parse_camera_ref(bad)


def test_a_file_whose_name_holds_hash_or_at_is_taken_whole(tmp_path: Path) -> None:
    path = save_opencv(sr305_camera(), tmp_path / "cam#1@2x.yaml")
    assert load_camera(path) == sr305_camera()
    assert load_mounting(f"{path}")[1][2] == 0.05


# --------------------------------------------------------------------------- through the commands

def _pad_frame(tmp_path: Path) -> tuple[Path, np.ndarray]:
    from onboard.flight.rotations import quat_from_euler
    from onboard.sim.camera import CLEAN, SimCamera
    from onboard.vision.pad import PadLayout

    cam = sr305_camera()
    sim = SimCamera(cam, PadLayout())
    q = quat_from_euler(math.radians(3.0), math.radians(-1.5), 0.4)
    pos = np.array([0.1, -0.2, -4.0 - cam.t_b_c_m[2]])
    img = sim.render(pos, q, degradation=CLEAN, rng=np.random.default_rng(3))
    cv2.imwrite(str(tmp_path / "pad.png"), img)
    return tmp_path / "pad.png", sim.pad_in_camera(pos, q)[0]


def _ftground(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`ftground ARGS`, the real command run in this process (a process start per call would cost seconds)."""
    from typer.testing import CliRunner

    from ftground.cli.main import app

    res = CliRunner().invoke(app, list(args), env={"COLUMNS": "200", "NO_COLOR": "1", "TERM": "dumb"})
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return subprocess.CompletedProcess(["ftground", *args], res.exit_code, res.stdout, res.stderr)


def test_vision_detect_takes_the_image_size_and_the_stereo_choice(tmp_path: Path) -> None:
    image, t_true = _pad_frame(tmp_path)
    K_sr305 = sr305_camera().K
    # intrinsic/distortion, no image size (as banne2266's calibration.xml): the image gives 1280 x 720
    nosize = _fs_write(tmp_path / "calibration.xml", {"intrinsic": K_sr305, "distortion": np.zeros((1, 5))})
    # a stereo file of the sample's kind (M1/D1, M2/D2), no size; camera 2 is the one that took the image
    stereo = _fs_write(tmp_path / "intrinsics.yml", {"M1": K_sr305 * [[0.5], [0.5], [1]], "D1": np.zeros((1, 5)),
                                                     "M2": K_sr305, "D2": np.zeros((1, 5))})
    k_only = _fs_write(tmp_path / "k_only.yml", {"K": K_sr305})
    for ref in (str(nosize), f"{stereo}#2", str(k_only)):
        p = _ftground("vision", "detect", str(image), "--camera", ref, "--json", cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        res = json.loads(p.stdout.strip().splitlines()[-1])["results"][0]
        assert res["found"] and not res["camera_scaled"]
        assert np.linalg.norm(np.array(res["t_cam_pad_m"]) - t_true) < 0.02
        assert ("taken as zero" in p.stderr) == (ref == str(k_only))
    p = _ftground("vision", "detect", str(image), "--camera", str(stereo), cwd=tmp_path)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "holds 2 cameras: #1 (M1/D1), #2 (M2/D2)" in lines[0]
    # camera 1 (half the focal length) is another camera: the pad comes out at half the distance
    p = _ftground("vision", "detect", str(image), "--camera", f"{stereo}#1", "--json", cwd=tmp_path)
    res = json.loads(p.stdout.strip().splitlines()[-1])["results"][0]
    assert res["t_cam_pad_m"][2] == pytest.approx(t_true[2] / 2, rel=0.05)


def test_onboard_commands_without_images_say_how_to_give_the_size(tmp_path: Path) -> None:
    nosize = _fs_write(tmp_path / "calibration.xml", {"intrinsic": K, "distortion": DIST})
    env = dict(os.environ, ONBOARD_STATE_DIR=str(tmp_path / "state"))
    p = subprocess.run([str(BIN / "onboard"), "sitl", "--camera-file", str(nosize), "--mavlink-port", "0",
                        "--gcs-port", "0"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert "no image size in the file" in lines[0] and f"{nosize}@640x480" in lines[0]


def test_frame_size_of_a_video_gives_the_camera_its_size(tmp_path: Path) -> None:
    """`onboard run --camera VIDEO --camera-file FILE-WITHOUT-SIZE`: the video's frames give the size."""
    from onboard.cli import _frame_size
    from onboard.sources import open_source

    video = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (320, 240))
    assert writer.isOpened()
    for i in range(3):
        writer.write(np.full((240, 320, 3), 40 * i, np.uint8))
    writer.release()
    source = open_source(str(video), lambda: 0.0)
    try:
        assert _frame_size(source, str(video)) == (320, 240)
    finally:
        source.close()
    nosize = _fs_write(tmp_path / "k.yml", {"K": np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]]),
                                            "D": np.zeros((1, 4))})
    cam = read_camera_file(nosize).model((320, 240))
    assert (cam.width, cam.height) == (320, 240)


def test_frame_size_of_a_frame_stream_is_its_first_frame(tmp_path: Path) -> None:
    """`onboard run --camera udp://...` with a camera file without a size: the stream's first frame gives it, and
    later frames of another size are refused as with a stated size."""
    import time

    from onboard.cli import _frame_size
    from onboard.sources.opencv import CameraSourceError
    from onboard.sources.stream import EncodedFrame, FrameStreamServer, FrameStreamSource

    ok, buf = cv2.imencode(".jpg", np.full((240, 320), 90, np.uint8))
    jpeg = buf.tobytes()
    server = FrameStreamServer(lambda: EncodedFrame(jpeg, 1.0, time.monotonic(), 320, 240), 30.0,
                               bind=("127.0.0.1", 0)).start()
    try:
        source = FrameStreamSource(*server.address, clock=time.monotonic)
        try:
            assert _frame_size(source, "udp://test", timeout_s=20.0) == (320, 240)
            assert source.size == (320, 240)
        finally:
            source.close()
    finally:
        server.stop()
    silent = FrameStreamSource("127.0.0.1", 9, clock=time.monotonic)  # the discard port: no frame comes
    try:
        with pytest.raises(CameraSourceError, match=r"no frame came in 0\.3 s .*--camera-file FILE@WIDTHxHEIGHT"):
            _frame_size(silent, "udp://127.0.0.1:9", timeout_s=0.3)
    finally:
        silent.close()


def test_onboard_run_refuses_a_poor_calibration_unless_accepted(tmp_path: Path) -> None:
    from onboard.vision.camera_files import save_opencv

    poor = save_opencv(sr305_camera(), tmp_path / "poor.yaml",
                       extra={"calibration_verdict": "poor", "rms_reprojection_error_px": 1.7})
    onboard = str(Path(sys.executable).parent / "onboard")
    base = [onboard, "run", "--sim", "--camera-file", str(poor), "--no-api", "--state-dir", str(tmp_path),
            "--log", str(tmp_path / "f.mcap"), "--duration-s", "0.5"]
    refused = subprocess.run(base, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    lines = [line for line in refused.stderr.splitlines() if line.strip()]
    assert refused.returncode == 2 and len(lines) == 1, refused.stderr
    assert lines[0] == (f"error: {poor}: the calibration in this file is marked POOR (RMS reprojection error "
                        "1.700 px): recalibrate (`ftground calibrate run`) or start with --accept-poor-calibration")
    assert not (tmp_path / "f.mcap").exists()
    accepted = subprocess.run(base + ["--accept-poor-calibration"], capture_output=True, text=True, timeout=120,
                              cwd=tmp_path)
    assert accepted.returncode == 0, accepted.stderr
    assert f"warning: {poor}: flying with a calibration marked POOR" in accepted.stderr
