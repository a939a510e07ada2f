"""Camera calibration: boards, their print files, detection, view selection, calibration, a verdict.

Boards
------
A :class:`BoardSpec` is either a **ChArUco** board (a chessboard with an ArUco marker
in each white square, OpenCV's ``cv2.aruco.CharucoBoard``) or a plain **chessboard**.
Both are described by their squares: ``squares_x`` across (columns), ``squares_y``
down (rows), ``square_m`` the side of a square; a chessboard's *inner corners* are
``(squares_x - 1) x (squares_y - 1)`` (what ``chessboard:COLSxROWS:SQUARE_MM`` and
OpenCV's ``patternSize`` count). ``board.yaml`` holds the spec in metres.

Board frame (this module): origin at the outer top-left corner of the top-left square,
x to the right of the printed sheet, y toward its bottom, z into the board (OpenCV's
ChArUco frame; right-handed). Inner corner ``(i, j)`` (column, row) is at
``((i + 1) s, (j + 1) s, 0)`` and has id ``j * (squares_x - 1) + i``.

OpenCV 4.6 changed where the markers of a ChArUco board with an **even number of
rows** go; boards printed by older OpenCV or by tools that follow it (calib.io) need
``legacy_pattern: true`` (``--legacy``). A mismatch is silent in OpenCV (markers are
found, corners are not); :func:`diagnose_no_board` names it.

Print files (:func:`write_board_files`) are drawn with the primitives and PDF writer
of :mod:`ftground.padgen` (millimetres, y down) at true scale.

Calibration
-----------
Frames (files, a video, a live camera) -> :func:`detect_board` per frame (corners,
ids, an edge-blur figure) -> :func:`select_views` (drops blurred and near-duplicate
views, and for a video moving ones; spreads a video's views over poses) ->
:func:`calibrate_views` (``cv2.calibrateCameraExtended``; outlier views, then, in a
good fit, single misplaced corners left out and the fit redone) -> :func:`judge`
(good / usable / poor against :data:`BARS`, with advice) -> :func:`camera_file_extra`
(the quality figures for ``save_opencv``/``save_ros``). :func:`run_calibration` does
it all; :func:`write_report` draws the pictures.

Synthetic views for tests and the benchmark: :class:`BoardRenderer`,
:func:`random_board_poses`, :func:`render_board_views`, :func:`synthetic_camera`,
:func:`intrinsic_errors`.

Units: pixels for image quantities, metres for the board (mm only at the CLI and on
the printed label). Every random thing takes a ``numpy.random.Generator``.
"""

from __future__ import annotations

import datetime as _dt
import glob as _glob
import math
import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
import yaml

from onboard.vision.camera import CameraModel

BOARD_FILE = "board.yaml"
#: the file names :func:`write_board_files` writes into its folder
BOARD_FILE_NAMES = {"pdf": "board.pdf", "svg": "board.svg", "png": "board.png", "yaml": BOARD_FILE}
DEFAULT_DICTIONARY = "DICT_5X5_100"  # not the pad's DICT_4X4_50: a board in view is never taken for the pad
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm")
#: least number of corners a ChArUco view needs (and not all on one line)
MIN_CORNERS = 6
#: least number of views :func:`calibrate_views` accepts (the verdict wants many more)
MIN_VIEWS = 4
#: regions of the image named in the coverage figures and advice (3 x 3, rows top to bottom)
REGION_NAMES = (("top-left", "top", "top-right"), ("left", "centre", "right"),
                ("bottom-left", "bottom", "bottom-right"))
#: a region counts as covered (in the advice and the heat map) when this fraction of it lies under some view's board
REGION_COVERED = 0.5
CORNER_NAMES = ("top-left", "top-right", "bottom-left", "bottom-right")


class CalibrationError(ValueError):
    """Bad input to the calibration (board spec, files, too few views), with the reason."""


# =========================================================================== boards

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
            raise CalibrationError(f"the marker ({_mm(self.marker_m * 1e3)} mm) must be positive and at most 95 % "
                                   f"of the square ({_mm(self.square_m * 1e3)} mm); 70-80 % is usual")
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
        s = _mm(self.square_m * 1e3)
        if self.kind == "chessboard":
            c, r = self.inner
            return (f"chessboard {c} x {r} inner corners ({self.squares_x} x {self.squares_y} squares of {s} mm)")
        layout = "legacy (pre-4.6) layout" if self.legacy_pattern else "OpenCV >= 4.6 layout"
        return (f"ChArUco {self.squares_x} x {self.squares_y} squares of {s} mm, markers {_mm(self.marker_m * 1e3)} mm, "
                f"{self.dictionary}, {layout}")

    def spec_text(self) -> str:
        """The board as ``--board`` text: ``chessboard:9x6:25`` or ``charuco:7x5:30:22:DICT_5X5_100[:legacy]``."""
        if self.kind == "chessboard":
            c, r = self.inner
            return f"chessboard:{c}x{r}:{_mm(self.square_m * 1e3)}"
        return (f"charuco:{self.squares_x}x{self.squares_y}:{_mm(self.square_m * 1e3)}:{_mm(self.marker_m * 1e3)}:"
                f"{self.dictionary}" + (":legacy" if self.legacy_pattern else ""))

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

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(f"# Calibration board ({self.describe()}), written by `ftground calibrate board`;\n"
                        "# read by `ftground calibrate run --board board.yaml`. Sizes in metres.\n"
                        + yaml.safe_dump(self.to_dict(), sort_keys=False))
        return path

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
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise CalibrationError(f"{path}: no such board file (make one with `ftground calibrate board`, or "
                                   "give chessboard:COLSxROWS:SQUARE_MM)") from None
        except IsADirectoryError:
            raise CalibrationError(f"{path}: is a folder, not a board file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise CalibrationError(f"{path}: cannot read the board file ({getattr(exc, 'strerror', None) or exc})"
                                   ) from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError:
            raise CalibrationError(f"{path}: not valid YAML, not a board file") from None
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


def _mm(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".")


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


# =========================================================================== the printed board

#: paper sizes tried in order (mm, width x height as printed); the first the sheet fits on is used
_PAPERS = (("A4 portrait", 210.0, 297.0), ("A4 landscape", 297.0, 210.0),
           ("A3 portrait", 297.0, 420.0), ("A3 landscape", 420.0, 297.0))
_PAGE_MARGIN_MM = 8.0  # most printers leave 3-6 mm unprinted


@dataclass(frozen=True)
class BoardSheet:
    """The printable page of a board (mm, origin top-left, y down), drawn with :mod:`ftground.padgen`'s
    primitives; ``board_x_mm``/``board_y_mm`` is where the board frame's origin lies on the page."""

    spec: BoardSpec
    width_mm: float
    height_mm: float
    paper: str
    board_x_mm: float
    board_y_mm: float
    groups: tuple
    warnings: tuple[str, ...] = ()


def board_drawing(spec: BoardSpec, x0_mm: float = 0.0, y0_mm: float = 0.0) -> list:
    """The board's black areas as padgen groups (squares, then one group per marker), board origin at
    ``(x0_mm, y0_mm)`` on the page (mm, y down)."""
    from ftground.padgen import Group, Rect, marker_rects
    from onboard.vision.pad import marker_cells
    s = spec.square_m * 1e3
    black = spec.black_squares()
    rects = []
    for j in range(spec.squares_y):
        i = 0
        while i < spec.squares_x:  # a run of black squares in a row cannot happen on a chessboard: one rect each
            if black[j, i]:
                rects.append(Rect(x0_mm + i * s, y0_mm + j * s, s, s))
            i += 1
    groups = [Group("squares", tuple(rects))]
    for mid, x, y, side in spec.markers_m():
        groups.append(Group(f"marker-{mid}", tuple(marker_rects(x0_mm + x * 1e3, y0_mm + y * 1e3, side * 1e3,
                                                                marker_cells(spec.dictionary, mid)))))
    return groups


def build_board_sheet(spec: BoardSpec) -> BoardSheet:
    """Lay out the page: the board, a label (what it is, "print at 100 %") and a 100 mm scale bar below it.

    The page is A4 or A3 (portrait or landscape, the first that holds it with 8 mm
    margins) so that a printer prints it at 100 % without scaling; a larger board gets a
    page of its own size. Nothing else comes nearer than a quarter of a square (at least
    5 mm) to the board: the white around it is the detector's quiet zone.
    """
    from ftground.padgen import Group, Line, Rect, Text, text_width_mm
    bw, bh = (v * 1e3 for v in spec.size_m)
    quiet = max(5.0, 0.25 * spec.square_m * 1e3)
    if spec.kind == "charuco":
        what = (f"ChArUco board {spec.squares_x} x {spec.squares_y} squares of {_mm(spec.square_m * 1e3)} mm, "
                f"ArUco markers {_mm(spec.marker_m * 1e3)} mm from {spec.dictionary} (ids 0..{spec.n_markers - 1}), "
                + ("legacy (pre-OpenCV 4.6) layout" if spec.legacy_pattern else "OpenCV >= 4.6 layout"))
    else:
        c, r = spec.inner
        what = (f"Chessboard {spec.squares_x} x {spec.squares_y} squares of {_mm(spec.square_m * 1e3)} mm: "
                f"{c} x {r} inner corners (--board chessboard:{c}x{r}:{_mm(spec.square_m * 1e3)})")
    lines = [(4.5, True, "PRINT AT 100 % (actual size, no fit to page): the scale bar must measure 100 mm"),
             (3.2, False, what),
             (3.2, False, f"board {_mm(bw)} x {_mm(bh)} mm. Glue it flat on a rigid panel; measure a square and "
                          f"give the measured size if it differs. Board file: {BOARD_FILE_NAMES['yaml']}")]
    bar = "100 mm (scale bar: check it with a ruler)"
    warnings: list[str] = []

    def font_scale(avail_w: float) -> float:
        """Font scale so every label line fits ``avail_w`` (1: as designed)."""
        widest = max(text_width_mm(t, sz, b) for sz, b, t in lines)
        return min(1.0, avail_w / widest, (avail_w - 104.0) / text_width_mm(bar, 3.2))

    def label_h(scale: float) -> float:
        return sum(sz * scale * 1.45 for sz, _, _ in lines) + 5.0 + 2.5

    chosen = None
    for paper, pw, ph in _PAPERS:
        avail_w = pw - 2 * _PAGE_MARGIN_MM
        sc = font_scale(avail_w)
        if bw <= avail_w and sc >= 0.6 and bh + quiet + label_h(sc) <= ph - 2 * _PAGE_MARGIN_MM:
            chosen = (paper, pw, ph)
            break
    if chosen is None:
        pw = max(bw, 200.0) + 2 * _PAGE_MARGIN_MM
        ph = bh + quiet + label_h(font_scale(pw - 2 * _PAGE_MARGIN_MM)) + 2 * _PAGE_MARGIN_MM
        chosen = (f"custom {_mm(pw)} x {_mm(ph)} mm", pw, ph)
        warnings.append(f"the board ({_mm(bw)} x {_mm(bh)} mm) does not fit on A3: the PDF page is "
                        f"{_mm(pw)} x {_mm(ph)} mm; have it printed at 100 % (a plotter or print shop)")
    paper, pw, ph = chosen
    scale = font_scale(pw - 2 * _PAGE_MARGIN_MM)
    bx = (pw - bw) / 2.0
    by = _PAGE_MARGIN_MM + max(0.0, (ph - 2 * _PAGE_MARGIN_MM - bh - quiet - label_h(scale)) / 3.0)
    groups = board_drawing(spec, bx, by)
    lx = min(bx, (pw - max(text_width_mm(t, sz * scale, b) for sz, b, t in lines)) / 2.0)
    lx = max(lx, _PAGE_MARGIN_MM)
    y = by + bh + quiet
    label = []
    for sz, bold, t in lines:
        y += sz * scale * 1.45
        label.append(Text(lx, y, sz * scale, t, bold=bold))
    groups.append(Group("label", tuple(label)))
    bar_y = y + 5.0
    ticks = [Line(lx + 10.0 * i, bar_y - (2.5 if i % 5 == 0 else 1.5), lx + 10.0 * i, bar_y, 0.25) for i in range(11)]
    groups.append(Group("scale-bar", (Rect(lx, bar_y, 100.0, 2.5), *ticks,
                                      Text(lx + 104.0, bar_y + 2.5, 3.2 * scale, bar))))
    # grey ticks off the board's outer corners, beyond the quiet zone: where the board is
    gap, length = quiet, 4.0
    ticks = []
    for cx, sx in ((bx, -1), (bx + bw, 1)):
        for cy, sy in ((by, -1), (by + bh, 1)):
            ticks.append(Line(cx + sx * gap, cy, cx + sx * (gap + length), cy, 0.2, grey=0.5))
            ticks.append(Line(cx, cy + sy * gap, cx, cy + sy * (gap + length), 0.2, grey=0.5))
    if bx - gap - length >= 2.0 and by - gap - length >= 2.0:
        groups.append(Group("corner-marks", tuple(ticks)))
    return BoardSheet(spec, pw, ph, paper, bx, by, tuple(groups), tuple(warnings))


def _sheet_title(spec: BoardSpec) -> str:
    return f"Calibration board: {spec.describe()} - print at 100 %"


def board_pdf(sheet: BoardSheet) -> bytes:
    """The page as a one-page PDF at true scale (padgen's writer)."""
    from ftground import padgen
    body = "\n".join(padgen._pdf_ops(sheet.groups, sheet.height_mm)) + "\n"
    k = padgen.PT_PER_MM
    return padgen._pdf_document([(sheet.width_mm * k, sheet.height_mm * k, body)], _sheet_title(sheet.spec))


def board_svg(sheet: BoardSheet) -> str:
    """The page as SVG, 1 user unit = 1 mm (padgen's writer, given a stand-in for the pad layout; the
    title is the board's)."""
    from ftground import padgen
    stand_in = SimpleNamespace(width_mm=sheet.width_mm, height_mm=sheet.height_mm, groups=sheet.groups,
                               layout=SimpleNamespace(dictionary=sheet.spec.dictionary, markers=()))
    text = padgen.sheet_svg(stand_in)  # type: ignore[arg-type]
    return re.sub(r"<title>.*?</title>", f"<title>{padgen._x(_sheet_title(sheet.spec))}</title>", text, count=1)


def board_texture(spec: BoardSpec, px_per_square: int, margin_squares: float = 1.0) -> tuple[np.ndarray, float]:
    """Top view of the board on white (uint8, 255 white) with ``px_per_square`` pixels per square and a white
    margin of ``margin_squares`` squares; returns the image and the margin in pixels (the board origin sits
    at pixel corner ``(margin, margin)``). Drawn from :func:`board_drawing`: a pixel is black when its centre
    is inside a black rectangle, so square edges fall on pixel edges exactly."""
    pps = int(px_per_square)
    if pps < 4:
        raise ValueError("px_per_square must be at least 4")
    m = int(round(margin_squares * pps))
    w, h = spec.squares_x * pps + 2 * m, spec.squares_y * pps + 2 * m
    img = np.full((h, w), 255, np.uint8)
    k = pps / (spec.square_m * 1e3)  # px per mm
    for g in board_drawing(spec, 0.0, 0.0):
        for r in g.items:
            x0, x1 = math.ceil(r.x_mm * k - 0.5 - 1e-9), math.ceil((r.x_mm + r.w_mm) * k - 0.5 - 1e-9)
            y0, y1 = math.ceil(r.y_mm * k - 0.5 - 1e-9), math.ceil((r.y_mm + r.h_mm) * k - 0.5 - 1e-9)
            img[m + y0:m + y1, m + x0:m + x1] = round(255 * r.grey)
    return img, float(m)


@dataclass
class BoardFiles:
    out_dir: Path
    files: dict[str, Path]
    bytes: dict[str, int]
    paper: str
    page_mm: tuple[float, float]
    warnings: list[str]

    def to_dict(self, spec: BoardSpec) -> dict:
        return {"out": str(self.out_dir), "files": {k: str(v) for k, v in self.files.items()}, "bytes": self.bytes,
                "paper": self.paper, "page_mm": [round(v, 3) for v in self.page_mm], "board": spec.to_dict(),
                "board_spec": spec.spec_text(), "description": spec.describe(), "warnings": self.warnings}


def write_board_files(spec: BoardSpec, out_dir: str | Path) -> BoardFiles:
    """Write ``board.pdf``, ``board.svg`` (vector, true scale), ``board.png`` (preview) and ``board.yaml``."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise CalibrationError(f"{out_dir}: is a file, not a folder (--out needs a folder)")
    sheet = build_board_sheet(spec)
    pdf = board_pdf(sheet)
    svg = board_svg(sheet).encode("utf-8")
    pps = max(8, min(200, int(2400 / max(spec.squares_x, spec.squares_y))))
    tex, _ = board_texture(spec, pps, margin_squares=0.5)
    ok, png = cv2.imencode(".png", tex)
    if not ok:
        raise CalibrationError("could not encode the PNG preview")
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {k: out_dir / v for k, v in BOARD_FILE_NAMES.items()}
    files["pdf"].write_bytes(pdf)
    files["svg"].write_bytes(svg)
    files["png"].write_bytes(png.tobytes())
    spec.save(files["yaml"])
    return BoardFiles(out_dir, files, {k: p.stat().st_size for k, p in files.items()}, sheet.paper,
                      (sheet.width_mm, sheet.height_mm), list(sheet.warnings))


# =========================================================================== detection

@dataclass
class Detection:
    """What one frame gave: the board's corners or the reason there are none.

    ``ids`` index :meth:`BoardSpec.corner_points_m`; ``image_px`` (n, 2) are pixel
    coordinates (pixel centres at integers); ``blur_px`` is the edge blur (the sigma of
    a Gaussian edge, px) measured at the corners; ``markers`` the ArUco markers seen.
    """

    source: str
    size: tuple[int, int] | None = None
    ids: np.ndarray | None = None
    image_px: np.ndarray | None = None
    object_m: np.ndarray | None = None
    blur_px: float = float("nan")
    markers: int = 0
    reason: str | None = None
    index: int = 0  # frame number (video) or file order
    motion_px: float | None = None  # corner motion since the previous examined frame (video)
    corners_rejected: int = 0  # corners the calibration left out as misplaced

    @property
    def found(self) -> bool:
        return self.image_px is not None

    @property
    def n(self) -> int:
        return 0 if self.image_px is None else len(self.image_px)


def _corner_spacing_px(det_px: np.ndarray, ids: np.ndarray, spec: BoardSpec) -> float:
    """Median image distance (px) between corners that are neighbours on the board."""
    cols = spec.inner[0]
    pos = {int(i): p for i, p in zip(ids, det_px)}
    d = [np.linalg.norm(pos[i + 1] - p) for i, p in pos.items() if (i % cols) < cols - 1 and (i + 1) in pos]
    d += [np.linalg.norm(pos[i + cols] - p) for i, p in pos.items() if (i + cols) in pos]
    return float(np.median(d)) if d else 10.0


def edge_blur_px(gray: np.ndarray, corners_px: np.ndarray, spacing_px: float, max_corners: int = 40) -> float:
    """Edge blur (px, the sigma of a Gaussian-blurred step) around the corners, median over corners.

    For a step of contrast C blurred with sigma s the steepest grey slope is C / (s sqrt(2 pi)),
    so s = C / (sqrt(2 pi) max|grad|), measured in a window of about a third of a square
    around each corner, separately for the board's two edge directions (the two peaks of the
    gradients' orientations) and the worse one taken: motion blur smears the edges across
    the motion and leaves the others sharp. A sharp edge sampled by pixels reads about 0.8 px;
    the window caps the figure near a third of a square.
    """
    h, w = gray.shape[:2]
    r = int(np.clip(0.35 * spacing_px, 3, 15))
    pts = np.asarray(corners_px, dtype=float).reshape(-1, 2)
    if len(pts) > max_corners:
        pts = pts[np.linspace(0, len(pts) - 1, max_corners).round().astype(int)]
    sig = []
    for x, y in pts:
        xi, yi = int(round(x)), int(round(y))
        if xi - r - 1 < 0 or yi - r - 1 < 0 or xi + r + 2 > w or yi + r + 2 > h:
            continue
        p = gray[yi - r - 1:yi + r + 2, xi - r - 1:xi + r + 2].astype(np.float32)
        gx = 0.5 * (p[1:-1, 2:] - p[1:-1, :-2])
        gy = 0.5 * (p[2:, 1:-1] - p[:-2, 1:-1])
        mag = np.hypot(gx, gy)
        q = p[1:-1, 1:-1]
        contrast = float(np.percentile(q, 95) - np.percentile(q, 5))
        if contrast <= 20.0:
            continue
        theta = np.arctan2(gy, gx) % math.pi
        # the two edge directions: the two peaks of the gradient orientations (perspective makes them
        # other than 90 degrees apart)
        hist = np.bincount((theta / math.pi * 36).astype(int).ravel() % 36, weights=mag.ravel(), minlength=36)
        hist = hist + np.roll(hist, 1) + np.roll(hist, -1)
        first = int(np.argmax(hist))
        masked = hist.copy()
        for k in range(-5, 6):  # 25 degrees either side
            masked[(first + k) % 36] = -1.0
        second = int(np.argmax(masked))
        worst = 0.0
        for b in (first, second):
            d = (b + 0.5) * math.pi / 36
            off = np.abs((theta - d + 0.5 * math.pi) % math.pi - 0.5 * math.pi)
            sel = mag[off < math.radians(12.5)]
            if sel.size < 4:
                continue
            g = float(np.percentile(sel, 95))
            if g > 0.0:
                worst = max(worst, contrast / (math.sqrt(2 * math.pi) * g))
        if worst > 0.0:
            sig.append(worst)
    return float(np.median(sig)) if sig else float("nan")


class BoardDetector:
    """Finds one board in grey frames: ChArUco through ``cv2.aruco.CharucoDetector`` +
    ``matchImagePoints``; a chessboard through ``findChessboardCorners`` (+ ``cornerSubPix``), with
    ``findChessboardCornersSB`` as the fallback where ``checkChessboard`` sees a board. Frames larger than 2000 px are searched at a lower
    resolution and refined at full resolution."""

    def __init__(self, spec: BoardSpec):
        self.spec = spec
        self._points = spec.corner_points_m()
        if spec.kind == "charuco":
            params = cv2.aruco.DetectorParameters()
            cparams = cv2.aruco.CharucoParameters()
            cparams.tryRefineMarkers = True
            cparams.minMarkers = 1
            self._charuco = cv2.aruco.CharucoDetector(spec.cv_board(), cparams, params)

    def detect(self, gray: np.ndarray, source: str = "", index: int = 0) -> Detection:
        if gray.ndim == 3:
            gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
        h, w = gray.shape[:2]
        det = Detection(source, (w, h), index=index)
        if self.spec.kind == "charuco":
            ok = self._detect_charuco(gray, det)
        else:
            ok = self._detect_chessboard(gray, det)
        if ok:
            det.object_m = self._points[det.ids]
            det.blur_px = edge_blur_px(gray, det.image_px, _corner_spacing_px(det.image_px, det.ids, self.spec))
        return det

    def _detect_charuco(self, gray: np.ndarray, det: Detection) -> bool:
        corners, ids, _, m_ids = self._charuco.detectBoard(gray)
        det.markers = 0 if m_ids is None else len(m_ids)
        n = 0 if ids is None else len(ids)
        if det.markers == 0:
            det.reason = f"no board: no {self.spec.dictionary} markers seen"
            return False
        if n == 0:
            det.reason = f"no board: {det.markers} markers seen but no ChArUco corners"
            det.reason += (" (the board may have the other layout: --legacy)" if self.spec.squares_y % 2 == 0
                           else " (the board seen at a steep angle, or another board)")
            return False
        if n < MIN_CORNERS:
            det.reason = f"no board: only {n} corners seen (at least {MIN_CORNERS} needed)"
            return False
        ids = ids.reshape(-1).astype(int)
        if ids.max() >= self.spec.n_corners:
            det.reason = "no board: corner ids beyond this board (wrong board size?)"
            return False
        if self.spec.cv_board().checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
            det.reason = f"no board: the {n} corners seen lie on one line"
            return False
        order = np.argsort(ids)
        ids = ids[order]
        px = corners.reshape(-1, 2).astype(np.float32)[order]
        # refine in a window that stays clear of the markers (they sit (square - marker) / 2 from each corner):
        # OpenCV's own window reaches them at some poses and pulls corners by up to 1-2 px
        spacing = _corner_spacing_px(px.astype(np.float64), ids, self.spec)
        margin = (self.spec.square_m - self.spec.marker_m) / (2.0 * self.spec.square_m) * spacing
        half = int(np.clip(round(0.5 * margin), 2, 10))
        px = cv2.cornerSubPix(gray, px.reshape(-1, 1, 2), (half, half), (-1, -1),
                              (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4))
        det.ids = ids
        det.image_px = px.reshape(-1, 2).astype(np.float64)
        return True

    def _detect_chessboard(self, gray: np.ndarray, det: Detection) -> bool:
        pattern = self.spec.inner
        h, w = gray.shape[:2]
        scale = 1.0
        small = gray
        if max(w, h) > 2000:
            scale = 1600.0 / max(w, h)
            small = cv2.resize(gray, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
        ok, c = cv2.findChessboardCorners(small, pattern, flags=flags)
        refined = False
        if not ok and cv2.checkChessboard(small, pattern):  # the slow detector only where a board may be
            ok, c = cv2.findChessboardCornersSB(small, pattern, flags=cv2.CALIB_CB_NORMALIZE_IMAGE
                                                | cv2.CALIB_CB_ACCURACY)
            refined = ok and scale == 1.0
        if not ok or c is None or len(c) != self.spec.n_corners:
            det.reason = f"no board: no {pattern[0]} x {pattern[1]} inner-corner chessboard found"
            return False
        c = c.reshape(-1, 1, 2).astype(np.float32)
        if scale != 1.0:
            c = ((c + 0.5) / scale - 0.5).astype(np.float32)
        if not refined:
            ids = np.arange(self.spec.n_corners)
            spacing = _corner_spacing_px(c.reshape(-1, 2).astype(float), ids, self.spec)
            half = int(np.clip(round(0.3 * spacing), 2, 11))
            c = cv2.cornerSubPix(gray, c, (half, half), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3))
        det.ids = np.arange(self.spec.n_corners)
        det.image_px = c.reshape(-1, 2).astype(np.float64)
        return True


def detect_board(gray: np.ndarray, spec: BoardSpec, source: str = "") -> Detection:
    """:class:`BoardDetector` on one frame (make one detector for many frames)."""
    return BoardDetector(spec).detect(gray, source)


def diagnose_no_board(frames: Sequence[np.ndarray], spec: BoardSpec) -> str:
    """Why a board is in none of ``frames`` (a few grey frames), as advice: another dictionary's
    markers, the other ChArUco layout, a chessboard of another size, or nothing board-like."""
    from onboard.vision.pad import DICTIONARIES, aruco_dictionary
    if spec.kind == "charuco":
        if spec.squares_y % 2 == 0:
            other = BoardSpec(spec.kind, spec.squares_x, spec.squares_y, spec.square_m, spec.marker_m,
                              spec.dictionary, not spec.legacy_pattern)
            d = BoardDetector(other)
            if any(d.detect(f).found for f in frames):
                return ("the images show this board with the " + ("OpenCV >= 4.6" if spec.legacy_pattern else
                        "legacy (pre-4.6)") + " layout: " + ("drop --legacy" if spec.legacy_pattern else
                                                             "add --legacy") + " (or set legacy_pattern in board.yaml)")
        det = cv2.aruco.ArucoDetector(aruco_dictionary(spec.dictionary))
        ids_seen: set[int] = set()
        for f in frames:
            _, ids, _ = det.detectMarkers(f)
            if ids is not None:
                ids_seen |= {int(i) for i in ids.ravel()}
        if ids_seen:
            beyond = sorted(i for i in ids_seen if i >= spec.n_markers)
            if beyond:
                return (f"markers of {spec.dictionary} with ids up to {max(ids_seen)} are seen but this board has ids "
                        f"0..{spec.n_markers - 1}: the board has more squares than {spec.squares_x} x {spec.squares_y}")
            return (f"markers of {spec.dictionary} are seen but the board's corners are not: check the squares "
                    f"({spec.squares_x} x {spec.squares_y}) and the layout (--legacy)")
    # markers of another dictionary (or of any, for a chessboard board file): another board
    for name in ("DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_7X7_250", "DICT_ARUCO_ORIGINAL",
                 "DICT_APRILTAG_36h11"):
        if (spec.kind == "charuco" and name == spec.dictionary) or name not in DICTIONARIES:
            continue
        other_det = cv2.aruco.ArucoDetector(aruco_dictionary(name))
        n = 0
        for f in frames[:2]:
            ids = other_det.detectMarkers(f)[1]
            n += 0 if ids is None else len(ids)
        if n >= 3:
            if spec.kind == "chessboard":
                return (f"markers of {name} are seen: the images show a ChArUco board, not a plain chessboard; give "
                        "its board.yaml or charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT")
            return f"markers of {name} are seen, not of {spec.dictionary}: the board file is for another board"
    # a chessboard of another size (or a plain chessboard photographed for a ChArUco board file)
    for f in frames[:3]:
        try:
            ok, _, meta = cv2.findChessboardCornersSBWithMeta(f, (3, 3), cv2.CALIB_CB_LARGER
                                                              | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE)
        except cv2.error:
            ok = False
        if ok and meta is not None:
            rows, cols = meta.shape[:2]
            if min(rows, cols) < 3 or not cv2.findChessboardCorners(f, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                                                    | cv2.CALIB_CB_NORMALIZE_IMAGE)[0]:
                continue  # not confirmed by the classic detector: texture, not a board
            want = spec.inner if spec.kind == "chessboard" else (spec.squares_x, spec.squares_y)
            if (cols >= rows) != (want[0] >= want[1]):  # the board was seen turned: name it as the spec does
                rows, cols = cols, rows
            if spec.kind == "chessboard":
                return (f"a chessboard of {cols} x {rows} inner corners is seen, not {spec.inner[0]} x "
                        f"{spec.inner[1]}: use --board chessboard:{cols}x{rows}:SQUARE_MM (count the inner corners, "
                        "where four squares meet)")
            return (f"a plain chessboard ({cols} x {rows} inner corners) is seen, not the ChArUco board: use "
                    f"--board chessboard:{cols}x{rows}:SQUARE_MM")
    return "nothing like the board is seen: check that the images show it whole, lit and in focus"


# =========================================================================== frames

@dataclass
class Frame:
    """One input frame: grey image or why it could not be read."""

    source: str
    image: np.ndarray | None
    index: int = 0
    error: str | None = None


def _natural_key(p: str) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p)]


def expand_images(patterns: Iterable[str | Path]) -> list[Path]:
    """Files of glob patterns, folders (their image files) and plain paths, naturally sorted
    (image2 before image10), duplicates removed. Raises :class:`CalibrationError` when nothing matches."""
    out: list[Path] = []
    seen: set[str] = set()
    for pat in patterns:
        s = str(pat)
        p = Path(s).expanduser()
        if p.is_dir():
            found = [str(q) for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS]
            if not found:
                raise CalibrationError(f"{s}: the folder holds no image files ({', '.join(IMAGE_EXTENSIONS[:4])}, ...)")
        elif any(ch in s for ch in "*?["):
            found = [q for q in _glob.glob(str(p), recursive=True) if Path(q).is_file()]
            if not found:
                raise CalibrationError(f"no files match '{s}'")
        elif p.exists():
            if not p.is_file():
                raise CalibrationError(f"{s}: not a file")
            found = [str(p)]
        else:
            raise CalibrationError(f"{s}: no such file")
        for q in sorted(found, key=_natural_key):
            if q not in seen:
                seen.add(q)
                out.append(Path(q))
    if not out:
        raise CalibrationError("no images given (--images 'DIR/*.jpg', --video FILE or --device N)")
    return out


def frames_from_files(paths: Sequence[Path]) -> Iterator[Frame]:
    """Grey frames of image files, named by file name (by path where two files share a name)."""
    unique = len({Path(p).name for p in paths}) == len(paths)
    for i, p in enumerate(paths):
        p = Path(p)
        name = p.name if unique else str(p)
        try:
            size = p.stat().st_size
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) if size else None
        except (OSError, cv2.error) as exc:
            yield Frame(name, None, i, f"cannot read: {getattr(exc, 'strerror', None) or exc}")
            continue
        if img is None:
            yield Frame(name, None, i, "cannot read: not an image OpenCV can read" if size else
                        "cannot read: empty file")
        else:
            yield Frame(name, img, i)


def open_capture(video: str | Path | None = None, device: int | None = None) -> cv2.VideoCapture:
    """A ``cv2.VideoCapture`` of a video file or a camera number; :class:`CalibrationError` if it does not
    open or gives no frame. FFmpeg's own log lines are silenced (``OPENCV_FFMPEG_LOGLEVEL``, unless set)."""
    import os
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # read when OpenCV first opens a video
    if video is not None:
        p = Path(video)
        if not p.is_file():
            raise CalibrationError(f"{p}: no such video file")
        probe = cv2.VideoCapture(str(p))
        ok = probe.isOpened() and probe.read()[0]
        probe.release()
        if not ok:
            raise CalibrationError(f"{p}: OpenCV cannot open it as a video (not a video, or a codec it lacks)")
        return cv2.VideoCapture(str(p))
    cap = cv2.VideoCapture(int(device))  # type: ignore[arg-type]
    if not cap.isOpened():
        raise CalibrationError(f"camera {device}: cannot open it (no such device, busy, or no permission)")
    return cap


def frames_from_capture(cap: cv2.VideoCapture, name: str, step: int = 1, duration_s: float | None = None,
                        max_frames: int | None = None) -> Iterator[Frame]:
    """Every ``step``-th frame of a capture (grey), until it ends, ``duration_s`` of wall time passed
    (live cameras) or ``max_frames`` frames were yielded."""
    t0 = time.monotonic()
    i = n = 0
    try:
        while True:
            if duration_s is not None and time.monotonic() - t0 > duration_s:
                break
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            if i % step == 0:
                gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
                yield Frame(f"{name} frame {i}", gray, i)
                n += 1
                if max_frames is not None and n >= max_frames:
                    break
            i += 1
    finally:
        cap.release()


# =========================================================================== views

@dataclass
class Dropped:
    source: str
    reason: str
    kind: str  # unreadable | no_board | blurred | moving | duplicate | outlier | size


def _signature(det: Detection, spec: BoardSpec) -> np.ndarray | None:
    """Where the board's four outer corners land (px, 8 numbers) by the board-to-image homography."""
    obj = det.object_m[:, :2]
    H, _ = cv2.findHomography(obj, det.image_px, 0)
    if H is None:
        return None
    bw, bh = spec.size_m
    quad = np.array([[0, 0], [bw, 0], [bw, bh], [0, bh]], float).reshape(-1, 1, 2)
    return cv2.perspectiveTransform(quad, H).reshape(-1)


def view_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance (px) between the board corners of two signatures; 180 degrees of in-plane turn
    are ignored (a chessboard's corners may come in either order)."""
    a4, b4 = a.reshape(4, 2), b.reshape(4, 2)
    return float(min(np.linalg.norm(a4 - np.roll(b4, k, axis=0), axis=1).mean() for k in (0, 2)))


def select_views(detections: Sequence[Detection], spec: BoardSpec, *, max_blur_px: float = 2.5,
                 duplicate_frac: float = 0.02, max_views: int | None = None, still_px: float | None = None
                 ) -> tuple[list[Detection], list[Dropped]]:
    """Keep well-spread, sharp (and, for video, still) views; every other view gets a reason.

    - blurred: :attr:`Detection.blur_px` above ``max_blur_px``;
    - moving (video, ``still_px`` given): corners moved more than ``still_px`` px per frame;
    - near-duplicate: its board lies within ``duplicate_frac`` of the image diagonal
      (mean over the board's four corners) of a view kept before it; views are taken
      sharpest and fullest first;
    - with ``max_views``: farthest-point sampling over the kept views' board positions.
    """
    dropped: list[Dropped] = []
    cand: list[tuple[Detection, np.ndarray]] = []
    for d in detections:
        if not d.found:
            continue
        if not (d.blur_px <= max_blur_px):  # NaN (no measurable edge) counts as blurred
            dropped.append(Dropped(d.source, f"blurred (edge blur {d.blur_px:.1f} px, limit {max_blur_px:g} px)"
                                   if math.isfinite(d.blur_px) else "blurred (no sharp edge found)", "blurred"))
            continue
        if still_px is not None and (d.motion_px is None or d.motion_px > still_px):
            dropped.append(Dropped(d.source, "moving (no still frame before it)" if d.motion_px is None else
                                   f"moving (corners moved {d.motion_px:.1f} px/frame, limit {still_px:g})", "moving"))
            continue
        sig = _signature(d, spec)
        if sig is None:
            dropped.append(Dropped(d.source, "degenerate corner layout", "no_board"))
            continue
        cand.append((d, sig))
    if not cand:
        return [], dropped
    diag = math.hypot(*cand[0][0].size)
    thresh = duplicate_frac * diag
    order = sorted(range(len(cand)), key=lambda k: (-cand[k][0].n, cand[k][0].blur_px, cand[k][0].index))
    kept: list[int] = []
    for k in order:
        near = [(view_distance(cand[k][1], cand[j][1]), j) for j in kept]
        if near and min(near)[0] < thresh:
            dist, j = min(near)
            dropped.append(Dropped(cand[k][0].source, f"near-duplicate of {cand[j][0].source} (board "
                                   f"{dist:.0f} px from it)", "duplicate"))
        else:
            kept.append(k)
    if max_views is not None and len(kept) > max_views:
        chosen = [kept[0]]
        dmin = np.array([view_distance(cand[k][1], cand[chosen[0]][1]) for k in kept])
        while len(chosen) < max_views:
            nxt = int(np.argmax(dmin))
            chosen.append(kept[nxt])
            dmin = np.minimum(dmin, [view_distance(cand[k][1], cand[kept[nxt]][1]) for k in kept])
        for k in kept:
            if k not in chosen:
                dropped.append(Dropped(cand[k][0].source, f"not needed (the {max_views} best-spread views were "
                                       "kept)", "duplicate"))
        kept = chosen
    views = sorted((cand[k][0] for k in kept), key=lambda d: d.index)
    return views, dropped


# =========================================================================== calibration

#: names of the intrinsics in OpenCV's order of ``stdDeviationsIntrinsics``
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


@dataclass
class CalibrationResult:
    """A calibration and its quality figures (pixels unless named otherwise)."""

    camera: CameraModel
    spec: BoardSpec
    rms_px: float
    views: list[Detection]
    per_view_px: np.ndarray
    std: dict[str, float]  # standard deviation of each intrinsic (px; distortion dimensionless)
    dropped: list[Dropped]
    coverage: float  # fraction of the image area under at least one view's board
    regions: np.ndarray  # (3, 3) coverage fraction of each region (REGION_NAMES)
    count_map: np.ndarray  # views covering each cell of a coarse grid (for the heat map)
    cell_px: int
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    dist_coeffs: int
    seconds: float
    outlier_rounds: int = 0
    verdict: Verdict | None = None

    @property
    def image_size(self) -> tuple[int, int]:
        return self.camera.width, self.camera.height

    @property
    def rel_std(self) -> dict[str, float]:
        """Standard deviation over value of fx, fy, cx, cy."""
        vals = {"fx": self.camera.fx, "fy": self.camera.fy, "cx": self.camera.cx, "cy": self.camera.cy}
        return {k: self.std[k] / abs(v) if v else float("inf") for k, v in vals.items()}


def _calib_flags(dist_coeffs: int) -> int:
    if dist_coeffs == 4:
        return cv2.CALIB_FIX_K3
    if dist_coeffs == 5:
        return 0
    if dist_coeffs == 8:
        return cv2.CALIB_RATIONAL_MODEL
    raise CalibrationError(f"--dist-coeffs must be 4 (k1 k2 p1 p2), 5 (and k3) or 8 (rational), got {dist_coeffs}")


def coverage_maps(views: Sequence[Detection], size: tuple[int, int], cell_px: int | None = None
                  ) -> tuple[np.ndarray, int, float, np.ndarray]:
    """Views covering each cell of a coarse grid (the convex hull of each view's corners), the cell size
    (px), the covered fraction of the image and the (3, 3) covered fraction of each region."""
    w, h = size
    cell = cell_px or max(2, int(round(max(w, h) / 320)))
    gw, gh = math.ceil(w / cell), math.ceil(h / cell)
    count = np.zeros((gh, gw), np.int32)
    tmp = np.zeros((gh, gw), np.uint8)
    for v in views:
        hull = cv2.convexHull(((v.image_px + 0.5) / cell * 16).round().astype(np.int32).reshape(-1, 1, 2))
        tmp[:] = 0
        cv2.fillConvexPoly(tmp, hull, 1, lineType=cv2.LINE_8, shift=4)
        count += tmp
    covered = count > 0
    xs = np.linspace(0, gw, 4).round().astype(int)
    ys = np.linspace(0, gh, 4).round().astype(int)
    regions = np.array([[covered[ys[r]:ys[r + 1], xs[c]:xs[c + 1]].mean() for c in range(3)] for r in range(3)])
    return count, cell, float(covered.mean()), regions


def calibrate_views(views: Sequence[Detection], spec: BoardSpec, *, dist_coeffs: int = 5,
                    dropped: Sequence[Dropped] = (), outlier_factor: float = 3.0, outlier_floor_px: float = 0.5,
                    max_outlier_frac: float = 0.2, corner_factor: float = 10.0, corner_floor_px: float = 0.75,
                    corner_fit_px: float = 0.5,
                    name: str = "camera", R_b_c: np.ndarray | None = None,
                    t_b_c_m: np.ndarray | None = None) -> CalibrationResult:
    """``cv2.calibrateCameraExtended`` on the views; outlier views, then outlier corners dropped and the fit redone.

    A view is an outlier when its RMS error exceeds ``max(outlier_factor * median,
    median + outlier_floor_px)``; at most ``max_outlier_frac`` of the views go per round
    (the worst first), never below :data:`MIN_VIEWS`, at most 3 rounds. Then, when the
    fit is good (median corner error at most ``corner_fit_px``), single corners whose
    error exceeds ``max(corner_factor * median corner error, corner_floor_px)`` are left
    out (a corner the detector misplaced on a steep, small board) and the fit redone; a
    view left with fewer than :data:`MIN_CORNERS` goes as an outlier. A poor fit keeps
    its corners: there the model (a flat board), not the detector, is usually what is
    wrong, and leaving corners out would only hide it. :attr:`Detection.corners_rejected`
    counts them per view.
    """
    t0 = time.perf_counter()
    flags = _calib_flags(dist_coeffs)
    views = [v for v in views if v.found]
    dropped = list(dropped)
    if len(views) < MIN_VIEWS:
        raise CalibrationError(f"only {len(views)} usable view{'s' if len(views) != 1 else ''}; at least "
                               f"{MIN_VIEWS} are needed (15 or more for a good calibration)")
    sizes = {v.size for v in views}
    if len(sizes) > 1:
        raise CalibrationError("the views have different image sizes: " + ", ".join(f"{a} x {b}" for a, b in sizes))
    size = views[0].size

    def fit(vs: list[Detection]):
        obj = [v.object_m.astype(np.float32).reshape(-1, 1, 3) for v in vs]
        img = [v.image_px.astype(np.float32).reshape(-1, 1, 2) for v in vs]
        try:
            return cv2.calibrateCameraExtended(obj, img, size, None, None, flags=flags,
                                               criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12))
        except cv2.error as exc:
            raise CalibrationError(f"OpenCV could not calibrate from these views "
                                   f"({str(exc).strip().splitlines()[-1]})") from None

    rounds = 0
    corners_done = False
    while True:
        rms, K, D, rvecs, tvecs, std_in, _, per_view = fit(views)
        per_view = np.asarray(per_view, dtype=float).reshape(-1)
        med = float(np.median(per_view))
        limit = max(outlier_factor * med, med + outlier_floor_px)
        bad = [i for i in np.argsort(-per_view) if per_view[i] > limit]
        room = min(int(max_outlier_frac * len(views)), len(views) - MIN_VIEWS)
        bad = bad[:max(0, room)] if len(bad) > 0 and room > 0 else []
        if bad and rounds < 3 and not corners_done:
            rounds += 1
            for i in bad:
                dropped.append(Dropped(views[i].source, f"outlier (reprojection error {per_view[i]:.2f} px, limit "
                                       f"{limit:.2f} px = max({outlier_factor:g} x median, median + "
                                       f"{outlier_floor_px:g} px))", "outlier"))
            views = [v for i, v in enumerate(views) if i not in set(bad)]
            continue
        if corners_done:
            break
        corners_done = True
        res = [np.linalg.norm(cv2.projectPoints(v.object_m, r, t, K, D)[0].reshape(-1, 2) - v.image_px, axis=1)
               for v, r, t in zip(views, rvecs, tvecs)]
        c_med = float(np.median(np.concatenate(res)))
        c_limit = max(corner_factor * c_med, corner_floor_px)
        if c_med > corner_fit_px or all(float(r.max()) <= c_limit for r in res):
            break
        kept = []
        for v, r in zip(views, res):
            keep = r <= c_limit
            if keep.all():
                kept.append(v)
            elif keep.sum() >= MIN_CORNERS and (spec.kind == "chessboard" or not spec.cv_board()
                                                .checkCharucoCornersCollinear(v.ids[keep].reshape(-1, 1)
                                                                              .astype(np.int32))):
                kept.append(Detection(v.source, v.size, v.ids[keep], v.image_px[keep], v.object_m[keep], v.blur_px,
                                      v.markers, v.reason, v.index, v.motion_px, int((~keep).sum())))
            else:
                dropped.append(Dropped(v.source, f"outlier ({int((~keep).sum())} of {len(keep)} corners off by more "
                                       f"than {c_limit:.2f} px)", "outlier"))
        if len(kept) < MIN_VIEWS:
            break  # keep the fit of all of them: too few views would be left
        views = kept
    D = np.asarray(D, dtype=float).reshape(-1)
    if dist_coeffs == 4:
        D = D[:5]
    D = D[:max(5, dist_coeffs)]
    std_in = np.asarray(std_in, dtype=float).reshape(-1)
    std = {n: float(std_in[i]) for i, n in enumerate(INTRINSIC_NAMES[:4 + len(D)])}
    kwargs: dict[str, Any] = {}
    if R_b_c is not None:
        kwargs["R_b_c"] = R_b_c
    if t_b_c_m is not None:
        kwargs["t_b_c_m"] = t_b_c_m
    K = np.asarray(K, dtype=float)
    K[0, 1] = 0.0
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    K[2, 2] = 1.0
    try:
        camera = CameraModel(size[0], size[1], K, D, name=name, **kwargs)
    except ValueError as exc:
        raise CalibrationError(f"the calibration gave no valid camera ({exc})") from None
    count, cell, cov, regions = coverage_maps(views, size)
    return CalibrationResult(camera, spec, float(rms), list(views), per_view, std, dropped, cov, regions, count, cell,
                             [np.asarray(r).reshape(3) for r in rvecs], [np.asarray(t).reshape(3) for t in tvecs],
                             dist_coeffs, time.perf_counter() - t0, rounds)


def corner_reach_px(views: Sequence[Detection], size: tuple[int, int]) -> dict[str, float]:
    """Distance (px) from each corner of the image to the nearest board corner detected in any view: how far
    the distortion fit extrapolates there."""
    w, h = size
    pts = np.concatenate([v.image_px for v in views]) if views else np.empty((0, 2))
    out = {}
    for name, (x, y) in zip(CORNER_NAMES, ((-0.5, -0.5), (w - 0.5, -0.5), (-0.5, h - 0.5), (w - 0.5, h - 0.5))):
        out[name] = float(np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y))) if len(pts) else float(math.hypot(w, h))
    return out


def distortion_fold(camera: CameraModel) -> float | None:
    """Where OpenCV's radial distortion turns back inside the image, as a fraction of the way from the
    principal point to the farthest image corner (None: monotonic across the whole image).

    A fitted polynomial that folds maps two rays to one pixel: the corners then lie
    beyond the data the fit saw (too few views there, or too many coefficients).
    """
    d = np.zeros(8)
    d[:min(8, camera.dist.size)] = camera.dist[:8]
    k1, k2, _, _, k3, k4, k5, k6 = d  # radial terms only: the fold is radial
    corners = np.array([[-0.5, -0.5], [camera.width - 0.5, -0.5], [-0.5, camera.height - 0.5],
                        [camera.width - 0.5, camera.height - 0.5]])
    r_img = float(max(math.hypot((x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy) for x, y in corners))
    r = np.linspace(0.0, 3.0 * r_img + 0.5, 4000)
    r2 = r * r
    rd = r * (1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3) / (1 + k4 * r2 + k5 * r2 ** 2 + k6 * r2 ** 3)
    inc = np.diff(rd) > 0
    if inc.all():
        return None
    first = int(np.argmin(inc))  # rd rises up to r[first], then falls
    peak = float(rd[first])
    return None if peak >= r_img else peak / r_img


# =========================================================================== verdict

@dataclass(frozen=True)
class Bars:
    """The bars of the verdict: a figure at or better than ``good`` is good, at or better than ``usable``
    usable, otherwise poor; the verdict is the worst figure."""

    rms_px: tuple[float, float] = (0.5, 1.0)
    rel_std: tuple[float, float] = (0.01, 0.03)
    views: tuple[int, int] = (15, 8)
    coverage: tuple[float, float] = (0.6, 0.35)
    corner_reach: tuple[float, float] = (0.10, 0.20)


BARS = Bars()
LEVELS = ("good", "usable", "poor")


@dataclass
class Check:
    name: str
    value: float
    level: str
    text: str
    bars: str


@dataclass
class Verdict:
    level: str  # good | usable | poor
    checks: list[Check]
    advice: list[str]
    retake: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"verdict": self.level,
                "checks": [{"name": c.name, "value": _json_num(c.value), "level": c.level, "text": c.text,
                            "bars": c.bars} for c in self.checks],
                "advice": self.advice, "retake": self.retake}


def _json_num(v: float) -> float | None:
    return None if v is None or not math.isfinite(float(v)) else round(float(v), 6)


def _level_low(v: float, bars: tuple[float, float]) -> str:
    return "good" if v <= bars[0] else ("usable" if v <= bars[1] else "poor")


def _level_high(v: float, bars: tuple[float, float]) -> str:
    return "good" if v >= bars[0] else ("usable" if v >= bars[1] else "poor")


def judge(result: CalibrationResult, bars: Bars = BARS) -> Verdict:
    """Good, usable or poor, figure by figure against ``bars``, and what to do about it."""
    checks: list[Check] = []
    advice: list[str] = []
    retake: list[str] = []
    # reprojection error
    lvl = _level_low(result.rms_px, bars.rms_px)
    checks.append(Check("rms_px", result.rms_px, lvl, f"RMS reprojection error {result.rms_px:.3f} px",
                        f"good <= {bars.rms_px[0]:g} px, usable <= {bars.rms_px[1]:g} px"))
    med = float(np.median(result.per_view_px))
    worst = [i for i in np.argsort(-result.per_view_px)
             if result.per_view_px[i] > max(bars.rms_px[0], 1.5 * med)]
    if lvl != "good":
        names = ", ".join(f"{result.views[i].source} ({result.per_view_px[i]:.2f} px)" for i in worst[:5])
        high = int(np.sum(result.per_view_px > bars.rms_px[1]))
        common = (f" {high} of the {len(result.views)} views are above {bars.rms_px[1]:g} px, so the cause is common "
                  "to the set, not a few bad shots." if high > len(result.views) / 2 else "")
        advice.append("The reprojection error is high: the usual causes are a board that is not flat (glue it on a "
                      "rigid panel), motion blur or rolling shutter (hold the camera and board still), a wrong square "
                      "size, or a board file for another board." + common
                      + (f" Views with the largest errors, to retake: {names}." if names else ""))
        retake += [result.views[i].source for i in worst[:5]]
    # uncertainty of the intrinsics
    rel = result.rel_std
    worst_rel = max(rel.values())
    lvl = _level_low(worst_rel, bars.rel_std)
    checks.append(Check("rel_std", worst_rel, lvl, "relative standard deviation " + ", ".join(
        f"{k} {100 * v:.2f} %" for k, v in rel.items()),
        f"largest of fx, fy, cx, cy: good <= {100 * bars.rel_std[0]:g} %, usable <= {100 * bars.rel_std[1]:g} %"))
    if lvl != "good":
        loose = [k for k, v in rel.items() if v > bars.rel_std[0]]
        advice.append(f"{', '.join(loose)} {'is' if len(loose) == 1 else 'are'} not pinned down: add views with "
                      "the board tilted 30-45 degrees toward each side (left, right, up, down) and at different "
                      "distances; views facing the camera square-on say little about the focal length.")
    # views
    n = len(result.views)
    lvl = _level_high(n, bars.views)
    checks.append(Check("views", n, lvl, f"{n} views used", f"good >= {bars.views[0]}, usable >= {bars.views[1]}"))
    if lvl != "good":
        advice.append(f"Only {n} views were used: take at least {bars.views[0]} sharp views of the whole board, "
                      "each from a different place and angle.")
    # coverage of the image
    lvl = _level_high(result.coverage, bars.coverage)
    checks.append(Check("coverage", result.coverage, lvl, f"{100 * result.coverage:.0f} % of the image area is "
                        "covered by the board in some view",
                        f"good >= {100 * bars.coverage[0]:g} %, usable >= {100 * bars.coverage[1]:g} %"))
    reach = corner_reach_px(result.views, result.image_size)
    diag = math.hypot(*result.image_size)
    worst_reach = max(reach.values()) / diag
    lvl_c = _level_low(worst_reach, bars.corner_reach)
    checks.append(Check("corner_reach", worst_reach, lvl_c, "nearest detected corner to each image corner: " + ", ".join(
        f"{k} {v:.0f} px" for k, v in reach.items()),
        f"farthest of the four, over the image diagonal ({diag:.0f} px): good <= {100 * bars.corner_reach[0]:g} %, "
        f"usable <= {100 * bars.corner_reach[1]:g} %"))
    if lvl_c != "good":
        far = [k for k, v in reach.items() if v / diag > bars.corner_reach[0]]
        advice.append(f"The {', '.join(far)} corner{'s' if len(far) > 1 else ''} of the image "
                      f"{'have' if len(far) > 1 else 'has'} no board corners near {'them' if len(far) > 1 else 'it'}: "
                      "hold the board right into each corner of the image"
                      + (" (a ChArUco board may run off the image; a chessboard must be seen whole)"
                         if result.spec.kind == "chessboard" else " (the board may run off the image there)") + ".")
    lacking = [REGION_NAMES[r][c] for r in range(3) for c in range(3) if result.regions[r, c] < REGION_COVERED
               and not (lvl_c != "good" and REGION_NAMES[r][c] in CORNER_NAMES)]  # the corners have their advice
    if lacking and lvl != "good":
        advice.append(f"No view covers enough of the {', '.join(lacking)} of the image: hold the board so that it "
                      "reaches into " + ("those regions" if len(lacking) > 1 else "that region")
                      + " (the lens distorts most at the edges and corners; a fit without views there extrapolates).")
    # distortion that folds inside the image
    fold = distortion_fold(result.camera)
    checks.append(Check("distortion_monotonic", 0.0 if fold is not None else 1.0, "poor" if fold is not None else "good",
                        "the distortion model is monotonic across the image" if fold is None else
                        f"the distortion model turns back at {100 * fold:.0f} % of the way to the image corners",
                        "must be monotonic across the image"))
    if fold is not None:
        advice.append("The fitted distortion folds inside the image, so the outer part of the image is wrong: add "
                      "views near the image corners, or fit fewer coefficients (--dist-coeffs 4).")
    # dropped views worth retaking
    for d in result.dropped:
        if d.kind in ("blurred", "outlier"):
            retake.append(d.source)
    blurred = [d.source for d in result.dropped if d.kind == "blurred"]
    if blurred:
        advice.append(f"{len(blurred)} view{'s were' if len(blurred) > 1 else ' was'} dropped as blurred ("
                      + ", ".join(blurred[:6]) + ("..." if len(blurred) > 6 else "")
                      + "): focus, more light, shorter exposure, hold still.")
    level = max((c.level for c in checks), key=LEVELS.index)
    seen: set[str] = set()
    retake = [s for s in retake if not (s in seen or seen.add(s))]
    return Verdict(level, checks, advice, retake)


# =========================================================================== the whole run

@dataclass
class RunOutcome:
    detections: list[Detection]
    result: CalibrationResult
    sample: np.ndarray | None  # one used frame (grey), for the report's undistorted picture
    frames: int


def collect(frames: Iterable[Frame], spec: BoardSpec, *, video: bool = False,
            progress: Callable[[int, Detection], None] | None = None, keep_frames: int = 3,
            stop_on_interrupt: bool = False
            ) -> tuple[list[Detection], list[Dropped], dict[str, np.ndarray], list[np.ndarray]]:
    """Detect the board in every frame. Returns the detections, the unreadable frames, the grey images of
    the ``keep_frames`` views with the most corners (by source, fullest first) and up to 3 frames without
    a board (for :func:`diagnose_no_board`). ``stop_on_interrupt``: Ctrl-C ends the frames (a live
    camera) instead of the run."""
    detector = BoardDetector(spec)
    detections: list[Detection] = []
    unreadable: list[Dropped] = []
    best: list[tuple[int, int, str, np.ndarray]] = []  # (corners, -order, source, image): the fullest views
    misses: list[np.ndarray] = []
    prev: Detection | None = None
    first_size: tuple[int, int] | None = None
    try:
        for k, fr in enumerate(frames):
            if fr.image is None:
                unreadable.append(Dropped(fr.source, fr.error or "cannot read", "unreadable"))
                d = Detection(fr.source, None, reason=fr.error, index=fr.index)
            else:
                h, w = fr.image.shape[:2]
                if first_size is None:
                    first_size = (w, h)
                if (w, h) != first_size:
                    d = Detection(fr.source, (w, h), reason=f"image size {w} x {h} differs from the first image's "
                                  f"{first_size[0]} x {first_size[1]}", index=fr.index)
                    unreadable.append(Dropped(fr.source, d.reason, "size"))
                else:
                    d = detector.detect(fr.image, fr.source, fr.index)
                    if d.found:
                        if video and prev is not None and prev.found and fr.index > prev.index:
                            common, ia, ib = np.intersect1d(prev.ids, d.ids, return_indices=True)
                            if len(common) >= 4:
                                move = np.linalg.norm(prev.image_px[ia] - d.image_px[ib], axis=1)
                                d.motion_px = float(np.median(move)) / (fr.index - prev.index)
                        if len(best) < keep_frames or d.n > best[-1][0]:
                            best.append((d.n, -k, fr.source, fr.image))
                            best.sort(key=lambda b: (b[0], b[1]), reverse=True)
                            del best[keep_frames:]
                    elif len(misses) < 3:
                        misses.append(fr.image)
            detections.append(d)
            prev = d
            if progress is not None:
                progress(k, d)
    except KeyboardInterrupt:
        if not stop_on_interrupt:
            raise
    samples = {src: img for _, _, src, img in best}
    return detections, unreadable, samples, misses


def run_calibration(frames: Iterable[Frame], spec: BoardSpec, *, video: bool = False, max_views: int | None = None,
                    max_blur_px: float = 2.5, still_px: float | None = None, dist_coeffs: int = 5,
                    duplicate_frac: float = 0.02, name: str = "camera", R_b_c: np.ndarray | None = None,
                    t_b_c_m: np.ndarray | None = None, bars: Bars = BARS,
                    progress: Callable[[int, Detection], None] | None = None,
                    stop_on_interrupt: bool = False) -> RunOutcome:
    """Detect, select, calibrate and judge. Raises :class:`CalibrationError` for input that cannot give a
    calibration (nothing readable, the board in no frame, too few views), naming why."""
    _calib_flags(dist_coeffs)
    detections, unreadable, samples, misses = collect(frames, spec, video=video, progress=progress,
                                                      stop_on_interrupt=stop_on_interrupt)
    n_frames = len(detections)
    if n_frames == 0:
        raise CalibrationError("no frames to calibrate from (the video is empty or unreadable)")
    if len(unreadable) == n_frames:
        first = unreadable[0]
        raise CalibrationError(f"none of the {n_frames} files can be read as an image ({first.source}: {first.reason})"
                               if n_frames > 1 else f"{first.source}: {first.reason}")
    found = [d for d in detections if d.found]
    if not found:
        what = "frames" if video else "images"
        raise CalibrationError(f"the board ({spec.describe()}) is in none of the {n_frames - len(unreadable)} "
                               f"readable {what}: {diagnose_no_board(misses, spec)}")
    views, dropped = select_views(found, spec, max_blur_px=max_blur_px, duplicate_frac=duplicate_frac,
                                  max_views=max_views, still_px=still_px if video else None)
    no_board = [Dropped(d.source, d.reason or "no board", "no_board") for d in detections
                if not d.found and d.image_px is None and d.reason and d.size is not None
                and not d.reason.startswith("image size")]
    all_dropped = unreadable + no_board + dropped
    if len(views) < MIN_VIEWS:
        why = _summary_of_drops(all_dropped)
        raise CalibrationError(f"only {len(views)} usable view{'s' if len(views) != 1 else ''} of the board in "
                               f"{n_frames} {'frames' if video else 'images'} (at least {MIN_VIEWS} needed, 15 for a "
                               f"good calibration){': ' + why if why else ''}")
    result = calibrate_views(views, spec, dist_coeffs=dist_coeffs, dropped=all_dropped, name=name, R_b_c=R_b_c,
                             t_b_c_m=t_b_c_m)
    result.verdict = judge(result, bars)
    used = {v.source for v in result.views}
    sample = next((img for src, img in samples.items() if src in used), next(iter(samples.values()), None))
    return RunOutcome(detections, result, sample, n_frames)


def _summary_of_drops(dropped: Sequence[Dropped]) -> str:
    counts: dict[str, int] = {}
    for d in dropped:
        counts[d.kind] = counts.get(d.kind, 0) + 1
    words = {"unreadable": "unreadable", "no_board": "without the board", "blurred": "blurred", "moving": "moving",
             "duplicate": "near-duplicates", "outlier": "outliers", "size": "of another size"}
    return ", ".join(f"{n} {words.get(k, k)}" for k, n in counts.items())


def camera_file_extra(result: CalibrationResult) -> dict[str, Any]:
    """The quality figures, as extra nodes of the camera file (:func:`save_opencv` / :func:`save_ros`)."""
    v = result.verdict or judge(result)
    extra: dict[str, Any] = {
        "calibration_time": _dt.datetime.now(_dt.UTC).replace(microsecond=0),
        "calibration_board": result.spec.spec_text(),
        "calibration_verdict": v.level,
        "rms_reprojection_error_px": float(result.rms_px),
        "views_used": len(result.views),
        "per_view_errors_px": np.asarray(result.per_view_px, dtype=float).reshape(1, -1),
        "per_view_sources": [d.source for d in result.views],
        "std_intrinsics": {k: float(s) for k, s in result.std.items()},
        "coverage": float(result.coverage),
        "coverage_regions": np.asarray(result.regions, dtype=float),
        "distortion_coefficients_fitted": int(result.dist_coeffs),
    }
    if result.dropped:
        extra["dropped_views"] = [f"{d.source}: {d.reason}" for d in result.dropped]
    return extra


def result_to_dict(outcome: RunOutcome) -> dict:
    """A JSON-ready summary of a run: camera, figures, per-view errors, dropped views, the verdict."""
    r = outcome.result
    cam = r.camera
    v = r.verdict or judge(r)
    return {
        "verdict": v.level,
        "image_size": [cam.width, cam.height],
        "camera_matrix": cam.K.tolist(),
        "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
        "distortion_coefficients": cam.dist.tolist(),
        "rms_px": round(r.rms_px, 6),
        "std_intrinsics": {k: _json_num(s) for k, s in r.std.items()},
        "rel_std": {k: _json_num(s) for k, s in r.rel_std.items()},
        "views_used": len(r.views),
        "frames": outcome.frames,
        "per_view": [{"source": d.source, "error_px": round(float(e), 4), "corners": d.n,
                      "corners_rejected": d.corners_rejected, "blur_px": _json_num(d.blur_px)}
                     for d, e in zip(r.views, r.per_view_px)],
        "dropped": [{"source": d.source, "kind": d.kind, "reason": d.reason} for d in r.dropped],
        "coverage": round(r.coverage, 4),
        "coverage_regions": {REGION_NAMES[i][j]: round(float(r.regions[i, j]), 3) for i in range(3) for j in range(3)},
        "distortion_fold": _json_num(distortion_fold(cam)) if distortion_fold(cam) is not None else None,
        "board": r.spec.spec_text(),
        "calibration_s": round(r.seconds, 3),
        **{k: val for k, val in v.to_dict().items() if k != "verdict"},
    }


# =========================================================================== report pictures

def write_report(outcome: RunOutcome, out_dir: str | Path) -> dict[str, Path]:
    """``per_view_errors.png``, ``coverage.png`` (heat map with the detected corners) and
    ``undistorted.png`` (a used view and its undistorted image side by side)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = outcome.result
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"{out}: is a file, not a folder (--report needs a folder)")
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    w, h = r.image_size
    v = r.verdict or judge(r)

    # --- per-view errors (used views, then the outliers that were dropped)
    names = [d.source for d in r.views]
    errs = list(r.per_view_px)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.28 * len(names) + 2.0), 4.0), dpi=110)
    colours = ["tab:blue" if e <= BARS.rms_px[0] else ("tab:orange" if e <= BARS.rms_px[1] else "tab:red")
               for e in errs]
    ax.bar(range(len(names)), errs, color=colours)
    ax.axhline(r.rms_px, color="k", lw=1.0, label=f"overall RMS {r.rms_px:.3f} px")
    ax.axhline(BARS.rms_px[0], color="tab:green", ls="--", lw=0.8, label=f"good <= {BARS.rms_px[0]:g} px")
    ax.axhline(BARS.rms_px[1], color="tab:orange", ls="--", lw=0.8, label=f"usable <= {BARS.rms_px[1]:g} px")
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("RMS reprojection error (px)")
    outliers = [d for d in r.dropped if d.kind == "outlier"]
    ax.set_title(f"Per-view reprojection error, {len(names)} views ({v.level})"
                 + (f"; {len(outliers)} outlier views dropped" if outliers else ""))
    ax.legend(fontsize=8)
    fig.tight_layout()
    files["per_view_errors"] = out / "per_view_errors.png"
    fig.savefig(files["per_view_errors"])
    plt.close(fig)

    # --- coverage heat map with the detected corners
    fig, ax = plt.subplots(figsize=(8.0, 8.0 * h / w + 0.8), dpi=110)
    cell = r.cell_px
    im = ax.imshow(r.count_map, extent=(-0.5, r.count_map.shape[1] * cell - 0.5, r.count_map.shape[0] * cell - 0.5,
                                        -0.5), cmap="magma", interpolation="nearest", vmin=0)
    for d in r.views:
        ax.plot(d.image_px[:, 0], d.image_px[:, 1], ".", ms=2.0, color="cyan", alpha=0.8)
    for k in (1, 2):
        ax.axvline(k * w / 3 - 0.5, color="w", lw=0.6, ls=":")
        ax.axhline(k * h / 3 - 0.5, color="w", lw=0.6, ls=":")
    for i in range(3):
        for j in range(3):
            frac = r.regions[i, j]
            ax.text((j + 0.5) * w / 3, (i + 0.5) * h / 3, f"{100 * frac:.0f} %", color="w" if frac >= REGION_COVERED
                    else "tab:red", ha="center", va="center", fontsize=11, fontweight="bold")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_title(f"Coverage: {100 * r.coverage:.0f} % of the image under the board in some view "
                 f"(dots: detected corners)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03, label="views covering")
    fig.tight_layout()
    files["coverage"] = out / "coverage.png"
    fig.savefig(files["coverage"])
    plt.close(fig)

    # --- undistorted sample
    if outcome.sample is not None:
        img = outcome.sample
        und = cv2.undistort(img, r.camera.K, r.camera.dist)
        both = np.hstack([img, np.full((h, 8), 255, np.uint8), und])
        both = cv2.cvtColor(both, cv2.COLOR_GRAY2BGR)
        scale = max(1.0, both.shape[1] / 2400)
        if scale > 1.0:
            both = cv2.resize(both, (round(both.shape[1] / scale), round(both.shape[0] / scale)),
                              interpolation=cv2.INTER_AREA)
        fs = max(0.6, both.shape[0] / 700)
        for x0, text in ((10, "as taken"), (both.shape[1] // 2 + 10, "undistorted (same camera matrix)")):
            cv2.putText(both, text, (x0, round(30 * fs)), cv2.FONT_HERSHEY_SIMPLEX, fs, (0, 0, 255), 2, cv2.LINE_AA)
        files["undistorted"] = out / "undistorted.png"
        if not cv2.imwrite(str(files["undistorted"]), both):
            raise CalibrationError(f"{files['undistorted']}: cannot write")
    return files


# =========================================================================== synthetic views

def synthetic_camera(width: int = 1280, height: int = 720) -> CameraModel:
    """The truth of the synthetic tests: the SR305's field of view with unequal focal lengths, an
    off-centre principal point and a moderate barrel distortion."""
    from onboard.vision.camera import sr305_camera
    base = sr305_camera().scaled(width, height)
    K = base.K.copy()
    K[0, 0] *= 1.004
    K[1, 1] *= 0.998
    K[0, 2] += 0.0048 * width
    K[1, 2] -= 0.0051 * height
    return CameraModel(width, height, K, np.array([-0.14, 0.09, 0.0012, -0.0009, -0.03]), name="synthetic_truth")


@dataclass
class RenderedView:
    image: np.ndarray  # uint8 grey, the camera's size
    rvec: np.ndarray  # board -> camera (Rodrigues)
    tvec: np.ndarray  # board origin in the camera frame, m
    blur_px: float  # the Gaussian defocus applied (sigma, px)


class BoardRenderer:
    """Renders a board seen by a camera with real lens distortion (an exact inverse map per pixel).

    For ``supersample`` x ``supersample`` points in each output (distorted) pixel the
    camera's ``undistort_px`` gives the ray (checked by projecting it back; refined with
    tighter iterations where it is off by more than 1e-4 px); the ray meets the board
    plane, whose texture (:func:`board_texture`, at a power-of-two resolution of about
    1.5 texture pixels per sample) is sampled there with ``cv2.remap``; the samples of a
    pixel are averaged (the pixel's area). Then defocus (Gaussian), sensor noise and
    optional JPEG. The board's square edges are exact in the texture, so the corners
    carry no rendering bias beyond the sampling.
    """

    def __init__(self, camera: CameraModel, spec: BoardSpec, supersample: int = 2):
        self.camera = camera
        self.spec = spec
        self.ss = int(supersample)
        w, h, ss = camera.width, camera.height, self.ss
        offs = (np.arange(ss) + 0.5) / ss - 0.5  # sample points inside each pixel (pixel centres at integers)
        u = (np.arange(w)[:, None] + offs[None, :]).ravel()
        v = (np.arange(h)[:, None] + offs[None, :]).ravel()
        uu, vv = np.meshgrid(u, v)
        px = np.stack([uu.ravel(), vv.ravel()], axis=1)
        rays = camera.undistort_px(px)
        if np.any(camera.dist):
            back = camera.project(np.column_stack([rays, np.ones(len(rays))]))
            off = np.linalg.norm(back - px, axis=1) > 1e-4
            if off.any():
                exact = cv2.undistortPoints(px[off].reshape(-1, 1, 2), camera.K, camera.dist, R=None, P=None,
                                            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
                rays[off] = exact.reshape(-1, 2)
        self._rx = rays[:, 0].reshape(h * ss, w * ss).astype(np.float32)
        self._ry = rays[:, 1].reshape(h * ss, w * ss).astype(np.float32)
        self._textures: dict[int, tuple[np.ndarray, float]] = {}

    def _texture(self, pps: int) -> tuple[np.ndarray, float]:
        if pps not in self._textures:
            tex, margin = board_texture(self.spec, pps, margin_squares=1.0)
            self._textures[pps] = (tex.astype(np.float32), margin)
        return self._textures[pps]

    def render(self, rvec: np.ndarray, tvec: np.ndarray, rng: np.random.Generator, *, blur_px: float = 0.7,
               noise_dn: float = 2.0, jpeg_quality: int | None = None, background: np.ndarray | None = None
               ) -> np.ndarray:
        cam = self.camera
        R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))
        t = np.asarray(tvec, dtype=np.float64).reshape(3)
        Hm = np.column_stack([R[:, 0], R[:, 1], t])  # board (x, y, 1) -> camera ray (unnormalised)
        M = np.linalg.inv(Hm)
        a = M[0, 0] * self._rx + M[0, 1] * self._ry + M[0, 2]
        b = M[1, 0] * self._rx + M[1, 1] * self._ry + M[1, 2]
        c = M[2, 0] * self._rx + M[2, 1] * self._ry + M[2, 2]
        front = c > 1e-9
        c = np.where(front, c, 1.0)
        X, Y = a / c, b / c
        depth = float(t[2])
        wanted = 1.5 * self.ss * cam.fx / max(depth, 1e-3) * self.spec.square_m  # texture px per square
        pps = int(2 ** np.clip(round(math.log2(max(wanted, 4.0))), 3, 11))
        tex, margin = self._texture(pps)
        k = pps / self.spec.square_m
        mx = np.where(front, X * k + (margin - 0.5), -1e6).astype(np.float32)
        my = np.where(front, Y * k + (margin - 0.5), -1e6).astype(np.float32)
        board = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        alpha = cv2.remap(np.ones_like(tex), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        if self.ss > 1:  # each pixel integrates its area
            size = (cam.width, cam.height)
            board = cv2.resize(board, size, interpolation=cv2.INTER_AREA)
            alpha = cv2.resize(alpha, size, interpolation=cv2.INTER_AREA)
        if background is None:
            background = _background(cam.width, cam.height, rng)
        img = board * alpha + background * (1.0 - alpha)
        img = 20.0 + img * (215.0 / 255.0)  # the paper is not pure white, the print not pure black
        if blur_px > 0.05:
            img = cv2.GaussianBlur(img, (0, 0), float(blur_px))
        if noise_dn > 0:
            img = img + rng.normal(0.0, noise_dn, img.shape).astype(np.float32)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if jpeg_quality is not None and 0 < jpeg_quality < 100:
            _, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
            out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        return out


def _background(w: int, h: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth random grey scene behind the board."""
    coarse = rng.uniform(40.0, 200.0, (6, 10)).astype(np.float32)
    fine = rng.uniform(-25.0, 25.0, (36, 64)).astype(np.float32)
    return (cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
            + cv2.resize(fine, (w, h), interpolation=cv2.INTER_LINEAR))


#: where the synthetic views aim the board's centre, in turn: (row, column) of the image's corners (0, 2),
#: edge middles (1) and centre; the board is then pushed back inside the image, so corner views reach them
_AIMS = ((0, 0), (2, 2), (0, 2), (2, 0), (1, 0), (1, 2), (0, 1), (2, 1), (1, 1))


def random_board_poses(camera: CameraModel, spec: BoardSpec, n: int, rng: np.random.Generator, *,
                       tilt_deg: tuple[float, float] = (10.0, 45.0), fill: tuple[float, float] = (0.35, 0.7),
                       margin_px: float = 12.0, roll_sigma_deg: float = 10.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` board poses (rvec, tvec) in front of the camera with the whole chessboard (and a white margin of
    half a square) in the image, or a ChArUco board's inner corners (it may run off the image): centres aimed at the image's corners, edges and centre in turn (so the corners get views),
    tilted ``tilt_deg`` about a random axis, turned by a multiple of 90 degrees plus a normal ``roll_sigma_deg``
    (as a person holds a board), the board's diagonal ``fill`` of the image's."""
    w, h = camera.width, camera.height
    bw, bh = spec.size_m
    # a chessboard must be seen whole, with white around it; a ChArUco board may run off the image as long
    # as its inner corners (with a quarter square around them) stay in it
    pad = 0.5 * spec.square_m if spec.kind == "chessboard" else -0.75 * spec.square_m
    outline = np.array([[-pad, -pad, 0], [bw + pad, -pad, 0], [bw + pad, bh + pad, 0], [-pad, bh + pad, 0]], float)
    centre = np.array([bw / 2, bh / 2, 0.0])
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    Kinv = np.linalg.inv(camera.K)
    tries = 0
    while len(poses) < n:
        tries += 1
        if tries > 200 * n:
            raise RuntimeError("could not place the board in view; a larger image or a smaller fill")
        ry, rx = _AIMS[len(poses) % len(_AIMS)]
        u = float(np.clip(rx / 2 + rng.uniform(-0.08, 0.08), 0.0, 1.0)) * (w - 1)
        v = float(np.clip(ry / 2 + rng.uniform(-0.08, 0.08), 0.0, 1.0)) * (h - 1)
        tilt = math.radians(rng.uniform(*tilt_deg))
        phi = rng.uniform(0, 2 * math.pi)
        R_tilt, _ = cv2.Rodrigues(np.array([math.cos(phi), math.sin(phi), 0.0]) * tilt)
        roll = rng.integers(0, 4) * math.pi / 2 + rng.normal(0.0, math.radians(roll_sigma_deg))
        R_roll, _ = cv2.Rodrigues(np.array([0.0, 0.0, roll]))
        R = R_tilt @ R_roll
        f = rng.uniform(*fill)
        depth = camera.fx * math.hypot(bw, bh) / (f * math.hypot(w, h))
        for _ in range(6):  # aim, then push the board back inside the image
            ray = Kinv @ np.array([u, v, 1.0])
            t = ray / ray[2] * depth - R @ centre
            cam_pts = (R @ outline.T).T + t
            if np.any(cam_pts[:, 2] <= 0.05 * depth):
                break
            px = camera.project(cam_pts)
            dx = max(0.0, margin_px - px[:, 0].min()) - max(0.0, px[:, 0].max() - (w - 1 - margin_px))
            dy = max(0.0, margin_px - px[:, 1].min()) - max(0.0, px[:, 1].max() - (h - 1 - margin_px))
            if abs(dx) < 0.5 and abs(dy) < 0.5:
                break
            u += dx * 1.05
            v += dy * 1.05
        else:
            continue
        cam_pts = (R @ outline.T).T + t
        if np.any(cam_pts[:, 2] <= 0.05 * depth):
            continue
        px = camera.project(cam_pts)
        if (px[:, 0].min() < margin_px - 1 or px[:, 1].min() < margin_px - 1 or px[:, 0].max() > w - margin_px
                or px[:, 1].max() > h - margin_px):
            continue
        # the ideal pinhole outline must not be wildly bigger than the distorted one (no ray past the lens' reach)
        rvec, _ = cv2.Rodrigues(R)
        poses.append((rvec.reshape(3), t))
    return poses


def render_board_views(camera: CameraModel, spec: BoardSpec, n: int, rng: np.random.Generator, *,
                       blur_px: tuple[float, float] = (0.4, 1.2), noise_dn: tuple[float, float] = (1.0, 4.0),
                       jpeg_quality: int | None = None, tilt_deg: tuple[float, float] = (10.0, 45.0),
                       fill: tuple[float, float] = (0.35, 0.7), renderer: BoardRenderer | None = None
                       ) -> list[RenderedView]:
    """``n`` seeded views of ``spec`` through ``camera`` (poses: :func:`random_board_poses`), each with a
    random defocus in ``blur_px`` and noise in ``noise_dn`` (DN sigma)."""
    rend = renderer or BoardRenderer(camera, spec)
    out = []
    for rvec, tvec in random_board_poses(camera, spec, n, rng, tilt_deg=tilt_deg, fill=fill):
        b = float(rng.uniform(*blur_px))
        img = rend.render(rvec, tvec, rng, blur_px=b, noise_dn=float(rng.uniform(*noise_dn)),
                          jpeg_quality=jpeg_quality)
        out.append(RenderedView(img, rvec, tvec, b))
    return out


def intrinsic_errors(est: CameraModel, truth: CameraModel, grid: int = 24) -> dict[str, float]:
    """Errors of an estimate against the truth: fx, fy (relative), cx, cy (px), and the distortion's
    reprojection difference across the image (px): rays through a ``grid`` x ``grid`` lattice of pixels
    (truth model) projected with the truth camera matrix and each model's distortion (``dist_max_px``,
    ``dist_rms_px``), and with each whole model (``model_max_px``)."""
    w, h = truth.width, truth.height
    u, v = np.meshgrid(np.linspace(0, w - 1, grid), np.linspace(0, h - 1, grid))
    px = np.stack([u.ravel(), v.ravel()], axis=1)
    rays = np.column_stack([truth.undistort_px(px), np.ones(grid * grid)])
    both = CameraModel(w, h, truth.K, est.dist)
    d = np.linalg.norm(both.project(rays) - truth.project(rays), axis=1)
    m = np.linalg.norm(est.project(rays) - truth.project(rays), axis=1)
    return {"fx_rel": (est.fx - truth.fx) / truth.fx, "fy_rel": (est.fy - truth.fy) / truth.fy,
            "cx_px": est.cx - truth.cx, "cy_px": est.cy - truth.cy,
            "dist_max_px": float(d.max()), "dist_rms_px": float(np.sqrt(np.mean(d ** 2))),
            "model_max_px": float(m.max())}
