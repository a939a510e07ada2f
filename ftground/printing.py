"""The print library: drawings in millimetres written as SVG, PDF and PNG at true scale.

A drawing is a list of :class:`Group` s of primitives (:class:`Rect`, :class:`Line`,
:class:`Polygon`, :class:`Text`) on a page, and is written three ways:

- **SVG** (:func:`svg_document`: hand-written XML, user units = millimetres,
  ``width``/``height`` in ``mm``);
- **PDF** 1.4 (:func:`pdf_file`: hand-written, uncompressed content streams, points:
  1 pt = 25.4/72 mm), one page the size of the drawing or, tiled
  (:func:`tile_layout`), A4/A3 pages that each show a window of it at true scale with
  an overlap and alignment marks;
- **PNG** (:func:`draw_groups`: the primitives drawn into a grey image with OpenCV);

and :func:`write_print_files` puts the three into a folder.

Shared pieces of a printed sheet: the marker cells of an ArUco marker
(:func:`marker_rects`), corner marks (:func:`corner_marks`) and the 100 mm scale bar
(:func:`scale_bar`); Helvetica text widths (:func:`text_width_mm`).

Page coordinates (this module and its users): millimetres, origin at the page's
top-left corner, x to the right, y **down** (as in SVG and images). Used by the pad
generator (:mod:`ftground.padgen`) and the calibration board
(:mod:`ftground.calibration.board_files`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from onboard.files import InputFileError, write_atomic
from onboard.vision.pad import PadError

#: points per millimetre (1 pt = 1/72 inch)
PT_PER_MM = 72.0 / 25.4
#: paper sizes (mm, portrait width x height)
PAPER_MM = {"a4": (210.0, 297.0), "a3": (297.0, 420.0)}
#: unprinted margin of a tile page (mm) on every side: the sheet window lies inside it, marks in it
PAGE_MARGIN_MM = 8.0
#: tiling choices: none (one page the size of the sheet) or a paper of PAPER_MM
TILE_CHOICES = ("none", "a4", "a3")
#: a single PDF page may not exceed 14 400 pt (200 in, 5.08 m) in most readers
PDF_MAX_PAGE_MM = 14400.0 / PT_PER_MM
#: the words after the 100 mm scale bar
SCALE_BAR_TEXT = "100 mm (scale bar: check it with a ruler)"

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


def mm_text(v: float) -> str:
    """A length in mm as short text for people: 640, 106.67, 0.5."""
    return f"{v:.2f}".rstrip("0").rstrip(".")


# --------------------------------------------------------------------------- primitives (page mm, y down)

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


# --------------------------------------------------------------------------- shared pieces of a sheet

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


def corner_marks(x0_mm: float, y0_mm: float, x1_mm: float, y1_mm: float, gap_mm: float, length_mm: float,
                 grey: float = 0.0) -> list[Line]:
    """Marks at the corners of the rectangle ``(x0, y0)``-``(x1, y1)`` (mm): at each corner two 0.2 mm
    segments along its edges, pointing away from it, from ``gap_mm`` to ``gap_mm + length_mm`` off the corner."""
    marks = []
    for cx, sx in ((x0_mm, -1), (x1_mm, 1)):
        for cy, sy in ((y0_mm, -1), (y1_mm, 1)):
            marks.append(Line(cx + sx * gap_mm, cy, cx + sx * (gap_mm + length_mm), cy, 0.2, grey))
            marks.append(Line(cx, cy + sy * gap_mm, cx, cy + sy * (gap_mm + length_mm), 0.2, grey))
    return marks


def scale_bar(x_mm: float, y_mm: float, bar_h_mm: float, size_mm: float) -> Group:
    """The 100 mm scale bar: a solid bar ``bar_h_mm`` tall with its top-left corner at ``(x_mm, y_mm)``, 10 mm
    ticks above it (longer at 0, 50 and 100 mm) and :data:`SCALE_BAR_TEXT` (``size_mm``) after it."""
    ticks = [Line(x_mm + 10.0 * i, y_mm - (2.5 if i % 5 == 0 else 1.5), x_mm + 10.0 * i, y_mm, 0.25) for i in range(11)]
    return Group("scale-bar", (Rect(x_mm, y_mm, 100.0, bar_h_mm), *ticks,
                               Text(x_mm + 104.0, y_mm + bar_h_mm, size_mm, SCALE_BAR_TEXT)))


# --------------------------------------------------------------------------- SVG

def _x(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _f(v: float) -> str:
    s = f"{v:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _grey_hex(g: float) -> str:
    v = round(255 * min(1.0, max(0.0, g)))
    return f"#{v:02x}{v:02x}{v:02x}"


def svg_document(width_mm: float, height_mm: float, groups: tuple[Group, ...] | list[Group], title: str) -> str:
    """The drawing as SVG text: ``width``/``height`` in mm and a viewBox in mm, so 1 user unit = 1 mm."""
    W, H = width_mm, height_mm
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           (f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{_f(W)}mm" height="{_f(H)}mm" '
            f'viewBox="0 0 {_f(W)} {_f(H)}">'),
           f"<title>{_x(title)}</title>",
           f'<rect id="sheet" x="0" y="0" width="{_f(W)}" height="{_f(H)}" fill="#ffffff"/>']
    for g in groups:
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
        raise PadError(f"the overlap must be between 0 and {mm_text(short / 3.0)} mm for {paper.upper()} pages, "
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


def _page_marks(tiles: TileLayout, row: int, col: int, what: str) -> Group:
    """Marks in a tile page's margin (page mm, y down): corner marks of the window, triangles where
    the right/lower neighbour's window begins, the page label (ending in ``what``) and a 50 mm check bar."""
    m, ov = tiles.margin_mm, tiles.overlap_mm
    _, _, cw, ch = tiles.window(row, col)
    x0, y0, x1, y1 = m, m, m + cw, m + ch
    items: list = corner_marks(x0, y0, x1, y1, 0.5, 4.5)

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
    name = f"row {row + 1}, column {col + 1} of {tiles.rows} x {tiles.cols}"
    label = Text(x0 + 7.0, y1 + 4.2, 3.0, f"{name}   |   {tiles.paper.upper()} {tiles.orientation}, print at 100 %   |   "
                 f"{what}", bold=False)
    items.append(label)
    bar_x = label.x_mm + label.width_mm + 8.0
    if bar_x + 50.0 + 14.0 < x1 - ov - 5.0:
        items += [Rect(bar_x, y1 + 2.2, 50.0, 1.2),
                  Line(bar_x, y1 + 1.5, bar_x, y1 + 4.1, 0.2), Line(bar_x + 50.0, y1 + 1.5, bar_x + 50.0, y1 + 4.1, 0.2),
                  Text(bar_x + 52.0, y1 + 4.2, 3.0, "50 mm")]
    hint = ("Trim the top and left margins (at the corner marks) where a page has neighbours; lay the trimmed "
            f"edge on the neighbours' triangles. Overlap {mm_text(ov)} mm.")
    if text_width_mm(hint, 2.5) > cw - ov - 14.0:
        hint = f"Trim top + left margins, lay onto the neighbours' triangles; overlap {mm_text(ov)} mm."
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


def pdf_file(width_mm: float, height_mm: float, groups: tuple[Group, ...] | list[Group], title: str,
             tiles: TileLayout | None = None, tile_label: str = "") -> bytes:
    """The drawing as a PDF at true scale: one page of its size, or with ``tiles`` one page of the paper
    per window (the drawing clipped to the window, marks in the margin, ``tile_label`` ending each page's
    label)."""
    k = PT_PER_MM
    body = "\n".join(_pdf_ops(groups, height_mm))
    if tiles is None:
        return _pdf_document([(width_mm * k, height_mm * k, body + "\n")], title)
    pages = []
    pw, ph, m = tiles.paper_w_mm, tiles.paper_h_mm, tiles.margin_mm
    for r in range(tiles.rows):
        for c in range(tiles.cols):
            x0, y0, cw, ch = tiles.window(r, c)
            # the sheet (pt, y up from its bottom) moved so the window's top-left lands at (m, m) from the top-left
            tx, ty = (m - x0) * k, (ph - height_mm + y0 - m) * k
            content = "\n".join([
                "q", f"{_f(m * k)} {_f((ph - m - ch) * k)} {_f(cw * k)} {_f(ch * k)} re W n",
                f"1 0 0 1 {_f(tx)} {_f(ty)} cm", body, "Q",
                *_pdf_ops([_page_marks(tiles, r, c, tile_label)], ph)]) + "\n"
            pages.append((pw * k, ph * k, content))
    return _pdf_document(pages, title + f" - {tiles.paper.upper()} tiles")


# --------------------------------------------------------------------------- PNG

def draw_groups(img: np.ndarray, groups: tuple[Group, ...] | list[Group], px_per_mm: float) -> np.ndarray:
    """Draw ``groups`` into the grey image ``img`` (uint8, page mm times ``px_per_mm``) with OpenCV,
    antialiased (Hershey font, so text widths differ a little from Helvetica's); returns ``img``."""
    s = px_per_mm
    shift = 4
    q = float(1 << shift)

    def pts(points) -> np.ndarray:
        return np.array([[round(x * s * q), round(y * s * q)] for x, y in points], np.int32)

    font = cv2.FONT_HERSHEY_SIMPLEX
    cap_px = cv2.getTextSize("H", font, 1.0, 1)[0][1]
    for g in groups:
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


# --------------------------------------------------------------------------- files

def write_print_files(out_dir: Path, names: dict[str, str], contents: dict[str, bytes],
                      force: bool = False) -> dict[str, Path]:
    """Write ``contents[k]`` to ``out_dir / names[k]`` for every key (pdf, svg, png, yaml), creating ``out_dir``.

    Nothing is written when one of the files already exists, unless ``force``: the refusal names them
    (the layout file beside a print may be what a vehicle flies with). Each file is written atomically
    (:func:`onboard.files.write_atomic`), so a full disk leaves the old file, never half a new one.
    Returns the path of every file."""
    files = {k: out_dir / names[k] for k in contents}
    there = [p.name for p in files.values() if p.exists()]
    if there and not force:
        raise InputFileError(f"{out_dir}: {', '.join(there)} already there; nothing written (use --force to "
                             "replace them)")
    out_dir.mkdir(parents=True, exist_ok=True)
    for key, path in files.items():
        write_atomic(path, contents[key])
    return files
