"""Where the dashboard's 3D view looks from, and what it can show at that distance: pure geometry, no viser.

Everything here is in the display frame of :mod:`web.frames` (east, north, up; m) and is tested
without a browser:

- :func:`camera_pose`: the camera of each view mode (:class:`ViewMode`): framing the whole mission
  with the vehicle in it, chasing the vehicle from behind, or looking down on it;
- :func:`project`: pixel positions of points seen by a pinhole camera (viser's vertical field of view);
- :func:`marker_scale`: how large (m) the vehicle's marker must be drawn to keep a minimum size on
  screen (0: the true-scale model is large enough on its own);
- :func:`declutter`: which labels to show so that no two overlap on screen (higher priority wins).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

UP = np.array([0.0, 0.0, 1.0])


class ViewMode(str, enum.Enum):
    """How the page's camera follows the flight (the panel's "View" control)."""

    MISSION = "mission"  # the whole mission and the vehicle, from the south-west, above (the default)
    CHASE = "chase"  # behind the vehicle along its heading, a little above
    TOP = "top-down"  # straight above the vehicle, north up
    FREE = "free"  # the operator's own orbit; the dashboard leaves the camera alone


@dataclass(frozen=True)
class CameraPose:
    """A camera: where it is and the point it looks at (display frame, m)."""

    position: np.ndarray
    look_at: np.ndarray

    def distance_to(self, p: np.ndarray | Sequence[float]) -> float:
        return float(np.linalg.norm(np.asarray(p, float) - self.position))

    def differs(self, other: CameraPose | None, rel: float = 0.03, abs_m: float = 0.05) -> bool:
        """Worth sending to the page: moved by more than ``rel`` of the viewing distance (or ``abs_m``)."""
        if other is None:
            return True
        tol = max(abs_m, rel * float(np.linalg.norm(self.look_at - self.position)))
        return bool(np.linalg.norm(self.position - other.position) > tol
                    or np.linalg.norm(self.look_at - other.look_at) > tol)


#: chase camera: metres behind the vehicle and above it; top-down camera: metres above it
CHASE_BACK_M, CHASE_UP_M, TOP_HEIGHT_M = 3.5, 1.6, 9.0
#: the mission view looks from the south-west, this many degrees above the horizon
MISSION_ELEVATION_DEG = 35.0
#: the mission view frames at least a sphere of this radius (m), so a hover is not seen from 1 m
MISSION_MIN_RADIUS_M = 4.0


def heading_zup(yaw_rad: float) -> np.ndarray:
    """Unit horizontal vector of a heading (rad from north toward east) in the display frame."""
    return np.array([math.sin(yaw_rad), math.cos(yaw_rad), 0.0])


def camera_pose(mode: ViewMode, vehicle: np.ndarray | None, yaw_rad: float, scene_points: np.ndarray,
                fov_v_rad: float, aspect: float = 16 / 9) -> CameraPose | None:
    """The camera of ``mode`` (None for :attr:`ViewMode.FREE`).

    ``vehicle``: the vehicle's position (None before the first state: the chase and top-down views then
    look at the take-off point); ``yaw_rad`` its heading; ``scene_points`` (n, 3) what the mission view
    must hold (take-off point, waypoints, land point, pad, the planned waypoints), to which the vehicle
    is added; ``fov_v_rad`` / ``aspect`` the page camera's vertical field of view and width / height.
    """
    mode = ViewMode(mode)
    if mode == ViewMode.FREE:
        return None
    target = np.zeros(3) if vehicle is None else np.asarray(vehicle, float)
    if mode == ViewMode.CHASE:
        back = heading_zup(yaw_rad)
        return CameraPose(target - CHASE_BACK_M * back + CHASE_UP_M * UP, target.copy())
    if mode == ViewMode.TOP:  # a few cm south of straight above, so that "up" on screen is north
        return CameraPose(target + np.array([0.0, -0.02 * TOP_HEIGHT_M, TOP_HEIGHT_M]), target.copy())
    pts = np.asarray(scene_points, float).reshape(-1, 3)
    pts = np.vstack([pts, target[None, :]]) if vehicle is not None else pts
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = max(MISSION_MIN_RADIUS_M, 0.5 * float(np.linalg.norm(hi - lo)))
    # the bounding sphere fits the narrower of the two fields of view, with a margin
    half = 0.5 * min(fov_v_rad, 2.0 * math.atan(math.tan(0.5 * fov_v_rad) * aspect))
    dist = 1.15 * radius / math.sin(half)
    el = math.radians(MISSION_ELEVATION_DEG)
    direction = np.array([-math.cos(el) * math.sqrt(0.5), -math.cos(el) * math.sqrt(0.5), math.sin(el)])
    return CameraPose(centre + dist * direction, centre)


def project(points: np.ndarray, cam: CameraPose, fov_v_rad: float, width_px: float,
            height_px: float) -> tuple[np.ndarray, np.ndarray]:
    """``(pixels (n, 2), depth (n,))`` of display-frame points seen by ``cam`` (up: +z on screen).

    Pixels from the top-left corner; depth (m) along the view axis, <= 0 behind the camera."""
    p = np.asarray(points, float).reshape(-1, 3)
    fwd = cam.look_at - cam.position
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, UP)
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up: north is up on screen
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = p - cam.position
    depth = rel @ fwd
    f = 0.5 * height_px / math.tan(0.5 * fov_v_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = 0.5 * width_px + f * (rel @ right) / depth
        v = 0.5 * height_px - f * (rel @ up) / depth
    return np.stack([u, v], axis=1), depth


def marker_scale(distance_m: float, fov_v_rad: float, height_px: float, model_size_m: float,
                 min_px: float = 20.0) -> float:
    """Size (m) to draw the vehicle's marker so it spans ``min_px`` pixels at ``distance_m``; 0 when the
    true-scale model (``model_size_m`` across) already spans that many pixels."""
    if distance_m <= 0 or height_px <= 0:
        return 0.0
    metres_per_px = 2.0 * distance_m * math.tan(0.5 * fov_v_rad) / height_px
    size = min_px * metres_per_px
    return 0.0 if size <= model_size_m else size


@dataclass(frozen=True)
class Label:
    """A label to place: ``key`` names it, higher ``priority`` wins a clash, ``point`` is its anchor."""

    key: str
    priority: int
    point: tuple[float, float, float]


def declutter(labels: Iterable[Label], cam: CameraPose, fov_v_rad: float, width_px: float, height_px: float,
              min_sep_px: float = 30.0) -> set[str]:
    """Keys of the labels to show: each in front of the camera and on screen, and at least ``min_sep_px``
    from every label of higher (or equal and earlier) priority shown; the others are hidden."""
    items = sorted(labels, key=lambda lb: -lb.priority)  # stable: equal priorities keep their order
    if not items:
        return set()
    px, depth = project(np.array([lb.point for lb in items]), cam, fov_v_rad, width_px, height_px)
    shown: list[int] = []
    for i, lb in enumerate(items):
        if not depth[i] > 0.05 or not np.all(np.isfinite(px[i])):
            continue
        if not (-min_sep_px <= px[i, 0] <= width_px + min_sep_px and -min_sep_px <= px[i, 1] <= height_px + min_sep_px):
            continue
        if all(float(np.linalg.norm(px[i] - px[j])) >= min_sep_px for j in shown):
            shown.append(i)
    return {items[i].key for i in shown}
