"""The landing-pad generator: the printable sheet of a :class:`~onboard.vision.pad.PadLayout`.

One sheet, drawn once as a list of primitives and written three ways:

- **SVG** (hand-written XML, user units = millimetres, ``width``/``height`` in ``mm``);
- **PDF** 1.4 (hand-written, uncompressed content streams, points: 1 pt = 25.4/72 mm),
  one page for the whole sheet or, tiled, A4/A3 pages that each show a window of
  the sheet at true scale with an overlap and alignment marks;
- **PNG** preview (the board from :meth:`PadLayout.texture`, the rest drawn with OpenCV);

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

from onboard.vision.pad import DICTIONARIES, MarkerSpec, PadError, PadLayout, aruco_dictionary, marker_cells

#: points per millimetre (1 pt = 1/72 inch)
PT_PER_MM = 72.0 / 25.4
#: least distance (mm) from the outer marker to anything printed that is not a marker
CLEAR_MM = 20.0
#: paper sizes (mm, portrait width x height)
PAPER_MM = {"a4": (210.0, 297.0), "a3": (297.0, 420.0)}
#: unprinted margin of a tile page (mm) on every side: the sheet window lies inside it, marks in it
PAGE_MARGIN_MM = 8.0
TILE_CHOICES = ("none", "a4", "a3")
#: the file names written into the output folder
FILE_NAMES = {"pdf": "pad.pdf", "svg": "pad.svg", "png": "pad.png", "yaml": "pad.yaml"}
#: longest side (px) of the PNG preview: a larger sheet gets fewer px/mm (the board's texture is drawn 4x finer)
PNG_MAX_PX = 4000
#: a single PDF page may not exceed 14 400 pt (200 in, 5.08 m) in most readers
PDF_MAX_PAGE_MM = 14400.0 / PT_PER_MM

# Helvetica and Helvetica-Bold advance widths (1/1000 em) of ASCII 32..126 (Adobe AFM files)
_HELVETICA = (
    278, 278, 355, 556, 556, 889, 667, 222, 333, 333, 389, 584, 278, 333, 278, 278, 556, 556, 556, 556, 556, 556,
    556, 556, 556, 556, 278, 278, 584, 584, 584, 556, 1015, 667, 667, 722, 722, 667, 611, 778, 722, 278, 500, 667,
    556, 833, 722, 778, 667, 778, 722, 667, 611, 722, 667, 944, 667, 667, 611, 278, 278, 278, 469, 556, 222, 556,
    556, 500, 556, 556, 278, 556, 556, 222, 222, 500, 222, 833, 556, 556, 556, 556, 333, 500, 278, 556, 500, 722,
    500, 500, 500, 334, 260, 334, 584)
_HELVETICA_BOLD = (
    278, 333, 474, 556, 556, 889, 722, 278, 333, 333, 389, 584, 278, 333, 278, 278, 556, 556, 556, 556, 556, 556,
    556, 556, 556, 556, 333, 333, 584, 584, 584, 611, 975, 722, 722, 722, 722, 667, 611, 778, 722, 278, 556, 722,
    611, 833, 722, 778, 667, 778, 722, 667, 611, 722, 667, 944, 667, 667, 611, 333, 278, 333, 584, 556, 278, 556,
    611, 556, 611, 556, 333, 611, 611, 278, 278, 556, 278, 889, 611, 611, 611, 611, 389, 556, 333, 611, 556, 778,
    556, 556, 500, 389, 280, 389, 584)


def text_width_mm(text: str, size_mm: float, bold: bool = False) -> float:
    """Width (mm) of ``text`` set in Helvetica (or Helvetica-Bold) at ``size_mm`` (em size, mm)."""
    table = _HELVETICA_BOLD if bold else _HELVETICA
    units = sum(table[ord(ch) - 32] if 32 <= ord(ch) <= 126 else 556 for ch in text)
    return units / 1000.0 * size_mm


# --------------------------------------------------------------------------- primitives (sheet mm, y down)

@dataclass(frozen=True)
class Rect:
    """Filled axis-aligned rectangle: top-left corner and size (mm); ``grey`` 0 black .. 1 white."""

    x_mm: float
    y_mm: float
    w_mm: float
    h_mm: float
    grey: float = 0.0


@dataclass(frozen=True)
class Line:
    """Stroked segment between two points (mm), ``width_mm`` thick."""

    x1_mm: float
    y1_mm: float
    x2_mm: float
    y2_mm: float
    width_mm: float = 0.25
    grey: float = 0.0


@dataclass(frozen=True)
class Polygon:
    """Filled closed polygon, points (mm)."""

    points_mm: tuple[tuple[float, float], ...]
    grey: float = 0.0


@dataclass(frozen=True)
class Text:
    """One line of Helvetica text: ``(x_mm, y_mm)`` is the baseline point fixed by ``anchor``
    (``start`` = left end, ``middle``, ``end`` = right end); ``size_mm`` is the em size."""

    x_mm: float
    y_mm: float
    size_mm: float
    text: str
    anchor: str = "start"
    bold: bool = False
    grey: float = 0.0

    @property
    def width_mm(self) -> float:
        return text_width_mm(self.text, self.size_mm, self.bold)

    @property
    def left_mm(self) -> float:
        return self.x_mm - {"start": 0.0, "middle": 0.5, "end": 1.0}[self.anchor] * self.width_mm


@dataclass(frozen=True)
class Group:
    """Named list of primitives, drawn together (an SVG ``<g id>``, a PDF marked-content sequence).

    Rectangles of a group that share a grey level are filled as one PDF path, so
    adjacent cells of a marker show no seam on screen.
    """

    name: str
    items: tuple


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

def _mm(v: float) -> str:
    """A length in mm as short text for people: 640, 106.67, 0.5."""
    return f"{v:.2f}".rstrip("0").rstrip(".")


def marker_rects(sheet_x_mm: float, sheet_y_mm: float, size_mm: float, cells: np.ndarray) -> list[Rect]:
    """Black cells of one marker as rectangles (mm): runs of black cells in a row merged, then runs
    identical in consecutive rows merged. ``(sheet_x_mm, sheet_y_mm)`` is the marker's top-left corner."""
    n = cells.shape[0]
    edge = [size_mm * i / n for i in range(n + 1)]  # no accumulated rounding
    runs_by_row: list[list[tuple[int, int]]] = []
    for r in range(n):
        runs, c = [], 0
        while c < n:
            if cells[r, c]:
                c += 1
                continue
            c0 = c
            while c < n and not cells[r, c]:
                c += 1
            runs.append((c0, c))
        runs_by_row.append(runs)
    rects: list[Rect] = []
    open_runs: dict[tuple[int, int], int] = {}  # run -> first row
    for r in range(n + 1):
        row = set(runs_by_row[r]) if r < n else set()
        for run in [k for k in open_runs if k not in row]:
            r0 = open_runs.pop(run)
            rects.append(Rect(sheet_x_mm + edge[run[0]], sheet_y_mm + edge[r0],
                              edge[run[1]] - edge[run[0]], edge[r] - edge[r0]))
        for run in row:
            open_runs.setdefault(run, r)
    return sorted(rects, key=lambda q: (q.y_mm, q.x_mm))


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
        warnings.append(f"the board leaves only {_mm(quiet)} mm of white around the outer marker (less than half "
                        f"a cell, {_mm(0.5 * outer.size_m * 1e3 / n)} mm): lay the pad on a plain light surface "
                        "or choose a larger --board-mm")

    # --- the label lines (their width may widen the sheet)
    def describe(m: MarkerSpec) -> str:
        s = f"{m.role} marker id {m.marker_id}: {_mm(m.size_m * 1e3)} mm, {n} x {n} cells of {_mm(m.size_m * 1e3 / n)} mm"
        if m.role == "inner":
            s += (" at the centre" if m.center_m == outer.center_m else
                  f" centred at ({_mm(m.center_m[0] * 1e3)}, {_mm(m.center_m[1] * 1e3)}) mm")
        return s

    lines = [
        (6.0, True, "PRINT AT 100 % (actual size, no fit to page): the scale bar must measure 100 mm"),
        (4.5, False, f"ArUco {layout.dictionary} ({d.markerSize}x{d.markerSize} bits)   |   "
                     + "   |   ".join(describe(m) for m in layout.markers)),
        (4.5, False, (f"board {_mm(board)} x {_mm(board)} mm: cut along the corner marks, keep the board white.   "
                      f"Layout for the detector (metres): {yaml_name}   (ftground pad generate)")),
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
    gap, length = 2.0 + extra, 5.0
    cut = []
    for cx, sgx in ((bx, -1), (bx + board, 1)):
        for cy, sgy in ((by, -1), (by + board, 1)):
            cut.append(Line(cx + sgx * gap, cy, cx + sgx * (gap + length), cy, 0.2))
            cut.append(Line(cx, cy + sgy * gap, cx, cy + sgy * (gap + length), 0.2))
    groups.append(Group("cut-marks", tuple(cut)))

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
    bar = [Rect(lx, bar_y, 100.0, 3.0)]
    ticks = [Line(lx + 10.0 * i, bar_y - (2.5 if i % 5 == 0 else 1.5), lx + 10.0 * i, bar_y, 0.25) for i in range(11)]
    words = [Text(lx + 104.0, bar_y + 3.0, 4.5, "100 mm (scale bar: check it with a ruler)")]
    groups.append(Group("scale-bar", tuple(bar + ticks + words)))
    height = bar_y + 3.0 + 8.0
    if max(width, height) > PDF_MAX_PAGE_MM:
        warnings.append(f"the sheet ({_mm(width)} x {_mm(height)} mm) is larger than a PDF page may be "
                        f"({_mm(PDF_MAX_PAGE_MM)} mm): some readers refuse it; use --tile")
    return Sheet(layout, width, height, bx, by, tuple(groups), tuple(warnings))


# --------------------------------------------------------------------------- SVG

def _x(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _f(v: float) -> str:
    s = f"{v:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _grey_hex(g: float) -> str:
    v = round(255 * min(1.0, max(0.0, g)))
    return f"#{v:02x}{v:02x}{v:02x}"


def sheet_svg(sheet: Sheet) -> str:
    """The sheet as SVG text: ``width``/``height`` in mm and a viewBox in mm, so 1 user unit = 1 mm."""
    W, H = sheet.width_mm, sheet.height_mm
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           (f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{_f(W)}mm" height="{_f(H)}mm" '
            f'viewBox="0 0 {_f(W)} {_f(H)}">'),
           f"<title>Landing pad {_x(sheet.layout.dictionary)} "
           + " / ".join(f"id {m.marker_id} {_mm(m.size_m * 1e3)} mm" for m in sheet.layout.markers)
           + " - print at 100 %</title>",
           f'<rect id="sheet" x="0" y="0" width="{_f(W)}" height="{_f(H)}" fill="#ffffff"/>']
    for g in sheet.groups:
        crisp = ' shape-rendering="crispEdges"' if g.name.endswith(tuple("0123456789")) else ""
        out.append(f'<g id="{_x(g.name)}"{crisp}>')
        for it in g.items:
            if isinstance(it, Rect):
                out.append(f'<rect x="{_f(it.x_mm)}" y="{_f(it.y_mm)}" width="{_f(it.w_mm)}" height="{_f(it.h_mm)}" '
                           f'fill="{_grey_hex(it.grey)}"/>')
            elif isinstance(it, Line):
                out.append(f'<line x1="{_f(it.x1_mm)}" y1="{_f(it.y1_mm)}" x2="{_f(it.x2_mm)}" y2="{_f(it.y2_mm)}" '
                           f'stroke="{_grey_hex(it.grey)}" stroke-width="{_f(it.width_mm)}"/>')
            elif isinstance(it, Polygon):
                pts = " ".join(f"{_f(x)},{_f(y)}" for x, y in it.points_mm)
                out.append(f'<polygon points="{pts}" fill="{_grey_hex(it.grey)}"/>')
            elif isinstance(it, Text):
                weight = ' font-weight="bold"' if it.bold else ""
                out.append(f'<text x="{_f(it.x_mm)}" y="{_f(it.y_mm)}" font-family="Helvetica, Arial, sans-serif" '
                           f'font-size="{_f(it.size_mm)}"{weight} text-anchor="{it.anchor}" '
                           f'fill="{_grey_hex(it.grey)}">{_x(it.text)}</text>')
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- tiles

@dataclass(frozen=True)
class TileLayout:
    """How the sheet goes onto pages: paper (mm, as printed: width x height), grid, and each page's
    window of the sheet (sheet mm: x0, y0, width, height), row by row from the top-left."""

    paper: str
    orientation: str
    paper_w_mm: float
    paper_h_mm: float
    margin_mm: float
    overlap_mm: float
    rows: int
    cols: int
    windows: tuple[tuple[float, float, float, float], ...]

    @property
    def pages(self) -> int:
        return self.rows * self.cols

    def window(self, row: int, col: int) -> tuple[float, float, float, float]:
        return self.windows[row * self.cols + col]


def _count(extent_mm: float, window_mm: float, overlap_mm: float) -> int:
    return max(1, math.ceil((extent_mm - overlap_mm) / (window_mm - overlap_mm) - 1e-9))


def tile_layout(sheet_w_mm: float, sheet_h_mm: float, paper: str = "a4", overlap_mm: float = 10.0,
                margin_mm: float = PAGE_MARGIN_MM) -> TileLayout:
    """Cut a ``sheet_w_mm`` x ``sheet_h_mm`` sheet into pages of ``paper`` (``a4``/``a3``) at true scale.

    Each page shows a window of the paper size less ``margin_mm`` on every side;
    neighbouring windows share ``overlap_mm``. Along one axis ``n = ceil((L - overlap) /
    (window - overlap))`` pages cover a length ``L``; portrait or landscape, whichever
    needs fewer pages (portrait on a tie). Windows start at the sheet's top-left corner;
    the last ones may reach past the sheet (blank there).
    """
    if paper not in PAPER_MM:
        raise PadError(f"unknown paper '{paper}' (choose {', '.join(PAPER_MM)})")
    pw, ph = PAPER_MM[paper]
    short = min(pw, ph) - 2 * margin_mm
    if not (math.isfinite(overlap_mm) and 0.0 <= overlap_mm <= short / 3.0):
        raise PadError(f"the overlap must be between 0 and {_mm(short / 3.0)} mm for {paper.upper()} pages, "
                       f"got {overlap_mm} mm")
    best = None
    for orientation, (w, h) in (("portrait", (pw, ph)), ("landscape", (ph, pw))):
        cw, ch = w - 2 * margin_mm, h - 2 * margin_mm
        cols, rows = _count(sheet_w_mm, cw, overlap_mm), _count(sheet_h_mm, ch, overlap_mm)
        if best is None or rows * cols < best[0]:
            best = (rows * cols, orientation, w, h, cw, ch, rows, cols)
    _, orientation, w, h, cw, ch, rows, cols = best
    windows = tuple((c * (cw - overlap_mm), r * (ch - overlap_mm), cw, ch) for r in range(rows) for c in range(cols))
    return TileLayout(paper, orientation, w, h, margin_mm, overlap_mm, rows, cols, windows)


def _page_marks(tiles: TileLayout, row: int, col: int, sheet: Sheet) -> Group:
    """Marks in a tile page's margin (page mm, y down): corner marks of the window, triangles where
    the right/lower neighbour's window begins, the page label and a 50 mm check bar."""
    m, ov = tiles.margin_mm, tiles.overlap_mm
    _, _, cw, ch = tiles.window(row, col)
    x0, y0, x1, y1 = m, m, m + cw, m + ch
    items: list = []
    gap, length = 0.5, 4.5
    for cx, sx in ((x0, -1), (x1, 1)):
        for cy, sy in ((y0, -1), (y1, 1)):
            items.append(Line(cx + sx * gap, cy, cx + sx * (gap + length), cy, 0.2))
            items.append(Line(cx, cy + sy * gap, cx, cy + sy * (gap + length), 0.2))

    def triangle(ax: float, ay: float, dx: float, dy: float) -> Polygon:  # apex at (ax, ay), pointing along (dx, dy)
        bx_, by_ = ax - 3.0 * dx, ay - 3.0 * dy
        return Polygon(((ax, ay), (bx_ - 1.5 * dy, by_ - 1.5 * dx), (bx_ + 1.5 * dy, by_ + 1.5 * dx)))

    if col + 1 < tiles.cols:  # the right neighbour's window starts here: lay its trimmed left edge on this line
        xg = x1 - ov
        items += [triangle(xg, y0 - 0.5, 0, 1), triangle(xg, y1 + 0.5, 0, -1),
                  Line(xg, y0 - 0.5, xg, y0 - 6.0, 0.2), Line(xg, y1 + 0.5, xg, y1 + 6.0, 0.2)]
    if row + 1 < tiles.rows:  # the lower neighbour's window starts here
        yg = y1 - ov
        items += [triangle(x0 - 0.5, yg, 1, 0), triangle(x1 + 0.5, yg, -1, 0),
                  Line(x0 - 0.5, yg, x0 - 6.0, yg, 0.2), Line(x1 + 0.5, yg, x1 + 6.0, yg, 0.2)]
    lo = sheet.layout
    name = f"row {row + 1}, column {col + 1} of {tiles.rows} x {tiles.cols}"
    label = Text(x0 + 7.0, y1 + 4.2, 3.0, f"{name}   |   {tiles.paper.upper()} {tiles.orientation}, print at 100 %   |   "
                 f"{lo.dictionary} ids {', '.join(str(mk.marker_id) for mk in lo.markers)}", bold=False)
    items.append(label)
    bar_x = label.x_mm + label.width_mm + 8.0
    if bar_x + 50.0 + 14.0 < x1 - ov - 5.0:
        items += [Rect(bar_x, y1 + 2.2, 50.0, 1.2),
                  Line(bar_x, y1 + 1.5, bar_x, y1 + 4.1, 0.2), Line(bar_x + 50.0, y1 + 1.5, bar_x + 50.0, y1 + 4.1, 0.2),
                  Text(bar_x + 52.0, y1 + 4.2, 3.0, "50 mm")]
    hint = ("Trim the top and left margins (at the corner marks) where a page has neighbours; lay the trimmed "
            f"edge on the neighbours' triangles. Overlap {_mm(ov)} mm.")
    if text_width_mm(hint, 2.5) > cw - ov - 14.0:
        hint = f"Trim top + left margins, lay onto the neighbours' triangles; overlap {_mm(ov)} mm."
    items.append(Text(x0 + 7.0, y0 - 2.6, 2.5, hint))
    return Group("page-marks", tuple(items))


# --------------------------------------------------------------------------- PDF

def _pdf_str(s: str) -> str:
    s = s.encode("latin-1", "replace").decode("latin-1")
    return "(" + s.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)") + ")"


def _pdf_ops(groups: tuple[Group, ...] | list[Group], height_mm: float) -> list[str]:
    """Content-stream operators (pt, y up) drawing ``groups`` given in mm with y down on a
    ``height_mm`` tall area. Each group is a marked-content sequence ``/Name BMC .. EMC``."""
    k = PT_PER_MM

    def X(x: float) -> str:
        return _f(x * k)

    def Y(y: float) -> str:
        return _f((height_mm - y) * k)

    ops: list[str] = []
    for g in groups:
        tag = "".join(p.capitalize() for p in g.name.replace("-", " ").split())
        ops.append(f"/{tag} BMC")
        rects: dict[float, list[Rect]] = {}
        for it in g.items:
            if isinstance(it, Rect):
                rects.setdefault(it.grey, []).append(it)
        for grey, rs in rects.items():  # one path per grey: no seams between adjacent cells
            ops.append(f"{_f(grey)} g")
            ops.extend(f"{X(r.x_mm)} {Y(r.y_mm + r.h_mm)} {_f(r.w_mm * k)} {_f(r.h_mm * k)} re" for r in rs)
            ops.append("f")
        for it in g.items:
            if isinstance(it, Line):
                ops.append(f"{_f(it.grey)} G {_f(it.width_mm * k)} w 0 J {X(it.x1_mm)} {Y(it.y1_mm)} m "
                           f"{X(it.x2_mm)} {Y(it.y2_mm)} l S")
            elif isinstance(it, Polygon):
                pts = it.points_mm
                ops.append(f"{_f(it.grey)} g {X(pts[0][0])} {Y(pts[0][1])} m "
                           + " ".join(f"{X(x)} {Y(y)} l" for x, y in pts[1:]) + " h f")
            elif isinstance(it, Text):
                font = "/F2" if it.bold else "/F1"
                ops.append(f"{_f(it.grey)} g BT {font} {_f(it.size_mm * k)} Tf {X(it.left_mm)} {Y(it.y_mm)} Td "
                           f"{_pdf_str(it.text)} Tj ET")
        ops.append("EMC")
    return ops


def _pdf_document(pages: list[tuple[float, float, str]], title: str) -> bytes:
    """A PDF 1.4 file from ``(width_pt, height_pt, content)`` pages; Helvetica and Helvetica-Bold
    (standard fonts, not embedded); uncompressed streams; print scaling "none" asked of the reader."""
    objs: list[bytes] = []
    n_fixed = 5
    kids = " ".join(f"{n_fixed + 1 + 2 * i} 0 R" for i in range(len(pages)))
    objs.append(b"<< /Type /Catalog /Pages 2 0 R /ViewerPreferences << /PrintScaling /None >> >>")
    objs.append(f"<< /Type /Pages /Kids [{kids}] /Count {len(pages)} >>".encode())
    objs.append(b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>")
    objs.append(b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica-Bold /Encoding /WinAnsiEncoding >>")
    objs.append(f"<< /Title {_pdf_str(title)} /Producer (ftground pad generate) >>".encode("latin-1"))
    for i, (w, h, content) in enumerate(pages):
        contents = n_fixed + 2 + 2 * i
        objs.append(f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {_f(w)} {_f(h)}] "
                    f"/Resources << /Font << /F1 3 0 R /F2 4 0 R >> >> /Contents {contents} 0 R >>".encode())
        data = content.encode("latin-1")
        objs.append(b"<< /Length %d >>\nstream\n" % len(data) + data + b"\nendstream")
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for i, body in enumerate(objs, start=1):
        offsets.append(len(out))
        out += b"%d 0 obj\n" % i + body + b"\nendobj\n"
    xref = len(out)
    out += b"xref\n0 %d\n0000000000 65535 f \n" % (len(objs) + 1)
    out += b"".join(b"%010d 00000 n \n" % off for off in offsets)
    out += b"trailer\n<< /Size %d /Root 1 0 R /Info 5 0 R >>\nstartxref\n%d\n%%%%EOF\n" % (len(objs) + 1, xref)
    return bytes(out)


def _title(layout: PadLayout) -> str:
    return (f"Landing pad {layout.dictionary} " + ", ".join(f"id {m.marker_id} {_mm(m.size_m * 1e3)} mm"
                                                           for m in layout.markers) + " - print at 100 %")


def sheet_pdf(sheet: Sheet, tiles: TileLayout | None = None) -> bytes:
    """The sheet as a PDF at true scale: one page the size of the sheet, or with ``tiles`` one page of
    the paper per window (the sheet's drawing clipped to the window, marks in the margin)."""
    k = PT_PER_MM
    body = "\n".join(_pdf_ops(sheet.groups, sheet.height_mm))
    if tiles is None:
        return _pdf_document([(sheet.width_mm * k, sheet.height_mm * k, body + "\n")], _title(sheet.layout))
    pages = []
    pw, ph, m = tiles.paper_w_mm, tiles.paper_h_mm, tiles.margin_mm
    for r in range(tiles.rows):
        for c in range(tiles.cols):
            x0, y0, cw, ch = tiles.window(r, c)
            # the sheet (pt, y up from its bottom) moved so the window's top-left lands at (m, m) from the top-left
            tx, ty = (m - x0) * k, (ph - sheet.height_mm + y0 - m) * k
            content = "\n".join([
                "q", f"{_f(m * k)} {_f((ph - m - ch) * k)} {_f(cw * k)} {_f(ch * k)} re W n",
                f"1 0 0 1 {_f(tx)} {_f(ty)} cm", body, "Q",
                *_pdf_ops([_page_marks(tiles, r, c, sheet)], ph)]) + "\n"
            pages.append((pw * k, ph * k, content))
    return _pdf_document(pages, _title(sheet.layout) + f" - {tiles.paper.upper()} tiles")


# --------------------------------------------------------------------------- PNG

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
    shift = 4
    q = float(1 << shift)

    def pts(points) -> np.ndarray:
        return np.array([[round(x * s * q), round(y * s * q)] for x, y in points], np.int32)

    font = cv2.FONT_HERSHEY_SIMPLEX
    cap_px = cv2.getTextSize("H", font, 1.0, 1)[0][1]
    for g in sheet.groups:
        if "-marker-" in g.name:
            continue  # the markers come from the texture
        for it in g.items:
            v = round(255 * it.grey)
            if isinstance(it, Rect):
                corners = ((it.x_mm, it.y_mm), (it.x_mm + it.w_mm, it.y_mm), (it.x_mm + it.w_mm, it.y_mm + it.h_mm),
                           (it.x_mm, it.y_mm + it.h_mm))
                cv2.fillPoly(img, [pts(corners)], v, cv2.LINE_AA, shift)
            elif isinstance(it, Polygon):
                cv2.fillPoly(img, [pts(it.points_mm)], v, cv2.LINE_AA, shift)
            elif isinstance(it, Line):
                a, b = pts([(it.x1_mm, it.y1_mm), (it.x2_mm, it.y2_mm)])
                cv2.line(img, tuple(int(t) for t in a), tuple(int(t) for t in b), v,
                         max(1, round(it.width_mm * s)), cv2.LINE_AA, shift)
            elif isinstance(it, Text):
                scale = 0.72 * it.size_mm * s / cap_px  # Helvetica's capitals are 0.72 em tall
                thick = max(1, round(scale * (3.0 if it.bold else 1.6)))
                (tw_px, _), _ = cv2.getTextSize(it.text, font, scale, thick)
                want = it.width_mm * s
                if tw_px > want * 1.15:  # Hershey runs wider than Helvetica: keep the line in its place
                    scale *= want * 1.15 / tw_px
                    (tw_px, _), _ = cv2.getTextSize(it.text, font, scale, thick)
                left = it.x_mm * s - {"start": 0.0, "middle": 0.5, "end": 1.0}[it.anchor] * tw_px
                cv2.putText(img, it.text, (round(left), round(it.y_mm * s)), font, scale, v, thick,
                            cv2.LINE_AA)
    return img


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
             png_px_per_mm: float = 2.0) -> GenerateResult:
    """Write ``pad.pdf``, ``pad.svg``, ``pad.png`` and ``pad.yaml`` of ``layout`` into ``out_dir``.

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
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {k: out_dir / v for k, v in FILE_NAMES.items()}
    files["pdf"].write_bytes(pdf)
    files["svg"].write_bytes(svg)
    files["png"].write_bytes(png.tobytes())
    layout.save(files["yaml"])
    sizes = {k: p.stat().st_size for k, p in files.items()}
    if tiles is not None:
        warnings = [w for w in warnings if "larger than a PDF page" not in w]
    return GenerateResult(out_dir, files, sizes, 1 if tiles is None else tiles.pages, tile, tiles,
                          (sheet.width_mm, sheet.height_mm), png_px_per_mm, warnings)
