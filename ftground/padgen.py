"""The landing-pad generator: the printable sheet of a :class:`~onboard.vision.pad.PadLayout`.

One sheet, drawn once as a list of primitives (:mod:`ftground.printing`) and written three ways:

- **SVG** (:func:`ftground.printing.svg_document`, millimetres);
- **PDF** (:func:`ftground.printing.pdf_file`): one page for the whole sheet or, tiled,
  A4/A3 pages that each show a window of the sheet at true scale with an overlap and
  alignment marks;
- **PNG** preview (the board from :meth:`PadLayout.texture`, the rest drawn by
  :func:`ftground.printing.draw_groups`);

plus ``pad.yaml`` (:meth:`PadLayout.save`, metres), the layout the detector reads.

Sheet coordinates (this module only): millimetres, origin at the sheet's top-left
corner, x to the right, y **down** (as in SVG and images). The board (a white square
carrying the markers) sits in the sheet; everything else (label, 100 mm scale bar,
orientation mark, corner cut marks) lies outside the board and at least
:data:`CLEAR_MM` from the outer marker, so the board's white margin stays the markers'
quiet zone. The pad frame (``pad.py``, CONVENTIONS.md) has x to the right of the sheet
and y toward its top, where the orientation mark is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ftground.printing import (
    PDF_MAX_PAGE_MM,
    TILE_CHOICES,
    Group,
    Polygon,
    Text,
    TileLayout,
    corner_marks,
    draw_groups,
    marker_rects,
    mm_text,
    pdf_file,
    scale_bar,
    svg_document,
    text_width_mm,
    tile_layout,
    write_print_files,
)
from onboard.vision.pad import DICTIONARIES, MarkerSpec, PadError, PadLayout, aruco_dictionary, marker_cells

#: least distance (mm) from the outer marker to anything printed that is not a marker
CLEAR_MM = 20.0
#: the file names written into the output folder
FILE_NAMES = {"pdf": "pad.pdf", "svg": "pad.svg", "png": "pad.png", "yaml": "pad.yaml"}
#: longest side (px) of the PNG preview: a larger sheet gets fewer px/mm (the board's texture is drawn 4x finer)
PNG_MAX_PX = 4000


@dataclass(frozen=True)
class Sheet:
    """The printable sheet: size (mm), where the board lies in it (mm, top-left corner), the layout
    it shows and its drawing (groups in painting order)."""

    layout: PadLayout
    width_mm: float
    height_mm: float
    board_x_mm: float
    board_y_mm: float
    groups: tuple[Group, ...]
    warnings: tuple[str, ...] = ()

    @property
    def board_mm(self) -> float:
        return self.layout.board_size_m * 1e3

    def pad_to_sheet_mm(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Pad-frame point (m, x right, y toward the top) to sheet coordinates (mm, y down)."""
        half = self.board_mm / 2.0
        return self.board_x_mm + half + x_m * 1e3, self.board_y_mm + half - y_m * 1e3

    def group(self, name: str) -> Group:
        return next(g for g in self.groups if g.name == name)


# --------------------------------------------------------------------------- options -> layout

def find_dictionary(name: str) -> str:
    """The canonical OpenCV name of an ArUco dictionary (case-insensitive, ``DICT_`` optional)."""
    key = name.strip()
    if key in DICTIONARIES:
        return key
    wanted = key.upper() if key.upper().startswith("DICT_") else "DICT_" + key.upper()
    for known in DICTIONARIES:
        if known.upper() == wanted:
            return known
    aruco_dictionary(key)  # raises PadError with the list of known names
    return key


def _positive_mm(what: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise PadError(f"{what} must be a positive size in mm, got {value}")
    return float(value)


def layout_from_options(outer_id: int = 16, outer_mm: float = 640.0, inner_id: int | None = 0,
                        inner_mm: float = 108.0, dictionary: str = "DICT_4X4_50",
                        board_mm: float = 800.0) -> PadLayout:
    """A centred nested pad from the generator's options (sizes in **mm**, ids of ``dictionary``).

    ``inner_id=None`` gives a pad with the outer marker only. Raises :class:`PadError`
    naming the problem (size not positive, unknown dictionary, id out of range, inner
    marker not smaller than the outer one, inner marker on black cells, marker off the board).
    """
    outer_mm = _positive_mm("the outer marker size (--outer-mm)", outer_mm)
    board_mm = _positive_mm("the board size (--board-mm)", board_mm)
    if inner_id is not None:
        inner_mm = _positive_mm("the inner marker size (--inner-mm)", inner_mm)
    dictionary = find_dictionary(dictionary)
    for role, mid in (("outer", outer_id), ("inner", inner_id)):
        if mid is not None:
            try:
                marker_cells(dictionary, int(mid))
            except PadError as exc:
                raise PadError(f"{role} marker: {exc}") from None
    markers = [MarkerSpec(int(outer_id), outer_mm / 1e3, role="outer")]
    if inner_id is not None:
        markers.append(MarkerSpec(int(inner_id), inner_mm / 1e3, role="inner"))
    return PadLayout(dictionary, tuple(markers), board_mm / 1e3)


# --------------------------------------------------------------------------- the sheet

def _outer_clearance_mm(layout: PadLayout) -> float:
    """Least white board (mm) between the outer marker and the board's edge."""
    o = layout.outer
    half = layout.board_size_m / 2.0
    return 1e3 * (half - (max(abs(o.center_m[0]), abs(o.center_m[1])) + o.size_m / 2.0))


def build_sheet(layout: PadLayout, yaml_name: str = FILE_NAMES["yaml"]) -> Sheet:
    """Lay out the sheet of ``layout``: board, markers, label, 100 mm scale bar, orientation mark, cut marks.

    Margins (mm) are sized so that nothing but the markers comes closer than
    :data:`CLEAR_MM` to the outer marker, and widened if the label is wider than the board.
    """
    d = aruco_dictionary(layout.dictionary)
    board = layout.board_size_m * 1e3
    quiet = _outer_clearance_mm(layout)
    extra = max(0.0, CLEAR_MM - quiet)  # pushes every mark away from a board with little white
    outer = layout.outer
    n = layout.cell_counts
    warnings: list[str] = []
    if quiet < 0.5 * outer.size_m * 1e3 / n:
        warnings.append(f"the board leaves only {mm_text(quiet)} mm of white around the outer marker (less than half "
                        f"a cell, {mm_text(0.5 * outer.size_m * 1e3 / n)} mm): lay the pad on a plain light surface "
                        "or choose a larger --board-mm")

    # --- the label lines (their width may widen the sheet)
    def describe(m: MarkerSpec) -> str:
        s = (f"{m.role} marker id {m.marker_id}: {mm_text(m.size_m * 1e3)} mm, {n} x {n} cells of "
             f"{mm_text(m.size_m * 1e3 / n)} mm")
        if m.role == "inner":
            s += (" at the centre" if m.center_m == outer.center_m else
                  f" centred at ({mm_text(m.center_m[0] * 1e3)}, {mm_text(m.center_m[1] * 1e3)}) mm")
        return s

    lines = [
        (6.0, True, "PRINT AT 100 % (actual size, no fit to page): the scale bar must measure 100 mm"),
        (4.5, False, f"ArUco {layout.dictionary} ({d.markerSize}x{d.markerSize} bits)   |   "
                     + "   |   ".join(describe(m) for m in layout.markers)),
        (4.5, False, (f"board {mm_text(board)} x {mm_text(board)} mm: cut along the corner marks, keep the board "
                      f"white.   Layout for the detector (metres): {yaml_name}   (ftground pad generate)")),
    ]
    text_w = max(text_width_mm(t, s, b) for s, b, t in lines)
    side = 8.0 + extra
    width = max(board + 2 * side, text_w + 2 * 8.0)
    top = 26.0 + extra
    bx, by = (width - board) / 2.0, top

    groups: list[Group] = []
    # --- markers (outer first, inner markers on its white cells)
    for m in layout.markers:
        sx, sy = bx + board / 2 + (m.center_m[0] - m.size_m / 2) * 1e3, by + board / 2 - (m.center_m[1] + m.size_m / 2) * 1e3
        rects = marker_rects(sx, sy, m.size_m * 1e3, marker_cells(layout.dictionary, m.marker_id))
        groups.append(Group(f"{m.role}-marker-{m.marker_id}", tuple(rects)))

    # --- cut marks at the board's corners, outside the board
    groups.append(Group("cut-marks", tuple(corner_marks(bx, by, bx + board, by + board, 2.0 + extra, 5.0))))

    # --- orientation mark: an arrow pointing up, above the board's centre, and its words
    ax, base, tip = bx + board / 2, by - 4.0 - extra, by - 20.0 - extra
    head = tip + 7.0
    arrow = Polygon(((ax - 1.2, base), (ax + 1.2, base), (ax + 1.2, head), (ax + 4.0, head), (ax, tip),
                     (ax - 4.0, head), (ax - 1.2, head)))
    groups.append(Group("orientation", (
        arrow,
        Text(ax + 7.0, base - 5.0, 7.0, "TOP / north", bold=True),
        Text(ax - 7.0, base - 5.0, 4.0, "pad +y: lay this edge toward north", anchor="end"),
    )))

    # --- label below the board, left-aligned with it (or centred if wider than the board)
    lx = bx if text_w <= board else (width - text_w) / 2.0
    y = by + board + 6.0 + extra
    label = []
    for size, bold, t in lines:
        y += size * 1.45
        label.append(Text(lx, y, size, t, bold=bold))
    groups.append(Group("label", tuple(label)))

    # --- 100 mm scale bar under the label: a solid bar, 10 mm ticks above it, its length written
    bar_y = y + 7.0
    groups.append(scale_bar(lx, bar_y, 3.0, 4.5))
    height = bar_y + 3.0 + 8.0
    if max(width, height) > PDF_MAX_PAGE_MM:
        warnings.append(f"the sheet ({mm_text(width)} x {mm_text(height)} mm) is larger than a PDF page may be "
                        f"({mm_text(PDF_MAX_PAGE_MM)} mm): some readers refuse it; use --tile")
    return Sheet(layout, width, height, bx, by, tuple(groups), tuple(warnings))


# --------------------------------------------------------------------------- SVG, PDF, PNG

def sheet_svg(sheet: Sheet) -> str:
    """The sheet as SVG text: ``width``/``height`` in mm and a viewBox in mm, so 1 user unit = 1 mm."""
    title = (f"Landing pad {sheet.layout.dictionary} "
             + " / ".join(f"id {m.marker_id} {mm_text(m.size_m * 1e3)} mm" for m in sheet.layout.markers)
             + " - print at 100 %")
    return svg_document(sheet.width_mm, sheet.height_mm, sheet.groups, title)


def _title(layout: PadLayout) -> str:
    return (f"Landing pad {layout.dictionary} " + ", ".join(f"id {m.marker_id} {mm_text(m.size_m * 1e3)} mm"
                                                           for m in layout.markers) + " - print at 100 %")


def sheet_pdf(sheet: Sheet, tiles: TileLayout | None = None) -> bytes:
    """The sheet as a PDF at true scale: one page the size of the sheet, or with ``tiles`` one page of
    the paper per window (the sheet's drawing clipped to the window, marks in the margin)."""
    lo = sheet.layout
    return pdf_file(sheet.width_mm, sheet.height_mm, sheet.groups, _title(lo), tiles,
                    f"{lo.dictionary} ids {', '.join(str(mk.marker_id) for mk in lo.markers)}")


def _check_px_per_mm(px_per_mm: float) -> None:
    if not (math.isfinite(px_per_mm) and 0.05 <= px_per_mm <= 20.0):
        raise PadError(f"the preview resolution must be between 0.05 and 20 px/mm, got {px_per_mm}")


def sheet_png(sheet: Sheet, px_per_mm: float = 2.0) -> np.ndarray:
    """A grey preview (uint8, 255 white) of the sheet, ``px_per_mm`` pixels per mm; the board is
    :meth:`PadLayout.texture`, the rest drawn with OpenCV (Hershey font, so text widths differ a little)."""
    _check_px_per_mm(px_per_mm)
    s = px_per_mm
    W, H = round(sheet.width_mm * s), round(sheet.height_mm * s)
    img = np.full((H, W), 255, np.uint8)
    tex = sheet.layout.texture(px_per_m=s * 1e3)
    x0, y0 = round(sheet.board_x_mm * s), round(sheet.board_y_mm * s)
    th, tw = tex.shape
    img[y0:y0 + th, x0:x0 + tw] = tex[:max(0, min(th, H - y0)), :max(0, min(tw, W - x0))]
    # the markers come from the texture
    return draw_groups(img, [g for g in sheet.groups if "-marker-" not in g.name], s)


# --------------------------------------------------------------------------- everything

@dataclass
class GenerateResult:
    """What :func:`generate` wrote: paths, their sizes (bytes), the PDF's pages, the sheet (mm)."""

    out_dir: Path
    files: dict[str, Path]
    bytes: dict[str, int]
    pages: int
    tile: str
    tiles: TileLayout | None
    sheet_mm: tuple[float, float]
    png_px_per_mm: float
    warnings: list[str] = field(default_factory=list)

    def to_dict(self, layout: PadLayout) -> dict:
        """A JSON-ready summary (paths as text, sizes in bytes and mm, the layout in metres)."""
        d = {"out": str(self.out_dir), "files": {k: str(v) for k, v in self.files.items()}, "bytes": self.bytes,
             "pdf_pages": self.pages, "tile": self.tile, "sheet_mm": [round(v, 3) for v in self.sheet_mm],
             "png_px_per_mm": self.png_px_per_mm, "layout": layout.to_dict(), "warnings": self.warnings}
        if self.tiles is not None:
            d.update(paper=self.tiles.paper.upper(), orientation=self.tiles.orientation, rows=self.tiles.rows,
                     cols=self.tiles.cols, overlap_mm=self.tiles.overlap_mm, page_margin_mm=self.tiles.margin_mm)
        return d


def generate(layout: PadLayout, out_dir: str | Path, tile: str = "none", overlap_mm: float = 10.0,
             png_px_per_mm: float = 2.0, force: bool = False) -> GenerateResult:
    """Write ``pad.pdf``, ``pad.svg``, ``pad.png`` and ``pad.yaml`` of ``layout`` into ``out_dir``; files already
    there are kept and nothing is written unless ``force``.

    ``tile`` is ``none`` (one PDF page the size of the sheet) or ``a4``/``a3`` (the PDF
    holds the sheet cut into pages at true scale, ``overlap_mm`` shared by neighbours);
    the SVG and PNG always show the whole sheet; the PNG's resolution is lowered if its
    longest side would pass :data:`PNG_MAX_PX`. ``out_dir`` is created if missing.
    Everything is drawn before anything is written, so a refused option leaves no files.
    Raises :class:`PadError` for bad options, ``OSError`` for folders that cannot be written.
    """
    out_dir = Path(out_dir)
    tile = str(tile).strip().lower()
    if tile not in TILE_CHOICES:
        raise PadError(f"unknown tile option '{tile}' (choose {', '.join(TILE_CHOICES)})")
    if out_dir.exists() and not out_dir.is_dir():
        raise PadError(f"{out_dir}: is a file, not a folder (--out needs a folder)")
    _check_px_per_mm(png_px_per_mm)
    sheet = build_sheet(layout)
    warnings = list(sheet.warnings)
    longest = max(sheet.width_mm, sheet.height_mm)
    if png_px_per_mm * longest > PNG_MAX_PX:
        png_px_per_mm = math.floor(PNG_MAX_PX / longest * 1000.0) / 1000.0
        warnings.append(f"the PNG preview is drawn at {png_px_per_mm:g} px/mm to stay within {PNG_MAX_PX} px")
    tiles = None if tile == "none" else tile_layout(sheet.width_mm, sheet.height_mm, tile, overlap_mm)
    pdf = sheet_pdf(sheet, tiles)
    svg = sheet_svg(sheet).encode("utf-8")
    ok, png = cv2.imencode(".png", sheet_png(sheet, png_px_per_mm))
    if not ok:
        raise PadError("could not encode the PNG preview")
    files = write_print_files(out_dir, FILE_NAMES, {"pdf": pdf, "svg": svg, "png": png.tobytes(),
                                                    "yaml": layout.to_text().encode("utf-8")}, force=force)
    sizes = {k: p.stat().st_size for k, p in files.items()}
    if tiles is not None:
        warnings = [w for w in warnings if "larger than a PDF page" not in w]
    return GenerateResult(out_dir, files, sizes, 1 if tiles is None else tiles.pages, tile, tiles,
                          (sheet.width_mm, sheet.height_mm), png_px_per_mm, warnings)
