"""The horizontal disturbance on the vehicle (wind), estimated from what the flight computer reports (pure, no I/O).

The rotors' thrust acceleration follows from the attitude: with the vertical in balance it is
``-R(q) e_z g / R_zz`` (NED, m/s^2), whose horizontal part is what the tilt pushes the vehicle
with. Whatever else accelerates it horizontally is the disturbance, mostly the wind's drag:

    d = dv/dt - a_thrust,h          (NED north and east, m/s^2)

``dv/dt`` is the change of the flight computer's velocity between two telemetry samples. ``d``
is low-passed (``bandwidth_rad_s``) into :attr:`DisturbanceEstimator.fast` (the gusts) and
averaged over ``mean_time_s`` into :attr:`DisturbanceEstimator.mean` (the steady wind, which the
flight computer's velocity integrator trims out by itself). Over a hover in a steady wind the
mean is the drag per unit mass: for the simulated F550 about 0.3 m/s^2 at 3 m/s and 1.3 m/s^2
at 6 m/s (drag 0.1 N s^2/m^2, 2.8 kg). Samples closer than ``min_dt_s`` to the previous one
(a second call at the same telemetry) are ignored; after a gap longer than ``max_dt_s`` the
derivative starts over.
"""

from __future__ import annotations

import math

import numpy as np

from onboard.constants import GRAVITY_M_S2


def _thrust_accel_ne(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """:func:`thrust_accel_h` on plain floats (the same operations in the same order)."""
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    # third column of R_ned_frd (body z, "down", in NED)
    bz2 = 1.0 - s * (x * x + y * y)
    if bz2 < 0.2:  # beyond about 78 deg of tilt the balance assumption means nothing
        return 0.0, 0.0
    k = GRAVITY_M_S2 / bz2
    return -(s * (x * z + w * y)) * k, -(s * (y * z - w * x)) * k


def thrust_accel_h(q_ned_frd: np.ndarray) -> np.ndarray:
    """Horizontal (north, east) acceleration of a thrust that holds the vertical, m/s^2, at attitude ``q_ned_frd``."""
    w, x, y, z = (float(c) for c in q_ned_frd)
    return np.array(_thrust_accel_ne(w, x, y, z))


class DisturbanceEstimator:
    """Horizontal disturbance acceleration (NED north, east; m/s^2): fast (gusts) and mean (steady wind)."""

    def __init__(self, bandwidth_rad_s: float, mean_time_s: float, min_dt_s: float = 1e-3,
                 max_dt_s: float = 0.25):
        if not (bandwidth_rad_s > 0 and mean_time_s > 0):
            raise ValueError("disturbance estimator: bandwidth and averaging time must be positive")
        self.bandwidth_rad_s = float(bandwidth_rad_s)
        self.mean_time_s = float(mean_time_s)
        self.min_dt_s = float(min_dt_s)
        self.max_dt_s = float(max_dt_s)
        # the state as plain floats (north, east): the update runs at every telemetry sample, and on 2-vectors
        # float arithmetic is numpy's elementwise arithmetic, bit for bit, without its per-operation overhead
        self._fast = (0.0, 0.0)
        self._mean = (0.0, 0.0)
        self.samples = 0
        self._t: float | None = None
        self._v: tuple[float, float] | None = None

    @property
    def fast(self) -> np.ndarray:
        """The low-passed disturbance (gusts included), NED north and east, m/s^2."""
        return np.array(self._fast)

    @property
    def mean(self) -> np.ndarray:
        """The steady part of the disturbance (the wind's drag per unit mass), NED north and east, m/s^2."""
        return np.array(self._mean)

    def update(self, t_s: float, vel_ned_m_s: np.ndarray, q_ned_frd: np.ndarray) -> None:
        """One telemetry sample: time (s), the flight computer's velocity (NED, m/s) and attitude."""
        vn, ve = float(vel_ned_m_s[0]), float(vel_ned_m_s[1])
        w, x, y, z = (float(c) for c in q_ned_frd)
        if not (math.isfinite(t_s) and math.isfinite(vn) and math.isfinite(ve) and math.isfinite(w)
                and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return
        if self._t is not None:
            dt = t_s - self._t
            if dt < self.min_dt_s:
                return
            if dt <= self.max_dt_s:
                an, ae = _thrust_accel_ne(w, x, y, z)
                raw_n = (vn - self._v[0]) / dt - an
                raw_e = (ve - self._v[1]) / dt - ae
                a = dt * self.bandwidth_rad_s / (1.0 + dt * self.bandwidth_rad_s)
                fn, fe = self._fast
                fn, fe = fn + a * (raw_n - fn), fe + a * (raw_e - fe)
                self._fast = (fn, fe)
                b = min(1.0, dt / self.mean_time_s)
                mn, me = self._mean
                self._mean = (mn + b * (fn - mn), me + b * (fe - me))
                self.samples += 1
        self._t, self._v = float(t_s), (vn, ve)

    @property
    def gust(self) -> np.ndarray:
        """The part of the disturbance the flight computer's integrator has not trimmed yet (m/s^2)."""
        (fn, fe), (mn, me) = self._fast, self._mean
        return np.array([fn - mn, fe - me])
