"""The landing loop: pad observations -> estimator -> landing controller -> velocity setpoints.

What runs on the companion computer once the vehicle is over the pad. The flight core
(:mod:`onboard.core.flight`) owns it, the same in lockstep and in real time: observations are
handed in with :meth:`LandingLoop.observe` (from the runner's vision thread, or from the lockstep
camera), the estimator is predicted with the flight computer's velocity and attitude at every
tick, and observations are applied when they arrive (stamped with their image time).
"""

from __future__ import annotations

import math
import threading
from collections import deque

import numpy as np

from onboard.landing.controller import LandingController, _In, bounded_f
from onboard.landing.wind import DisturbanceEstimator
from onboard.msgs import LandingStatus, PadObservation
from onboard.params import ParamSet
from onboard.vision.camera import CameraModel
from onboard.vision.estimator import KalmanEstimator


class LandingLoop:
    """Estimator, controller and the queue of observations in flight for one precision landing.

    ``link`` is the flight link the setpoints go to; ``fc_limits`` the flight computer's
    (max horizontal speed, max climb, max descent) in m/s, which setpoints are bounded to.
    """

    def __init__(self, camera: CameraModel, inner_ids, landing: ParamSet, link,
                 fc_limits: tuple[float, float, float], bus=None):
        self.p = landing
        self.camera = camera
        self.estimator = KalmanEstimator()
        self.controller = LandingController(landing)
        self.wind = DisturbanceEstimator(landing["disturbance_bandwidth_rad_s"], landing["disturbance_mean_time_s"])
        self.link, self.bus = link, bus
        self.fc_limits = fc_limits
        self._inner_ids = set(inner_ids)
        self._pending: deque[tuple[float, PadObservation]] = deque()
        self._lock = threading.Lock()  # observe() may be called from another thread
        self.frames = 0
        self.detections = 0
        self.last_obs_t: float | None = None
        self.last_inner = False
        self.active = False  # the controller flies the vehicle
        self.started_t: float | None = None
        self.done = False
        self.samples: list[tuple[float, np.ndarray | None]] = []  # (t, estimate) for the report
        self.last_phase = None
        self.last_setpoint_ned_m_s: np.ndarray | None = None  # the newest velocity setpoint sent

    def observe(self, arrival_t_s: float, obs: PadObservation | None) -> None:
        """A processed frame: ``obs`` (None when no pad was found) reaches the estimator at ``arrival_t_s``."""
        with self._lock:
            self.frames += 1
            if obs is not None:
                self.detections += 1
                self._pending.append((arrival_t_s, obs))

    def predict(self, t: float, vel_ned_m_s, q_ned_frd) -> None:
        """A new vehicle state of the flight computer: the estimator's prediction and the wind estimate.

        ``vel_ned_m_s`` (NED m/s) and ``q_ned_frd`` (w, x, y, z): arrays or tuples of floats."""
        self.estimator.predict(t, vel_ned_m_s, q_ned_frd)
        self.wind.update(t, vel_ned_m_s, q_ned_frd)

    def control(self, t: float, vel_ned_m_s, rate_norm_rad_s: float | None, fdi_detected: bool,
                fdi_handled: bool, omega_frd_rad_s=None) -> None:
        """Apply the observations due by ``t``, then (when active) one controller step sent to the link.

        The body-rate magnitude (rad/s) is ``rate_norm_rad_s``, or (None) that of ``omega_frd_rad_s`` (FRD, rad/s),
        computed only if the controller's step needs it."""
        pending = self._pending
        if pending and pending[0][0] <= t + 1e-9:
            with self._lock:
                due = []
                while pending and pending[0][0] <= t + 1e-9:
                    due.append(pending.popleft()[1])
            est, cam = self.estimator, self.camera
            for obs in due:
                if est.update(obs.t_s, obs.t_cam_pad_m, cam.R_b_c, cam.t_b_c_m):
                    self.last_obs_t = obs.t_s
                    self.last_inner = any(i in self._inner_ids for i in obs.marker_ids)
        rel = self.estimator.position_ned_m  # a copy already: the sample keeps it, nothing below writes into it
        self.samples.append((t, rel))
        if not self.active or self.done:
            return
        (fn, fe), (mn, me) = self.wind._fast, self.wind._mean  # the gust and the steady part, as wind.gust/.mean
        vel = tuple(vel_ned_m_s.tolist()) if type(vel_ned_m_s) is np.ndarray else vel_ned_m_s
        x = _In(t, None if rel is None else tuple(rel.tolist()),
                math.inf if self.last_obs_t is None else t - self.last_obs_t, vel, self.last_inner, fdi_detected,
                fdi_handled, rate_norm_rad_s, (fn - mn, fe - me), float(np.hypot(mn, me)), omega_frd_rad_s)
        out = self.controller._step(x)
        self.last_phase = out.phase
        if out.disarm:
            self.link.disarm(after_landing=True)
            self.done = True
        elif out.plain_land:
            self.link.land()
            self.done = True
        elif out.vel_ned_m_s is not None:
            v0, v1, v2 = out.vel_ned_m_s.tolist()
            self.last_setpoint_ned_m_s = np.array(bounded_f(v0, v1, v2, *self.fc_limits))
            self.link.set_velocity(self.last_setpoint_ned_m_s)
        if self.bus is not None and self.bus.wanted("landing/status"):
            err = None if rel is None else float(math.hypot(rel[0], rel[1]))
            self.bus.publish("landing/status", LandingStatus(t, out.phase, None if rel is None else tuple(
                (-rel).tolist()), err, self.controller.record.retries))

    def start(self, t: float) -> None:
        """The landing controller takes over."""
        self.active = True
        self.started_t = t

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
