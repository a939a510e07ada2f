"""The simulated downward camera in lockstep: frames rendered from the true pose, with their degradations.

The lockstep flight (:mod:`onboard.sim.scenarios`) takes a frame at ``camera_rate_hz`` once the
flight core's landing loop is armed, hands it to the same pad detection the real-time runner's
vision thread runs (:class:`onboard.core.vision.PadVision`), and delivers the observation to the
core ``processing_latency_s`` later. Only the rendering uses the truth, as a real camera would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.sim.camera import CLEAN, MILD, Degradation, SimCamera
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout

DEGRADATIONS = ("clean", "mild", "random")


@dataclass(frozen=True)
class Blinding:
    """The camera sees nothing useful (over-exposed) for ``duration_s`` once, during the landing, the camera's
    true height above the ground drops below ``below_m``."""

    below_m: float
    duration_s: float


class LockstepCamera:
    """Renders the pad at ``pad_ne_m`` as ``camera`` sees it from the vehicle's true pose."""

    def __init__(self, camera: CameraModel, pad: PadLayout, pad_ne_m, rng: np.random.Generator,
                 degradation: str = "mild", blinding: Blinding | None = None):
        if degradation not in DEGRADATIONS:
            raise ValueError(f"camera degradation must be one of {', '.join(DEGRADATIONS)}, got '{degradation}'")
        self.sim_camera = SimCamera(camera, pad, pad_pos_ne_m=pad_ne_m)
        self.rng = rng
        self.degradation = degradation
        self.blinding = blinding
        self._blind_until: float | None = None

    def pad_truth(self, t_s: float):
        """Where the pad lies (the ``truth/pad`` message at ``t_s``)."""
        return self.sim_camera.pad_truth(t_s)

    def _frame_degradation(self) -> Degradation:
        if self.degradation == "clean":
            return CLEAN
        if self.degradation == "mild":
            return MILD
        return Degradation.random(self.rng)

    def capture(self, t: float, rb: np.ndarray, landing: bool) -> np.ndarray | None:
        """The frame exposed at ``t`` from rigid-body state ``rb``; None when blinded or at the ground.

        ``landing``: the landing has started (blinding happens only then).
        """
        if self.blinding is not None and self._blind_until is None and landing and -rb[2] < self.blinding.below_m:
            self._blind_until = t + self.blinding.duration_s
        if self._blind_until is not None and t < self._blind_until:
            return None  # over-exposed: nothing to detect
        try:
            return self.sim_camera.render(rb[0:3], rb[6:10], rb[10:13], rb[3:6], self._frame_degradation(), self.rng)
        except ValueError:
            return None  # the camera is at the ground
