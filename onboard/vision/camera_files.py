"""Camera files: OpenCV FileStorage YAML and ROS ``camera_info`` YAML.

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
:func:`load_camera` / :func:`load_camera_with_extra` read

* OpenCV FileStorage YAML (first line ``%YAML:1.0`` or ``%YAML 1.x``) and XML, parsed
  by ``cv2.FileStorage``; node names ``camera_matrix`` / ``cameraMatrix`` / ``K`` and
  ``distortion_coefficients`` / ``distCoeffs`` / ``dist_coeffs`` / ``D``;
* ROS ``camera_info`` YAML as ROS 1 and ROS 2 ``camera_calibration_parsers`` write it
  (also its older FileStorage-based variant, which has the ``%YAML:1.0`` header);
* ROS ``sensor_msgs/CameraInfo`` messages dumped as YAML: ``rostopic echo`` (ROS 1:
  ``height``, ``width``, ``D``, ``K``, ``R``, ``P`` flat lists) and ``ros2 topic echo``
  (ROS 2: ``d``, ``k``, ``r``, ``p``); the first YAML document of a dump is used.

Image size: ``image_width``/``image_height``, ``width``/``height``, or ``image_size``
/ ``imageSize`` / ``cameraResolution`` as ``[width, height]``. A file without one (the
UIUC published calibration, say) needs ``image_size=(width, height)`` from the caller.

Matrices may be written as OpenCV matrices, ``{rows, cols, data}`` mappings, flat
lists (row-major) or lists of rows. A file without ``R_b_c`` / ``t_b_c_m`` (every
file another tool wrote) gets the default downward mounting: ``R_B_C_DOWN`` (image
top toward the nose) and a zero offset. A rotation that is orthonormal only to 1e-3
(a hand-written one with four decimals) is snapped to the nearest rotation; a worse
one is refused. The ROS rectification and projection matrices are checked for shape
but not used: the model is the raw (distorted) monocular camera ``K``, ``D``.

Distortion models: OpenCV's rational model only. ROS ``plumb_bob`` (4 or 5
coefficients) and ``rational_polynomial`` (8, or OpenCV's 12 / 14) load; fisheye
(``equidistant``) and other models are refused. An empty ``D`` means no distortion.

Every problem is a :class:`CameraFileError` naming the file and what is missing or
wrong; no OpenCV or YAML traceback reaches the caller.

The shipped default, ``onboard/params/camera_sr305.yaml``, is written by
``python -m onboard.vision.camera_files`` (``save_opencv(sr305_camera(), ...)``).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from onboard.params import PARAMS_DIR
from onboard.vision.camera import R_B_C_DOWN, CameraModel, sr305_camera

__all__ = [
    "CameraFileError",
    "default_camera_path",
    "load_camera",
    "load_camera_with_extra",
    "save_opencv",
    "save_ros",
]


class CameraFileError(ValueError):
    """A camera file is missing, unreadable, or lacks or misstates a value; the message names the file."""


def default_camera_path() -> Path:
    """The shipped camera file of the paper's camera (Intel RealSense SR305 colour, 1280 x 720)."""
    return PARAMS_DIR / "camera_sr305.yaml"


# --------------------------------------------------------------------------- names

_K_KEYS = ("camera_matrix", "cameraMatrix", "K", "k")
_D_KEYS = ("distortion_coefficients", "distCoeffs", "dist_coeffs", "D", "d")
_W_KEYS = ("image_width", "width")
_H_KEYS = ("image_height", "height")
_SIZE_KEYS = ("image_size", "imageSize", "cameraResolution")  # [width, height]
_NAME_KEYS = ("camera_name",)
_MOUNT_KEYS = ("R_b_c", "t_b_c_m")
_CORE_KEYS = frozenset(_K_KEYS + _D_KEYS + _W_KEYS + _H_KEYS + _SIZE_KEYS + _NAME_KEYS + _MOUNT_KEYS
                       + ("distortion_model",))
#: fields of ROS camera_info files and messages that are not part of the model
_ROS_KEYS = frozenset(("rectification_matrix", "projection_matrix", "R", "P", "r", "p",
                       "header", "binning_x", "binning_y", "roi"))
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
    """Write ``text`` to ``path`` through a temporary file, so a reader never sees half a file."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise CameraFileError(f"{path}: cannot write ({exc.strerror})") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise CameraFileError(f"{path}: cannot write ({exc.strerror})") from None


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


# --------------------------------------------------------------------------- reading

def load_camera(path: str | os.PathLike, *, image_size: tuple[int, int] | None = None) -> CameraModel:
    """The camera of an OpenCV FileStorage or ROS camera_info file (formats: module docstring).

    A file without ``R_b_c`` / ``t_b_c_m`` gets the default downward mounting
    (``R_B_C_DOWN``: camera looking down, image top toward the nose; zero offset from
    the centre of mass). A file without ``camera_name`` is named ``"camera"``.

    ``image_size``: (width, height) in px for files that do not state it; a file that
    does state it must agree. Raises :class:`CameraFileError`.
    """
    return load_camera_with_extra(path, image_size=image_size)[0]


def load_camera_with_extra(path: str | os.PathLike, *, image_size: tuple[int, int] | None = None
                           ) -> tuple[CameraModel, dict[str, Any]]:
    """:func:`load_camera`, and the file's other nodes (e.g. the calibration's quality figures).

    Extra values come back as int, float, str, lists, dicts and numpy arrays (an OpenCV
    matrix or a ``{rows, cols, data}`` mapping becomes a rows x cols array). For ROS
    files the camera_info fields that the model does not use (rectification and
    projection matrices, header, binning, roi) are left out.
    """
    path = Path(path)
    text = _read_text(path)
    first = text.lstrip("\ufeff \t\r\n")[:64]
    if first.startswith(("%YAML", "<?xml", "<opencv_storage")):
        try:
            data = _parse_filestorage(path, text)
        except CameraFileError as fs_error:
            if not re.match(r"%YAML 1\.\d", first):
                raise
            try:  # a plain YAML 1.x file with a standard directive: PyYAML may read what OpenCV does not
                data = _parse_yaml(path, text)
            except CameraFileError:
                raise fs_error from None
            return _camera_from_mapping(path, data, True, image_size)
        ros = any(k in data for k in ("distortion_model", "rectification_matrix", "projection_matrix"))
    else:
        data, ros = _parse_yaml(path, text), True
    return _camera_from_mapping(path, data, ros, image_size)


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CameraFileError(f"{path}: no such camera file") from None
    except IsADirectoryError:
        raise CameraFileError(f"{path}: is a directory, not a camera file") from None
    except OSError as exc:
        raise CameraFileError(f"{path}: cannot read ({exc.strerror})") from None
    if b"\x00" in raw:
        raise CameraFileError(f"{path}: not a camera file (binary data, not YAML text)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CameraFileError(f"{path}: not a camera file (not UTF-8 text)") from None
    if not text.strip():
        raise CameraFileError(f"{path}: empty file, not a camera file")
    return text


class _Loader(yaml.SafeLoader):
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


def _parse_yaml(path: Path, text: str) -> dict:
    try:
        docs = [d for d in yaml.load_all(text, Loader=_Loader) if d is not None]
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise CameraFileError(f"{path}: not valid YAML ({problem}{where})") from None
    if not docs:
        raise CameraFileError(f"{path}: no YAML content (only comments), not a camera file")
    data = docs[0]
    if not isinstance(data, dict):
        raise CameraFileError(f"{path}: not a camera file (a YAML mapping of camera fields expected, "
                              f"found {type(data).__name__})")
    return data


def _parse_filestorage(path: Path, text: str) -> dict:
    fs = cv2.FileStorage()
    try:
        fs.open(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:
        err = exc.__cause__ if isinstance(exc, SystemError) and exc.__cause__ else exc
        msg = str(err)
        m = re.search(r"\((\d+)\):\s*([^'\n]+)", msg)
        problem = f"{m.group(2).strip()} at line {m.group(1)}" if m else msg.strip().splitlines()[-1]
        raise CameraFileError(f"{path}: not valid OpenCV FileStorage data ({problem})") from None
    if not fs.isOpened():
        raise CameraFileError(f"{path}: OpenCV FileStorage could not open it")
    try:
        root = fs.root()
        if root.empty() or root.isNone():
            raise CameraFileError(f"{path}: no nodes after the header, not a camera file")
        if not root.isMap():
            raise CameraFileError(f"{path}: not a camera file (top level is not a mapping of named nodes)")
        return _fs_node(root)
    finally:
        fs.release()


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


# --------------------------------------------------------------------------- interpretation

def _camera_from_mapping(path: Path, data: dict, ros: bool,
                         image_size: tuple[int, int] | None) -> tuple[CameraModel, dict[str, Any]]:
    def pick(keys: tuple[str, ...], what: str) -> tuple[str, Any] | None:
        found = [k for k in keys if k in data]
        if len(found) > 1:
            raise CameraFileError(f"{path}: both '{found[0]}' and '{found[1]}' give the {what}; keep one")
        return (found[0], data[found[0]]) if found else None

    # camera matrix
    k_entry = pick(_K_KEYS, "camera matrix")
    if k_entry is None:
        raise CameraFileError(f"{path}: missing camera matrix (looked for {', '.join(_K_KEYS)})")
    K = _fixed(path, *k_entry, (3, 3))
    if not (K[0, 0] > 0 and K[1, 1] > 0) or K[2, 2] != 1.0 or K[1, 0] or K[2, 0] or K[2, 1]:
        raise CameraFileError(f"{path}: '{k_entry[0]}' is not a camera matrix (fx, fy > 0, below the "
                              f"diagonal 0, last row 0 0 1): {K.tolist()}")

    # distortion
    d_entry = pick(_D_KEYS, "distortion coefficients")
    if d_entry is None:
        raise CameraFileError(f"{path}: missing distortion coefficients (looked for {', '.join(_D_KEYS)}; "
                              "write zeros for a lens without distortion)")
    dist = _vector(path, *d_entry)
    if dist.size not in (0, 4, 5, 8, 12, 14):
        raise CameraFileError(f"{path}: '{d_entry[0]}' has {dist.size} coefficients; OpenCV's model takes "
                              "4, 5, 8, 12 or 14")
    if "distortion_model" in data:
        _check_model(path, data["distortion_model"], dist.size)

    # image size
    width, height = _image_size(path, data, pick)
    if width is None:
        if image_size is None:
            raise CameraFileError(f"{path}: missing image size (image_width and image_height, or width and "
                                  "height); pass image_size=(width, height) for a file that does not state it")
        width, height = (_positive_int(path, "image_size", v) for v in image_size)
    elif image_size is not None and (int(image_size[0]), int(image_size[1])) != (width, height):
        raise CameraFileError(f"{path}: the file is for {width} x {height} px, not the "
                              f"{image_size[0]} x {image_size[1]} px asked for")

    # mounting
    R = R_B_C_DOWN.copy() if "R_b_c" not in data else _rotation(path, _fixed(path, "R_b_c", data["R_b_c"], (3, 3)))
    t = np.zeros(3) if "t_b_c_m" not in data else _vector(path, "t_b_c_m", data["t_b_c_m"], size=3)

    name = data.get("camera_name", "camera")
    if name is None or isinstance(name, (dict, list)):
        raise CameraFileError(f"{path}: 'camera_name' must be text, got {name!r}")

    if ros:  # shapes of the fields the model does not use, as ROS's own readers need them
        for key, shape in (("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4)),
                           ("R", (3, 3)), ("P", (3, 4)), ("r", (3, 3)), ("p", (3, 4))):
            if key in data and not (len(key) == 1 and data[key] in ([], None)):  # a message may leave R, P empty
                _fixed(path, key, data[key], shape)

    try:
        camera = CameraModel(width, height, K, dist, R, t, str(name))
    except ValueError as exc:
        raise CameraFileError(f"{path}: {exc}") from None

    skip = _CORE_KEYS | (_ROS_KEYS if ros else frozenset())
    extra = {k: _extra_value(path, k, v) for k, v in data.items() if k not in skip}
    return camera, extra


def _image_size(path: Path, data: dict, pick) -> tuple[int | None, int | None]:
    w, h = pick(_W_KEYS, "image width"), pick(_H_KEYS, "image height")
    s = pick(_SIZE_KEYS, "image size")
    if w is not None or h is not None:
        if w is None or h is None:
            have, lack = (w, "height") if w is not None else (h, "width")
            raise CameraFileError(f"{path}: '{have[0]}' given but the image {lack} is missing")
        return _positive_int(path, w[0], w[1]), _positive_int(path, h[0], h[1])
    if s is not None:
        key, value = s
        if isinstance(value, dict) and "data" in value:
            value = value["data"]
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise CameraFileError(f"{path}: '{key}' must be [width, height], got {value!r}")
        return _positive_int(path, key, value[0]), _positive_int(path, key, value[1])
    return None, None


def _positive_int(path: Path, key: str, value: Any) -> int:
    try:
        number = _number(value)
    except ValueError:
        number = None
    if number is None or not number.is_integer() or number <= 0:
        raise CameraFileError(f"{path}: '{key}' must be a positive whole number of pixels, got {value!r}")
    return int(number)


def _check_model(path: Path, model: Any, n: int) -> None:
    allowed = {"plumb_bob": (4, 5), "rational_polynomial": (8, 12, 14)}
    if not isinstance(model, str) or model not in allowed:
        raise CameraFileError(
            f"{path}: distortion_model {model!r} is not supported (plumb_bob or rational_polynomial: "
            "OpenCV's pinhole model; fisheye / equidistant lenses are not)")
    if n and n not in allowed[model]:
        raise CameraFileError(f"{path}: distortion_model {model} takes "
                              f"{' or '.join(map(str, allowed[model]))} coefficients, the file has {n}")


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
            raise CameraFileError(f"{path}: '{key}' is a mapping without 'data' (a matrix needs rows, cols, data)")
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
