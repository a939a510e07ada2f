"""The board drawn: its black squares and markers as print primitives (:mod:`ftground.printing`, mm) and as a
top-view raster (the PNG preview, the synthetic views' texture)."""

from __future__ import annotations

import math

import numpy as np

from ftground.calibration.boards import BoardSpec
from ftground.printing import Group, Rect, marker_rects


def board_drawing(spec: BoardSpec, x0_mm: float = 0.0, y0_mm: float = 0.0) -> list:
    """The board's black areas as print groups (squares, then one group per marker), board origin at
    ``(x0_mm, y0_mm)`` on the page (mm, y down)."""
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
