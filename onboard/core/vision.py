"""Pad detection on one frame, with the attitude the flight computer reports at its exposure.

The same step for the real-time runner's vision thread and the lockstep flight: the expected
pad normal in the camera frame (from the attitude estimate) lets the detector pick the right
one of the two planar-pose solutions.
"""

from __future__ import annotations

import numpy as np

from onboard.flight.rotations import quat_to_dcm
from onboard.vision.camera import CameraModel
from onboard.vision.detector import PadDetector
from onboard.vision.pad import PadLayout

_UP_NED = np.array([0.0, 0.0, -1.0])


class PadVision:
    """The detector for ``pad`` seen by ``camera``."""

    def __init__(self, pad: PadLayout, camera: CameraModel):
        self.pad, self.camera = pad, camera
        self.detector = PadDetector(pad, camera)
        # quat_to_dcm is compiled code (numba): loaded here, not on the first frame (a runner without the simulator
        # would otherwise pay numba's first load, about 2 s of CPU, in the vision thread as its camera starts)
        quat_to_dcm(np.array([1.0, 0.0, 0.0, 0.0]))

    def detect(self, image: np.ndarray, t_s: float, q_ned_frd):
        """The detection (:class:`onboard.vision.detector.Detection`) in ``image`` exposed at ``t_s`` (s)."""
        R_nb = quat_to_dcm(np.asarray(q_ned_frd, dtype=float))
        normal_cam = (R_nb @ self.camera.R_b_c).T @ _UP_NED
        return self.detector.detect(image, t_s, expected_normal_cam=normal_cam)
