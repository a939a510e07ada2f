"""Simulated downward camera: renders the pad on a textured ground from the true camera pose.

Grey 8-bit images (the detector works on luminance) at the camera model's size. A
frame is rendered as an ideal pinhole image (the ground plane and the pad are both
planes, so each is one homography: ``cv2.warpPerspective``), then degraded in the
order a real camera does it: defocus, motion blur (from the body rates and velocity
over the exposure), lens distortion (a fixed ``cv2.remap``), exposure, gamma and an
illumination gradient, sensor noise, and JPEG compression (or, for a frame stream, the
JPEG file itself). Everything random comes from the ``numpy.random.Generator`` passed in.

Aliasing: the pad and the ground are sampled from pyramids (power-of-two texture
scales) chosen so that a texture pixel is about half an image pixel, which stands in
for the pixel's area integration at any height.

Frames: NED world, FRD body, OpenCV camera (CONVENTIONS.md); the pad frame is
described in :mod:`onboard.vision.pad`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from onboard.flight.rotations import quat_to_dcm
from onboard.msgs import PadTruth
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout

_GROUND_PX = 1024  # side of the tileable ground texture
#: the ground texture is also kept tiled this many times a side, so that a view that fits in it is warped
#: without the border-wrapping path of ``cv2.warpPerspective`` (3x slower; it was most of a frame's cost)
_GROUND_TILES = 7


@dataclass(frozen=True)
class Degradation:
    """How one frame is spoiled. Units: pixels, digital numbers (DN, 0..255), seconds."""

    defocus_px: float = 0.5  # Gaussian sigma
    exposure_s: float = 0.004  # motion blur integrates over this
    gain: float = 1.0  # exposure: multiplies the light
    gamma: float = 1.0
    gradient: float = 0.0  # relative brightness change from one side of the image to the other
    gradient_angle_rad: float = 0.0
    noise_dn: float = 2.0  # Gaussian sigma of the sensor noise
    jpeg_quality: int = 90  # 0 or 100: no compression

    @staticmethod
    def random(rng: np.random.Generator) -> "Degradation":
        """A frame of a bad day: the ranges of the benchmark's degraded frames."""
        return Degradation(
            defocus_px=float(rng.uniform(0.3, 1.5)), exposure_s=float(rng.uniform(0.002, 0.012)),
            gain=float(rng.uniform(0.6, 1.3)), gamma=float(rng.uniform(0.7, 1.4)),
            gradient=float(rng.uniform(0.0, 0.5)), gradient_angle_rad=float(rng.uniform(0, 2 * math.pi)),
            noise_dn=float(rng.uniform(2.0, 8.0)), jpeg_quality=int(rng.integers(50, 96)))


CLEAN = Degradation(defocus_px=0.0, exposure_s=0.0, noise_dn=0.0, jpeg_quality=100)
#: what the simulated SR305 gives by default, in lockstep and in real time
MILD = Degradation(defocus_px=0.7, exposure_s=0.004, noise_dn=3.0, jpeg_quality=85, gamma=1.1, gain=0.9)


def _ground_texture(seed: int) -> np.ndarray:
    """A tileable, roughly scale-free grey texture (sum of wrapped blurred noise octaves)."""
    rng = np.random.default_rng(seed)
    acc = np.zeros((_GROUND_PX, _GROUND_PX), np.float32)
    for octave in range(1, 8):
        n = 2 ** octave
        coarse = rng.standard_normal((n, n)).astype(np.float32)
        tiled = np.tile(coarse, (3, 3))
        up = cv2.resize(tiled, (3 * _GROUND_PX, 3 * _GROUND_PX), interpolation=cv2.INTER_CUBIC)
        acc += up[_GROUND_PX:2 * _GROUND_PX, _GROUND_PX:2 * _GROUND_PX] / octave ** 0.6
    acc = (acc - acc.mean()) / (acc.std() + 1e-9)
    return np.clip(110.0 + 35.0 * acc, 0, 255).astype(np.uint8)


class SimCamera:
    """Renders frames of ``pad`` lying on the ground at ``pad_pos_ne_m`` with its top toward ``pad_yaw_rad``.

    ``pad_yaw_rad`` is the heading of the pad's +y axis (the top of the sheet),
    clockwise from north; 0 lays the pad frame east-north-up.
    """

    def __init__(self, camera: CameraModel, pad: PadLayout, pad_pos_ne_m=(0.0, 0.0), pad_yaw_rad: float = 0.0,
                 ground_seed: int = 0):
        self.camera = camera
        self.pad = pad
        self.pad_pos_ne_m = np.array(pad_pos_ne_m, dtype=float)
        self.pad_yaw_rad = float(pad_yaw_rad)
        self.ground_seed = int(ground_seed)  # a renderer elsewhere (another process) makes the same ground
        self._ground = _ground_texture(ground_seed)
        self._ground_tiled: np.ndarray | None = None  # made on the first frame (51 MB)
        self._pad_levels: dict[int, np.ndarray] = {}
        self._distort_maps = self._build_distortion_maps(camera)
        self._noise_bank = np.random.default_rng([ground_seed, 1]).standard_normal(
            (2 * camera.height, 2 * camera.width), dtype=np.float32)
        c, s = math.cos(self.pad_yaw_rad), math.sin(self.pad_yaw_rad)
        self._x_dir = np.array([-s, c])  # pad +x (right of the sheet) in (north, east)
        self._y_dir = np.array([c, s])  # pad +y (top of the sheet)

    def pad_truth(self, t_s: float) -> PadTruth:
        """Where this camera's pad lies (the ``truth/pad`` message at ``t_s``)."""
        n, e = (float(x) for x in self.pad_pos_ne_m)
        return PadTruth(t_s, (n, e, 0.0), self.pad_yaw_rad, self.pad.board_size_m)

    # ------------------------------------------------------------------ geometry
    def camera_pose(self, pos_ned_m, q_ned_frd) -> tuple[np.ndarray, np.ndarray]:
        """Camera centre in NED (m) and ``R_ned_cam`` for a vehicle pose."""
        R_nb = quat_to_dcm(np.asarray(q_ned_frd, dtype=float))
        return np.asarray(pos_ned_m, dtype=float) + R_nb @ self.camera.t_b_c_m, R_nb @ self.camera.R_b_c

    def pad_in_camera(self, pos_ned_m, q_ned_frd) -> tuple[np.ndarray, np.ndarray]:
        """Ground truth: the pad origin in the camera frame (m) and ``R_cam_pad``."""
        p_cam, R_nc = self.camera_pose(pos_ned_m, q_ned_frd)
        origin = np.array([self.pad_pos_ne_m[0], self.pad_pos_ne_m[1], 0.0])
        R_np = np.column_stack([np.append(self._x_dir, 0.0), np.append(self._y_dir, 0.0), [0.0, 0.0, -1.0]])
        return R_nc.T @ (origin - p_cam), R_nc.T @ R_np

    def _ground_homography(self, p_cam: np.ndarray, R_nc: np.ndarray) -> np.ndarray:
        """Homography from ground (north, east, 1) in metres to ideal (undistorted) pixels."""
        R_cn = R_nc.T
        t = -R_cn @ p_cam
        return self.camera.K @ np.column_stack([R_cn[:, 0], R_cn[:, 1], t])

    def _pad_level(self, px_per_m: float) -> tuple[np.ndarray, float]:
        level = int(np.clip(round(math.log2(max(px_per_m, 1.0))), 5, 12))
        if level not in self._pad_levels:
            self._pad_levels[level] = self.pad.texture(2.0 ** level)
        tex = self._pad_levels[level]
        return tex, tex.shape[0] / self.pad.board_size_m

    @staticmethod
    def _build_distortion_maps(camera: CameraModel):
        if not np.any(camera.dist):
            return None
        u, v = np.meshgrid(np.arange(camera.width, dtype=np.float32), np.arange(camera.height, dtype=np.float32))
        pts = np.stack([u.ravel(), v.ravel()], axis=1)
        norm = camera.undistort_px(pts)
        map_x = (camera.fx * norm[:, 0] + camera.cx).reshape(camera.height, camera.width).astype(np.float32)
        map_y = (camera.fy * norm[:, 1] + camera.cy).reshape(camera.height, camera.width).astype(np.float32)
        return cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)

    # ------------------------------------------------------------------ rendering
    def render(self, pos_ned_m, q_ned_frd, omega_frd_rad_s=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0),
               degradation: Degradation = Degradation(), rng: np.random.Generator | None = None,
               encode: bool = False) -> np.ndarray | bytes:
        """One grey frame (``height x width`` uint8) seen from the vehicle's pose.

        ``encode``: return the frame as the JPEG file a camera would stream (at the degradation's
        quality; 95 where it asks for none) instead of decoding it again.
        """
        cam = self.camera
        size = (cam.width, cam.height)
        p_cam, R_nc = self.camera_pose(pos_ned_m, q_ned_frd)
        height = -p_cam[2]
        if height <= 0.01:
            raise ValueError(f"the camera is at or below the ground (height {height:.3f} m)")
        H = self._ground_homography(p_cam, R_nc)
        # ground: texture pixels -> (north, east) at a scale near half an image pixel on the ground
        ground_m_per_px = 2.0 ** round(math.log2(max(height / cam.fx * 0.5, 1e-5)))
        S = np.array([[0.0, ground_m_per_px, 0.0], [ground_m_per_px, 0.0, 0.0], [0.0, 0.0, 1.0]])
        img = self._warp_ground(H @ S, size)
        # pad: texture pixels -> pad frame -> (north, east)
        rng_pad = float(np.linalg.norm(np.append(self.pad_pos_ne_m, 0.0) - p_cam))
        tex, px_per_m = self._pad_level(2.0 * cam.fx / max(rng_pad, 1e-3))
        half = self.pad.board_size_m / 2.0
        # (u, v) texture pixel centre -> pad (x, y) = ((u + 0.5)/s - half, half - (v + 0.5)/s)
        to_pad = np.array([[1.0 / px_per_m, 0.0, 0.5 / px_per_m - half],
                           [0.0, -1.0 / px_per_m, half - 0.5 / px_per_m], [0.0, 0.0, 1.0]])
        to_ne = np.array([[self._x_dir[0], self._y_dir[0], self.pad_pos_ne_m[0]],
                          [self._x_dir[1], self._y_dir[1], self.pad_pos_ne_m[1]], [0.0, 0.0, 1.0]])
        A = to_ne @ to_pad
        cv2.warpPerspective(tex, H @ A, size, dst=img, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
        img = self._degrade(img, degradation, np.asarray(omega_frd_rad_s, float), np.asarray(vel_ned_m_s, float),
                            R_nc, height, rng)
        if encode:
            quality = degradation.jpeg_quality if 0 < degradation.jpeg_quality < 100 else 95
            return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])[1].tobytes()
        if 0 < degradation.jpeg_quality < 100:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(degradation.jpeg_quality)])
            img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        return img

    def _warp_ground(self, M: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        """The endless ground seen through ``M`` (texture pixels -> image pixels).

        Where the whole view falls on the ground (no horizon in it) and spans less than the tiled
        texture, the view is moved by whole texture periods into the tiled copy and warped with
        plain border replication; the result is the wrapped texture's, sample for sample.
        """
        w, h = size
        uvw = np.linalg.inv(M) @ np.array([[-1.0, w + 1.0, -1.0, w + 1.0], [-1.0, -1.0, h + 1.0, h + 1.0],
                                           [1.0, 1.0, 1.0, 1.0]])
        if np.all(uvw[2] > 1e-12):
            uv = uvw[:2] / uvw[2]
            off = np.floor(uv.min(axis=1) / _GROUND_PX) * _GROUND_PX
            if np.all(uv.max(axis=1) - off < _GROUND_TILES * _GROUND_PX - 2):
                if self._ground_tiled is None:
                    self._ground_tiled = np.tile(self._ground, (_GROUND_TILES, _GROUND_TILES))
                shift = np.array([[1.0, 0.0, off[0]], [0.0, 1.0, off[1]], [0.0, 0.0, 1.0]])
                return cv2.warpPerspective(self._ground_tiled, M @ shift, size, flags=cv2.INTER_LINEAR,
                                           borderMode=cv2.BORDER_REPLICATE)
        return cv2.warpPerspective(self._ground, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)

    def _degrade(self, img: np.ndarray, d: Degradation, omega_frd: np.ndarray, vel_ned: np.ndarray,
                 R_nc: np.ndarray, height: float, rng: np.random.Generator | None) -> np.ndarray:
        cam = self.camera
        out = img
        if d.defocus_px > 0.05:
            out = cv2.GaussianBlur(out, (0, 0), d.defocus_px)
        if d.exposure_s > 0.0:
            # image motion over the exposure: rotation (f * omega) and translation (f * v / height), in pixels
            w_cam = cam.R_b_c.T @ omega_frd
            v_cam = R_nc.T @ vel_ned
            du = (cam.fx * (w_cam[1] - v_cam[0] / max(height, 0.05))) * d.exposure_s
            dv = (cam.fy * (-w_cam[0] - v_cam[1] / max(height, 0.05))) * d.exposure_s
            length = math.hypot(du, dv)
            if length > 0.7:
                n = int(math.ceil(length)) | 1
                kernel = np.zeros((n, n), np.float32)
                c = n // 2
                for k in range(4 * n):
                    s = k / (4 * n - 1) - 0.5
                    x, y = int(round(c + s * du * (n - 1) / length)), int(round(c + s * dv * (n - 1) / length))
                    kernel[y, x] += 1.0
                out = cv2.filter2D(out, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)
        if self._distort_maps is not None:
            out = cv2.remap(out, self._distort_maps[0], self._distort_maps[1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
        if d.gain != 1.0 or d.gamma != 1.0:
            lut = np.clip(255.0 * np.clip(np.arange(256) * (d.gain / 255.0), 0.0, None) ** (1.0 / d.gamma), 0, 255)
            out = cv2.LUT(out, lut.astype(np.uint8))
        if d.gradient > 0.0:
            gx = np.linspace(-0.5, 0.5, cam.width, dtype=np.float32) * math.cos(d.gradient_angle_rad)
            gy = np.linspace(-0.5, 0.5, cam.height, dtype=np.float32) * math.sin(d.gradient_angle_rad)
            out = cv2.multiply(out, 1.0 + d.gradient * np.add.outer(gy, gx), dtype=cv2.CV_8U)
        if d.noise_dn > 0.0:
            if rng is None:
                raise ValueError("sensor noise needs a random generator (rng)")
            # a window at a random offset into a fixed bank of normal deviates: fast and still seeded
            oy, ox = int(rng.integers(0, cam.height)), int(rng.integers(0, cam.width))
            window = self._noise_bank[oy:oy + cam.height, ox:ox + cam.width]
            out = cv2.addWeighted(out, 1.0, window, float(d.noise_dn), 0.0, dtype=cv2.CV_8U)
        return out
