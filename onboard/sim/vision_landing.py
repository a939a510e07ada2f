"""The vision landing loop in lockstep: camera frames -> detector -> estimator -> landing controller.

What the onboard runner does on the companion computer, stepped by the lockstep
scenario runner: the simulated camera renders a frame from the true pose at
``camera_rate_hz``; the detector's pad observation reaches the estimator
``processing_latency_s`` later (stamped with the image time); the estimator is
predicted with the flight computer's velocity and attitude at every runner tick; the
landing controller turns its estimate into velocity setpoints sent through the flight
link. Only the rendering uses the truth, as a real camera would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.flight.rotations import quat_to_dcm
from onboard.landing.loop import LandingLoop
from onboard.msgs import PadTruth
from onboard.params import ParamSet
from onboard.sim.camera import CLEAN, Degradation, SimCamera
from onboard.vision.camera import CameraModel
from onboard.vision.detector import PadDetector
from onboard.vision.pad import PadLayout

DEGRADATIONS = ("clean", "mild", "random")
MILD = Degradation(defocus_px=0.7, exposure_s=0.004, noise_dn=3.0, jpeg_quality=85, gamma=1.1, gain=0.9)


@dataclass(frozen=True)
class Blinding:
    """The camera sees nothing useful (over-exposed) for ``duration_s`` once the vision height drops below ``below_m``."""

    below_m: float
    duration_s: float


class VisionLanding(LandingLoop):
    """The landing loop fed by the simulated camera and the detector, stepped by the lockstep runner."""

    def __init__(self, camera: CameraModel, pad: PadLayout, pad_ne_m, landing: ParamSet, link, vehicle,
                 rng: np.random.Generator, degradation: str = "mild", blinding: Blinding | None = None,
                 bus=None):
        if degradation not in DEGRADATIONS:
            raise ValueError(f"camera degradation must be one of {', '.join(DEGRADATIONS)}, got '{degradation}'")
        c = vehicle.controller
        super().__init__(camera, {m.marker_id for m in pad.inners}, landing, link,
                         (c["max_speed_xy_m_s"], c["max_climb_m_s"], c["max_descent_m_s"]), bus)
        self.sim_camera = SimCamera(camera, pad, pad_pos_ne_m=pad_ne_m)
        self.detector = PadDetector(pad, camera)
        self.vehicle, self.rng = vehicle, rng
        self.degradation = degradation
        self.blinding = blinding
        self._blind_until: float | None = None
        self._next_frame_t = 0.0

    def _frame_degradation(self) -> Degradation:
        if self.degradation == "clean":
            return CLEAN
        if self.degradation == "mild":
            return MILD
        return Degradation.random(self.rng)

    def tick(self, t: float, fdi_detected: bool, fdi_handled: bool) -> None:
        """One runner tick: predict, take a frame when due, deliver due observations, control."""
        fs = self.vehicle.fs
        self.predict(t, fs.vel_est.copy(), fs.q_est.copy())
        if t >= self._next_frame_t - 1e-9:
            self._next_frame_t = t + 1.0 / self.p["camera_rate_hz"]
            self._frame(t)
        self.control(t, fs.vel_est.copy(), float(np.linalg.norm(fs.gyro_filt)), fdi_detected, fdi_handled)

    def start(self, t: float) -> None:
        """The last waypoint is done: the landing controller takes over."""
        super().start(t)
        if self.bus is not None and self.bus.wanted("truth/pad"):
            ne = self.sim_camera.pad_pos_ne_m
            self.bus.publish("truth/pad", PadTruth(t, (float(ne[0]), float(ne[1]), 0.0), self.sim_camera.pad_yaw_rad,
                                                   self.sim_camera.pad.board_size_m))

    def _frame(self, t: float) -> None:
        v = self.vehicle
        rb = v.ws.rb
        rel = self.estimator.position_ned_m
        if self.blinding is not None and self._blind_until is None and rel is not None and self.active \
                and -rel[2] < self.blinding.below_m:
            self._blind_until = t + self.blinding.duration_s
        if self._blind_until is not None and t < self._blind_until:
            self.observe(t, None)  # an over-exposed frame: nothing to detect
            return
        try:
            img = self.sim_camera.render(rb[0:3], rb[6:10], rb[10:13], rb[3:6], self._frame_degradation(), self.rng)
        except ValueError:
            self.observe(t, None)  # the camera is at the ground
            return
        R_nb = quat_to_dcm(v.fs.q_est)
        normal_cam = (R_nb @ self.camera.R_b_c).T @ np.array([0.0, 0.0, -1.0])
        det = self.detector.detect(img, t, expected_normal_cam=normal_cam)
        self.observe(t + self.p["processing_latency_s"], det.pad)
        if det.pad is not None and self.bus is not None and self.bus.wanted("vision/pad"):
            self.bus.publish("vision/pad", det.pad)
