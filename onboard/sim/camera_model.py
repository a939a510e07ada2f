"""The measured camera model: the fast camera mode of lockstep flights (``camera_mode='model'``).

Instead of rendering a frame and running the detector on it, the pad's marker points are projected
through the calibrated camera (:class:`onboard.vision.camera.CameraModel`) from the vehicle's true pose,
and spoiled the way the detector was measured to spoil them on rendered frames
(``scripts/measure_camera_model.py`` writes ``onboard/params/camera_noise.yaml``):

- **dropout**: a marker wholly in view and large enough to decode is still missed with the measured
  probability of missing it (the inner and the outer marker each), a function of range and view angle;
- **corner noise**, as measured on each found marker's four refined corners and split in three: a shift
  common to the marker (``shift_px``, standard deviation per coordinate), a growth of the marker along the
  directions from its centre (median ``grow_bias_px``, standard deviation ``grow_px``: blur and exposure move
  the edges), and independent noise per point (``sigma_px``); all Gaussian, functions of the marker, the
  range and the view angle. The grid corners move with the marker's shift and growth (in proportion to their
  distance from its centre) and get the same independent noise;
- **latency**: the observation reaches the flight core ``processing_latency_s`` after the exposure, as in
  the rendered mode (the lockstep flight adds it in both modes; the detector's measured compute time is
  in the file for the record).

The pose then comes from those points exactly as the detector's pose step makes it: every marker's four
corners and, where a cell spans at least 6 px, its X-junction grid corners, IPPE (compiled; OpenCV's
``SOLVEPNP_IPPE`` candidates) with the
planar ambiguity resolved by the pad normal expected from the attitude estimate, polished on all points
(:func:`onboard.vision.pnp.planar_pose`, the detector's own pose step; :meth:`ModelVision.pose`). Range: distance from the camera to the pad centre (m);
view angle: between the pad's normal and the line of sight from the pad centre to the camera (degrees).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from onboard.files import InputFileError, load_yaml, read_input_text
from onboard.flight.rotations import dcm_to_quat, quat_to_dcm
from onboard.msgs import PadObservation, PadTruth
from onboard.sim.lockstep_camera import DEGRADATIONS, Blinding
from onboard.vision.camera import CameraModel
from onboard.vision.estimator import vec_norm
from onboard.vision.pad import PadLayout, marker_cells
from onboard.vision.pnp import distortion12, planar_pose, project_kernel

CAMERA_MODES = ("rendered", "model")
NOISE_FILE = Path(__file__).resolve().parent.parent / "params" / "camera_noise.yaml"
MAX_NOISE_FILE_BYTES = 1024 * 1024
ROLES = ("outer", "inner")
#: a marker's corners must lie this far inside the image for the detector to refine them
EDGE_MARGIN_PX = 2.0
#: grid corners are used once a marker cell spans this many pixels (as the detector does)
GRID_MIN_CELL_PX = 6.0
_UP_NED = np.array([0.0, 0.0, -1.0])


def check_camera_mode(mode: str) -> str:
    """The one check of a camera mode (scenarios, campaign specs, `ftground sim run`)."""
    if mode not in CAMERA_MODES:
        raise ValueError(f"camera mode must be one of {', '.join(CAMERA_MODES)}, got {mode!r}")
    return mode


@dataclass(frozen=True)
class NoiseTable:
    """One degradation's measured tables on a range x view-angle grid of bins (piecewise constant)."""

    range_edges_m: np.ndarray
    angle_edges_deg: np.ndarray
    p_found: dict[str, np.ndarray]  # role -> (ranges, angles)
    sigma_px: dict[str, np.ndarray]  # role -> (ranges, angles): independent noise per point and coordinate
    shift_px: dict[str, np.ndarray]  # ... the marker's common shift, per coordinate
    grow_bias_px: dict[str, np.ndarray]  # ... the marker's median growth along its centre-to-corner directions
    grow_px: dict[str, np.ndarray]  # ... and its spread

    def __post_init__(self) -> None:
        # every frame looks its bin up: plain lists (bisect) instead of numpy calls on scalars, the same bins
        object.__setattr__(self, "_edges", (self.range_edges_m.tolist(), self.angle_edges_deg.tolist()))
        object.__setattr__(self, "_cells", {role: (self.p_found[role].tolist(), self.sigma_px[role].tolist(),
                                                   self.shift_px[role].tolist(), self.grow_bias_px[role].tolist(),
                                                   self.grow_px[role].tolist()) for role in self.p_found})

    def _bin(self, range_m: float, angle_deg: float) -> tuple[int, int]:
        """The bin (range row, angle column) of a view: the last edge at or below each value, clipped to the table."""
        r, a = self._edges
        i = min(max(bisect.bisect_right(r, range_m) - 1, 0), len(r) - 2)
        j = min(max(bisect.bisect_right(a, angle_deg) - 1, 0), len(a) - 2)
        return i, j

    def lookup(self, role: str, b: tuple[int, int]) -> tuple[float, float, float, float, float]:
        """(p_found, sigma, shift, growth bias, growth spread) of bin ``b`` (:meth:`_bin`) for a marker of ``role``."""
        i, j = b
        return tuple(t[i][j] for t in self._cells[role])

    def found_probability(self, role: str, range_m: float, angle_deg: float) -> float:
        return self.lookup(role, self._bin(range_m, angle_deg))[0]

    def sigma(self, role: str, range_m: float, angle_deg: float) -> float:
        return self.lookup(role, self._bin(range_m, angle_deg))[1]

    def noise(self, role: str, range_m: float, angle_deg: float) -> tuple[float, float, float, float]:
        """(sigma, shift, growth bias, growth spread) in px for a marker of ``role`` seen at this range and angle."""
        return self.lookup(role, self._bin(range_m, angle_deg))[1:]


@dataclass(frozen=True)
class CameraNoise:
    """The measured camera model: a :class:`NoiseTable` per camera degradation, and where it came from."""

    tables: dict[str, NoiseTable]
    provenance: dict

    def table(self, degradation: str) -> NoiseTable:
        if degradation not in self.tables:
            raise ValueError(f"the camera model has no measurement for degradation '{degradation}' "
                             f"(measured: {', '.join(self.tables)})")
        return self.tables[degradation]


def _grid(raw, shape, where: str, lo: float, hi: float) -> np.ndarray:
    a = np.asarray(raw, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)) or a.min() < lo or a.max() > hi:
        raise ValueError(f"{where} must be a {shape[0]} x {shape[1]} table of numbers in [{lo:g}, {hi:g}]")
    return a


def parse_noise(data, where: str = "camera noise file") -> CameraNoise:
    """A :class:`CameraNoise` from the file's mapping; ValueError (one line, naming the place) otherwise."""
    if not isinstance(data, dict) or not isinstance(data.get("degradations"), dict):
        raise ValueError(f"{where}: needs range_edges_m, angle_edges_deg and degradations")
    try:
        r = np.asarray(data.get("range_edges_m"), dtype=float)
        a = np.asarray(data.get("angle_edges_deg"), dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: range_edges_m and angle_edges_deg must be lists of numbers") from None
    for name, e in (("range_edges_m", r), ("angle_edges_deg", a)):
        if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)) or not np.all(np.diff(e) > 0):
            raise ValueError(f"{where}: {name} must be at least two increasing numbers")
    shape = (r.size - 1, a.size - 1)
    tables = {}
    for deg, t in data["degradations"].items():
        if deg not in DEGRADATIONS or not isinstance(t, dict):
            raise ValueError(f"{where}: degradation '{deg}' is not one of {', '.join(DEGRADATIONS)}")
        try:
            p = {role: _grid(t["p_found"][role], shape, f"{where}: {deg}.p_found.{role}", 0.0, 1.0) for role in ROLES}
            px = {key: {role: _grid(t[key][role], shape, f"{where}: {deg}.{key}.{role}", lo, 100.0) for role in ROLES}
                  for key, lo in (("sigma_px", 0.0), ("shift_px", 0.0), ("grow_bias_px", -100.0), ("grow_px", 0.0))}
        except (KeyError, TypeError):
            raise ValueError(f"{where}: {deg} needs p_found, sigma_px, shift_px, grow_bias_px and grow_px for "
                             f"{' and '.join(ROLES)}") from None
        tables[deg] = NoiseTable(r, a, p, **px)
    if not tables:
        raise ValueError(f"{where}: no degradation measured")
    return CameraNoise(tables, dict(data.get("provenance") or {}))


_CACHE: dict[str, CameraNoise] = {}


def load_noise(path: str | Path | None = None) -> CameraNoise:
    """The measured camera model of ``path`` (default: the shipped ``onboard/params/camera_noise.yaml``)."""
    p = Path(path) if path is not None else NOISE_FILE
    key = str(p.resolve())
    if key not in _CACHE:
        try:
            data = load_yaml(read_input_text(p, MAX_NOISE_FILE_BYTES, "camera noise file"), p, "camera noise file")
        except InputFileError as exc:
            raise ValueError(str(exc)) from None
        _CACHE[key] = parse_noise(data, str(p))
    return _CACHE[key]


# ---------------------------------------------------------------------------------------------- geometry

def pad_points(pad: PadLayout) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """For each marker: its four corners (4, 3), its X-junction grid corners (k, 3) in the pad frame (m), and
    their (column, row) cell coordinates (k, 2): the points the detector's pose step uses."""
    out = {}
    n = pad.cell_counts
    for m in pad.markers:
        cells = marker_cells(pad.dictionary, m.marker_id)
        padded = np.ones((n + 2, n + 2), bool)
        padded[1:-1, 1:-1] = cells
        corners = m.corners_pad_m()
        xyz, uv = [], []
        for r in range(n + 1):
            for c in range(n + 1):
                q = padded[r:r + 2, c:c + 2]  # the cells around vertex (row r, column c)
                if q[0, 0] == q[1, 1] and q[0, 1] == q[1, 0] and q[0, 0] != q[0, 1]:
                    xyz.append(corners[0] + c / n * (corners[1] - corners[0]) + r / n * (corners[3] - corners[0]))
                    uv.append((c, r))
        out[m.marker_id] = (corners, np.array(xyz, dtype=float).reshape(-1, 3), np.array(uv, float).reshape(-1, 2))
    return out


#: pad frame (east-north-up, top to north) to NED
_R_NED_PAD = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def pad_in_camera(camera: CameraModel, pad_ne_m, rb: np.ndarray,
                  R_nb: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Truth: the pad origin in the camera frame (m) and ``R_cam_pad``, for a pad laid top to north (pad frame
    east-north-up), as :class:`onboard.sim.camera.SimCamera` lays it, seen from rigid-body state ``rb``
    (``R_nb``: its attitude as a matrix, where the caller has it already)."""
    if R_nb is None:
        R_nb = quat_to_dcm(rb[6:10])
    p_cam = rb[0:3] + R_nb @ camera.t_b_c_m
    R_nc = R_nb @ camera.R_b_c
    origin = np.array([pad_ne_m[0], pad_ne_m[1], 0.0])
    return R_nc.T @ (origin - p_cam), R_nc.T @ _R_NED_PAD


def view_geometry(t_cam_pad: np.ndarray, R_cam_pad: np.ndarray) -> tuple[float, float]:
    """(range m, view angle deg): camera to pad centre, and the angle of that line from the pad's normal."""
    rng = vec_norm(t_cam_pad)
    normal = R_cam_pad[:, 2]  # pad +z (toward the sky) in the camera frame
    cosang = float(-(t_cam_pad @ normal)) / max(rng, 1e-9)
    return rng, math.degrees(math.acos(max(-1.0, min(1.0, cosang))))


@dataclass
class ModelFrame:
    """What the model camera 'captured': the true pad pose in the camera at the exposure."""

    t_s: float
    t_cam_pad: np.ndarray
    R_cam_pad: np.ndarray


@dataclass
class ModelDetection:
    """Shaped like the detector's result where the lockstep flight reads it (``.pad``)."""

    pad: PadObservation | None


class ModelCamera:
    """The model camera: where the pad is in the camera frame, from the vehicle's true pose (with the
    lockstep camera's blinding and its 'camera at the ground' rule)."""

    def __init__(self, camera: CameraModel, pad: PadLayout, pad_ne_m, rng: np.random.Generator,
                 degradation: str = "mild", blinding: Blinding | None = None):
        if degradation not in DEGRADATIONS:
            raise ValueError(f"camera degradation must be one of {', '.join(DEGRADATIONS)}, got '{degradation}'")
        self.camera, self.pad, self.rng = camera, pad, rng
        self.pad_ne_m = (float(pad_ne_m[0]), float(pad_ne_m[1]))
        self.degradation = degradation
        self.blinding = blinding
        self._blind_until: float | None = None

    def pad_truth(self, t_s: float) -> PadTruth:
        return PadTruth(t_s, (self.pad_ne_m[0], self.pad_ne_m[1], 0.0), 0.0, self.pad.board_size_m)

    def capture(self, t: float, rb: np.ndarray, landing: bool) -> ModelFrame | None:
        if self.blinding is not None and self._blind_until is None and landing and -rb[2] < self.blinding.below_m:
            self._blind_until = t + self.blinding.duration_s
        if self._blind_until is not None and t < self._blind_until:
            return None
        R_nb = quat_to_dcm(rb[6:10])
        if -(rb[2] + (R_nb @ self.camera.t_b_c_m)[2]) <= 0.01:
            return None  # the camera is at the ground
        t_cp, R_cp = pad_in_camera(self.camera, self.pad_ne_m, rb, R_nb)
        return ModelFrame(t, t_cp, R_cp)


class ModelVision:
    """The detector's measured behaviour on a :class:`ModelFrame`, and its pose step."""

    def __init__(self, pad: PadLayout, camera: CameraModel, table: NoiseTable, rng: np.random.Generator):
        self.pad, self.camera, self.table, self.rng = pad, camera, table, rng
        self.points = pad_points(pad)
        # every marker's corners and grid corners one after the other in one array, projected in one call a
        # frame (onboard.vision.pnp.project_kernel) into buffers kept here; each marker's pad points as the
        # pose step takes them (read-only: every detection hands the same arrays on)
        spans, stack, k = [], [], 0
        for mid, (corners, grid, _) in self.points.items():
            both = np.concatenate([corners, grid])
            both.setflags(write=False)
            spans.append((mid, k, len(grid), corners, both))
            stack.append(both)
            k += len(both)
        self._spans = tuple(spans)
        self._stack = np.ascontiguousarray(np.concatenate(stack)) if stack else np.empty((0, 3))
        self._cam_buf, self._px_buf = np.empty((k, 3)), np.empty((k, 2))
        self._K = np.ascontiguousarray(camera.K, dtype=np.float64)
        self._d = distortion12(camera.dist)
        self._roles = {m.marker_id: m.role for m in pad.markers}
        self._min_side_px = 2.0 * pad.cell_counts  # the detector's smallest marker it believes
        self._found_last = False

    def visible_markers(self, t_cam_pad: np.ndarray, R_cam_pad: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """The markers wholly in the image and big enough to decode: id -> (image points, pad points), true.

        Every frame comes here, so every pad point is projected in one compiled call (each point on its own:
        ``cv2.projectPoints``' formula, its pixels to rounding) and the checks are made on floats."""
        cam = self.camera
        if self._d is None:  # a tilted sensor: OpenCV's projection, marker by marker
            return self._visible_opencv(t_cam_pad, R_cam_pad)
        xyz, pix = self._cam_buf, self._px_buf
        project_kernel(self._stack, np.ascontiguousarray(R_cam_pad, dtype=np.float64),
                       np.ascontiguousarray(t_cam_pad, dtype=np.float64), self._K, self._d, xyz, pix)
        zs = xyz[:, 2].tolist()
        out = {}
        lo, hi_u, hi_v = EDGE_MARGIN_PX, cam.width - 1 - EDGE_MARGIN_PX, cam.height - 1 - EDGE_MARGIN_PX
        for mid, k, n_grid, corners, both in self._spans:
            if min(zs[k], zs[k + 1], zs[k + 2], zs[k + 3]) <= 0.01:
                continue
            (u0, v0), (u1, v1), (u2, v2), (u3, v3) = pix[k:k + 4].tolist()
            if (min(u0, u1, u2, u3) < lo or min(v0, v1, v2, v3) < lo
                    or max(u0, u1, u2, u3) > hi_u or max(v0, v1, v2, v3) > hi_v):
                continue
            # the mean side (px), as numpy's mean of the four norms would add them
            side = (math.sqrt((u0 - u1) ** 2 + (v0 - v1) ** 2) + math.sqrt((u1 - u2) ** 2 + (v1 - v2) ** 2)
                    + math.sqrt((u2 - u3) ** 2 + (v2 - v3) ** 2) + math.sqrt((u3 - u0) ** 2 + (v3 - v0) ** 2)) / 4.0
            if side < self._min_side_px:
                continue
            if side / self.pad.cell_counts >= GRID_MIN_CELL_PX and n_grid:
                out[mid] = (pix[k:k + 4 + n_grid].copy(), both)
            else:
                out[mid] = (pix[k:k + 4].copy(), corners)
        return out

    def _visible_opencv(self, t_cam_pad: np.ndarray, R_cam_pad: np.ndarray) -> dict:
        """:meth:`visible_markers` through ``cv2.projectPoints`` (the tilted sensor's 14 coefficients)."""
        cam = self.camera
        out = {}
        lo, hi_u, hi_v = EDGE_MARGIN_PX, cam.width - 1 - EDGE_MARGIN_PX, cam.height - 1 - EDGE_MARGIN_PX
        for mid, _, n_grid, corners, both in self._spans:
            c_cam = corners @ R_cam_pad.T + t_cam_pad
            if c_cam[:, 2].min() <= 0.01:
                continue
            px_all = cam.project(both @ R_cam_pad.T + t_cam_pad)
            px = px_all[:4]
            if px[:, 0].min() < lo or px[:, 1].min() < lo or px[:, 0].max() > hi_u or px[:, 1].max() > hi_v:
                continue
            side = float(np.mean(np.linalg.norm(px - np.roll(px, -1, axis=0), axis=1)))
            if side < self._min_side_px:
                continue
            if side / self.pad.cell_counts >= GRID_MIN_CELL_PX and n_grid:
                out[mid] = (px_all, both)
            else:
                out[mid] = (px.copy(), corners)
        return out

    def detect(self, frame: ModelFrame, t_s: float, q_ned_frd) -> ModelDetection:
        rng_m, angle = view_geometry(frame.t_cam_pad, frame.R_cam_pad)
        seen = self.visible_markers(frame.t_cam_pad, frame.R_cam_pad)
        img, obj, ids = [], [], []
        b = self.table._bin(rng_m, angle)
        for mid, (pts, o) in seen.items():
            p_found, *noise = self.table.lookup(self._roles[mid], b)
            draw = self.rng.random()
            if draw >= p_found:
                continue
            img.append(self.spoil(pts, *noise))
            obj.append(o)
            ids.append(mid)
        if not ids:
            self._found_last = False
            return ModelDetection(None)
        R_nb = quat_to_dcm(np.asarray(q_ned_frd, dtype=float))
        normal_cam = (R_nb @ self.camera.R_b_c).T @ _UP_NED
        obs = self.pose(np.concatenate(img), np.concatenate(obj), tuple(sorted(ids)), t_s, normal_cam,
                        "track" if self._found_last else "search")
        self._found_last = obs is not None
        return ModelDetection(obs)

    def spoil(self, pts: np.ndarray, sigma: float, shift: float, grow_bias: float, grow: float) -> np.ndarray:
        """A marker's true image points (its four corners first) moved by the measured noise: one shift and one
        growth for the marker, independent noise for each point."""
        corners = pts[:4].tolist()
        (u0, v0), (u1, v1), (u2, v2), (u3, v3) = corners
        # numpy's mean over the four rows, pts[:4].mean(axis=0): added in order, divided by the count
        cu, cv = (u0 + u1 + u2 + u3) / 4.0, (v0 + v1 + v2 + v3) / 4.0
        centre = np.array((cu, cv))
        radius = sum(math.sqrt((u - cu) ** 2 + (v - cv) ** 2) for u, v in corners) / 4.0
        g = grow_bias + grow * self.rng.standard_normal()
        d = self.rng.normal(0.0, shift, 2)
        return pts + d + (g / max(radius, 1e-9)) * (pts - centre) + self.rng.normal(0.0, sigma, pts.shape)

    def pose(self, img: np.ndarray, obj: np.ndarray, ids: tuple[int, ...], t_s: float,
             normal_cam: np.ndarray | None, mode: str) -> PadObservation | None:
        """The pad's pose from image points and their pad-frame points by the detector's own pose step
        (:func:`onboard.vision.pnp.planar_pose`); None where it gives none or behind the camera."""
        pose = planar_pose(obj, img, self.camera.K, self.camera.dist, normal_cam)
        if pose is None or pose.t[2] <= 0.0:
            return None
        t = pose.t
        return PadObservation(t_s, tuple(t.tolist()), tuple(dcm_to_quat(pose.R).tolist()), ids, vec_norm(t),
                              pose.rms_px, mode)


def model_camera(camera: CameraModel, pad: PadLayout, pad_ne_m, rng: np.random.Generator, degradation: str = "mild",
                 blinding: Blinding | None = None, noise: CameraNoise | None = None) -> tuple[ModelCamera, ModelVision]:
    """The model camera and its vision for a lockstep flight (one random stream for both, like the rendered
    camera's)."""
    table = (noise or load_noise()).table(degradation)
    return (ModelCamera(camera, pad, pad_ne_m, rng, degradation, blinding), ModelVision(pad, camera, table, rng))
