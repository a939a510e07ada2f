"""The print files of a board: the page (A4/A3 or larger) with the board, a label and a 100 mm scale bar,
written as ``board.pdf``, ``board.svg`` (true scale, :mod:`ftground.printing`), ``board.png`` (preview) and
``board.yaml``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2

from ftground.calibration.boards import BOARD_FILE, BoardSpec
from ftground.calibration.drawing import board_drawing, board_texture
from ftground.calibration.errors import CalibrationError
from ftground.printing import (
    SCALE_BAR_TEXT,
    Group,
    Text,
    corner_marks,
    mm_text,
    pdf_file,
    scale_bar,
    svg_document,
    text_width_mm,
    write_print_files,
)

#: the file names :func:`write_board_files` writes into its folder
BOARD_FILE_NAMES = {"pdf": "board.pdf", "svg": "board.svg", "png": "board.png", "yaml": BOARD_FILE}
#: paper sizes tried in order (mm, width x height as printed); the first the sheet fits on is used
_PAPERS = (("A4 portrait", 210.0, 297.0), ("A4 landscape", 297.0, 210.0),
           ("A3 portrait", 297.0, 420.0), ("A3 landscape", 420.0, 297.0))
_PAGE_MARGIN_MM = 8.0  # most printers leave 3-6 mm unprinted


@dataclass(frozen=True)
class BoardSheet:
    """The printable page of a board (mm, origin top-left, y down), drawn with :mod:`ftground.printing`'s
    primitives; ``board_x_mm``/``board_y_mm`` is where the board frame's origin lies on the page."""

    spec: BoardSpec
    width_mm: float
    height_mm: float
    paper: str
    board_x_mm: float
    board_y_mm: float
    groups: tuple
    warnings: tuple[str, ...] = ()


def build_board_sheet(spec: BoardSpec) -> BoardSheet:
    """Lay out the page: the board, a label (what it is, "print at 100 %") and a 100 mm scale bar below it.

    The page is A4 or A3 (portrait or landscape, the first that holds it with 8 mm
    margins) so that a printer prints it at 100 % without scaling; a larger board gets a
    page of its own size. Nothing else comes nearer than a quarter of a square (at least
    5 mm) to the board: the white around it is the detector's quiet zone.
    """
    bw, bh = (v * 1e3 for v in spec.size_m)
    quiet = max(5.0, 0.25 * spec.square_m * 1e3)
    if spec.kind == "charuco":
        what = (f"ChArUco board {spec.squares_x} x {spec.squares_y} squares of {mm_text(spec.square_m * 1e3)} mm, "
                f"ArUco markers {mm_text(spec.marker_m * 1e3)} mm from {spec.dictionary} "
                f"(ids 0..{spec.n_markers - 1}), "
                + ("legacy (pre-OpenCV 4.6) layout" if spec.legacy_pattern else "OpenCV >= 4.6 layout"))
    else:
        c, r = spec.inner
        what = (f"Chessboard {spec.squares_x} x {spec.squares_y} squares of {mm_text(spec.square_m * 1e3)} mm: "
                f"{c} x {r} inner corners (--board chessboard:{c}x{r}:{mm_text(spec.square_m * 1e3)})")
    lines = [(4.5, True, "PRINT AT 100 % (actual size, no fit to page): the scale bar must measure 100 mm"),
             (3.2, False, what),
             (3.2, False, f"board {mm_text(bw)} x {mm_text(bh)} mm. Glue it flat on a rigid panel; measure a square "
                          f"and give the measured size if it differs. Board file: {BOARD_FILE_NAMES['yaml']}")]
    bar = SCALE_BAR_TEXT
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
        chosen = (f"custom {mm_text(pw)} x {mm_text(ph)} mm", pw, ph)
        warnings.append(f"the board ({mm_text(bw)} x {mm_text(bh)} mm) does not fit on A3: the PDF page is "
                        f"{mm_text(pw)} x {mm_text(ph)} mm; have it printed at 100 % (a plotter or print shop)")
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
    groups.append(scale_bar(lx, bar_y, 2.5, 3.2 * scale))
    # grey ticks off the board's outer corners, beyond the quiet zone: where the board is
    gap, length = quiet, 4.0
    if bx - gap - length >= 2.0 and by - gap - length >= 2.0:
        groups.append(Group("corner-marks", tuple(corner_marks(bx, by, bx + bw, by + bh, gap, length, grey=0.5))))
    return BoardSheet(spec, pw, ph, paper, bx, by, tuple(groups), tuple(warnings))


def _sheet_title(spec: BoardSpec) -> str:
    return f"Calibration board: {spec.describe()} - print at 100 %"


def board_pdf(sheet: BoardSheet) -> bytes:
    """The page as a one-page PDF at true scale."""
    return pdf_file(sheet.width_mm, sheet.height_mm, sheet.groups, _sheet_title(sheet.spec))


def board_svg(sheet: BoardSheet) -> str:
    """The page as SVG, 1 user unit = 1 mm."""
    return svg_document(sheet.width_mm, sheet.height_mm, sheet.groups, _sheet_title(sheet.spec))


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


def write_board_files(spec: BoardSpec, out_dir: str | Path, force: bool = False) -> BoardFiles:
    """Write ``board.pdf``, ``board.svg`` (vector, true scale), ``board.png`` (preview) and ``board.yaml``;
    existing files are kept (nothing written) unless ``force``."""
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
    files = write_print_files(out_dir, BOARD_FILE_NAMES, {"pdf": pdf, "svg": svg, "png": png.tobytes(),
                                                          "yaml": spec.to_text().encode("utf-8")}, force=force)
    return BoardFiles(out_dir, files, {k: p.stat().st_size for k, p in files.items()}, sheet.paper,
                      (sheet.width_mm, sheet.height_mm), list(sheet.warnings))
