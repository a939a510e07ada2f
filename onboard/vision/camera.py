"""Camera model: pinhole with OpenCV's distortion, and where the camera sits on the body.

Camera frame (CONVENTIONS.md): OpenCV's, x right in the image, y down, z along the
optical axis. ``R_b_c`` rotates camera vectors into the body frame (FRD) and
``t_b_c_m`` is the camera's position in the body frame. The default camera looks
straight down with the top of the image toward the nose:
camera x = body y (right), camera y = body -x (aft), camera z = body z (down).

The file formats (OpenCV FileStorage YAML, ROS ``camera_info`` YAML) are read and
written by :mod:`onboard.vision.camera_files`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

#: camera to body rotation of a camera looking down, image top toward the nose
R_B_C_DOWN = np.array([[0.0, -1.0, 0.0],
                       [1.0, 0.0, 0.0],
                       [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics (px), distortion (OpenCV order k1 k2 p1 p2 [k3 ...]), image size and mounting."""

    width: int
    height: int
    K: np.ndarray  # 3 x 3
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R_b_c: np.ndarray = field(default_factory=lambda: R_B_C_DOWN.copy())
    t_b_c_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "camera"

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float).reshape(3, 3)
        dist = np.asarray(self.dist, dtype=float).reshape(-1)
        R = np.asarray(self.R_b_c, dtype=float).reshape(3, 3)
        t = np.asarray(self.t_b_c_m, dtype=float).reshape(3)
        if not all(np.all(np.isfinite(a)) for a in (K, dist, R, t)):
            raise ValueError("camera matrix, distortion and mounting must be finite numbers")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width} x {self.height}")
        if not (K[0, 0] > 0 and K[1, 1] > 0) or K[2, 2] != 1.0 or K[1, 0] or K[2, 0] or K[2, 1]:
            raise ValueError(f"not a camera matrix (fx, fy > 0, last row 0 0 1): {K.tolist()}")
        if dist.size not in (0, 4, 5, 8, 12, 14):
            raise ValueError(f"distortion needs 4, 5, 8, 12 or 14 coefficients, got {dist.size}")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("R_b_c must be a rotation matrix")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist if dist.size else np.zeros(5))
        object.__setattr__(self, "R_b_c", R)
        object.__setattr__(self, "t_b_c_m", t)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view of the undistorted pinhole (degrees)."""
        return (math.degrees(2 * math.atan(self.width / (2 * self.fx))),
                math.degrees(2 * math.atan(self.height / (2 * self.fy))))

    def project(self, points_cam_m: np.ndarray) -> np.ndarray:
        """Pixels (n, 2) of points (n, 3) in the camera frame, with distortion."""
        pts = np.asarray(points_cam_m, dtype=float).reshape(-1, 1, 3)
        px, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
        return px.reshape(-1, 2)

    def undistort_px(self, pixels: np.ndarray) -> np.ndarray:
        """Normalised image coordinates (n, 2) (x/z, y/z) of distorted pixels (n, 2)."""
        pts = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
        return cv2.undistortPoints(pts, self.K, self.dist).reshape(-1, 2)

    def scaled(self, width: int, height: int) -> "CameraModel":
        """The same lens at another resolution (intrinsics scaled; distortion unchanged)."""
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        # pixel centres are at integers: the image edge at -0.5 stays at -0.5
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return CameraModel(width, height, K, self.dist.copy(), self.R_b_c.copy(), self.t_b_c_m.copy(), self.name)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented
        return (self.width, self.height, self.name) == (other.width, other.height, other.name) and all(
            np.array_equal(a, b) for a, b in ((self.K, other.K), (self.dist, other.dist),
                                              (self.R_b_c, other.R_b_c), (self.t_b_c_m, other.t_b_c_m)))


def sr305_camera() -> CameraModel:
    """The paper's camera: Intel RealSense SR305 colour stream, 1280 x 720, about 68 x 41.5 degrees.

    fx = fy = 640 / tan(34 deg) = 948.8 px, principal point at the centre, no
    distortion (calibrate the real one: ``ftground calibrate``), mounted 5 cm below
    the centre of mass looking down.
    """
    f = 640.0 / math.tan(math.radians(34.0))
    K = np.array([[f, 0.0, 639.5], [0.0, f, 359.5], [0.0, 0.0, 1.0]])
    return CameraModel(1280, 720, K, np.zeros(5), R_B_C_DOWN.copy(), np.array([0.0, 0.0, 0.05]),
                       name="realsense_sr305_color")
