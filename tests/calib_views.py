"""Synthetic views of a calibration board with known intrinsics and distortion, for the calibration tests
and ``scripts/bench_calibration.py``: :func:`synthetic_camera` (the truth), :class:`BoardRenderer` (the board
through a camera with real lens distortion), :func:`random_board_poses`, :func:`render_board_views` and
:func:`intrinsic_errors` (an estimate against the truth).

Units: pixels for image quantities, metres for the board. Every random thing takes a
``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ftground.calibration import BoardSpec, board_texture
from onboard.vision.camera import CameraModel


def synthetic_camera(width: int = 1280, height: int = 720) -> CameraModel:
    """The truth of the synthetic tests: the SR305's field of view with unequal focal lengths, an
    off-centre principal point and a moderate barrel distortion."""
    from onboard.vision.camera import sr305_camera
    base = sr305_camera().scaled(width, height)
    K = base.K.copy()
    K[0, 0] *= 1.004
    K[1, 1] *= 0.998
    K[0, 2] += 0.0048 * width
    K[1, 2] -= 0.0051 * height
    return CameraModel(width, height, K, np.array([-0.14, 0.09, 0.0012, -0.0009, -0.03]), name="synthetic_truth")


@dataclass
class RenderedView:
    image: np.ndarray  # uint8 grey, the camera's size
    rvec: np.ndarray  # board -> camera (Rodrigues)
    tvec: np.ndarray  # board origin in the camera frame, m
    blur_px: float  # the Gaussian defocus applied (sigma, px)


class BoardRenderer:
    """Renders a board seen by a camera with real lens distortion (an exact inverse map per pixel).

    For ``supersample`` x ``supersample`` points in each output (distorted) pixel the
    camera's ``undistort_px`` gives the ray (checked by projecting it back; refined with
    tighter iterations where it is off by more than 1e-4 px); the ray meets the board
    plane, whose texture (:func:`board_texture`, at a power-of-two resolution of about
    1.5 texture pixels per sample) is sampled there with ``cv2.remap``; the samples of a
    pixel are averaged (the pixel's area). Then defocus (Gaussian), sensor noise and
    optional JPEG. The board's square edges are exact in the texture, so the corners
    carry no rendering bias beyond the sampling.
    """

    def __init__(self, camera: CameraModel, spec: BoardSpec, supersample: int = 2):
        self.camera = camera
        self.spec = spec
        self.ss = int(supersample)
        w, h, ss = camera.width, camera.height, self.ss
        offs = (np.arange(ss) + 0.5) / ss - 0.5  # sample points inside each pixel (pixel centres at integers)
        u = (np.arange(w)[:, None] + offs[None, :]).ravel()
        v = (np.arange(h)[:, None] + offs[None, :]).ravel()
        uu, vv = np.meshgrid(u, v)
        px = np.stack([uu.ravel(), vv.ravel()], axis=1)
        rays = camera.undistort_px(px)
        if np.any(camera.dist):
            back = camera.project(np.column_stack([rays, np.ones(len(rays))]))
            off = np.linalg.norm(back - px, axis=1) > 1e-4
            if off.any():
                exact = cv2.undistortPoints(px[off].reshape(-1, 1, 2), camera.K, camera.dist, R=None, P=None,
                                            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
                rays[off] = exact.reshape(-1, 2)
        self._rx = rays[:, 0].reshape(h * ss, w * ss).astype(np.float32)
        self._ry = rays[:, 1].reshape(h * ss, w * ss).astype(np.float32)
        self._textures: dict[int, tuple[np.ndarray, float]] = {}

    def _texture(self, pps: int) -> tuple[np.ndarray, float]:
        if pps not in self._textures:
            tex, margin = board_texture(self.spec, pps, margin_squares=1.0)
            self._textures[pps] = (tex.astype(np.float32), margin)
        return self._textures[pps]

    def render(self, rvec: np.ndarray, tvec: np.ndarray, rng: np.random.Generator, *, blur_px: float = 0.7,
               noise_dn: float = 2.0, jpeg_quality: int | None = None, background: np.ndarray | None = None
               ) -> np.ndarray:
        cam = self.camera
        R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))
        t = np.asarray(tvec, dtype=np.float64).reshape(3)
        Hm = np.column_stack([R[:, 0], R[:, 1], t])  # board (x, y, 1) -> camera ray (unnormalised)
        M = np.linalg.inv(Hm)
        a = M[0, 0] * self._rx + M[0, 1] * self._ry + M[0, 2]
        b = M[1, 0] * self._rx + M[1, 1] * self._ry + M[1, 2]
        c = M[2, 0] * self._rx + M[2, 1] * self._ry + M[2, 2]
        front = c > 1e-9
        c = np.where(front, c, 1.0)
        X, Y = a / c, b / c
        depth = float(t[2])
        wanted = 1.5 * self.ss * cam.fx / max(depth, 1e-3) * self.spec.square_m  # texture px per square
        pps = int(2 ** np.clip(round(math.log2(max(wanted, 4.0))), 3, 11))
        tex, margin = self._texture(pps)
        k = pps / self.spec.square_m
        mx = np.where(front, X * k + (margin - 0.5), -1e6).astype(np.float32)
        my = np.where(front, Y * k + (margin - 0.5), -1e6).astype(np.float32)
        board = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        alpha = cv2.remap(np.ones_like(tex), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        if self.ss > 1:  # each pixel integrates its area
            size = (cam.width, cam.height)
            board = cv2.resize(board, size, interpolation=cv2.INTER_AREA)
            alpha = cv2.resize(alpha, size, interpolation=cv2.INTER_AREA)
        if background is None:
            background = _background(cam.width, cam.height, rng)
        img = board * alpha + background * (1.0 - alpha)
        img = 20.0 + img * (215.0 / 255.0)  # the paper is not pure white, the print not pure black
        if blur_px > 0.05:
            img = cv2.GaussianBlur(img, (0, 0), float(blur_px))
        if noise_dn > 0:
            img = img + rng.normal(0.0, noise_dn, img.shape).astype(np.float32)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if jpeg_quality is not None and 0 < jpeg_quality < 100:
            _, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
            out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        return out


def _background(w: int, h: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth random grey scene behind the board."""
    coarse = rng.uniform(40.0, 200.0, (6, 10)).astype(np.float32)
    fine = rng.uniform(-25.0, 25.0, (36, 64)).astype(np.float32)
    return (cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
            + cv2.resize(fine, (w, h), interpolation=cv2.INTER_LINEAR))


#: where the synthetic views aim the board's centre, in turn: (row, column) of the image's corners (0, 2),
#: edge middles (1) and centre; the board is then pushed back inside the image, so corner views reach them
_AIMS = ((0, 0), (2, 2), (0, 2), (2, 0), (1, 0), (1, 2), (0, 1), (2, 1), (1, 1))


def random_board_poses(camera: CameraModel, spec: BoardSpec, n: int, rng: np.random.Generator, *,
                       tilt_deg: tuple[float, float] = (10.0, 45.0), fill: tuple[float, float] = (0.35, 0.7),
                       margin_px: float = 12.0, roll_sigma_deg: float = 10.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` board poses (rvec, tvec) in front of the camera with the whole chessboard (and a white margin of
    half a square) in the image, or a ChArUco board's inner corners (it may run off the image): centres aimed at the image's corners, edges and centre in turn (so the corners get views),
    tilted ``tilt_deg`` about a random axis, turned by a multiple of 90 degrees plus a normal ``roll_sigma_deg``
    (as a person holds a board), the board's diagonal ``fill`` of the image's."""
    w, h = camera.width, camera.height
    bw, bh = spec.size_m
    # a chessboard must be seen whole, with white around it; a ChArUco board may run off the image as long
    # as its inner corners (with a quarter square around them) stay in it
    pad = 0.5 * spec.square_m if spec.kind == "chessboard" else -0.75 * spec.square_m
    outline = np.array([[-pad, -pad, 0], [bw + pad, -pad, 0], [bw + pad, bh + pad, 0], [-pad, bh + pad, 0]], float)
    centre = np.array([bw / 2, bh / 2, 0.0])
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    Kinv = np.linalg.inv(camera.K)
    tries = 0
    while len(poses) < n:
        tries += 1
        if tries > 200 * n:
            raise RuntimeError("could not place the board in view; a larger image or a smaller fill")
        ry, rx = _AIMS[len(poses) % len(_AIMS)]
        u = float(np.clip(rx / 2 + rng.uniform(-0.08, 0.08), 0.0, 1.0)) * (w - 1)
        v = float(np.clip(ry / 2 + rng.uniform(-0.08, 0.08), 0.0, 1.0)) * (h - 1)
        tilt = math.radians(rng.uniform(*tilt_deg))
        phi = rng.uniform(0, 2 * math.pi)
        R_tilt, _ = cv2.Rodrigues(np.array([math.cos(phi), math.sin(phi), 0.0]) * tilt)
        roll = rng.integers(0, 4) * math.pi / 2 + rng.normal(0.0, math.radians(roll_sigma_deg))
        R_roll, _ = cv2.Rodrigues(np.array([0.0, 0.0, roll]))
        R = R_tilt @ R_roll
        f = rng.uniform(*fill)
        depth = camera.fx * math.hypot(bw, bh) / (f * math.hypot(w, h))
        for _ in range(6):  # aim, then push the board back inside the image
            ray = Kinv @ np.array([u, v, 1.0])
            t = ray / ray[2] * depth - R @ centre
            cam_pts = (R @ outline.T).T + t
            if np.any(cam_pts[:, 2] <= 0.05 * depth):
                break
            px = camera.project(cam_pts)
            dx = max(0.0, margin_px - px[:, 0].min()) - max(0.0, px[:, 0].max() - (w - 1 - margin_px))
            dy = max(0.0, margin_px - px[:, 1].min()) - max(0.0, px[:, 1].max() - (h - 1 - margin_px))
            if abs(dx) < 0.5 and abs(dy) < 0.5:
                break
            u += dx * 1.05
            v += dy * 1.05
        else:
            continue
        cam_pts = (R @ outline.T).T + t
        if np.any(cam_pts[:, 2] <= 0.05 * depth):
            continue
        px = camera.project(cam_pts)
        if (px[:, 0].min() < margin_px - 1 or px[:, 1].min() < margin_px - 1 or px[:, 0].max() > w - margin_px
                or px[:, 1].max() > h - margin_px):
            continue
        # the ideal pinhole outline must not be wildly bigger than the distorted one (no ray past the lens' reach)
        rvec, _ = cv2.Rodrigues(R)
        poses.append((rvec.reshape(3), t))
    return poses


def render_board_views(camera: CameraModel, spec: BoardSpec, n: int, rng: np.random.Generator, *,
                       blur_px: tuple[float, float] = (0.4, 1.2), noise_dn: tuple[float, float] = (1.0, 4.0),
                       jpeg_quality: int | None = None, tilt_deg: tuple[float, float] = (10.0, 45.0),
                       fill: tuple[float, float] = (0.35, 0.7), renderer: BoardRenderer | None = None
                       ) -> list[RenderedView]:
    """``n`` seeded views of ``spec`` through ``camera`` (poses: :func:`random_board_poses`), each with a
    random defocus in ``blur_px`` and noise in ``noise_dn`` (DN sigma)."""
    rend = renderer or BoardRenderer(camera, spec)
    out = []
    for rvec, tvec in random_board_poses(camera, spec, n, rng, tilt_deg=tilt_deg, fill=fill):
        b = float(rng.uniform(*blur_px))
        img = rend.render(rvec, tvec, rng, blur_px=b, noise_dn=float(rng.uniform(*noise_dn)),
                          jpeg_quality=jpeg_quality)
        out.append(RenderedView(img, rvec, tvec, b))
    return out


def intrinsic_errors(est: CameraModel, truth: CameraModel, grid: int = 24) -> dict[str, float]:
    """Errors of an estimate against the truth: fx, fy (relative), cx, cy (px), and the distortion's
    reprojection difference across the image (px): rays through a ``grid`` x ``grid`` lattice of pixels
    (truth model) projected with the truth camera matrix and each model's distortion (``dist_max_px``,
    ``dist_rms_px``), and with each whole model (``model_max_px``)."""
    w, h = truth.width, truth.height
    u, v = np.meshgrid(np.linspace(0, w - 1, grid), np.linspace(0, h - 1, grid))
    px = np.stack([u.ravel(), v.ravel()], axis=1)
    rays = np.column_stack([truth.undistort_px(px), np.ones(grid * grid)])
    both = CameraModel(w, h, truth.K, est.dist)
    d = np.linalg.norm(both.project(rays) - truth.project(rays), axis=1)
    m = np.linalg.norm(est.project(rays) - truth.project(rays), axis=1)
    return {"fx_rel": (est.fx - truth.fx) / truth.fx, "fy_rel": (est.fy - truth.fy) / truth.fy,
            "cx_px": est.cx - truth.cx, "cy_px": est.cy - truth.cy,
            "dist_max_px": float(d.max()), "dist_rms_px": float(np.sqrt(np.mean(d ** 2))),
            "model_max_px": float(m.max())}
