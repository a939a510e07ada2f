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

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from onboard.flight.rotations import quat_to_dcm
from onboard.landing.controller import LandingController, LandingInput, bounded
from onboard.msgs import LandingStatus, PadObservation, PadTruth
from onboard.params import ParamSet
from onboard.sim.camera import CLEAN, Degradation, SimCamera
from onboard.vision.camera import CameraModel
from onboard.vision.detector import PadDetector
from onboard.vision.estimator import KalmanEstimator
from onboard.vision.pad import PadLayout

DEGRADATIONS = ("clean", "mild", "random")
MILD = Degradation(defocus_px=0.7, exposure_s=0.004, noise_dn=3.0, jpeg_quality=85, gamma=1.1, gain=0.9)


@dataclass(frozen=True)
class Blinding:
    """The camera sees nothing useful (over-exposed) for ``duration_s`` once the vision height drops below ``below_m``."""

    below_m: float
    duration_s: float


class VisionLanding:
    """Camera, detector, estimator and controller for one precision landing."""

    def __init__(self, camera: CameraModel, pad: PadLayout, pad_ne_m, landing: ParamSet, link, vehicle,
                 rng: np.random.Generator, degradation: str = "mild", blinding: Blinding | None = None,
                 bus=None):
        if degradation not in DEGRADATIONS:
            raise ValueError(f"camera degradation must be one of {', '.join(DEGRADATIONS)}, got '{degradation}'")
        self.p = landing
        self.camera = camera
        self.sim_camera = SimCamera(camera, pad, pad_pos_ne_m=pad_ne_m)
        self.detector = PadDetector(pad, camera)
        self.estimator = KalmanEstimator()
        self.controller = LandingController(landing)
        self.link, self.vehicle, self.rng, self.bus = link, vehicle, rng, bus
        self.degradation = degradation
        self.blinding = blinding
        self._blind_until: float | None = None
        self._pending: deque[tuple[float, PadObservation]] = deque()
        self.frames = 0
        self.detections = 0
        self.last_obs_t: float | None = None
        self.last_inner = False
        self.active = False  # the controller flies the vehicle (after the last waypoint)
        self.started_t: float | None = None
        self.done = False
        self._next_frame_t = 0.0
        inners = {m.marker_id for m in pad.inners}
        self._inner_ids = inners
        self.samples: list[tuple[float, np.ndarray | None]] = []  # (t, estimate) for the report

    def _frame_degradation(self) -> Degradation:
        if self.degradation == "clean":
            return CLEAN
        if self.degradation == "mild":
            return MILD
        return Degradation.random(self.rng)

    def tick(self, t: float, fdi_detected: bool, fdi_handled: bool) -> None:
        """One runner tick: predict, take a frame when due, deliver due observations, control."""
        v = self.vehicle
        fs = v.fs
        self.estimator.predict(t, fs.vel_est.copy(), fs.q_est.copy())
        if t >= self._next_frame_t - 1e-9:
            self._next_frame_t = t + 1.0 / self.p["camera_rate_hz"]
            self._frame(t)
        while self._pending and self._pending[0][0] <= t + 1e-9:
            _, obs = self._pending.popleft()
            if self.estimator.update(obs.t_s, obs.t_cam_pad_m, self.camera.R_b_c, self.camera.t_b_c_m):
                self.last_obs_t = obs.t_s
                self.last_inner = any(i in self._inner_ids for i in obs.marker_ids)
        rel = self.estimator.position_ned_m
        self.samples.append((t, None if rel is None else rel.copy()))
        if not self.active or self.done:
            return
        x = LandingInput(t, rel, math.inf if self.last_obs_t is None else t - self.last_obs_t, fs.vel_est.copy(),
                         self.last_inner, fdi_detected, fdi_handled, float(np.linalg.norm(fs.gyro_filt)))
        out = self.controller.step(x)
        if out.disarm:
            self.link.disarm(after_landing=True)
            self.done = True
        elif out.plain_land:
            self.link.land()
            self.done = True
        elif out.vel_ned_m_s is not None:
            c = v.controller
            self.link.set_velocity(bounded(out.vel_ned_m_s, c["max_speed_xy_m_s"], c["max_climb_m_s"],
                                           c["max_descent_m_s"]))
        if self.bus is not None and self.bus.wanted("landing/status"):
            err = None if rel is None else float(math.hypot(rel[0], rel[1]))
            self.bus.publish("landing/status", LandingStatus(t, out.phase, None if rel is None else tuple(
                (-rel).tolist()), err, self.controller.record.retries))

    def start(self, t: float) -> None:
        """The last waypoint is done: the landing controller takes over."""
        self.active = True
        self.started_t = t
        if self.bus is not None and self.bus.wanted("truth/pad"):
            ne = self.sim_camera.pad_pos_ne_m
            self.bus.publish("truth/pad", PadTruth(t, (float(ne[0]), float(ne[1]), 0.0), self.sim_camera.pad_yaw_rad,
                                                   self.sim_camera.pad.board_size_m))

    def _frame(self, t: float) -> None:
        v = self.vehicle
        rb = v.ws.rb
        self.frames += 1
        rel = self.estimator.position_ned_m
        if self.blinding is not None and self._blind_until is None and rel is not None and self.active \
                and -rel[2] < self.blinding.below_m:
            self._blind_until = t + self.blinding.duration_s
        if self._blind_until is not None and t < self._blind_until:
            return  # an over-exposed frame: nothing to detect
        try:
            img = self.sim_camera.render(rb[0:3], rb[6:10], rb[10:13], rb[3:6], self._frame_degradation(), self.rng)
        except ValueError:
            return  # the camera is at the ground
        R_nb = quat_to_dcm(v.fs.q_est)
        normal_cam = (R_nb @ self.camera.R_b_c).T @ np.array([0.0, 0.0, -1.0])
        det = self.detector.detect(img, t, expected_normal_cam=normal_cam)
        if det.pad is not None:
            self.detections += 1
            self._pending.append((t + self.p["processing_latency_s"], det.pad))
            if self.bus is not None and self.bus.wanted("vision/pad"):
                self.bus.publish("vision/pad", det.pad)

    def report(self, touchdown_t: float | None) -> dict:
        rec = self.controller.record
        return {
            "phases": [{"phase": ph, "t_s": round(ts, 3)} for ph, ts in rec.phases],
            "aborts": rec.aborts,
            "restarts": rec.restarts,
            "retries": rec.retries,
            "fallback": rec.fallback,
            "time_to_land_s": None if (touchdown_t is None or self.started_t is None) else touchdown_t - self.started_t,
            "vision_fraction": self.detections / self.frames if self.frames else 0.0,
            "frames": self.frames,
            "estimator": self.estimator.stats,
        }

