"""Helpers of the vision tests: the other design's nested pad, and frames of a pad seen from above."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from onboard.flight.rotations import quat_from_euler
from onboard.vision.camera import sr305_camera

CAM = sr305_camera()
OTHER_PAD_FILE = Path(__file__).resolve().parent.parent / "pads" / "mip36h12-nested" / "pad.yaml"


def pad_frame(sim, h: float, rng, degradation):
    """A frame of ``sim``'s pad from ``h`` m above it (a few degrees of tilt, any heading, up to 0.1 h off its
    centre): the image, the pad in the camera (t, R), the board's box in the image (x0, y0, x1, y1) and the
    outer marker's corners in the image (4, 2)."""
    q = quat_from_euler(rng.normal(0, 0.05), rng.normal(0, 0.05), rng.uniform(-math.pi, math.pi))
    pos = np.array([*rng.uniform(-0.1, 0.1, 2) * h, -h - CAM.t_b_c_m[2]])
    img = sim.render(pos, q, (0.02, -0.02, 0.0), (0.1, 0.0, 0.0), degradation, rng)
    t, R = sim.pad_in_camera(pos, q)

    def square(half):
        return CAM.project((R @ np.array([[-half, half, 0], [half, half, 0], [half, -half, 0],
                                          [-half, -half, 0]]).T).T + t)

    board = square(sim.pad.board_size_m / 2)
    box = (board[:, 0].min(), board[:, 1].min(), board[:, 0].max(), board[:, 1].max())
    return img, t, R, box, square(sim.pad.outer.size_m / 2)
