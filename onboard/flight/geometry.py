"""Rotor geometry and effectiveness matrices (pure functions).

Frames, the rotor numbering, spin signs, tilt direction and the wrench row order
are defined in CONVENTIONS.md; this module is their one implementation.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
from numba import njit

from onboard.constants import N_ROTORS
from onboard.flight.jit import kernel
from onboard.params import ParamError, ParamSet

#: rows of the full effectiveness matrix
FULL_ROWS = ("tau_x", "tau_y", "tau_z", "f_x", "f_y", "f_z")
#: rows of the allocation matrix A (the paper's order)
WRENCH_ROWS = ("tau_x", "tau_y", "tau_z", "f_z")
_A_ROWS = [0, 1, 2, 5]


def rotor_index(number: int, n: int = N_ROTORS) -> int:
    """Array index (0..n-1) of the rotor users call ``number`` (1..n; the hexarotor's 1..6 by default)."""
    if isinstance(number, bool) or not isinstance(number, (int, np.integer)) or not 1 <= number <= n:
        raise ValueError(f"rotor number must be an integer 1..{n}, got {number!r}")
    return int(number) - 1


def rotor_number(index: int, n: int = N_ROTORS) -> int:
    """Rotor number (1..n) shown to users for array index ``index`` (0..n-1; the hexarotor's by default)."""
    if not 0 <= index < n:
        raise ValueError(f"rotor index must be 0..{n - 1}, got {index!r}")
    return int(index) + 1


@dataclass(frozen=True)
class RotorGeometry:
    """Where the rotors are and how they spin (body FRD, metres)."""

    azimuth_rad: np.ndarray  # (n,)
    arm_length_m: float
    spin: np.ndarray  # (n,) +1 / -1
    yaw_moment_coeff_m: float
    max_thrust_n: float

    def __post_init__(self) -> None:
        az = np.asarray(self.azimuth_rad, dtype=float)
        spin = np.asarray(self.spin, dtype=float)
        if az.ndim != 1 or az.shape != spin.shape:
            raise ValueError("azimuth_rad and spin must be 1-D arrays of the same length")
        if not np.all(np.abs(spin) == 1.0):
            raise ValueError(f"spin signs must be +1 or -1, got {spin.tolist()}")
        object.__setattr__(self, "azimuth_rad", az)
        object.__setattr__(self, "spin", spin)

    @property
    def n(self) -> int:
        return len(self.azimuth_rad)

    @property
    def positions_frd_m(self) -> np.ndarray:
        """(n, 3) rotor hub positions in the rotor plane (z = 0 in the allocation model)."""
        d = self.arm_length_m
        return np.stack([d * np.cos(self.azimuth_rad), d * np.sin(self.azimuth_rad),
                         np.zeros(self.n)], axis=1)

    @classmethod
    def from_airframe(cls, airframe: ParamSet) -> "RotorGeometry":
        spin = np.array(airframe["rotor_spin"], dtype=float)
        if not np.all(np.abs(spin) == 1.0):
            raise ParamError(f"{airframe.path}: 'rotor_spin' entries must be +1 or -1, got "
                             f"{list(airframe['rotor_spin'])}")
        return cls(np.radians(airframe["rotor_azimuth_deg"]), airframe["arm_length_m"], spin,
                   airframe["yaw_moment_coeff_m"], airframe["max_thrust_n"])


def rotor_axes(geometry: RotorGeometry, tilt_rad: np.ndarray | None = None) -> np.ndarray:
    """(n, 3) unit thrust directions in FRD for the given tilts (radians, about each arm).

    Untilted axes point up, ``(0, 0, -1)``; a positive tilt turns the axis toward the
    tangential direction ``(-sin psi, cos psi, 0)`` (right-hand rule about the arm).
    """
    tilt = np.zeros(geometry.n) if tilt_rad is None else np.asarray(tilt_rad, dtype=float)
    if tilt.shape != (geometry.n,):
        raise ValueError(f"need {geometry.n} tilt angles, got shape {tilt.shape}")
    return rotor_axes_frd(geometry.azimuth_rad, np.ascontiguousarray(tilt))


@njit(cache=True)
def rotor_axes_frd(azimuth_rad: np.ndarray, tilt_rad: np.ndarray) -> np.ndarray:
    """Compiled :func:`rotor_axes` for inner loops: (n, 3) unit thrust axes in FRD."""
    n = np.empty((azimuth_rad.shape[0], 3))
    for i in range(azimuth_rad.shape[0]):
        n[i, 0], n[i, 1], n[i, 2] = rotor_axis3(azimuth_rad[i], tilt_rad[i])
    return n


@njit(cache=True)
def rotor_axis3(azimuth_rad: float, tilt_rad: float) -> tuple:
    """One rotor's unit thrust axis (FRD) as a 3-tuple: the formula of :func:`rotor_axes_frd`."""
    s = math.sin(tilt_rad)
    return -s * math.sin(azimuth_rad), s * math.cos(azimuth_rad), -math.cos(tilt_rad)


@njit(cache=True)
def rotor_wrench_frd(thrust_n: np.ndarray, axes: np.ndarray, pos_frd_m: np.ndarray, spin: np.ndarray,
                     yaw_moment_coeff_m: float) -> tuple:
    """Body force (N) and torque (N m) of all rotors, for rotors at ``pos_frd_m`` (n, 3) along ``axes``.

    The compiled counterpart of :func:`effectiveness_full` (which puts the rotors in the
    plane of the centre of mass); the simulator and the FDI models call it in their loops.
    """
    force = np.empty(3)
    torque = np.empty(3)
    force[0], force[1], force[2], torque[0], torque[1], torque[2] = rotor_wrench6(
        thrust_n, np.ascontiguousarray(axes).reshape(-1), 0, pos_frd_m, spin, yaw_moment_coeff_m)
    return force, torque


@njit(cache=True)
def same_float(a: float, b: float) -> bool:
    """``a`` and ``b`` are the same float, the sign of zero included (NaN is never the same): the test of the
    compiled kernels' cache keys, so that a cached result is always the one computing it again would give."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


@kernel
def rotor_axes_cached(azimuth_rad: np.ndarray, tilt_rad: np.ndarray, work: np.ndarray, at: int) -> None:
    """:func:`rotor_axes_frd` kept in ``work[at:at + 5 n]``: the azimuths and tilts (2n) the axes were computed
    for, then the axes row by row (3n, read them from ``at + 2 n``). A rotor's axis is computed again only when
    its tilt or azimuth is not the one it was computed for (NaN keys: never computed), so the same numbers
    without the trigonometry of every step."""
    n = tilt_rad.shape[0]
    for i in range(n):
        if not (same_float(work[at + i], azimuth_rad[i]) and same_float(work[at + n + i], tilt_rad[i])):
            a = at + 2 * n + 3 * i
            work[a], work[a + 1], work[a + 2] = rotor_axis3(azimuth_rad[i], tilt_rad[i])
            work[at + i] = azimuth_rad[i]
            work[at + n + i] = tilt_rad[i]


@kernel
def rotor_wrench6(thrust_n: np.ndarray, axes_flat: np.ndarray, at: int, pos_frd_m: np.ndarray, spin: np.ndarray,
                  yaw_moment_coeff_m: float) -> tuple:
    """:func:`rotor_wrench_frd` as the 6-tuple ``(fx, fy, fz, tx, ty, tz)``, the axes read row by row from
    ``axes_flat[at:at + 3 n]`` (no arrays allocated)."""
    fx = fy = fz = tx = ty = tz = 0.0
    r = pos_frd_m
    for i in range(thrust_n.shape[0]):
        f = thrust_n[i]
        nx, ny, nz = axes_flat[at + 3 * i], axes_flat[at + 3 * i + 1], axes_flat[at + 3 * i + 2]
        fx += f * nx
        fy += f * ny
        fz += f * nz
        k = spin[i] * yaw_moment_coeff_m
        tx += f * (r[i, 1] * nz - r[i, 2] * ny - k * nx)
        ty += f * (r[i, 2] * nx - r[i, 0] * nz - k * ny)
        tz += f * (r[i, 0] * ny - r[i, 1] * nx - k * nz)
    return fx, fy, fz, tx, ty, tz


def effectiveness_full(geometry: RotorGeometry, tilt_rad: np.ndarray | None = None) -> np.ndarray:
    """6 x n matrix mapping rotor thrusts (N) to ``[tau_x, tau_y, tau_z, f_x, f_y, f_z]`` (body)."""
    n = rotor_axes(geometry, tilt_rad)
    r = geometry.positions_frd_m
    torque = np.cross(r, n) - (geometry.spin * geometry.yaw_moment_coeff_m)[:, None] * n
    return np.concatenate([torque.T, n.T], axis=0)


def effectiveness(geometry: RotorGeometry, tilt_rad: np.ndarray | None = None) -> np.ndarray:
    """The 4 x n allocation matrix A: thrusts to ``[tau_x, tau_y, tau_z, f_z]`` (the paper's rows)."""
    return effectiveness_full(geometry, tilt_rad)[_A_ROWS]


@dataclass(frozen=True)
class FailureState:
    """What the allocation assumes: a failed rotor and a tilted rotor (1-based), or nominal.

    ``FailureState()`` is the nominal vehicle. ``tilt_rad`` is the tilt of
    ``tilted_rotor`` about its arm (CONVENTIONS.md for the sign).
    """

    failed_rotor: int | None = None
    tilted_rotor: int | None = None
    tilt_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("failed_rotor", "tilted_rotor"):
            value = getattr(self, name)
            if value is not None:
                rotor_index(value)  # validates 1..6
        if self.tilted_rotor is None and self.tilt_rad != 0.0:
            raise ValueError("a tilt angle needs a tilted rotor")
        if self.failed_rotor is not None and self.failed_rotor == self.tilted_rotor:
            raise ValueError(f"rotor {self.failed_rotor} cannot be both failed and tilted")

    @property
    def is_nominal(self) -> bool:
        return self.failed_rotor is None

    def tilts_rad(self, n: int = N_ROTORS) -> np.ndarray:
        tilt = np.zeros(n)
        if self.tilted_rotor is not None:
            tilt[rotor_index(self.tilted_rotor)] = self.tilt_rad
        return tilt

    def alive(self, n: int = N_ROTORS) -> np.ndarray:
        """Boolean mask of the rotors this state expects to produce thrust."""
        mask = np.ones(n, dtype=bool)
        if self.failed_rotor is not None:
            mask[rotor_index(self.failed_rotor)] = False
        return mask


def failure_matrix(geometry: RotorGeometry, state: FailureState, full: bool = False) -> np.ndarray:
    """A (or the full 6 x n matrix) of a failure state: the failed column zeroed, the tilted one recomputed."""
    m = (effectiveness_full if full else effectiveness)(geometry, state.tilts_rad(geometry.n))
    m[:, ~state.alive(geometry.n)] = 0.0
    return m
