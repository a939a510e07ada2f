"""`ftground pad generate`: the printed pad is at true scale and decodes to the ids in pad.yaml.

The PDF is read back by a small content-stream interpreter written here (filled
`re` rectangles, stroked segments, `cm`, clipping, marked-content tags, text); the
SVG with xml.etree; the PNG and synthetic camera views with OpenCV's ArucoDetector.
Sizes in mm unless a name says otherwise; pad.yaml is in metres (pad.py).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest

from ftground import padgen, printing
from onboard.vision.pad import PadLayout, aruco_dictionary, marker_cells

FTGROUND = str(Path(sys.executable).parent / "ftground")
K = 72.0 / 25.4  # pt per mm
TOL_MM = 0.1
FX, IMG_W, IMG_H = 948.8, 1280, 720
PAPER_PT = {"a4": (595.2756, 841.8898), "a3": (841.8898, 1190.5512)}


def ftground(*args: str, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    return subprocess.run([FTGROUND, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)


# --------------------------------------------------------------------------- a small PDF reader

@dataclass
class Fill:
    tag: str
    grey: float
    rects_mm: list  # (x, y, w, h), page mm, y up from the page's bottom


@dataclass
class Page:
    width_mm: float
    height_mm: float
    fills: list = field(default_factory=list)
    segments: list = field(default_factory=list)  # (tag, x1, y1, x2, y2) mm, y up
    texts: list = field(default_factory=list)  # (tag, x_mm, y_mm, size_mm, text)
    clips: list = field(default_factory=list)  # (x, y, w, h) mm, y up
    cms: list = field(default_factory=list)  # (a, b, c, d, e_mm, f_mm)

    def rects(self, tag: str, grey: float = 0.0) -> list:
        return [r for f in self.fills if f.tag == tag and f.grey == grey for r in f.rects_mm]


TOKEN = re.compile(r"\((?:\\.|[^\\()])*\)|/[^\s/\[\]()<>]+|[-+]?(?:\d+\.\d*|\.\d+|\d+)|[A-Za-z*'\"]+|\[|\]")


def read_pdf(path: Path) -> list[Page]:
    """Pages of a PDF written without compression: MediaBox and what the content stream paints."""
    data = path.read_bytes()
    assert data.startswith(b"%PDF-1.4\n")
    assert data.rstrip().endswith(b"%%EOF")
    objs = {int(m.group(1)): m.group(2) for m in re.finditer(rb"(?s)(\d+) 0 obj\n(.*?)\nendobj", data)}
    # the cross-reference table points at the objects
    start = int(re.search(rb"startxref\n(\d+)", data).group(1))
    assert data[start:start + 4] == b"xref"
    table = data[start:].split(b"\n")
    n = int(table[1].split()[1])
    for i in range(1, n):
        off = int(table[2 + i][:10])
        assert data[off:].startswith(b"%d 0 obj" % i), f"xref entry {i} is wrong"
    root = int(re.search(rb"/Root (\d+) 0 R", data).group(1))
    pages_ref = int(re.search(rb"/Pages (\d+) 0 R", objs[root]).group(1))
    kids = [int(k) for k in re.findall(rb"(\d+) 0 R", re.search(rb"/Kids \[(.*?)\]", objs[pages_ref]).group(1))]
    assert int(re.search(rb"/Count (\d+)", objs[pages_ref]).group(1)) == len(kids)
    pages = []
    for kid in kids:
        obj = objs[kid]
        assert b"/Type /Page " in obj
        box = [float(v) for v in re.search(rb"/MediaBox \[([^\]]*)\]", obj).group(1).split()]
        assert box[:2] == [0.0, 0.0]
        contents = objs[int(re.search(rb"/Contents (\d+) 0 R", obj).group(1))]
        length = int(re.search(rb"/Length (\d+)", contents).group(1))
        stream = contents[contents.index(b"stream\n") + 7:]
        assert stream[length:].strip() == b"endstream", "stream /Length is wrong"
        page = Page(box[2] / K, box[3] / K)
        _interpret(stream[:length].decode("latin-1"), page)
        pages.append(page)
    return pages


def _interpret(content: str, page: Page) -> None:
    stack: list = []
    path_rects: list = []
    path_pts: list = []
    segs: list = []
    grey, ctm, saved, tags, font_size, text_pos = 0.0, (1.0, 0.0, 0.0, 1.0, 0.0, 0.0), [], [""], 0.0, (0.0, 0.0)

    def tr(x: float, y: float) -> tuple[float, float]:
        a, b, c, d, e, f = ctm
        return (a * x + c * y + e) / K, (b * x + d * y + f) / K

    for tok in TOKEN.findall(content):
        if tok[0] in "-+.0123456789":
            stack.append(float(tok))
            continue
        if tok[0] in "(/[]":
            stack.append(tok)
            continue
        op = tok
        if op == "q":
            saved.append((ctm, grey))
        elif op == "Q":
            ctm, grey = saved.pop()
        elif op == "cm":
            a2, b2, c2, d2, e2, f2 = stack[-6:]
            a, b, c, d, e, f = ctm
            ctm = (a2 * a + b2 * c, a2 * b + b2 * d, c2 * a + d2 * c, c2 * b + d2 * d,
                   e2 * a + f2 * c + e, e2 * b + f2 * d + f)
            page.cms.append((*ctm[:4], ctm[4] / K, ctm[5] / K))
        elif op == "g":
            grey = stack[-1]
        elif op == "re":
            x, y, w, h = stack[-4:]
            assert ctm[1] == 0 and ctm[2] == 0 and ctm[0] > 0 and ctm[3] > 0, "rectangles stay axis-aligned"
            (x0, y0), (x1, y1) = tr(x, y), tr(x + w, y + h)
            path_rects.append((x0, y0, x1 - x0, y1 - y0))
        elif op == "m":
            path_pts = [tr(*stack[-2:])]
        elif op == "l":
            p = tr(*stack[-2:])
            segs.append((*path_pts[-1], *p))
            path_pts.append(p)
        elif op in ("f", "f*"):
            page.fills.append(Fill(tags[-1], grey, path_rects))
            path_rects, path_pts, segs = [], [], []
        elif op == "S":
            page.segments += [(tags[-1], *s) for s in segs]
            path_rects, path_pts, segs = [], [], []
        elif op == "W":
            page.clips += path_rects
        elif op == "n":
            path_rects, path_pts, segs = [], [], []
        elif op == "BMC":
            tags.append(stack[-1][1:])
        elif op == "EMC":
            tags.pop()
        elif op == "Tf":
            font_size = stack[-1]
        elif op == "Td":
            text_pos = tr(*stack[-2:])
        elif op == "Tj":
            s = stack[-1][1:-1].replace("\\(", "(").replace("\\)", ")").replace("\\\\", "\\")
            page.texts.append((tags[-1], *text_pos, font_size / K, s))
        stack.clear()


def bbox(rects: list) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of rectangles (x, y, w, h)."""
    return (min(r[0] for r in rects), min(r[1] for r in rects),
            max(r[0] + r[2] for r in rects), max(r[1] + r[3] for r in rects))


def check_marker(rects: list, size_mm: float, cells: np.ndarray, y_up: bool) -> tuple[float, float]:
    """The rectangles form the marker: side ``size_mm``, edges on its cell grid, black where
    ``cells`` is black. Returns the marker's centre."""
    x0, y0, x1, y1 = bbox(rects)
    assert x1 - x0 == pytest.approx(size_mm, abs=TOL_MM)
    assert y1 - y0 == pytest.approx(size_mm, abs=TOL_MM)
    n = cells.shape[0]
    cell = size_mm / n
    for x, y, w, h in rects:  # every edge on the grid of cells
        for v in ((x - x0) / cell, (x + w - x0) / cell, (y - y0) / cell, (y + h - y0) / cell):
            assert abs(v - round(v)) * cell < TOL_MM
    black = np.zeros((n, n), bool)
    for r in range(n):
        for c in range(n):
            px = x0 + (c + 0.5) * cell
            py = (y1 - (r + 0.5) * cell) if y_up else (y0 + (r + 0.5) * cell)  # row 0 is the top
            black[r, c] = any(x <= px <= x + w and y <= py <= y + h for x, y, w, h in rects)
    assert (black == ~cells).all(), "the cells printed differ from the marker's"
    return (x0 + x1) / 2, (y0 + y1) / 2


# --------------------------------------------------------------------------- detection helpers

def detector(layout: PadLayout) -> cv2.aruco.ArucoDetector:
    return cv2.aruco.ArucoDetector(aruco_dictionary(layout.dictionary), cv2.aruco.DetectorParameters())


def detect_all(det: cv2.aruco.ArucoDetector, img: np.ndarray) -> dict[int, np.ndarray]:
    """Ids and corners (4, 2) px found, with a second pass after painting the found markers white
    (the outer id's central cells are white), since one pass returns only the inner marker."""
    img = img.copy()
    found: dict[int, np.ndarray] = {}
    for _ in range(2):
        corners, ids, _ = det.detectMarkers(img)
        if ids is None:
            break
        for c, i in zip(corners, ids.ravel()):
            q = c.reshape(4, 2)
            found[int(i)] = q
            mid = q.mean(axis=0)
            cv2.fillConvexPoly(img, np.round(mid + 1.25 * (q - mid)).astype(np.int32), 255)
    return found


def side_px(q: np.ndarray) -> float:
    return float(np.mean([np.linalg.norm(q[i] - q[(i + 1) % 4]) for i in range(4)]))


def camera_view(layout: PadLayout, height_m: float, yaw_deg: float = 12.0, ground: int = 110) -> np.ndarray:
    """A 1280x720 pinhole camera (fx = fy = 948.8 px) ``height_m`` above the pad's centre, looking
    straight down, image top toward pad +y rotated by ``yaw_deg``; grey ground around the board."""
    ppm = min(FX / height_m, 2500.0)
    tex = layout.texture(px_per_m=ppm)
    s = tex.shape[0] / layout.board_size_m  # texture px per m
    half = layout.board_size_m / 2
    tex_to_pad = np.array([[1 / s, 0, -half], [0, -1 / s, half], [0, 0, 1]])  # px -> m, y up
    c, si = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    f = FX / height_m
    pad_to_img = np.array([[f, 0, IMG_W / 2], [0, -f, IMG_H / 2], [0, 0, 1]]) @ np.array(
        [[c, -si, 0], [si, c, 0], [0, 0, 1]])
    H = pad_to_img @ tex_to_pad
    img = cv2.warpPerspective(tex, H, (IMG_W, IMG_H), flags=cv2.INTER_LINEAR)
    mask = cv2.warpPerspective(np.full_like(tex, 255), H, (IMG_W, IMG_H), flags=cv2.INTER_LINEAR) / 255.0
    return np.round(img * mask + ground * (1 - mask)).astype(np.uint8)


# --------------------------------------------------------------------------- the generated files

@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict:
    """Default pad, untiled, A4 and A3 tiles, each through the CLI with --json."""
    root = tmp_path_factory.mktemp("pad")
    out = {}
    for name, extra in (("none", []), ("a4", ["--tile", "a4", "--overlap-mm", "10"]), ("a3", ["--tile", "a3"])):
        proc = ftground("pad", "generate", "--out", str(root / name), *extra, "--json", cwd=root)
        assert proc.returncode == 0, proc.stderr
        assert "Traceback" not in proc.stderr
        out[name] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def test_json_and_files(made: dict) -> None:
    r = made["none"]
    assert set(r["files"]) == {"pdf", "svg", "png", "yaml"}
    for key, path in r["files"].items():
        assert Path(path).name == f"pad.{key}"
        assert Path(path).stat().st_size == r["bytes"][key] > 0
    assert r["pdf_pages"] == 1 and r["tile"] == "none" and r["warnings"] == []
    layout = PadLayout.load(r["files"]["yaml"])
    assert layout == padgen.layout_from_options()  # the paper's pad: 16 / 640 mm, 0 / 108 mm, 800 mm
    assert layout.outer.size_m == 0.640 and layout.inners[0].size_m == 0.108 and layout.board_size_m == 0.800
    assert made["a4"]["pdf_pages"] == made["a4"]["rows"] * made["a4"]["cols"]


def test_pdf_is_true_scale(made: dict) -> None:
    r = made["none"]
    layout = PadLayout.load(r["files"]["yaml"])
    (page,) = read_pdf(Path(r["files"]["pdf"]))
    assert (page.width_mm, page.height_mm) == pytest.approx(tuple(r["sheet_mm"]), abs=0.01)
    outer, inner = layout.outer, layout.inners[0]
    tag_o, tag_i = f"OuterMarker{outer.marker_id}", f"InnerMarker{inner.marker_id}"
    co = check_marker(page.rects(tag_o), 640.0, marker_cells(layout.dictionary, outer.marker_id), y_up=True)
    ci = check_marker(page.rects(tag_i), 108.0, marker_cells(layout.dictionary, inner.marker_id), y_up=True)
    assert ci == pytest.approx(co, abs=TOL_MM)  # the inner marker at the outer one's centre
    cell = [r[3] for r in page.rects(tag_o)]
    assert min(cell) == pytest.approx(640.0 / 6, abs=TOL_MM)  # one row of cells: 106.67 mm
    # the board: its corner cut marks lie on its edges, 800 mm apart, the outer marker centred in it
    xs = sorted({round(s[1], 3) for s in page.segments if s[0] == "CutMarks" and abs(s[1] - s[3]) < 1e-6})
    ys = sorted({round(s[2], 3) for s in page.segments if s[0] == "CutMarks" and abs(s[2] - s[4]) < 1e-6})
    assert len(xs) == len(ys) == 2
    assert xs[1] - xs[0] == pytest.approx(800.0, abs=TOL_MM) and ys[1] - ys[0] == pytest.approx(800.0, abs=TOL_MM)
    assert ((xs[0] + xs[1]) / 2, (ys[0] + ys[1]) / 2) == pytest.approx(co, abs=TOL_MM)
    # nothing but the markers on the board, nothing printed closer than 20 mm to the outer marker
    ox0, oy0, ox1, oy1 = co[0] - 320, co[1] - 320, co[0] + 320, co[1] + 320

    def gap(x: float, y: float) -> float:
        return math.hypot(max(ox0 - x, 0, x - ox1), max(oy0 - y, 0, y - oy1))

    others = [(x, y) for f in page.fills if "Marker" not in f.tag for rx, ry, w, h in f.rects_mm
              for x, y in ((rx, ry), (rx + w, ry + h))]
    others += [p for s in page.segments for p in (s[1:3], s[3:5])] + [t[1:3] for t in page.texts]
    assert others and min(gap(x, y) for x, y in others) >= padgen.CLEAR_MM - 1e-6
    inside = [(x, y) for x, y in others if xs[0] < x < xs[1] and ys[0] < y < ys[1]]
    assert not inside, "marks printed on the board"
    # the 100 mm scale bar, the label and the orientation mark
    (bar,) = page.rects("ScaleBar")
    assert bar[2] == pytest.approx(100.0, abs=TOL_MM)
    words = " ".join(t[4] for t in page.texts)
    for w in ("PRINT AT 100 %", "100 mm", "DICT_4X4_50", "id 16: 640 mm", "id 0: 108 mm", "board 800 x 800 mm",
              "TOP / north", "pad.yaml"):
        assert w in words, w
    assert any(t[0] == "Orientation" and t[2] > ys[1] for t in page.texts)  # above the board's top edge
    # the vector markers themselves decode: rasterise the black rectangles at 2 px/mm
    s = 2.0
    img = np.full((int(page.height_mm * s), int(page.width_mm * s)), 255, np.uint8)
    for x, y, w, h in page.rects(tag_o) + page.rects(tag_i):
        img[round((page.height_mm - y - h) * s):round((page.height_mm - y) * s),
            round(x * s):round((x + w) * s)] = 0
    found = detect_all(detector(layout), img)
    assert set(found) == {outer.marker_id, inner.marker_id}
    assert side_px(found[outer.marker_id]) == pytest.approx(640 * s, abs=2.0)


def test_svg_is_true_scale(made: dict) -> None:
    r = made["none"]
    layout = PadLayout.load(r["files"]["yaml"])
    root = ET.parse(r["files"]["svg"]).getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    assert root.get("width").endswith("mm") and root.get("height").endswith("mm")
    w_mm, h_mm = float(root.get("width")[:-2]), float(root.get("height")[:-2])
    assert (w_mm, h_mm) == pytest.approx(tuple(r["sheet_mm"]), abs=0.01)
    assert [float(v) for v in root.get("viewBox").split()] == pytest.approx([0, 0, w_mm, h_mm])  # 1 unit = 1 mm

    def rects(gid: str, fill: str = "#000000") -> list:
        g = root.find(f"s:g[@id='{gid}']", ns)
        assert g is not None, gid
        return [tuple(float(e.get(k)) for k in ("x", "y", "width", "height"))
                for e in g.findall("s:rect", ns) if e.get("fill") == fill]

    co = check_marker(rects("outer-marker-16"), 640.0, marker_cells(layout.dictionary, 16), y_up=False)
    ci = check_marker(rects("inner-marker-0"), 108.0, marker_cells(layout.dictionary, 0), y_up=False)
    assert ci == pytest.approx(co, abs=TOL_MM)
    assert min(r[3] for r in rects("outer-marker-16")) == pytest.approx(640 / 6, abs=TOL_MM)
    (bar,) = rects("scale-bar")
    assert bar[2] == pytest.approx(100.0, abs=TOL_MM)
    lines = root.findall("s:g[@id='cut-marks']/s:line", ns)
    xs = sorted({float(e.get("x1")) for e in lines if e.get("x1") == e.get("x2")})
    assert xs[1] - xs[0] == pytest.approx(800.0, abs=TOL_MM)
    words = " ".join(t.text for t in root.iter("{http://www.w3.org/2000/svg}text"))
    assert "PRINT AT 100 %" in words and "TOP / north" in words and "100 mm" in words
    assert root.find("s:g[@id='orientation']/s:polygon", ns) is not None  # the arrow


def test_png_decodes(made: dict) -> None:
    r = made["none"]
    layout = PadLayout.load(r["files"]["yaml"])
    s = r["png_px_per_mm"]
    img = cv2.imread(r["files"]["png"], cv2.IMREAD_GRAYSCALE)
    assert img.shape == (round(r["sheet_mm"][1] * s), round(r["sheet_mm"][0] * s))
    det = detector(layout)
    _, ids, _ = det.detectMarkers(img)
    assert ids is not None and ids.ravel().tolist() == [0]  # nested: one pass returns the inner marker only
    found = detect_all(det, img)
    assert set(found) == {16, 0}
    assert side_px(found[16]) == pytest.approx(640 * s, abs=3.0)
    assert side_px(found[0]) == pytest.approx(108 * s, abs=3.0)
    cx, cy = found[16].mean(axis=0)
    h = int(80 * s)  # a 160 mm crop around the centre
    crop = img[int(cy) - h:int(cy) + h, int(cx) - h:int(cx) + h]
    _, ids, _ = det.detectMarkers(crop)
    assert ids is not None and ids.ravel().tolist() == [0]


@pytest.mark.parametrize("height_m, role", [(2.0, "outer"), (10.0, "outer"), (25.0, "outer"),
                                             (0.3, "inner"), (1.0, "inner")])
def test_camera_finds_the_pad(made: dict, height_m: float, role: str) -> None:
    layout = PadLayout.load(made["none"]["files"]["yaml"])
    marker = layout.outer if role == "outer" else layout.inners[0]
    img = camera_view(layout, height_m)
    found = detect_all(detector(layout), img)
    assert marker.marker_id in found, f"{role} marker {marker.marker_id} not found at {height_m} m: {sorted(found)}"
    # the side seen matches pad.yaml's size (unrefined corners sit up to a pixel inside the border)
    assert side_px(found[marker.marker_id]) == pytest.approx(FX * marker.size_m / height_m, rel=0.03, abs=1.5)
    assert set(found) <= {m.marker_id for m in layout.markers}


@pytest.mark.parametrize("paper", ["a4", "a3"])
def test_tiles(made: dict, paper: str) -> None:
    r, one = made[paper], made["none"]
    pages = read_pdf(Path(r["files"]["pdf"]))
    (sheet,) = read_pdf(Path(one["files"]["pdf"]))
    W, H, ov = sheet.width_mm, sheet.height_mm, 10.0
    pw, ph = (v / K for v in PAPER_PT[paper])
    for p in pages:  # every page is the paper, portrait or landscape
        assert sorted((p.width_mm, p.height_mm)) == pytest.approx([pw, ph], abs=0.01)
    # the arithmetic: windows = paper less the margin measured on page 1, overlapping by 10 mm
    mx, my, _, _ = pages[0].clips[0]
    assert mx == pytest.approx(my)
    expect = min(math.ceil((W - ov) / (w - 2 * mx - ov)) * math.ceil((H - ov) / (h - 2 * mx - ov))
                 for w, h in ((pw, ph), (ph, pw)))
    assert len(pages) == expect == r["pdf_pages"]
    # each page: the sheet moved (never scaled) into a clip window, and its label
    windows, labels = [], set()
    for p in pages:
        (clip,) = p.clips
        a, b, c, d, e, f = p.cms[-1]
        assert (a, b, c, d) == (1, 0, 0, 1), "a tile must not scale the sheet"
        windows.append((clip[0] - e, clip[1] - f, clip[2], clip[3]))  # sheet mm, y up
        (lab,) = [t[4] for t in p.texts if t[0] == "PageMarks" and t[4].startswith("row ")]
        labels.add(re.match(r"row (\d+), column (\d+) of (\d+) x (\d+)", lab).groups())
        cells = [rr[3] for rr in p.rects("OuterMarker16")]
        assert min(cells) == pytest.approx(640 / 6, abs=TOL_MM)
    R, C = r["rows"], r["cols"]
    assert labels == {(str(i), str(j), str(R), str(C)) for i in range(1, R + 1) for j in range(1, C + 1)}
    # the windows cover the sheet, and neighbours share the overlap
    xs = sorted({0.0, W, *(v for w in windows for v in (w[0], w[0] + w[2]) if 0 < v < W)})
    ys = sorted({0.0, H, *(v for w in windows for v in (w[1], w[1] + w[3]) if 0 < v < H)})
    for x0, x1 in itertools.pairwise(xs):
        for y0, y1 in itertools.pairwise(ys):
            px, py = (x0 + x1) / 2, (y0 + y1) / 2
            assert any(w[0] <= px <= w[0] + w[2] and w[1] <= py <= w[1] + w[3] for w in windows), (px, py)
    if C > 1:
        assert windows[0][0] + windows[0][2] - windows[1][0] == pytest.approx(ov, abs=0.01)
    if R > 1:  # y up: the next row's window lies below, its top edge 10 mm above this one's bottom
        assert windows[C][1] + windows[C][3] - windows[0][1] == pytest.approx(ov, abs=0.01)
    # the library's layout says the same
    t = printing.tile_layout(W, H, paper, ov)
    assert (t.rows, t.cols, t.orientation) == (R, C, r["orientation"])


def test_tile_arithmetic() -> None:
    t = printing.tile_layout(800.0, 800.0, "a4", 10.0, margin_mm=10.0)
    # window 190 x 277 mm portrait: ceil(790 / 180) = 5 columns, ceil(790 / 267) = 3 rows
    assert (t.orientation, t.cols, t.rows, t.pages) == ("portrait", 5, 3, 15)
    assert t.window(2, 4) == (4 * 180.0, 2 * 267.0, 190.0, 277.0)
    assert printing.tile_layout(100.0, 100.0, "a3").pages == 1


# --------------------------------------------------------------------------- refusals

@pytest.mark.parametrize("args, words", [
    pytest.param(["--inner-mm", "700"], ["inner marker", "smaller"], id="inner-larger"),
    pytest.param(["--dict", "DICT_9X9_7"], ["unknown ArUco dictionary", "DICT_9X9_7"], id="unknown-dict"),
    pytest.param(["--outer-id", "50"], ["outer marker", "out of range", "0..49"], id="outer-id-range"),
    pytest.param(["--inner-id", "-1"], ["inner marker", "out of range"], id="inner-id-range"),
    pytest.param(["--outer-id", "3"], ["black cells", "16, 45"], id="inner-on-black"),
    pytest.param(["--outer-mm", "0"], ["--outer-mm", "positive"], id="size-zero"),
    pytest.param(["--board-mm", "600"], ["does not fit", "600 mm board"], id="board-small"),
    pytest.param(["--tile", "a5"], ["tile", "a5"], id="tile"),
    pytest.param(["--tile", "a4", "--overlap-mm", "-1"], ["overlap"], id="overlap"),
    pytest.param(["--inner-id", "16"], ["ids must differ"], id="same-ids"),
])
def test_bad_options(tmp_path: Path, args: list[str], words: list[str]) -> None:
    proc = ftground("pad", "generate", "--out", str(tmp_path / "out"), *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not (tmp_path / "out").exists(), "a refused command wrote files"


def test_out_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "taken").write_text("x")
    proc = ftground("pad", "generate", "--out", str(tmp_path / "taken"), cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "is a file" in proc.stderr


def test_help_and_text_output(tmp_path: Path) -> None:
    proc = ftground("pad", "generate", "--help", cwd=tmp_path)
    assert proc.returncode == 0
    for w in ("--out", "--outer-mm", "--tile", "millimetres", "mm", "100 %"):
        assert w in proc.stdout, w
    proc = ftground("pad", "generate", "--out", "p", "--tile", "a3", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "pages" in proc.stdout and "pad.yaml" in proc.stdout and "100 %" in proc.stdout
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["pad.pdf", "pad.png", "pad.svg", "pad.yaml"]


def test_an_existing_pad_is_kept_unless_forced(tmp_path: Path) -> None:
    first = ftground("pad", "generate", "--out", "p", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    yaml_before = (tmp_path / "p" / "pad.yaml").read_bytes()
    again = ftground("pad", "generate", "--out", "p", "--outer-id", "45", cwd=tmp_path)
    assert again.returncode == 2 and "Traceback" not in again.stderr
    assert again.stderr.strip() == ("error: p: pad.pdf, pad.svg, pad.png, pad.yaml already there; nothing written "
                                    "(use --force to replace them)")
    assert (tmp_path / "p" / "pad.yaml").read_bytes() == yaml_before
    forced = ftground("pad", "generate", "--out", "p", "--outer-id", "45", "--force", cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert PadLayout.load(tmp_path / "p" / "pad.yaml").markers[0].marker_id == 45
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["pad.pdf", "pad.png", "pad.svg", "pad.yaml"]


def test_a_write_that_fails_leaves_the_old_file_whole(tmp_path: Path) -> None:
    """A file-size limit (RLIMIT_FSIZE) makes the writes fail as a full disk does (EFBIG instead of ENOSPC, and
    it works as root): the old files stay byte for byte, no temporary file is left, the error names the file."""
    import resource

    out = tmp_path / "p"
    assert ftground("pad", "generate", "--out", str(out), cwd=tmp_path).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    limit = min(len(b) for b in before.values()) // 2

    def small_disk() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run([str(Path(sys.executable).parent / "ftground"), "pad", "generate", "--out", str(out),
                           "--force", "--outer-id", "45"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60, preexec_fn=small_disk)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "cannot write" in proc.stderr and str(out / "pad.pdf") in proc.stderr, proc.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
