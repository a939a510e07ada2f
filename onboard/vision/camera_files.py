"""Camera files: OpenCV FileStorage (YAML and XML), ROS ``camera_info``, Kalibr, EuRoC and others.

Units and frames (CONVENTIONS.md): the camera matrix ``K`` and the image size are
in pixels, distortion coefficients are OpenCV's (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4
[tx ty]]]]), dimensionless. ``R_b_c`` rotates vectors of the camera frame (OpenCV:
x right, y down, z along the optical axis) into the body frame (FRD), and
``t_b_c_m`` is the camera's position in the body frame, metres.

Writing
-------
:func:`save_opencv` writes OpenCV FileStorage YAML with :class:`cv2.FileStorage`
itself, so every OpenCV tool (C++ ``cv::FileStorage``, ``cv2.FileStorage``) reads it::

    %YAML 1.2                     <- OpenCV 5 writes "%YAML 1.2"; OpenCV 3/4 wrote
    ---                              "%YAML:1.0"; OpenCV >= 3 reads both
    # comment lines (FileStorage writes them after the header)
    image_width: 1280
    image_height: 720
    camera_name: "realsense_sr305_color"
    camera_matrix: !!opencv-matrix    (3 x 3, dt d)
    distortion_coefficients: !!opencv-matrix   (1 x N, dt d)
    R_b_c: !!opencv-matrix            (3 x 3, camera -> body FRD)
    t_b_c_m: !!opencv-matrix          (3 x 1, m, camera position in body FRD)
    ... optional extra nodes (rms_reprojection_error_px, per_view_errors_px, ...)

The node names are those of OpenCV's own calibration sample. Numbers are written
with 17 significant digits, so a file reads back bit for bit.

:func:`save_ros` writes the YAML of ROS ``camera_calibration`` /
``camera_calibration_parsers`` (``image_width``, ``image_height``, ``camera_name``,
``camera_matrix``, ``distortion_model``, ``distortion_coefficients``,
``rectification_matrix`` = identity, ``projection_matrix`` = [K | 0], each matrix a
mapping ``{rows, cols, data}``), followed by ``R_b_c`` and ``t_b_c_m`` in the same
matrix style (ROS readers ignore keys they do not know).

Reading
-------
:func:`read_camera_file` is the one loader (:func:`load_camera`, :func:`load_camera_with_extra`
and :func:`load_mounting` are built on it; every command, the runner and the dashboard use it).
A command names a camera file as ``FILE[#CAMERA][@WIDTHxHEIGHT]`` (:func:`parse_camera_ref`):
``#CAMERA`` picks one camera of a file of several, ``@WIDTHxHEIGHT`` gives the image size of a
file that states none. It reads

* OpenCV FileStorage YAML (``%YAML:1.0`` / ``%YAML 1.x``, ``!!opencv-matrix``) and XML
  (``<opencv_storage>``, ``type_id="opencv-matrix"``), parsed by ``cv2.FileStorage``: the files of
  OpenCV's calibration sample and app (``camera_matrix``, ``distortion_coefficients``,
  ``image_width``), its tutorial (``Camera_Matrix``, ``Distortion_Coefficients``, ``image_Width``),
  ``cameraMatrix`` / ``distCoeffs``, ``K`` / ``D``, ``intrinsic`` / ``distortion``, ``M`` / ...;
* ROS ``camera_info`` YAML as ROS 1 and ROS 2 ``camera_calibration_parsers`` write it, and
  ``sensor_msgs/CameraInfo`` dumps of ``rostopic echo`` (``K``, ``D``, ``width``) and
  ``ros2 topic echo`` (``k``, ``d``); the first YAML document of a dump is used;
* Kalibr camchains (``cam0: {camera_model, intrinsics: [fu, fv, pu, pv], distortion_model,
  distortion_coeffs, resolution}``), EuRoC ``sensor.yaml`` (``intrinsics``, ``resolution``,
  ``distortion_coefficients``), VINS-Fusion / camodocal (``projection_parameters: {fx, fy, cx,
  cy}``, ``distortion_parameters: {k1, k2, p1, p2}``), ORB-SLAM settings (``Camera.fx``,
  ``Camera1.fx``, ..., ``Camera.k1``);
* stereo and multi-camera files: OpenCV's ``M1``/``D1``, ``M2``/``D2`` (``#1``, ``#2``; also
  ``cameraMatrix1``, ``K_left``, ...), Kalibr's ``cam0``, ``cam1`` (``#cam0`` or ``#0``), mappings
  such as ``left:`` / ``right:`` (``#left``). A file of several cameras needs the choice; the
  refusal lists them.

Node names are matched ignoring letter case, ``_`` and ``-``. The camera matrix is a 3 x 3 matrix,
``[fx, fy, cx, cy]``, a ``{fx, fy, cx, cy}`` mapping or ``fx``/``fy``/``cx``/``cy`` nodes; matrices
may be OpenCV matrices, ``{rows, cols, data}`` mappings, flat lists (row-major) or lists of rows.
Image size: ``image_width``/``image_height``, ``width``/``height``, or ``image_size`` / ``resolution``
/ ``cameraResolution`` as ``[width, height]``. A file without one takes the size of the images
of the command (``ftground vision detect``, ``onboard run`` with a camera or a video), or
``@WIDTHxHEIGHT``.

A file with a camera matrix and no distortion coefficients loads with zero distortion and a
warning. A file without ``R_b_c`` / ``t_b_c_m`` (every file another tool wrote; a Kalibr
``T_cam_imu`` or EuRoC ``T_BS`` is relative to an IMU, not to this vehicle's body, and is kept
as an extra node) gets the default downward mounting: ``R_B_C_DOWN`` (image top toward the nose)
and a zero offset. A rotation that is orthonormal only to 1e-3 is snapped to the nearest
rotation; a worse one is refused. The ROS rectification and projection matrices are checked for
shape but not used: the model is the raw (distorted) monocular camera ``K``, ``D``.

Distortion models: OpenCV's pinhole model. ``plumb_bob`` / ``radtan`` / ``radial-tangential``
(4, 5 or 8 coefficients) and ``rational_polynomial`` (8, or OpenCV's 12 / 14) load; a file that
names none takes 4, 5, 8, 12 or 14. Fisheye (``equidistant``, ``fisheye``, Kannala-Brandt) and
other projections (``omni``, ``ds``, ``eucm``, MEI) are refused with the reason: the pad
detector's pose (``cv2.solvePnP``) and the simulated camera use the pinhole model, which would
read fisheye coefficients as other terms. An empty ``D`` means no distortion.

A truncated file (one that breaks inside its last top-level node) is read up to that node, with
a warning, when that node is not one the camera needs; otherwise it is refused. Every value is
checked against :data:`LIMITS` (the one place for the ranges: image size 1 to 65535 px, focal
lengths up to 1e6 px, the principal point inside the image, distortion coefficients within
+-1e4, the mounting offset within 10 m, files up to 2 MiB). Every problem is a
:class:`CameraFileError` of one line naming the file and what is missing or wrong (a missing
camera matrix lists the keys the file has); no OpenCV or YAML traceback reaches the caller.

The shipped default, ``onboard/params/camera_sr305.yaml``, is written by
``python -m onboard.vision.camera_files`` (``save_opencv(sr305_camera(), ...)``).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.parsers import expat

import cv2
import numpy as np
import yaml

from onboard.files import InputFileError, read_input_bytes, write_atomic
from onboard.params import PARAMS_DIR
from onboard.vision.camera import R_B_C_DOWN, CameraModel, sr305_camera

__all__ = [
    "LIMITS",
    "CameraFile",
    "CameraFileError",
    "CameraFileWarning",
    "CameraLimits",
    "CameraRef",
    "default_camera_path",
    "load_camera",
    "load_camera_with_extra",
    "load_mounting",
    "parse_camera_ref",
    "read_camera_file",
    "save_opencv",
    "save_ros",
]


class CameraFileError(ValueError):
    """A camera file is missing, unreadable, or lacks or misstates a value; the message names the file."""


def default_camera_path() -> Path:
    """The shipped camera file of the paper's camera (Intel RealSense SR305 colour, 1280 x 720)."""
    return PARAMS_DIR / "camera_sr305.yaml"


#: node names save_opencv itself writes; extra nodes must not reuse them
_WRITTEN_KEYS = frozenset(("image_width", "image_height", "camera_name", "camera_matrix",
                           "distortion_coefficients", "R_b_c", "t_b_c_m"))
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_PLAIN_STR_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-./]*$")
_YAML_WORDS = frozenset(("y", "n", "yes", "no", "on", "off", "true", "false", "null", "none"))
_ROT_SNAP_TOL = 1e-3

_DEFAULT_COMMENT = (
    "Camera intrinsics (px) and mounting; frames and units: CONVENTIONS.md.\n"
    "camera frame: OpenCV (x right, y down, z along the optical axis);\n"
    "R_b_c rotates camera vectors into the body frame (FRD); t_b_c_m: camera position in FRD, m.\n"
    "distortion_coefficients: OpenCV order k1 k2 p1 p2 [k3 ...].\n"
    "Written by onboard.vision.camera_files.save_opencv; read by any cv::FileStorage.")


# --------------------------------------------------------------------------- writing

def save_opencv(camera: CameraModel, path: str | os.PathLike, extra: Mapping[str, Any] | None = None,
                comment: str | None = None) -> Path:
    """Write ``camera`` as OpenCV FileStorage YAML (see the module docstring for the nodes).

    ``extra``: further nodes, e.g. the quality figures of a calibration
    (``rms_reprojection_error_px``, ``per_view_errors_px``, ``std_intrinsics``,
    ``views_used``, ``coverage``, ``calibration_time``). A value may be an int, float,
    bool (written as 0 / 1: FileStorage has no booleans), str, ``datetime`` (ISO 8601
    text), a numeric array or list (an OpenCV matrix; a 1-D one is written 1 x N and
    reads back as a 1 x N array), a list of str, or a mapping of these. Keys start with
    a letter or ``_`` and hold letters, digits, ``_`` and ``-``. (OpenCV 5 writes the
    strings ``true`` / ``false`` unquoted and reads them back as 1 / 0.)

    ``comment``: the comment lines at the top of the file (after the ``%YAML`` header,
    where FileStorage puts comments); the default says what the nodes mean.

    Returns the path written. Raises ``ValueError`` / ``TypeError`` for an extra node
    FileStorage cannot hold, :class:`CameraFileError` when the file cannot be written.
    """
    path = Path(path)
    extra = dict(extra or {})
    _check_extra(extra, reserved=_WRITTEN_KEYS)
    fs = cv2.FileStorage("", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML)
    text = _DEFAULT_COMMENT if comment is None else comment
    if text:
        fs.writeComment(text)
    fs.write("image_width", int(camera.width))
    fs.write("image_height", int(camera.height))
    fs.write("camera_name", str(camera.name))
    fs.write("camera_matrix", np.asarray(camera.K, dtype=np.float64).reshape(3, 3))
    fs.write("distortion_coefficients", np.asarray(camera.dist, dtype=np.float64).reshape(1, -1))
    fs.write("R_b_c", np.asarray(camera.R_b_c, dtype=np.float64).reshape(3, 3))
    fs.write("t_b_c_m", np.asarray(camera.t_b_c_m, dtype=np.float64).reshape(3, 1))
    for key, value in extra.items():
        _fs_write(fs, key, value)
    _write_text(path, fs.releaseAndGetString())
    return path


def save_ros(camera: CameraModel, path: str | os.PathLike, extra: Mapping[str, Any] | None = None) -> Path:
    """Write ``camera`` as ROS ``camera_info`` YAML, the format of ``camera_calibration_parsers``.

    ``distortion_model`` is ``plumb_bob`` for 5 coefficients (4 are padded with k3 = 0,
    which is the same lens) and ``rational_polynomial`` for 8; ROS has no name for
    OpenCV's 12- and 14-coefficient models, so those raise ``ValueError`` (use
    :func:`save_opencv`). ``rectification_matrix`` is the identity and
    ``projection_matrix`` is [K | 0] (a monocular camera). Our mounting follows as
    ``R_b_c`` and ``t_b_c_m`` matrices; ``extra`` nodes (same kinds as for
    :func:`save_opencv`) after it. Returns the path written.
    """
    path = Path(path)
    extra = dict(extra or {})
    _check_extra(extra, reserved=_WRITTEN_KEYS | _ROS_KEYS | {"distortion_model"})
    dist = np.asarray(camera.dist, dtype=np.float64).reshape(-1)
    if dist.size == 4:
        dist = np.append(dist, 0.0)
    if dist.size == 5:
        model = "plumb_bob"
    elif dist.size == 8:
        model = "rational_polynomial"
    else:
        raise ValueError(f"ROS camera_info has no distortion model for {dist.size} coefficients "
                         "(plumb_bob: 5, rational_polynomial: 8); write an OpenCV file instead")
    K = np.asarray(camera.K, dtype=np.float64).reshape(3, 3)
    lines = [
        f"image_width: {int(camera.width)}",
        f"image_height: {int(camera.height)}",
        f"camera_name: {_yaml_str(str(camera.name))}",
        *_ros_matrix("camera_matrix", K),
        f"distortion_model: {model}",
        *_ros_matrix("distortion_coefficients", dist.reshape(1, -1)),
        *_ros_matrix("rectification_matrix", np.eye(3)),
        *_ros_matrix("projection_matrix", np.hstack([K, np.zeros((3, 1))])),
        "# mounting on the vehicle (not part of ROS camera_info; ROS readers ignore these keys):",
        "# R_b_c rotates camera vectors (OpenCV frame) into body FRD; t_b_c_m: camera position in FRD, m",
        *_ros_matrix("R_b_c", np.asarray(camera.R_b_c, dtype=np.float64).reshape(3, 3)),
        *_ros_matrix("t_b_c_m", np.asarray(camera.t_b_c_m, dtype=np.float64).reshape(3, 1)),
    ]
    for key, value in extra.items():
        lines += _ros_value(key, value, "")
    _write_text(path, "\n".join(lines) + "\n")
    return path


def _write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`onboard.files.write_atomic`): a reader never sees half a file."""
    try:
        write_atomic(path, text)
    except InputFileError as exc:
        raise CameraFileError(str(exc)) from None


def _check_extra(extra: Mapping[str, Any], reserved: frozenset[str] | set[str], where: str = "") -> None:
    for key, value in extra.items():
        if not isinstance(key, str) or not _KEY_RE.match(key):
            raise ValueError(f"extra node name {where}{key!r}: must start with a letter or '_' and hold "
                             "only letters, digits, '_' and '-'")
        if key in reserved:
            raise ValueError(f"extra node {key!r} would overwrite a node of the camera file")
        if isinstance(value, Mapping):
            _check_extra(value, reserved=frozenset(), where=f"{where}{key}.")
        else:
            _classify(value, f"{where}{key}")


def _classify(value: Any, key: str) -> tuple[str, Any]:
    """('int' | 'float' | 'str' | 'strs' | 'matrix', normalised value) of an extra node value."""
    if isinstance(value, (bool, np.bool_)):
        return "int", int(value)
    if isinstance(value, (int, np.integer)):
        value = int(value)
        return ("int", value) if -2**31 <= value < 2**31 else ("float", float(value))
    if isinstance(value, (float, np.floating)):
        return "float", float(value)
    if isinstance(value, str):
        return "str", value
    if isinstance(value, (_dt.datetime, _dt.date)):
        return "str", value.isoformat()
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return "strs", list(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        try:
            arr = np.asarray(value)
        except ValueError:
            arr = np.asarray([], dtype=object)
        if arr.dtype.kind in "biu":
            big = arr.size and (arr.min() < -2**31 or arr.max() >= 2**31)
            arr = arr.astype(np.float64 if big else np.int32)
        elif arr.dtype.kind == "f" or (arr.size == 0 and arr.dtype.kind != "O"):
            arr = arr.astype(np.float64)
        else:
            raise TypeError(f"extra node {key!r}: a list must hold only numbers (a matrix) or only strings")
        if arr.ndim > 2:
            raise TypeError(f"extra node {key!r}: matrices have at most 2 dimensions, got shape {arr.shape}")
        return "matrix", arr.reshape(1, -1) if arr.ndim < 2 else arr
    raise TypeError(f"extra node {key!r}: {type(value).__name__} cannot be written "
                    "(int, float, bool, str, datetime, numeric array, list of str, or a mapping of these)")


def _fs_write(fs: cv2.FileStorage, key: str, value: Any) -> None:
    if isinstance(value, Mapping):
        fs.startWriteStruct(key, cv2.FileNode_MAP)
        for k, v in value.items():
            _fs_write(fs, k, v)
        fs.endWriteStruct()
        return
    kind, v = _classify(value, key)
    if kind == "strs":
        fs.startWriteStruct(key, cv2.FileNode_SEQ)
        for s in v:
            fs.write("", s)
        fs.endWriteStruct()
    else:
        fs.write(key, v)


def _yaml_float(x: float) -> str:
    """Shortest exact text of ``x`` that YAML 1.1 readers (PyYAML, ROS's Python tools) take as a float."""
    x = float(x)
    if math.isnan(x):
        return ".nan"
    if math.isinf(x):
        return ".inf" if x > 0 else "-.inf"
    text = repr(x)
    if "e" in text:
        mant, exp = text.split("e")
        if "." not in mant:
            mant += ".0"
        if exp[0] not in "+-":
            exp = "+" + exp
        text = f"{mant}e{exp}"
    return text


def _yaml_str(s: str) -> str:
    if _PLAIN_STR_RE.match(s) and s.lower() not in _YAML_WORDS:
        return s
    return json.dumps(s)  # a JSON string is a valid YAML double-quoted scalar


def _ros_matrix(key: str, m: np.ndarray, indent: str = "") -> list[str]:
    fmt = (lambda v: str(int(v))) if m.dtype.kind in "iu" else _yaml_float
    return [f"{indent}{key}:", f"{indent}  rows: {m.shape[0]}", f"{indent}  cols: {m.shape[1]}",
            f"{indent}  data: [{', '.join(fmt(v) for v in m.reshape(-1))}]"]


def _ros_value(key: str, value: Any, indent: str) -> list[str]:
    if isinstance(value, Mapping):
        lines = [f"{indent}{key}:"]
        for k, v in value.items():
            lines += _ros_value(k, v, indent + "  ")
        return lines
    kind, v = _classify(value, key)
    if kind == "matrix":
        return _ros_matrix(key, v, indent)
    if kind == "strs":
        return [f"{indent}{key}: [{', '.join(json.dumps(s) for s in v)}]"]
    if kind == "str":
        return [f"{indent}{key}: {json.dumps(v)}"]
    return [f"{indent}{key}: {v if kind == 'int' else _yaml_float(v)}"]


# --------------------------------------------------------------------------- limits (the one place)

@dataclass(frozen=True)
class CameraLimits:
    """The ranges every value of a camera file (and every size given with one) is checked against.

    They are wide enough for any real camera and narrow enough that nothing downstream overflows
    or allocates without bound (an image of 1e20 px, a focal length of 1e308 px).
    """

    file_bytes: int = 2 << 20  # a camera file is a few kB; one with 50 000 numbers is far beyond any real one
    image_px: tuple[int, int] = (1, 65535)  # image width and height, px (JPEG's limit)
    focal_px_max: float = 1e6  # fx, fy in (0, 1e6] px
    skew_px_max: float = 1e6  # |K[0, 1]|
    # the principal point lies in the image: 0 <= cx <= width, 0 <= cy <= height (px)
    distortion_max: float = 1e4  # |each distortion coefficient|
    mount_m_max: float = 10.0  # |each component of t_b_c_m|, m
    name_chars: int = 256  # camera_name
    nodes: int = 1_000_000  # values in the whole file


LIMITS = CameraLimits()


# --------------------------------------------------------------------------- names

def _norm(key: Any) -> str:
    """A key as the loader matches it: case, '_', '-' and blanks ignored (Camera_Matrix = cameraMatrix)."""
    return re.sub(r"[\s_\-]+", "", str(key)).lower()


def _names(text: str) -> frozenset[str]:
    return frozenset(_norm(k) for k in text.split())


#: the node names of each field (matched with :func:`_norm`), as OpenCV's samples and calibration app,
#: ROS, Kalibr, EuRoC, VINS-Fusion/camodocal and ORB-SLAM write them, with the common aliases
_K_NAMES = _names("camera_matrix K intrinsic intrinsics intrinsic_matrix camera_intrinsics M mtx cam_matrix "
                  "projection_parameters")
_D_NAMES = _names("distortion_coefficients distortion_coefficient distortion_coeffs distortion_coeff dist_coeffs "
                  "dist_coeff dist_coefs dist_coef distortion dist D distortion_parameters distortion_params")
_W_NAMES = _names("image_width width img_width")
_H_NAMES = _names("image_height height img_height")
_SIZE_NAMES = _names("image_size img_size resolution image_resolution camera_resolution")  # [width, height]
_DMODEL_NAMES = _names("distortion_model distortion_type")
_PMODEL_NAMES = _names("camera_model model_type camera_type projection_model type")
_NAME_NAMES = _names("camera_name")
_R_NAMES, _T_NAMES = _names("R_b_c"), _names("t_b_c_m")
_K_SCALARS = ("fx", "fy", "cx", "cy")
#: OpenCV's order of the distortion coefficients
_D_SCALARS = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty")
_D_SIZES = (0, 4, 5, 8, 12, 14)
_SHOWN_K = ("camera_matrix", "Camera_Matrix", "cameraMatrix", "K", "intrinsic(s)", "M", "fx fy cx cy")
_SHOWN_D = ("distortion_coefficients", "Distortion_Coefficients", "distCoeffs", "D", "distortion",
            "distortion_coeffs", "k1 k2 p1 p2")
_SHOWN_SIZE = ("image_width and image_height", "width and height", "image_size or resolution [width, height]")
#: fields of ROS camera_info files and messages that are not part of the model
_ROS_KEYS = frozenset(("rectification_matrix", "projection_matrix", "R", "P", "r", "p",
                       "header", "binning_x", "binning_y", "roi"))
_FIELD_NAMES = (_K_NAMES | _D_NAMES | _W_NAMES | _H_NAMES | _SIZE_NAMES | _DMODEL_NAMES | _PMODEL_NAMES
                | _NAME_NAMES | _R_NAMES | _T_NAMES | frozenset(_K_SCALARS) | frozenset(_D_SCALARS))
_CAMERA_NAME_RE = re.compile(r"(?:cam|camera)?(\d+)|left|right|camera")

#: distortion models by the names files use (matched with _norm): the coefficient counts each takes
_PINHOLE_DISTORTION = {"plumbbob": (4, 5, 8), "radtan": (4, 5, 8), "radialtangential": (4, 5, 8),
                       "brown": (4, 5, 8), "brownconrady": (4, 5, 8), "opencv": _D_SIZES,
                       "rationalpolynomial": (8, 12, 14), "none": (0, 4, 5, 8, 12, 14)}
_FISHEYE = frozenset(("equidistant", "fisheye", "kannalabrandt", "kannalabrandt4", "kannalabrandt8", "kb4", "kb8",
                      "opencvfisheye", "equi"))
_PINHOLE_PROJECTION = frozenset(("pinhole", "pinholecamera", "perspective", "rectified"))
_FISHEYE_REASON = ("the pad detector's pose (cv2.solvePnP) and the simulated camera use OpenCV's pinhole "
                   "distortion model, which would read the fisheye coefficients as other terms and misplace the pad; "
                   "calibrate the camera with `ftground calibrate run --dist-coeffs 8` (OpenCV's rational model, "
                   "for wide-angle lenses)")


# --------------------------------------------------------------------------- what a command names

_REF_SIZE_RE = re.compile(r"@(\d{1,12})[xX](\d{1,12})$")
_REF_CAMERA_RE = re.compile(r"#([A-Za-z0-9_.\-]{1,64})$")

@dataclass(frozen=True)
class CameraRef:
    """A camera file as a command names it: ``FILE[#CAMERA][@WIDTHxHEIGHT]`` (:func:`parse_camera_ref`)."""

    path: Path
    camera: str | None = None
    size: tuple[int, int] | None = None

    def __str__(self) -> str:
        return (str(self.path) + (f"#{self.camera}" if self.camera else "")
                + (f"@{self.size[0]}x{self.size[1]}" if self.size else ""))


def parse_camera_ref(ref: str | os.PathLike | CameraRef) -> CameraRef:
    """``FILE``, ``FILE#CAMERA``, ``FILE@WIDTHxHEIGHT`` or ``FILE#CAMERA@WIDTHxHEIGHT``; a file whose name
    itself holds ``#`` or ``@`` is taken whole. Raises :class:`CameraFileError` for a malformed size."""
    if isinstance(ref, CameraRef):
        return ref
    text = os.fspath(ref)
    if os.path.exists(text):
        return CameraRef(Path(text))
    rest, camera, size = text, None, None
    m = _REF_SIZE_RE.search(rest)
    if m:
        rest = rest[:m.start()]
        size = (int(m.group(1)), int(m.group(2)))
    elif "@" in os.path.basename(rest):
        base = rest.rsplit("@", 1)[0]
        raise CameraFileError(f"{text}: the image size after '@' must be WIDTHxHEIGHT in px, e.g. {base}@640x480")
    m = _REF_CAMERA_RE.search(rest)
    if m:
        rest = rest[:m.start()]
        camera = m.group(1)
    elif rest.endswith("#"):
        raise CameraFileError(f"{text}: name the camera after '#', e.g. {rest}1 or {rest}cam0")
    path = Path(rest)
    if size is not None:
        size = (_check_px(path, "@WIDTHxHEIGHT", size[0]), _check_px(path, "@WIDTHxHEIGHT", size[1]))
    return CameraRef(path, camera, size)


# --------------------------------------------------------------------------- the loaded file

@dataclass(frozen=True, eq=False)
class CameraFile:
    """One camera of a camera file, checked; the image size may be missing (:meth:`model` takes it then).

    ``camera``: the camera's name in a file of several (``"1"`` for M1/D1, ``"cam0"``, ``"left"``), else None.
    ``warnings``: what the loader assumed (no distortion given: zero; a truncated file read up to its end).
    ``keys``: the file's top-level node names, for messages.
    """

    path: Path
    camera: str | None
    K: np.ndarray
    dist: np.ndarray
    R_b_c: np.ndarray
    t_b_c_m: np.ndarray
    name: str
    size: tuple[int, int] | None
    extra: dict[str, Any]
    warnings: tuple[str, ...]
    keys: tuple[str, ...]

    def model(self, image_size: tuple[int, int] | None = None) -> CameraModel:
        """The camera model. ``image_size`` (width, height) px: the size of the images it is used on, needed when
        the file states none; a file that states one must agree (scale with :meth:`CameraModel.scaled` instead)."""
        where = f"{self.path}" + (f"#{self.camera}" if self.camera else "")
        size = self.size
        if image_size is not None:
            asked = (_check_px(self.path, "image size", image_size[0]), _check_px(self.path, "image size",
                                                                                  image_size[1]))
            if size is not None and size != asked:
                raise CameraFileError(f"{self.path}: the file is for {size[0]} x {size[1]} px, not the "
                                      f"{asked[0]} x {asked[1]} px asked for")
            size = asked
        if size is None:
            raise CameraFileError(
                f"{self.path}: no image size in the file (looked for {'; '.join(_SHOWN_SIZE)}; it has "
                f"{_key_list(self.keys)}): give it after the file name, e.g. {where}@640x480, or add image_width "
                "and image_height to the file (commands that read images take their size)")
        cx, cy = self.K[0, 2], self.K[1, 2]
        if not (0.0 <= cx <= size[0] and 0.0 <= cy <= size[1]):
            raise CameraFileError(f"{self.path}: the principal point ({cx:g}, {cy:g}) px lies outside the "
                                  f"{size[0]} x {size[1]} px image: the camera matrix is for another image size")
        try:
            return CameraModel(size[0], size[1], self.K, self.dist, self.R_b_c, self.t_b_c_m, self.name)
        except ValueError as exc:
            raise CameraFileError(f"{self.path}: {exc}") from None


# --------------------------------------------------------------------------- reading

def load_camera(path: str | os.PathLike | CameraRef, *, image_size: tuple[int, int] | None = None,
                on_warning: Callable[[str], None] | None = None) -> CameraModel:
    """The camera of a camera file (formats: the module docstring); ``path`` may be ``FILE[#CAMERA][@WxH]``.

    A file without ``R_b_c`` / ``t_b_c_m`` gets the default downward mounting
    (``R_B_C_DOWN``: camera looking down, image top toward the nose; zero offset from
    the centre of mass). A file without ``camera_name`` is named ``"camera"``.

    ``image_size``: (width, height) in px of the images, for files that do not state it; a file that
    does state it must agree. ``on_warning``: called with each warning (default: :func:`warnings.warn`
    with :class:`CameraFileWarning`). Raises :class:`CameraFileError`.
    """
    return load_camera_with_extra(path, image_size=image_size, on_warning=on_warning)[0]


def load_camera_with_extra(path: str | os.PathLike | CameraRef, *, image_size: tuple[int, int] | None = None,
                           on_warning: Callable[[str], None] | None = None) -> tuple[CameraModel, dict[str, Any]]:
    """:func:`load_camera`, and the file's other nodes (e.g. the calibration's quality figures).

    Extra values come back as int, float, str, lists, dicts and numpy arrays (an OpenCV
    matrix or a ``{rows, cols, data}`` mapping becomes a rows x cols array). For ROS
    files the camera_info fields that the model does not use (rectification and
    projection matrices, header, binning, roi) are left out.
    """
    cam = read_camera_file(path, on_warning=on_warning)
    return cam.model(image_size), cam.extra


def load_mounting(path: str | os.PathLike | CameraRef) -> tuple[np.ndarray, np.ndarray]:
    """``(R_b_c, t_b_c_m)`` of a camera file: its mounting on the vehicle; no image size needed."""
    cam = read_camera_file(path, on_warning=lambda _msg: None)
    return cam.R_b_c, cam.t_b_c_m


class CameraFileWarning(UserWarning):
    """Something a camera file left out that the loader assumed (zero distortion, a truncated tail)."""


def read_camera_file(ref: str | os.PathLike | CameraRef,
                     on_warning: Callable[[str], None] | None = None) -> CameraFile:
    """The one loader: read, choose the camera, check every value; every entry point goes through here.

    ``ref``: ``FILE[#CAMERA][@WIDTHxHEIGHT]`` (:func:`parse_camera_ref`). ``on_warning`` is called with
    each warning (default: :func:`warnings.warn`); they are also in :attr:`CameraFile.warnings`.
    Raises :class:`CameraFileError` with one line naming the file and what is wrong.
    """
    ref = parse_camera_ref(ref)
    path = ref.path
    text = _read_text(path)
    data, ros, cut = _parse(path, text)
    _count_nodes(path, data)
    keys = tuple(str(k) for k in data)
    cams = _find_cameras(data)
    what = "" if cut is None else f"the file ends early (truncated?) inside '{cut[0]}' at line {cut[1]}"
    if cut is not None and not cams:
        raise CameraFileError(f"{path}: {what}, before any camera matrix")
    cam = _select(path, cams, ref.camera, keys)
    notes: list[str] = []
    if cut is not None:
        if _needed(cut[0], cam, ref.camera is not None):
            raise CameraFileError(f"{path}: {what}, which the camera needs")
        notes.append(f"{path}: {what}; read what comes before it")
    K, dist, size, R, t, name, used = _interpret(path, cam, notes, several=len(cams) > 1)
    if ros and cam.name is None:  # shapes of the fields the model does not use, as ROS's own readers need them
        for key, shape in (("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4)),
                           ("R", (3, 3)), ("P", (3, 4)), ("r", (3, 3)), ("p", (3, 4))):
            if key in data and not (len(key) == 1 and data[key] in ([], None)):  # a message may leave R, P empty
                _fixed(path, key, data[key], shape)
    skip = set(used) | (set(_ROS_KEYS) if ros else set())
    extra = {str(k): _extra_value(path, str(k), v) for k, _n, v in cam.own if k not in skip}
    if ref.size is not None:
        if size is not None and size != ref.size:
            raise CameraFileError(f"{path}: the file is for {size[0]} x {size[1]} px, not the "
                                  f"{ref.size[0]} x {ref.size[1]} px given after its name")
        size = ref.size
    result = CameraFile(path, cam.name, K, dist, R, t, name, size, extra, tuple(notes), keys)
    if size is not None:
        result.model()  # the principal point against the size, now
    for note in notes:
        if on_warning is None:
            warnings.warn(note, CameraFileWarning, stacklevel=3)
        else:
            on_warning(note)
    return result


def _key_list(keys: tuple[str, ...] | list[str], limit: int = 24) -> str:
    if not keys:
        return "no keys"
    shown = ", ".join(str(k) for k in keys[:limit])
    more = f" and {len(keys) - limit} more" if len(keys) > limit else ""
    return f"keys {shown}{more}"


def _read_text(path: Path) -> str:
    if not path.exists() and not path.is_symlink():
        raise CameraFileError(f"{path}: no such camera file")
    try:  # the one rule for operators' files: regular files only, bounded, refused before reading
        raw = read_input_bytes(path, LIMITS.file_bytes, "camera file")
    except InputFileError as exc:
        raise CameraFileError(str(exc)) from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):  # UTF-16 with its byte order mark (Windows "Unicode")
        try:
            raw = raw.decode("utf-16").encode("utf-8")
        except UnicodeDecodeError:
            raise CameraFileError(f"{path}: not a camera file (broken UTF-16 text)") from None
    if b"\x00" in raw:
        raise CameraFileError(f"{path}: not a camera file (binary data, not text)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # a legacy 8-bit text (a date in the local code page): numbers are ASCII
    if not text.strip():
        raise CameraFileError(f"{path}: empty file, not a camera file")
    return text


_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when present: 10 x faster


class _Loader(_BaseLoader):  # type: ignore[misc, valid-type]
    """PyYAML's safe loader, plus OpenCV's matrix tags and YAML 1.2 floats such as ``1e-05``."""


def _construct_opencv(loader: yaml.SafeLoader, node: yaml.Node) -> Any:
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", _construct_opencv)
_Loader.add_constructor("tag:yaml.org,2002:opencv-nd-matrix", _construct_opencv)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$"),
                              list("-+0123456789."))


class _ParseError(Exception):
    def __init__(self, message: str, line: int | None):
        super().__init__(message)
        self.line = line


def _parse(path: Path, text: str) -> tuple[dict, bool, tuple[str, int] | None]:
    """(top-level mapping, whether it is ROS-style YAML, (node, line) a truncated file ends inside, or None)."""
    head = text.lstrip(" \t\r\n")[:64]
    if head.startswith(("<?xml", "<opencv_storage")):
        data, cut = _recovering(path, text, _filestorage, "not valid OpenCV FileStorage XML", xml=True)
        return data, _looks_ros(data), cut
    if head.startswith("%YAML"):
        try:
            data, cut = _recovering(path, text, _filestorage, "not valid OpenCV FileStorage data")
            return data, _looks_ros(data), cut
        except CameraFileError as fs_error:
            if not re.match(r"%YAML 1\.\d", head):
                raise
            try:  # a plain YAML 1.x file with a standard directive: PyYAML may read what OpenCV does not
                data, cut = _recovering(path, text, _yaml_doc, "not valid YAML")
            except CameraFileError:
                raise fs_error from None
            return data, True, cut
    data, cut = _recovering(path, text, _yaml_doc, "not valid YAML")
    return data, True, cut


def _looks_ros(data: dict) -> bool:
    return any(k in data for k in ("distortion_model", "rectification_matrix", "projection_matrix"))


_TOP_KEY_RE = re.compile(r"""^(?:"([^"\n]+)"|'([^'\n]+)'|([A-Za-z_][^:#\n]*?))\s*:(?:\s|$)""")


def _recovering(path: Path, text: str, parse: Callable[[str], Any], what: str,
                xml: bool = False) -> tuple[dict, tuple[str, int] | None]:
    """``parse(text)``, and for a truncated file (one that breaks inside its last top-level node) the nodes
    before that node, and its name and line. FileStorage reads some truncated files without an error (it
    drops or keeps half of the last node), so the end of the file is checked on its own."""
    if xml:
        head = _xml_truncated(text)
        if head is not None:
            try:
                return _mapping(path, parse(head[0]), parse, empty_ok=True), (head[1], head[2])
            except _ParseError:
                pass  # read whole below, for FileStorage's own message
    lines = text.splitlines()
    tops = [(i + 1, m.group(1) or m.group(2) or m.group(3)) for i, line in enumerate(lines)
            if (m := _TOP_KEY_RE.match(line))]

    def without_last() -> tuple[Any, tuple[str, int]] | None:
        if len(tops) < 2:
            return None
        line_no, key = tops[-1]
        try:
            return parse("\n".join(lines[:line_no - 1]) + "\n"), (key, line_no)
        except _ParseError:
            return None

    try:
        data = parse(text)
    except _ParseError as exc:
        recovered = None
        if exc.line is not None and not xml and tops and tops[-1][0] <= exc.line:  # broken in the last node
            recovered = without_last()
        if recovered is None:
            at = f" at line {exc.line}" if exc.line is not None else ""
            raise CameraFileError(f"{path}: {what} ({exc}{at})") from None
        return _mapping(path, recovered[0], parse, empty_ok=True), recovered[1]
    if parse is _filestorage and not xml and tops and _yaml_tail_cut(lines[tops[-1][0] - 1:]):
        recovered = without_last()
        if recovered is not None:
            return _mapping(path, recovered[0], parse, empty_ok=True), recovered[1]
    return _mapping(path, data, parse), None


def _yaml_tail_cut(tail: list[str]) -> bool:
    """Whether the last top-level node of a FileStorage YAML file breaks off at the end of the file."""
    try:
        _yaml_doc("\n".join(tail) + "\n")
    except _ParseError as exc:
        return "end" in str(exc) or (exc.line is not None and exc.line >= len(tail))
    return False


def _mapping(path: Path, data: Any, parse: Callable[[str], Any], empty_ok: bool = False) -> dict:
    if empty_ok and data is None:
        return {}
    if data is None:
        raise CameraFileError(f"{path}: no YAML content (only comments), not a camera file" if parse is _yaml_doc
                              else f"{path}: no nodes after the header, not a camera file")
    if not isinstance(data, dict):
        raise CameraFileError(f"{path}: not a camera file (a mapping of named camera fields expected, "
                              f"found {type(data).__name__})")
    if not data and not empty_ok:
        raise CameraFileError(f"{path}: no nodes after the header, not a camera file")
    return data


def _yaml_doc(text: str) -> Any:
    try:
        for doc in yaml.load_all(text, Loader=_Loader):
            if doc is not None:
                return doc  # the first document (a `topic echo` dump holds many)
        return None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise _ParseError(problem, mark.line + 1 if mark is not None else None) from None
    except RecursionError:
        raise _ParseError("nested too deeply", None) from None


def _filestorage(text: str) -> Any:
    fs = cv2.FileStorage()
    try:
        fs.open(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:
        err = exc.__cause__ if isinstance(exc, SystemError) and exc.__cause__ else exc
        msg = str(err)
        m = re.search(r"\((\d+)\):\s*([^'\n]+)", msg)
        if m:
            raise _ParseError(m.group(2).strip(), int(m.group(1))) from None
        raise _ParseError((msg.strip().splitlines() or ["unreadable"])[-1], None) from None
    if not fs.isOpened():
        raise _ParseError("OpenCV FileStorage could not open it", None)
    try:
        root = fs.root()
        if root.empty() or root.isNone():
            return None
        if not root.isMap():
            return []
        return _fs_node(root)
    finally:
        fs.release()



def _xml_truncated(text: str) -> tuple[str, str, int] | None:
    """A truncated XML file (it breaks off at its end): (the file up to its last complete top-level node, closed
    again; the node it ends inside; that node's line). None for a complete file, or one malformed before its end
    (FileStorage's own message says what is wrong there)."""
    raw = text.encode("utf-8")
    parser = expat.ParserCreate("UTF-8")
    state: dict[str, Any] = {"depth": 0, "end": None, "open": None, "line": None, "root": None}

    def start(name, _attrs):
        state["depth"] += 1
        if state["depth"] == 1:
            state["root"] = name
        elif state["depth"] == 2:
            state["open"], state["line"] = name, parser.CurrentLineNumber

    def end(_name):
        if state["depth"] == 2:
            state["end"], state["open"] = raw.index(b">", parser.CurrentByteIndex) + 1, None
        state["depth"] -= 1

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(raw, True)
        return None
    except expat.ExpatError as exc:
        if exc.lineno < len(text.rstrip().splitlines()) or state["depth"] < 1 or state["root"] is None:
            return None
    head = (raw[:state["end"]] if state["end"] is not None else raw[:raw.index(b">", raw.index(
        b"<" + state["root"].encode())) + 1]).decode("utf-8")
    key = state["open"] or state["root"]
    return head + f"\n</{state['root']}>\n", key, state["line"] or len(text.splitlines())


def _fs_node(node: cv2.FileNode) -> Any:
    if node.isMap():
        return {k: _fs_node(node.getNode(k)) for k in node.keys()}  # noqa: SIM118 (a cv2.FileNode)
    if node.isSeq():
        return [_fs_node(node.at(i)) for i in range(node.size())]
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return float(node.real())
    if node.isString():
        return node.string()
    return None


def _count_nodes(path: Path, data: Any) -> None:
    """Refuse a file of more values than :data:`LIMITS` allows (YAML aliases can multiply a small file)."""
    stack, n = [data], 0
    while stack:
        v = stack.pop()
        n += 1
        if n > LIMITS.nodes:
            raise CameraFileError(f"{path}: more than {LIMITS.nodes} values, not a camera file")
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)


# --------------------------------------------------------------------------- cameras of a file

@dataclass
class _Cam:
    """One camera in a file: its own fields as (key, matched name, value), the file's shared fields (image size,
    models, name), its name in a file of several (None for a file of one) and what selects it."""

    name: str | None
    label: str
    own: list[tuple[str, str, Any]]
    shared: list[tuple[str, str, Any]]
    selectors: frozenset[str]
    top_key: str | None = None  # the top-level node that holds it (a nested camera)


def _entries(mapping: dict) -> list[tuple[str, str, Any]]:
    return [(str(k), _norm(k), v) for k, v in mapping.items()]


def _is_matrix_map(v: Any) -> bool:
    """An OpenCV matrix or a {rows, cols, data} mapping (also one whose data is missing: a truncated file)."""
    return isinstance(v, dict) and bool({"data", "rows", "cols", "sizes", "dt"} & set(v)) and not (
        set(v) & {"fx", "k1"})


def _has_camera(entries: list[tuple[str, str, Any]]) -> bool:
    names = {n for _k, n, _v in entries}
    return bool(names & _K_NAMES) or {"fx", "fy"} <= names


def _find_cameras(data: dict) -> list[_Cam]:
    # ORB-SLAM style "Camera.fx", "Camera1.fx": dotted keys grouped into mappings by their prefix
    top: dict[str, Any] = {}
    groups: dict[str, dict[str, Any]] = {}
    for k, v in data.items():
        k = str(k)
        prefix, dot, field_ = k.partition(".")
        if dot and field_ and prefix not in data and _CAMERA_NAME_RE.fullmatch(_norm(prefix)):
            groups.setdefault(prefix, {})[field_] = v
        else:
            top[k] = v
    top.update(groups)
    entries = _entries(top)
    if _has_camera(entries):
        return [_Cam(None, "", entries, [], frozenset())]
    cams: list[_Cam] = []
    nested = [k for k, v in top.items() if isinstance(v, dict) and not _is_matrix_map(v)
              and _has_camera(_entries(v))]
    shared = [e for e in entries if e[0] not in nested]
    for k, v in groups.items():  # "Camera.width" beside "Camera1.fx": the size shared by the cameras
        if k not in nested:
            shared += _entries(v)
    for k in nested:
        n = _norm(k)
        m = re.fullmatch(r"(?:cam|camera)(\d+)", n)
        sel = {n} | ({m.group(1)} if m else set())
        cams.append(_Cam(k, k, _entries(top[k]), shared, frozenset(sel), top_key=k))
    # OpenCV's stereo files: M1/D1, M2/D2 (cameraMatrix1, K_left, left_camera_matrix, ...)
    suffixed: dict[str, list[tuple[str, str, Any]]] = {}
    for k, n, v in entries:
        if k in nested or not isinstance(v, (list, dict)):
            continue
        m = re.fullmatch(r"(.+?)(\d+|left|right)", n) or None
        if m:
            base, suffix = m.group(1), m.group(2)
        else:
            m = re.fullmatch(r"(left|right)(.+)", n)
            if not m:
                continue
            suffix, base = m.group(1), m.group(2)
        if base in _FIELD_NAMES:
            suffixed.setdefault(suffix, []).append((k, base, v))
    for suffix, own in suffixed.items():
        if not _has_camera(own):
            continue
        kname = next(k for k, b, _v in own if b in _K_NAMES)
        dname = next((k for k, b, _v in own if b in _D_NAMES), None)
        label = f"{kname}/{dname}" if dname else kname
        taken = {k for k, _b, _v in own}
        cams.append(_Cam(suffix, label, own, [e for e in shared if e[0] not in taken],
                         frozenset({suffix, _norm(kname), f"cam{suffix}", f"camera{suffix}"})))
    return cams


def _select(path: Path, cams: list[_Cam], selector: str | None, keys: tuple[str, ...]) -> _Cam:
    if not cams:
        raise CameraFileError(f"{path}: missing camera matrix (looked for {', '.join(_SHOWN_K)}, in any letter "
                              f"case; the file has {_key_list(keys)})")
    if selector is None:
        if len(cams) == 1:
            return cams[0]
        names = ", ".join(f"#{c.name} ({c.label})" if c.label != c.name else f"#{c.name}" for c in cams)
        raise CameraFileError(f"{path}: holds {len(cams)} cameras: {names}; choose one, e.g. {path}#{cams[0].name}")
    want = _norm(selector)
    if len(cams) == 1 and cams[0].name is None:
        raise CameraFileError(f"{path}: holds one camera, not several: leave out '#{selector}'")
    hits = [c for c in cams if want in c.selectors]
    if len(hits) != 1:
        names = ", ".join(f"#{c.name}" for c in cams)
        raise CameraFileError(f"{path}: no camera '#{selector}' in the file (it holds {names})")
    return hits[0]


def _needed(key: str, cam: _Cam, selected: bool) -> bool:
    """Whether the top-level node ``key`` that a truncated file ends inside may hold what the camera needs."""
    n = _norm(key)
    if cam.top_key is not None and key == cam.top_key:
        return True
    if _CAMERA_NAME_RE.fullmatch(n):
        return not selected  # a camera of the file is cut off: unless one was chosen, the choice is not known
    base = re.sub(r"(\d+|left|right)$", "", n) or n
    base = re.sub(r"^(left|right)", "", base) or base
    return n in _FIELD_NAMES or base in _FIELD_NAMES or n.partition(".")[2] in _FIELD_NAMES


# --------------------------------------------------------------------------- interpretation

def _interpret(path: Path, cam: _Cam, notes: list[str], several: bool):
    """(K, dist, size or None, R_b_c, t_b_c_m, name, the keys used) of one camera, every value checked."""
    used: list[str] = []

    def pick(names: frozenset[str], what: str, shared: bool = False) -> tuple[str, Any] | None:
        for entries in ([cam.own, cam.shared] if shared else [cam.own]):
            found = [(k, v) for k, n, v in entries if n in names]
            if len(found) > 1:
                raise CameraFileError(f"{path}: both '{found[0][0]}' and '{found[1][0]}' give the {what}; keep one")
            if found:
                used.append(found[0][0])
                return found[0]
        return None

    def scalars(names: tuple[str, ...]) -> dict[str, tuple[str, Any]]:
        got = {}
        for k, n, v in cam.own:
            if n in names:
                got[n] = (k, v)
                used.append(k)
        return got

    # camera matrix
    k_entry = pick(_K_NAMES, "camera matrix")
    if k_entry is not None:
        kkey = k_entry[0]
        K = _camera_matrix(path, *k_entry)
    else:
        got = scalars(_K_SCALARS)
        missing = [s for s in _K_SCALARS if s not in got]
        if missing:
            raise CameraFileError(f"{path}: camera matrix incomplete: fx, fy, cx, cy expected, "
                                  f"{', '.join(missing)} missing")
        kkey = "fx fy cx cy"
        fx, fy, cx, cy = (_scalar(path, got[s][0], got[s][1]) for s in _K_SCALARS)
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    _check_camera_matrix(path, kkey, K)

    # distortion
    d_entry = pick(_D_NAMES, "distortion coefficients")
    if d_entry is not None:
        dkey, dist = d_entry[0], _distortion(path, *d_entry)
    else:
        got = scalars(_D_SCALARS)
        if got:
            dkey, dist = "k1 k2 p1 p2 ...", _named_coefficients(path, {n: v for n, (_k, v) in got.items()},
                                                                 "k1 k2 p1 p2 ...")
        else:
            dkey, dist = "", np.zeros(0)
            notes.append(f"{path}: no distortion coefficients (looked for {', '.join(_SHOWN_D)}): taken as zero, "
                         "a lens without distortion")
    for i, c in enumerate(dist):
        if abs(c) > LIMITS.distortion_max:
            raise CameraFileError(f"{path}: coefficient {i + 1} of '{dkey}' is {c:g}, beyond "
                                  f"+-{LIMITS.distortion_max:g}: not a lens")

    # distortion and projection models
    model = pick(_DMODEL_NAMES, "distortion model", shared=True)
    if model is not None:
        _check_model(path, model[0], model[1], dist.size, d_entry is not None or dist.size > 0)
    proj = pick(_PMODEL_NAMES, "camera model", shared=True)
    if proj is not None:
        _check_projection(path, proj[0], proj[1], dist.size, d_entry is not None or dist.size > 0)

    # image size
    size = _image_size(path, pick)

    # mounting
    r_entry, t_entry = pick(_R_NAMES, "rotation R_b_c"), pick(_T_NAMES, "offset t_b_c_m")
    R = R_B_C_DOWN.copy() if r_entry is None else _rotation(path, _fixed(path, r_entry[0], r_entry[1], (3, 3)))
    t = np.zeros(3) if t_entry is None else _vector(path, t_entry[0], t_entry[1], size=3)
    if np.any(np.abs(t) > LIMITS.mount_m_max):
        raise CameraFileError(f"{path}: '{t_entry[0]}' puts the camera {float(np.max(np.abs(t))):g} m from the "
                              f"centre of mass, beyond {LIMITS.mount_m_max:g} m")

    n_entry = pick(_NAME_NAMES, "camera name", shared=cam.name is None)
    if n_entry is not None:
        name = n_entry[1]
        if name is None or isinstance(name, (dict, list)):
            raise CameraFileError(f"{path}: '{n_entry[0]}' must be text, got {name!r}")
        name = str(name)
        if len(name) > LIMITS.name_chars:
            raise CameraFileError(f"{path}: '{n_entry[0]}' is over {LIMITS.name_chars} characters")
    elif cam.name is not None and several:
        name = f"{path.stem}#{cam.name}"
    else:
        name = "camera"
    return K, dist, size, R, t, name, used


def _scalar(path: Path, key: str, value: Any) -> float:
    try:
        x = _number(value)
    except ValueError:
        raise CameraFileError(f"{path}: '{key}' is {value!r}, not a number") from None
    if not math.isfinite(x):
        raise CameraFileError(f"{path}: '{key}' is {value!r}, not a finite number")
    return x


def _camera_matrix(path: Path, key: str, value: Any) -> np.ndarray:
    """A 3 x 3 matrix, [fx, fy, cx, cy] (Kalibr, EuRoC), or a mapping {fx, fy, cx, cy} (VINS-Fusion)."""
    if isinstance(value, dict) and not _is_matrix_map(value):
        got = {_norm(k): v for k, v in value.items()}
        missing = [s for s in _K_SCALARS if s not in got]
        if missing:
            raise CameraFileError(f"{path}: '{key}' needs fx, fy, cx, cy; {', '.join(missing)} missing")
        fx, fy, cx, cy = (_scalar(path, f"{key}.{s}", got[s]) for s in _K_SCALARS)
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    if value is None:
        raise CameraFileError(f"{path}: '{key}' has no value")
    flat, shape = _numbers(path, key, value)
    if flat.size == 4 and (shape is None or 1 in shape):
        fx, fy, cx, cy = flat
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    if shape is not None and tuple(shape) != (3, 3):
        raise CameraFileError(f"{path}: '{key}' must be 3 x 3, got {' x '.join(map(str, shape))}")
    if flat.size != 9:
        raise CameraFileError(f"{path}: '{key}' must be 3 x 3 (9 numbers) or [fx, fy, cx, cy], "
                              f"got {flat.size} numbers")
    return flat.reshape(3, 3)


def _check_camera_matrix(path: Path, key: str, K: np.ndarray) -> None:
    if not (K[0, 0] > 0 and K[1, 1] > 0) or K[2, 2] != 1.0 or K[1, 0] or K[2, 0] or K[2, 1]:
        raise CameraFileError(f"{path}: '{key}' is not a camera matrix (fx, fy > 0, below the "
                              f"diagonal 0, last row 0 0 1): {K.tolist()}")
    for what, v in (("fx", K[0, 0]), ("fy", K[1, 1])):
        if v > LIMITS.focal_px_max:
            raise CameraFileError(f"{path}: '{key}' has {what} = {v:g} px, beyond {LIMITS.focal_px_max:g} px")
    if abs(K[0, 1]) > LIMITS.skew_px_max:
        raise CameraFileError(f"{path}: '{key}' has skew {K[0, 1]:g} px, beyond {LIMITS.skew_px_max:g} px")
    for what, v in (("cx", K[0, 2]), ("cy", K[1, 2])):
        if not 0.0 <= v <= LIMITS.image_px[1]:
            raise CameraFileError(f"{path}: '{key}' has {what} = {v:g} px, outside 0 to {LIMITS.image_px[1]} px")


def _distortion(path: Path, key: str, value: Any) -> np.ndarray:
    if value is None:
        raise CameraFileError(f"{path}: '{key}' has no value (write [] or zeros for a lens without distortion)")
    if isinstance(value, dict) and not _is_matrix_map(value):
        return _named_coefficients(path, {_norm(k): v for k, v in value.items()}, key)
    dist = _vector(path, key, value)
    if dist.size not in _D_SIZES:
        raise CameraFileError(f"{path}: '{key}' has {dist.size} coefficients; OpenCV's model takes "
                              "4, 5, 8, 12 or 14")
    return dist


def _named_coefficients(path: Path, named: dict[str, Any], key: str) -> np.ndarray:
    """{k1, k2, p1, p2, [k3 ...]} in OpenCV's order; coefficients not given are zero."""
    unknown = [n for n in named if n not in _D_SCALARS]
    if unknown:
        raise CameraFileError(f"{path}: '{key}' has {', '.join(unknown)}: not OpenCV distortion coefficients "
                              f"({' '.join(_D_SCALARS)})")
    last = max(_D_SCALARS.index(n) for n in named)
    size = next(s for s in _D_SIZES if s > last)
    dist = np.zeros(size)
    for n, v in named.items():
        dist[_D_SCALARS.index(n)] = _scalar(path, f"{key}: {n}", v)
    return dist


def _check_model(path: Path, key: str, model: Any, n: int, given: bool) -> None:
    name = _norm(model) if isinstance(model, str) else None
    if name in _FISHEYE:
        raise CameraFileError(f"{path}: {key} '{model}' is not supported: fisheye (equidistant) lenses are not; "
                              + _FISHEYE_REASON)
    if name not in _PINHOLE_DISTORTION:
        raise CameraFileError(
            f"{path}: {key} {model!r} is not supported (plumb_bob or radtan: 4, 5 or 8 coefficients; "
            "rational_polynomial: 8, 12 or 14: OpenCV's pinhole model; fisheye / equidistant lenses are not)")
    allowed = _PINHOLE_DISTORTION[name]
    if given and n not in allowed:
        raise CameraFileError(f"{path}: {key} {model} takes "
                              f"{' or '.join(map(str, allowed))} coefficients, the file has {n}")


def _check_projection(path: Path, key: str, model: Any, n: int, given: bool) -> None:
    name = _norm(model) if isinstance(model, str) else None
    if name in _PINHOLE_PROJECTION:
        return
    if name in _PINHOLE_DISTORTION or name in _FISHEYE:  # ROS files that name the distortion model here
        _check_model(path, key, model, n, given)
        return
    if _norm(key) == "type" and name is not None and not re.search(r"fish|kannala|omni|equi|sphere|mei", name):
        return  # a "type" node that names something else
    reason = _FISHEYE_REASON if name and re.search(r"fish|kannala|equi", name) else (
        "the pad detector's pose and the simulated camera use the pinhole model (OpenCV's camera matrix)")
    raise CameraFileError(f"{path}: {key} {model!r} is not supported (pinhole only): {reason}")


def _image_size(path: Path, pick) -> tuple[int, int] | None:
    w, h = pick(_W_NAMES, "image width", shared=True), pick(_H_NAMES, "image height", shared=True)
    s = pick(_SIZE_NAMES, "image size", shared=True)
    if w is not None or h is not None:
        if w is None or h is None:
            have, lack = (w, "height") if w is not None else (h, "width")
            raise CameraFileError(f"{path}: '{have[0]}' given but the image {lack} is missing")
        return _check_px(path, w[0], w[1]), _check_px(path, h[0], h[1])
    if s is not None:
        key, value = s
        if isinstance(value, dict) and "data" in value:
            value = value["data"]
        if isinstance(value, dict):
            got = {_norm(k): v for k, v in value.items()}
            if "width" in got and "height" in got:
                return _check_px(path, key, got["width"]), _check_px(path, key, got["height"])
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise CameraFileError(f"{path}: '{key}' must be [width, height], got {value!r}")
        return _check_px(path, key, value[0]), _check_px(path, key, value[1])
    return None


def _check_px(path: Path, key: str, value: Any) -> int:
    """An image width or height: a whole number of pixels in :data:`LIMITS`'s range."""
    lo, hi = LIMITS.image_px
    try:
        number = _number(value)
    except ValueError:
        number = None
    if number is None or not math.isfinite(number) or not number.is_integer() or not lo <= number <= hi:
        raise CameraFileError(f"{path}: '{key}' must be a positive whole number of pixels ({lo} to {hi}), "
                              f"got {value!r}")
    return int(number)


def _number(x: Any) -> float:
    """``x`` as a float; raises ValueError for anything that is not a number (booleans included)."""
    if isinstance(x, (bool, np.bool_)) or x is None:
        raise ValueError
    if isinstance(x, (int, float, np.integer, np.floating)):
        return float(x)
    if isinstance(x, str):
        return float(x.strip())  # PyYAML 1.1 leaves "1e-05" and the like as text
    raise ValueError


def _numbers(path: Path, key: str, value: Any, channels_ok: bool = False) -> tuple[np.ndarray, tuple | None]:
    """Flat float array of a matrix node, and its declared shape (None for a flat list)."""
    shape: tuple | None = None
    if isinstance(value, np.ndarray):
        return value.astype(float).reshape(-1), value.shape
    if isinstance(value, dict):
        if "data" not in value:
            raise CameraFileError(f"{path}: '{key}' is a matrix without its data (rows, cols, data expected; "
                                  "a truncated file?)")
        channels = 1
        dt = value.get("dt")
        if dt is not None:
            parts = re.findall(r"(\d*)([ucwsifdrh])", str(dt))
            if not parts or "".join(n + c for n, c in parts) != str(dt):
                raise CameraFileError(f"{path}: '{key}' has an unknown element type dt: {dt!r}")
            channels = sum(int(n or 1) for n, _ in parts)
            if channels != 1 and not channels_ok:
                raise CameraFileError(f"{path}: '{key}' has {channels} channels (dt: {dt}); one expected")
        if "sizes" in value:
            sizes = value["sizes"] if isinstance(value["sizes"], list) else [value["sizes"]]
            shape = tuple(_positive_or_zero(path, key, "sizes", s) for s in sizes)
        elif "rows" in value or "cols" in value:
            if "rows" not in value or "cols" not in value:
                raise CameraFileError(f"{path}: '{key}' needs both rows and cols")
            shape = (_positive_or_zero(path, key, "rows", value["rows"]),
                     _positive_or_zero(path, key, "cols", value["cols"]))
        if channels != 1 and shape is not None:
            shape = shape + (channels,)
        value = value["data"]
        if (value is None or value == "...") and shape is not None and math.prod(shape):
            # nothing after "data:" (FileStorage reads it as "..."): the file was cut there
            raise CameraFileError(f"{path}: '{key}' declares {' x '.join(map(str, shape))} but its data is empty "
                                  "(a truncated file?)")
        if value is None:
            value = []
        if not isinstance(value, list):
            value = [value]
    if isinstance(value, list):
        if value and all(isinstance(row, list) for row in value):  # a list of rows
            lengths = {len(row) for row in value}
            if len(lengths) != 1:
                raise CameraFileError(f"{path}: '{key}' has rows of different lengths {sorted(lengths)}")
            if shape is None:
                shape = (len(value), lengths.pop())
            value = [x for row in value for x in row]
        flat = value
    elif isinstance(value, str):
        raise CameraFileError(f"{path}: '{key}' is text ({value!r}), not a matrix of numbers")
    else:
        flat = [value]
    out = np.empty(len(flat))
    for i, x in enumerate(flat):
        try:
            out[i] = _number(x)
        except ValueError:
            raise CameraFileError(f"{path}: entry {i + 1} of '{key}' is {x!r}, not a number") from None
        if not math.isfinite(out[i]):
            raise CameraFileError(f"{path}: entry {i + 1} of '{key}' is {x!r}, not a finite number")
    if shape is not None and math.prod(shape) != out.size:
        dims = " x ".join(map(str, shape))
        raise CameraFileError(f"{path}: '{key}' declares {dims} but holds {out.size} numbers")
    return out, shape


def _positive_or_zero(path: Path, key: str, field: str, v: Any) -> int:
    try:
        n = _number(v)
    except ValueError:
        n = -1.0
    if not n.is_integer() or n < 0:
        raise CameraFileError(f"{path}: '{key}' has {field}: {v!r}, not a whole number")
    return int(n)


def _fixed(path: Path, key: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    flat, got = _numbers(path, key, value)
    want = " x ".join(map(str, shape))
    if got is not None and tuple(got) != shape:
        raise CameraFileError(f"{path}: '{key}' must be {want}, got {' x '.join(map(str, got))}")
    if flat.size != math.prod(shape):
        raise CameraFileError(f"{path}: '{key}' must be {want} ({math.prod(shape)} numbers), "
                              f"got {flat.size} numbers")
    return flat.reshape(shape)


def _vector(path: Path, key: str, value: Any, size: int | None = None) -> np.ndarray:
    flat, got = _numbers(path, key, value)
    if got is not None and sum(d != 1 for d in got) > 1:
        raise CameraFileError(f"{path}: '{key}' must be a vector (1 x N or N x 1), "
                              f"got {' x '.join(map(str, got))}")
    if size is not None and flat.size != size:
        raise CameraFileError(f"{path}: '{key}' must hold {size} numbers, got {flat.size}")
    return flat


def _rotation(path: Path, R: np.ndarray) -> np.ndarray:
    err = float(np.max(np.abs(R @ R.T - np.eye(3))))
    det = float(np.linalg.det(R))
    if err <= 1e-9 and det > 0:
        return R
    if err > _ROT_SNAP_TOL or det <= 0:
        raise CameraFileError(f"{path}: 'R_b_c' is not a rotation matrix (R R^T differs from the identity "
                              f"by up to {err:.3g}, det = {det:.3g}; a rotation has R R^T = I, det = +1)")
    u, _, vt = np.linalg.svd(R)
    return u @ vt  # nearest rotation (det > 0 kept since err is small)


def _extra_value(path: Path, key: str, value: Any) -> Any:
    if isinstance(value, dict):
        if "data" in value and ("sizes" in value or ("rows" in value and "cols" in value)):
            flat, shape = _numbers(path, key, value, channels_ok=True)
            integer = str(value.get("dt", "d")).strip("0123456789") in ("u", "c", "w", "s", "i")
            arr = flat.reshape(shape)
            return arr.astype(np.int64) if integer else arr
        return {k: _extra_value(path, f"{key}.{k}", v) for k, v in value.items()}
    if isinstance(value, list):
        return [_extra_value(path, key, v) for v in value]
    return value



def _main() -> None:
    """Rewrite the shipped default camera file from :func:`sr305_camera`."""
    path = save_opencv(sr305_camera(), default_camera_path(), comment=_SR305_COMMENT)
    print(f"wrote {path}")


_SR305_COMMENT = (
    "Default camera of the vehicle: Intel RealSense SR305 colour stream, 1280 x 720 px,\n"
    "about 68 x 41.5 deg field of view; nominal intrinsics (fx = fy = 640 / tan 34 deg,\n"
    "principal point at the image centre, no distortion), not a calibration of a unit:\n"
    "calibrate the real camera with `ftground calibrate`.\n"
    "Mounted 5 cm below the centre of mass, looking down, image top toward the nose.\n"
    + _DEFAULT_COMMENT + "\n"
    "Regenerate with: python -m onboard.vision.camera_files")


if __name__ == "__main__":
    _main()
