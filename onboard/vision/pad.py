"""The landing pad's layout: which ArUco markers, how big, where (one file, ``pad.yaml``).

Written by the pad generator (``ftground pad generate``), read by the detector and
by the simulated camera. Pad frame (CONVENTIONS.md): origin at the pad's centre, x to
the right of the printed sheet, y toward its top (the orientation mark), z out of the
pad, toward the sky. Laid with its top toward north, the pad frame is east-north-up.

The default pad is the paper's: a 640 mm outer marker with a 108 mm inner marker at
its centre on an 800 mm board, both from DICT_4X4_50. The outer id is 16: its four
central cells are white, so the inner marker sits on white and decodes (measured with
OpenCV 5.1: on black cells it merges and is almost never found). The inner marker
fits inside those four cells with a white ring of at least half a cell around it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from onboard.files import InputFileError, load_yaml, read_input_text, write_atomic

#: a pad layout file is under a KiB; anything this large is not one
MAX_PAD_FILE_BYTES = 256 * 1024

DICTIONARIES = {name: getattr(cv2.aruco, name) for name in dir(cv2.aruco)
                if name.startswith("DICT_") and not name.startswith("DICT_APRILTAG")}
# the AprilTag families are valid ArUco dictionaries too
DICTIONARIES.update({name: getattr(cv2.aruco, name) for name in dir(cv2.aruco) if name.startswith("DICT_APRILTAG")})


class PadError(ValueError):
    """A pad layout (file or options) that cannot work, with the reason."""


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    if name not in DICTIONARIES:
        known = ", ".join(sorted(n for n in DICTIONARIES if not n.startswith("DICT_ARUCO_MIP")))
        raise PadError(f"unknown ArUco dictionary '{name}' (known: {known})")
    return cv2.aruco.getPredefinedDictionary(DICTIONARIES[name])


def marker_cells(dictionary: str, marker_id: int) -> np.ndarray:
    """The marker's cells including its black border, ``True`` = white, rows top to bottom."""
    d = aruco_dictionary(dictionary)
    n_ids = d.bytesList.shape[0]
    if not 0 <= marker_id < n_ids:
        raise PadError(f"marker id {marker_id} is out of range for {dictionary} (0..{n_ids - 1})")
    n = d.markerSize + 2
    return cv2.aruco.generateImageMarker(d, marker_id, n) > 127


@dataclass(frozen=True)
class MarkerSpec:
    """One marker of the pad: its id, side (m, outer black border included) and centre in the pad frame (m)."""

    marker_id: int
    size_m: float
    center_m: tuple[float, float] = (0.0, 0.0)
    role: str = "outer"  # "outer" or "inner"

    def corners_pad_m(self) -> np.ndarray:
        """(4, 3) corners in the pad frame in OpenCV's order: top-left, top-right, bottom-right, bottom-left."""
        h = self.size_m / 2.0
        cx, cy = self.center_m
        return np.array([[cx - h, cy + h, 0.0], [cx + h, cy + h, 0.0], [cx + h, cy - h, 0.0],
                         [cx - h, cy - h, 0.0]])

    def object_points_m(self) -> np.ndarray:
        """(4, 3) corners in the marker's own frame, the order ``SOLVEPNP_IPPE_SQUARE`` requires."""
        h = self.size_m / 2.0
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class PadLayout:
    """The whole pad: dictionary, markers (outer first), board side (m)."""

    dictionary: str = "DICT_4X4_50"
    markers: tuple[MarkerSpec, ...] = field(default_factory=lambda: (
        MarkerSpec(16, 0.640, role="outer"), MarkerSpec(0, 0.108, role="inner")))
    board_size_m: float = 0.800

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Refuse layouts whose markers could not all be found (reasons in the message)."""
        d = aruco_dictionary(self.dictionary)
        if not (np.isfinite(self.board_size_m) and self.board_size_m > 0.0):
            raise PadError(f"the board size must be a positive number of metres, got {self.board_size_m}")
        if not self.markers:
            raise PadError("a pad needs at least one marker")
        ids = [m.marker_id for m in self.markers]
        if len(set(ids)) != len(ids):
            raise PadError(f"marker ids must differ, got {ids}")
        for m in self.markers:
            marker_cells(self.dictionary, m.marker_id)  # id in range
            if not (np.isfinite(m.size_m) and m.size_m > 0.0):
                raise PadError(f"marker {m.marker_id}: size must be positive, got {m.size_m} m")
            if m.role not in ("outer", "inner"):
                raise PadError(f"marker {m.marker_id}: role must be 'outer' or 'inner', got '{m.role}'")
            half = self.board_size_m / 2.0
            if max(abs(m.center_m[0]), abs(m.center_m[1])) + m.size_m / 2.0 > half + 1e-9:
                raise PadError(f"marker {m.marker_id} ({m.size_m * 1e3:.0f} mm) does not fit on the "
                               f"{self.board_size_m * 1e3:.0f} mm board")
        outers = [m for m in self.markers if m.role == "outer"]
        if len(outers) != 1:
            raise PadError(f"a pad has exactly one outer marker, got {len(outers)}")
        outer = outers[0]
        for inner in (m for m in self.markers if m.role == "inner"):
            if inner.size_m >= outer.size_m:
                raise PadError(f"the inner marker ({inner.size_m * 1e3:.0f} mm) must be smaller than the outer "
                               f"one ({outer.size_m * 1e3:.0f} mm)")
            placed = self._inner_cells(outer, inner, outer.marker_id)
            if placed is None:
                raise PadError(f"the inner marker {inner.marker_id} must lie inside the outer marker")
            if not placed:
                good = [i for i in range(d.bytesList.shape[0]) if self._inner_cells(outer, inner, i)]
                raise PadError(
                    f"the inner marker {inner.marker_id} would sit on black cells of outer marker "
                    f"{outer.marker_id} and would not decode; outer ids of {self.dictionary} with white cells "
                    f"under it: {', '.join(map(str, good)) or 'none'}")

    def _inner_cells(self, outer: MarkerSpec, inner: MarkerSpec, outer_id: int) -> bool | None:
        """Whether the outer marker ``outer_id`` is white under ``inner`` and a ring of half an inner cell
        around it (None: the inner marker is not inside the outer one)."""
        cells = marker_cells(self.dictionary, outer_id)
        n = cells.shape[0]
        cell = outer.size_m / n
        ring = 0.5 * inner.size_m / n
        x0, y0 = outer.center_m
        half = inner.size_m / 2 + ring
        lo_x = inner.center_m[0] - half - (x0 - outer.size_m / 2)
        hi_x = inner.center_m[0] + half - (x0 - outer.size_m / 2)
        lo_y = (y0 + outer.size_m / 2) - (inner.center_m[1] + half)
        hi_y = (y0 + outer.size_m / 2) - (inner.center_m[1] - half)
        c0, c1 = int(np.floor(lo_x / cell + 1e-9)), int(np.ceil(hi_x / cell - 1e-9))
        r0, r1 = int(np.floor(lo_y / cell + 1e-9)), int(np.ceil(hi_y / cell - 1e-9))
        if c0 < 0 or r0 < 0 or c1 > n or r1 > n:
            return None
        return bool(cells[r0:r1, c0:c1].all())

    def hidden_cells(self, read_margin: float = 0.3, min_cover: float = 0.5) -> np.ndarray:
        """The outer marker's data cells an inner marker hides: ``(m, m)`` bool over the data cells
        (border excluded, rows top to bottom), True where an inner marker covers at least
        ``min_cover`` of the part of the cell a reader samples (the cell less ``read_margin`` of
        its side on each edge, OpenCV's ``perspectiveRemoveIgnoredMarginPerCell``).

        Those cells show the inner marker, not the outer's bits, whenever the inner is
        printed there; a far-away outer marker is decoded without them. The default pad
        hides none (its inner marker covers a quarter of each central cell's read area).
        """
        outer = self.outer
        n = self.cell_counts
        cell = outer.size_m / n
        left, top = outer.center_m[0] - outer.size_m / 2, outer.center_m[1] + outer.size_m / 2
        hidden = np.zeros((n - 2, n - 2), bool)
        for inner in self.inners:
            h = inner.size_m / 2
            ix = (inner.center_m[0] - h, inner.center_m[0] + h)
            iy = (inner.center_m[1] - h, inner.center_m[1] + h)
            for r in range(1, n - 1):
                for c in range(1, n - 1):
                    x0, x1 = left + (c + read_margin) * cell, left + (c + 1 - read_margin) * cell
                    y1, y0 = top - (r + read_margin) * cell, top - (r + 1 - read_margin) * cell
                    ox = max(0.0, min(x1, ix[1]) - max(x0, ix[0]))
                    oy = max(0.0, min(y1, iy[1]) - max(y0, iy[0]))
                    if ox * oy >= min_cover * (x1 - x0) * (y1 - y0):
                        hidden[r - 1, c - 1] = True
        return hidden

    # ------------------------------------------------------------------ accessors
    @property
    def outer(self) -> MarkerSpec:
        return next(m for m in self.markers if m.role == "outer")

    @property
    def inners(self) -> tuple[MarkerSpec, ...]:
        return tuple(m for m in self.markers if m.role == "inner")

    def marker(self, marker_id: int) -> MarkerSpec | None:
        return next((m for m in self.markers if m.marker_id == marker_id), None)

    @property
    def cell_counts(self) -> int:
        """Cells along a marker side, black border included."""
        return aruco_dictionary(self.dictionary).markerSize + 2

    # ------------------------------------------------------------------ the picture
    def texture(self, px_per_m: float) -> np.ndarray:
        """Top view of the board (uint8 grey, 255 white), ``px_per_m`` pixels per metre.

        Row 0 is the top of the printed sheet (pad +y). Cell edges are anti-aliased so
        that any resolution gives the right area of black.
        """
        n_px = max(8, int(round(self.board_size_m * px_per_m)))
        scale = n_px / self.board_size_m
        ss = 4 if n_px <= 2048 else (2 if n_px <= 4096 else 1)  # supersampling for the edges, memory-bounded
        img = np.full((n_px * ss, n_px * ss), 255, np.uint8)
        half = self.board_size_m / 2.0
        for m in self.markers:  # outer first, inner markers painted on top
            cells = marker_cells(self.dictionary, m.marker_id)
            n = cells.shape[0]
            x0 = (m.center_m[0] - m.size_m / 2 + half) * scale * ss
            y0 = (half - (m.center_m[1] + m.size_m / 2)) * scale * ss
            side = m.size_m * scale * ss
            for r in range(n):
                for c in range(n):
                    v = 255 if cells[r, c] else 0
                    xa, xb = int(round(x0 + c * side / n)), int(round(x0 + (c + 1) * side / n))
                    ya, yb = int(round(y0 + r * side / n)), int(round(y0 + (r + 1) * side / n))
                    img[ya:yb, xa:xb] = v
        return cv2.resize(img, (n_px, n_px), interpolation=cv2.INTER_AREA)

    # ------------------------------------------------------------------ the file
    def to_dict(self) -> dict:
        return {
            "dictionary": self.dictionary,
            "board_size_m": self.board_size_m,
            "markers": [{"id": m.marker_id, "role": m.role, "size_m": m.size_m,
                         "center_m": [float(m.center_m[0]), float(m.center_m[1])]} for m in self.markers],
            "frame": "pad: origin at the centre, x right, y toward the top of the sheet, z up; metres",
        }

    def to_text(self) -> str:
        """The layout file's text (what :meth:`save` writes)."""
        return ("# Landing pad layout, written by `ftground pad generate`; read by the detector.\n"
                + yaml.safe_dump(self.to_dict(), sort_keys=False))

    def save(self, path: str | Path) -> None:
        """Write the layout file atomically (:func:`onboard.files.write_atomic`)."""
        write_atomic(path, self.to_text())

    @classmethod
    def from_dict(cls, data: dict, where: str = "pad layout") -> "PadLayout":
        try:
            markers = []
            for m in data["markers"]:
                if isinstance(m["id"], bool) or not isinstance(m["id"], int):
                    raise PadError(f"{where}: marker id must be an integer, got {m['id']!r}")
                centre = tuple(float(v) for v in m.get("center_m", (0, 0)))
                if len(centre) != 2:
                    raise PadError(f"{where}: center_m of marker {m['id']} needs 2 values (x, y in metres)")
                markers.append(MarkerSpec(m["id"], float(m["size_m"]), centre, str(m.get("role", "outer"))))
            markers = tuple(markers)
            return cls(str(data["dictionary"]), markers, float(data["board_size_m"]))
        except PadError as exc:
            raise PadError(f"{where}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise PadError(f"{where}: malformed pad layout ({type(exc).__name__}: {exc}); expected keys "
                           "dictionary, board_size_m, markers[id, role, size_m, center_m]") from None

    @classmethod
    def load(cls, path: str | Path) -> "PadLayout":
        path = Path(path)
        try:
            data = load_yaml(read_input_text(path, MAX_PAD_FILE_BYTES, "pad layout file"), path, "pad layout file")
        except InputFileError as exc:
            raise PadError(str(exc)) from None
        if not isinstance(data, dict):
            raise PadError(f"{path}: expected a mapping with dictionary, board_size_m and markers")
        return cls.from_dict(data, str(path))
