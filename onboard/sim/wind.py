"""Wind: a steady mean plus gusts (first-order Gauss-Markov per axis), seeded (NED, m/s)."""

from __future__ import annotations

import math

import numpy as np

from onboard.params import ParamSet

#: normals drawn at a time (steps of gusts)
_BLOCK = 256


class WindModel:
    """Wind velocity in NED (m/s) sampled at a fixed interval ``dt_s``.

    The mean blows *from* ``from_deg`` (clockwise from north, meteorological
    convention). Gusts have a standard deviation of ``gust_intensity`` times the
    mean speed horizontally and half that vertically, and correlation time
    ``gust_time_constant_s``; their first sample is drawn from the stationary law.
    """

    def __init__(self, speed_m_s: float, from_deg: float, gust_intensity: float, gust_time_constant_s: float,
                 dt_s: float, rng: np.random.Generator):
        if speed_m_s < 0.0:
            raise ValueError(f"wind speed must be >= 0 m/s, got {speed_m_s}")
        a = math.radians(from_deg)
        self.mean_ned_m_s = np.array([-speed_m_s * math.cos(a), -speed_m_s * math.sin(a), 0.0])
        self.sigma_m_s = gust_intensity * speed_m_s * np.array([1.0, 1.0, 0.5])
        self.phi = math.exp(-dt_s / gust_time_constant_s)
        self.rng = rng
        # each step in floats, with the same operations in the same order as on the arrays above;
        # the normals are drawn a block at a time (the same stream as three per step)
        self._drive_sigma = (math.sqrt(1.0 - self.phi * self.phi) * self.sigma_m_s).tolist()
        self._mean = self.mean_ned_m_s.tolist()
        self._gust = (self.sigma_m_s * rng.standard_normal(3)).tolist()
        self._normals: list[list[float]] = []
        self._next = 0

    @classmethod
    def from_params(cls, sim: ParamSet, dt_s: float, rng: np.random.Generator,
                    speed_m_s: float | None = None) -> "WindModel":
        speed = sim["wind_speed_m_s"] if speed_m_s is None else speed_m_s
        return cls(speed, sim["wind_from_deg"], sim["gust_intensity"], sim["gust_time_constant_s"], dt_s, rng)

    def step(self) -> np.ndarray:
        """Advance one interval; returns the wind velocity (NED, m/s)."""
        return np.array(self._step())

    def step_into(self, out: np.ndarray) -> None:
        """:meth:`step`, the wind velocity (NED, m/s) written into ``out`` (3,): the lockstep world's, every tick."""
        out[0], out[1], out[2] = self._step()

    def _step(self) -> tuple[float, float, float]:
        if self._next == len(self._normals):
            self._normals = self.rng.standard_normal((_BLOCK, 3)).tolist()
            self._next = 0
        nx, ny, nz = self._normals[self._next]
        self._next += 1
        phi = self.phi
        gx, gy, gz = self._gust
        dx, dy, dz = self._drive_sigma
        self._gust = g = [phi * gx + dx * nx, phi * gy + dy * ny, phi * gz + dz * nz]
        mx, my, mz = self._mean
        return mx + g[0], my + g[1], mz + g[2]

    @property
    def gust_ned_m_s(self) -> np.ndarray:
        """The gust now (NED, m/s): the wind less its mean."""
        return np.array(self._gust)
