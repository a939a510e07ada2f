"""Control allocation: rotor thrusts for a wrench, within the rotors' limits (pure functions).

Solves ``A f = w`` for ``w = [tau_x, tau_y, tau_z, f_z]`` (CONVENTIONS.md) with
``0 <= f <= f_max``. When the wrench is attainable the answer is exact. When it is
not, the allocation minimises a weighted error in which yaw counts far less than
roll, pitch and thrust, so that yaw is given up first. The rows are first
normalised by their norm in ``A`` so that the weights compare like with like.

The problem is a strictly convex quadratic programme on a box,
``min |W (A f - w)|^2 + eps |f|^2``, solved exactly by a primal active-set method
(a few iterations for six rotors), each step a small QR least-squares solve. The
tiny ``eps`` picks the smallest thrusts among equal solutions; its effect on an
attainable wrench is below 1e-7 (measured, ``tests/test_geometry_allocation.py``).

The kernel is compiled with numba because the flight-controller model calls it at
the control rate inside the simulator's inner loop; :func:`allocate` is the
typed front door for everything else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: weights of the rows [tau_x, tau_y, tau_z, f_z] after normalisation: yaw is given up first
PRIORITY = np.array([1.0, 1.0, 0.001, 1.0])
_EPS = 1e-18
_MAX_ITER = 40
#: a rotor within this fraction of a bound counts as saturated there
_SAT_TOL = 1e-7


@dataclass(frozen=True)
class Allocation:
    """Thrusts (N, rotors in order 1..n), the part of the wrench not produced, and saturation."""

    thrust_n: np.ndarray
    unallocated_wrench: np.ndarray  # w - A f, rows as the wrench
    saturated: np.ndarray  # bool per rotor: at zero or at its maximum (failed rotors are not counted)


def row_weights(A: np.ndarray, priority: np.ndarray = PRIORITY) -> np.ndarray:
    """Weights ``priority / |row of A|``; a zero row gets weight 0."""
    norms = np.linalg.norm(A, axis=1)
    return np.where(norms > 0.0, priority / np.where(norms > 0.0, norms, 1.0), 0.0)


@njit(cache=True, fastmath=False)
def _lstsq_free(WA: np.ndarray, r: np.ndarray, free: np.ndarray, m: int, sqrt_eps: float,
                out: np.ndarray) -> None:
    """Least squares ``min |WA[:, free] x - r|^2 + eps |x|^2`` by Householder QR of the stacked system.

    QR of ``[WA_F; sqrt(eps) I]`` rather than normal equations: the problem is
    ill-conditioned along the allocation's null space (only ``eps`` holds it there)
    and the normal equations would lose the smallest-thrust choice to rounding.
    """
    rows = WA.shape[0] + m
    M = np.zeros((rows, m))
    y = np.zeros(rows)
    for i in range(WA.shape[0]):
        for k in range(m):
            M[i, k] = WA[i, free[k]]
        y[i] = r[i]
    for k in range(m):
        M[WA.shape[0] + k, k] = sqrt_eps
    v = np.empty(rows)
    for k in range(m):
        norm = 0.0
        for i in range(k, rows):
            norm += M[i, k] * M[i, k]
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if M[k, k] >= 0.0 else norm
        vnorm2 = 0.0
        for i in range(k, rows):
            v[i] = M[i, k]
        v[k] -= alpha
        for i in range(k, rows):
            vnorm2 += v[i] * v[i]
        if vnorm2 == 0.0:
            continue
        for j in range(k, m):
            s = 0.0
            for i in range(k, rows):
                s += v[i] * M[i, j]
            s *= 2.0 / vnorm2
            for i in range(k, rows):
                M[i, j] -= s * v[i]
        s = 0.0
        for i in range(k, rows):
            s += v[i] * y[i]
        s *= 2.0 / vnorm2
        for i in range(k, rows):
            y[i] -= s * v[i]
    for k in range(m - 1, -1, -1):
        s = y[k]
        for j in range(k + 1, m):
            s -= M[k, j] * out[j]
        out[k] = s / M[k, k]


@njit(cache=True, fastmath=False)
def allocate_kernel(A: np.ndarray, w: np.ndarray, weights: np.ndarray, f_max: np.ndarray,
                    f: np.ndarray) -> int:
    """Box-constrained weighted least squares for ``A f = w``; writes ``f``, returns iterations used.

    ``A`` is 4 x n, ``weights`` 4, ``f_max`` n (0 for a rotor that must stay off).
    """
    nr, n = A.shape
    WA = np.empty((nr, n))
    Ww = np.empty(nr)
    for r in range(nr):
        for i in range(n):
            WA[r, i] = weights[r] * A[r, i]
        Ww[r] = weights[r] * w[r]
    sqrt_eps = np.sqrt(_EPS)
    # state: 0 free, -1 at the lower bound (0), +1 at the upper bound
    state = np.zeros(n, dtype=np.int64)
    free = np.empty(n, dtype=np.int64)
    rhs = np.empty(nr)
    sol = np.empty(n)
    # start from the unconstrained optimum, clipped
    _lstsq_free(WA, Ww, np.arange(n), n, sqrt_eps, sol)
    for i in range(n):
        if f_max[i] <= 0.0 or sol[i] <= 0.0:
            f[i] = 0.0
            state[i] = -1
        elif sol[i] >= f_max[i]:
            f[i] = f_max[i]
            state[i] = 1
        else:
            f[i] = sol[i]
    it = 0
    while it < _MAX_ITER:
        it += 1
        m = 0
        for i in range(n):
            if state[i] == 0:
                free[m] = i
                m += 1
        if m > 0:
            # the free thrusts minimise with the others held at their bounds
            for r in range(nr):
                s = Ww[r]
                for j in range(n):
                    if state[j] != 0:
                        s -= WA[r, j] * f[j]
                rhs[r] = s
            _lstsq_free(WA, rhs, free, m, sqrt_eps, sol)
            # largest step toward that optimum that keeps every bound
            alpha = 1.0
            block = -1
            for k in range(m):
                i = free[k]
                step = sol[k] - f[i]
                if step < 0.0 and sol[k] < 0.0:
                    a = -f[i] / step
                    if a < alpha:
                        alpha = a
                        block = i
                elif step > 0.0 and sol[k] > f_max[i]:
                    a = (f_max[i] - f[i]) / step
                    if a < alpha:
                        alpha = a
                        block = i
            for k in range(m):
                i = free[k]
                f[i] += alpha * (sol[k] - f[i])
            if block >= 0:
                if f[block] <= 0.5 * f_max[block]:
                    f[block] = 0.0
                    state[block] = -1
                else:
                    f[block] = f_max[block]
                    state[block] = 1
                continue
        # optimal on this face: release the bound whose multiplier has the wrong sign, if any
        for r in range(nr):
            s = -Ww[r]
            for j in range(n):
                s += WA[r, j] * f[j]
            rhs[r] = s  # weighted residual
        worst = 1e-13
        release = -1
        for i in range(n):
            if state[i] == 0 or f_max[i] <= 0.0:
                continue
            grad = _EPS * f[i]
            for r in range(nr):
                grad += WA[r, i] * rhs[r]
            # at the lower bound the gradient must be >= 0, at the upper bound <= 0
            viol = -grad if state[i] == -1 else grad
            if viol > worst:
                worst = viol
                release = i
        if release < 0:
            break
        state[release] = 0
    for i in range(n):
        if f[i] < 0.0:
            f[i] = 0.0
        elif f[i] > f_max[i]:
            f[i] = f_max[i]
    return it


def allocate(A: np.ndarray, wrench: np.ndarray, f_max: float | np.ndarray,
             priority: np.ndarray = PRIORITY) -> Allocation:
    """Rotor thrusts for ``wrench = [tau_x, tau_y, tau_z (N m), f_z (N)]`` within ``0 <= f <= f_max``.

    ``A`` is the 4 x n matrix of :func:`onboard.flight.geometry.effectiveness` (a failed
    rotor's column zero: that rotor is held at zero thrust). ``f_max`` is one limit
    for all rotors or one per rotor, in N.
    """
    A = np.ascontiguousarray(A, dtype=float)
    w = np.ascontiguousarray(wrench, dtype=float).reshape(-1)
    if A.ndim != 2 or A.shape[0] != 4 or w.shape != (4,):
        raise ValueError(f"allocate needs a 4 x n matrix and a 4-vector, got {A.shape} and {w.shape}")
    n = A.shape[1]
    limits = np.broadcast_to(np.asarray(f_max, dtype=float), (n,)).copy()
    if np.any(limits < 0.0) or not np.all(np.isfinite(limits)) or not np.all(np.isfinite(w)):
        raise ValueError("thrust limits must be finite and >= 0 and the wrench finite")
    dead = ~np.any(A != 0.0, axis=0)
    limits[dead] = 0.0
    weights = row_weights(A, priority)
    f = np.zeros(n)
    allocate_kernel(A, w, weights, limits, f)
    tol = _SAT_TOL * np.maximum(limits, 1.0)
    saturated = ~dead & ((f <= tol) | (f >= limits - tol))
    return Allocation(thrust_n=f, unallocated_wrench=w - A @ f, saturated=saturated)
