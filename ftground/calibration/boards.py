"""Calibration boards: :class:`BoardSpec`, its ``board.yaml`` file and the ``--board`` text.

A :class:`BoardSpec` is either a **ChArUco** board (a chessboard with an ArUco marker
in each white square, OpenCV's ``cv2.aruco.CharucoBoard``) or a plain **chessboard**.
Both are described by their squares: ``squares_x`` across (columns), ``squares_y``
down (rows), ``square_m`` the side of a square; a chessboard's *inner corners* are
``(squares_x - 1) x (squares_y - 1)`` (what ``chessboard:COLSxROWS:SQUARE_MM`` and
OpenCV's ``patternSize`` count). ``board.yaml`` holds the spec in metres.

Board frame (this package): origin at the outer top-left corner of the top-left square,
x to the right of the printed sheet, y toward its bottom, z into the board (OpenCV's
ChArUco frame; right-handed). Inner corner ``(i, j)`` (column, row) is at
``((i + 1) s, (j + 1) s, 0)`` and has id ``j * (squares_x - 1) + i``.

OpenCV 4.6 changed where the markers of a ChArUco board with an **even number of
rows** go; boards printed by older OpenCV or by tools that follow it (calib.io) need
``legacy_pattern: true`` (``--legacy``). A mismatch is silent in OpenCV (markers are
found, corners are not); :func:`~ftground.calibration.detection.diagnose_no_board` names it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from ftground.calibration.errors import CalibrationError
from onboard.files import InputFileError, load_yaml, read_input_text, write_atomic

#: a board file is under a KiB; anything this large is not one
MAX_BOARD_FILE_BYTES = 256 * 1024
from ftground.printing import mm_text

BOARD_FILE = "board.yaml"
DEFAULT_DICTIONARY = "DICT_5X5_100"  # not the pad's DICT_4X4_50: a board in view is never taken for the pad


@dataclass(frozen=True)
class BoardSpec:
    """A calibration board. ``kind`` is ``charuco`` or ``chessboard``; sizes in metres."""

    kind: str
    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float = 0.0
    dictionary: str = DEFAULT_DICTIONARY
    legacy_pattern: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("charuco", "chessboard"):
            raise CalibrationError(f"unknown board kind '{self.kind}' (charuco or chessboard)")
        for what, v in (("squares across", self.squares_x), ("squares down", self.squares_y)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 3 or v > 100:
                raise CalibrationError(f"a board needs 3 to 100 {what}, got {v!r}"
                                       + (" (a chessboard needs at least 2 x 2 inner corners)"
                                          if self.kind == "chessboard" else ""))
        object.__setattr__(self, "squares_x", int(self.squares_x))
        object.__setattr__(self, "squares_y", int(self.squares_y))
        if not _positive(self.square_m):
            raise CalibrationError(f"the square size must be a positive length, got {self.square_m} m")
        if self.kind == "chessboard":
            object.__setattr__(self, "marker_m", 0.0)
            object.__setattr__(self, "legacy_pattern", False)
            return
        from ftground.padgen import find_dictionary
        from onboard.vision.pad import PadError, aruco_dictionary
        try:
            name = find_dictionary(str(self.dictionary))
            d = aruco_dictionary(name)
        except PadError as exc:
            raise CalibrationError(str(exc)) from None
        object.__setattr__(self, "dictionary", name)
        if not _positive(self.marker_m) or self.marker_m > 0.95 * self.square_m:
            raise CalibrationError(f"the marker ({mm_text(self.marker_m * 1e3)} mm) must be positive and at most 95 % "
                                   f"of the square ({mm_text(self.square_m * 1e3)} mm); 70-80 % is usual")
        n_ids = d.bytesList.shape[0]
        if self.n_markers > n_ids:
            raise CalibrationError(f"a {self.squares_x} x {self.squares_y} ChArUco board needs {self.n_markers} "
                                   f"markers but {name} has {n_ids}: choose a larger dictionary")

    # ------------------------------------------------------------------ geometry
    @property
    def inner(self) -> tuple[int, int]:
        """Inner corners (across, down): OpenCV's ``patternSize`` of a chessboard."""
        return self.squares_x - 1, self.squares_y - 1

    @property
    def n_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)

    @property
    def n_markers(self) -> int:
        return (self.squares_x * self.squares_y) // 2 if self.kind == "charuco" else 0

    @property
    def size_m(self) -> tuple[float, float]:
        """Width and height of the squares area (m)."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def corner_points_m(self) -> np.ndarray:
        """(n_corners, 3) inner corners in the board frame (m), ids in order (row by row from the top-left)."""
        cols, rows = self.inner
        j, i = np.mgrid[0:rows, 0:cols]
        pts = np.zeros((rows * cols, 3))
        pts[:, 0] = (i.ravel() + 1) * self.square_m
        pts[:, 1] = (j.ravel() + 1) * self.square_m
        return pts

    def black_squares(self) -> np.ndarray:
        """(squares_y, squares_x) bool, True where a square is black (rows from the top).

        A chessboard's top-left square is black; a ChArUco board's squares are those of
        OpenCV's board (markers sit in the white ones; the legacy layout differs for even rows).
        """
        if self.kind == "chessboard":
            j, i = np.mgrid[0:self.squares_y, 0:self.squares_x]
            return (i + j) % 2 == 0
        black = np.ones((self.squares_y, self.squares_x), bool)
        for _, x, y, _ in self.markers_m():
            black[int((y + self.marker_m / 2) // self.square_m), int((x + self.marker_m / 2) // self.square_m)] = False
        return black

    def markers_m(self) -> list[tuple[int, float, float, float]]:
        """ChArUco markers as ``(id, x, y, side)``: top-left corner in the board frame (m), OpenCV's placement."""
        if self.kind != "charuco":
            return []
        b = self.cv_board()
        out = []
        for mid, corners in zip(np.asarray(b.getIds()).ravel(), b.getObjPoints()):
            c = np.asarray(corners, dtype=float).reshape(4, 3)
            out.append((int(mid), float(c[0, 0]), float(c[0, 1]), self.marker_m))
        return out

    def cv_board(self) -> cv2.aruco.CharucoBoard:
        """OpenCV's board (ChArUco only), legacy layout set as the spec says."""
        if self.kind != "charuco":
            raise CalibrationError("a plain chessboard has no ArUco board")
        return _cv_board(self)

    # ------------------------------------------------------------------ words
    def describe(self) -> str:
        s = mm_text(self.square_m * 1e3)
        if self.kind == "chessboard":
            c, r = self.inner
            return (f"chessboard {c} x {r} inner corners ({self.squares_x} x {self.squares_y} squares of {s} mm)")
        layout = "legacy (pre-4.6) layout" if self.legacy_pattern else "OpenCV >= 4.6 layout"
        return (f"ChArUco {self.squares_x} x {self.squares_y} squares of {s} mm, "
                f"markers {mm_text(self.marker_m * 1e3)} mm, {self.dictionary}, {layout}")

    def spec_text(self) -> str:
        """The board as ``--board`` text: ``chessboard:9x6:25`` or ``charuco:7x5:30:22:DICT_5X5_100[:legacy]``."""
        if self.kind == "chessboard":
            c, r = self.inner
            return f"chessboard:{c}x{r}:{mm_text(self.square_m * 1e3)}"
        return (f"charuco:{self.squares_x}x{self.squares_y}:{mm_text(self.square_m * 1e3)}:"
                f"{mm_text(self.marker_m * 1e3)}:{self.dictionary}" + (":legacy" if self.legacy_pattern else ""))

    # ------------------------------------------------------------------ the file
    def to_dict(self) -> dict:
        d: dict[str, Any] = {"kind": self.kind, "squares_x": self.squares_x, "squares_y": self.squares_y,
                             "square_m": self.square_m}
        if self.kind == "charuco":
            d.update(marker_m=self.marker_m, dictionary=self.dictionary, legacy_pattern=self.legacy_pattern)
        else:
            d["inner_corners"] = list(self.inner)
        d["frame"] = ("board: origin at the outer top-left corner of the squares, x right, y down the sheet, "
                      "z into the board; metres")
        return d

    def to_text(self) -> str:
        """The board file's text (what :meth:`save` writes)."""
        return (f"# Calibration board ({self.describe()}), written by `ftground calibrate board`;\n"
                "# read by `ftground calibrate run --board board.yaml`. Sizes in metres.\n"
                + yaml.safe_dump(self.to_dict(), sort_keys=False))

    def save(self, path: str | Path) -> Path:
        """Write the board file atomically."""
        return write_atomic(path, self.to_text())

    @classmethod
    def from_dict(cls, data: Any, where: str = "board") -> BoardSpec:
        if not isinstance(data, dict):
            raise CalibrationError(f"{where}: not a board file (a mapping with kind, squares_x, squares_y, "
                                   "square_m expected)")
        kind = data.get("kind")
        missing = [k for k in ("kind", "squares_x", "squares_y", "square_m") if k not in data]
        if kind == "charuco":
            missing += [k for k in ("marker_m", "dictionary") if k not in data]
        if missing:
            raise CalibrationError(f"{where}: missing {', '.join(missing)} (a board file from "
                                   "`ftground calibrate board` has them)")
        legacy = data.get("legacy_pattern", False)
        if not isinstance(legacy, bool):
            raise CalibrationError(f"{where}: legacy_pattern must be true or false, got {legacy!r}")
        try:
            sq = _as_float(data["square_m"], "square_m")
            marker = _as_float(data.get("marker_m", 0.0), "marker_m")
            spec = cls(str(kind), data["squares_x"], data["squares_y"], sq, marker,
                       str(data.get("dictionary", DEFAULT_DICTIONARY)), legacy)
        except CalibrationError as exc:
            raise CalibrationError(f"{where}: {exc}") from None
        if kind == "chessboard" and "inner_corners" in data and list(data["inner_corners"]) != list(spec.inner):
            raise CalibrationError(f"{where}: inner_corners {data['inner_corners']} disagrees with "
                                   f"{spec.squares_x} x {spec.squares_y} squares")
        return spec

    @classmethod
    def load(cls, path: str | Path) -> BoardSpec:
        path = Path(path)
        if not path.exists() and not path.is_symlink():
            raise CalibrationError(f"{path}: no such board file (make one with `ftground calibrate board`, or "
                                   "give chessboard:COLSxROWS:SQUARE_MM)")
        try:
            data = load_yaml(read_input_text(path, MAX_BOARD_FILE_BYTES, "board file"), path, "board file")
        except InputFileError as exc:
            raise CalibrationError(str(exc)) from None
        return cls.from_dict(data, str(path))


@lru_cache(maxsize=32)
def _cv_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    from onboard.vision.pad import aruco_dictionary
    b = cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), float(spec.square_m), float(spec.marker_m),
                               aruco_dictionary(spec.dictionary))
    b.setLegacyPattern(bool(spec.legacy_pattern))
    return b


def _positive(v: Any) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _as_float(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CalibrationError(f"{what} must be a number, got {v!r}")
    return float(v)


def _grid(text: str, what: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX*]\s*(\d+)\s*", text)
    if not m:
        raise CalibrationError(f"{what} must be COLSxROWS like 7x5, got '{text}'")
    return int(m.group(1)), int(m.group(2))


def _mm_value(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise CalibrationError(f"{what} must be a number of mm, got '{text}'") from None
    if not (math.isfinite(v) and v > 0):
        raise CalibrationError(f"{what} must be a positive number of mm, got '{text}'")
    return v / 1e3


def charuco_spec(squares: str = "7x5", square_mm: float = 30.0, marker_mm: float = 22.0,
                 dictionary: str = DEFAULT_DICTIONARY, legacy: bool = False) -> BoardSpec:
    """A ChArUco spec from the CLI's options (squares ``COLSxROWS``, sizes in mm)."""
    sx, sy = _grid(squares, "--squares")
    for what, v in (("--square-mm", square_mm), ("--marker-mm", marker_mm)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise CalibrationError(f"{what} must be a positive number of mm, got {v}")
    return BoardSpec("charuco", sx, sy, square_mm / 1e3, marker_mm / 1e3, dictionary, legacy)


def parse_board(text: str | Path, legacy: bool | None = None) -> BoardSpec:
    """A board from ``--board``: a board.yaml path, ``chessboard:COLSxROWS:SQUARE_MM`` (inner corners), or
    ``charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT][:legacy]`` (squares). ``legacy`` overrides the layout."""
    s = str(text).strip()
    low = s.lower()
    if low.startswith("chessboard:"):
        parts = s.split(":")
        if len(parts) != 3:
            raise CalibrationError(f"a chessboard is chessboard:COLSxROWS:SQUARE_MM (inner corners), e.g. "
                                   f"chessboard:9x6:25; got '{s}'")
        c, r = _grid(parts[1], "the chessboard's inner corners")
        if legacy:
            raise CalibrationError("--legacy applies to ChArUco boards only, not to a plain chessboard")
        return BoardSpec("chessboard", c + 1, r + 1, _mm_value(parts[2], "the chessboard's square size"))
    if low.startswith("charuco:"):
        parts = s.split(":")
        flags = [p for p in parts[4:] if p.lower() == "legacy"]
        rest = [p for p in parts[4:] if p.lower() != "legacy"]
        if len(parts) < 4 or len(rest) > 1:
            raise CalibrationError(f"a ChArUco board is charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT][:legacy] "
                                   f"(squares), e.g. charuco:7x5:30:22:DICT_5X5_100; got '{s}'")
        sx, sy = _grid(parts[1], "the ChArUco board's squares")
        spec = BoardSpec("charuco", sx, sy, _mm_value(parts[2], "the square size"), _mm_value(parts[3], "the marker size"),
                         rest[0] if rest else DEFAULT_DICTIONARY, bool(flags))
    else:
        spec = BoardSpec.load(s)
    if legacy is not None and legacy != spec.legacy_pattern:
        if spec.kind != "charuco":
            raise CalibrationError("--legacy applies to ChArUco boards only, not to a plain chessboard")
        spec = BoardSpec(spec.kind, spec.squares_x, spec.squares_y, spec.square_m, spec.marker_m, spec.dictionary,
                         legacy)
    return spec
