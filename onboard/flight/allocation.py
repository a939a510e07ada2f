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

from onboard.flight.geometry import same_float
from onboard.flight.jit import kernel, nan_scratch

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


# The scratch array of :func:`allocate_kernel_work` (:func:`new_alloc_work`), for ``nr`` wrench rows and ``n``
# rotors: the weighted matrix ``W A`` (nr x n, also the key of the cached factorisations), ``W w``, the residual
# (nr), the solution (n), the bound states (n: 0 free, -1 at 0, +1 at the maximum), the free rotors (n), the
# right-hand side of a solve (nr + n), then two factorisation slots (:func:`_qr_factor`): one for all rotors
# free (the start, and every step that saturates nothing), one for the last other set of free rotors.


@njit(cache=True)
def _offsets(nr: int, n: int) -> tuple:
    """Offsets of the parts of the scratch array: WA, Ww, rhs, sol, state, free, y, slot 0, slot 1, end."""
    o_wa = 0
    o_ww = o_wa + nr * n
    o_rhs = o_ww + nr
    o_sol = o_rhs + nr
    o_state = o_sol + n
    o_free = o_state + n
    o_y = o_free + n
    o_s0 = o_y + nr + n
    slot = 1 + n + 2 * n + 2 * (nr + n) * n + nr + n
    return o_wa, o_ww, o_rhs, o_sol, o_state, o_free, o_y, o_s0, o_s0 + slot, o_s0 + 2 * slot


@njit(cache=True)
def alloc_work_size(nr: int, n: int) -> int:
    """Length of the scratch array of :func:`allocate_kernel_work` for a ``nr`` x ``n`` matrix."""
    return _offsets(nr, n)[-1]


@njit(cache=True)
def new_alloc_work(nr: int, n: int) -> np.ndarray:
    """A scratch array for :func:`allocate_kernel_work`, its caches empty."""
    return nan_scratch(_offsets(nr, n)[-1])


@kernel
def _qr_factor(WA: np.ndarray, nr: int, n: int, free: np.ndarray, m: int, sqrt_eps: float, slot: np.ndarray) -> None:
    """Householder QR of the stacked system ``[WA_F; sqrt(eps) I]`` into ``slot`` (``WA``: nr x n, row by row).

    QR of ``[WA_F; sqrt(eps) I]`` rather than normal equations: the problem is
    ill-conditioned along the allocation's null space (only ``eps`` holds it there)
    and the normal equations would lose the smallest-thrust choice to rounding.

    ``slot``: the key (``m``, then the ``m`` free columns of ``free``), per column whether its reflection is
    skipped and its factor ``2 / |v|^2``, the triangular factor ``M`` ((nr + n) x n) and the reflections ``v``
    (n x (nr + n)), each row by row, then the last right-hand side solved with it (nr, NaN: none) and its
    solution (n). A right-hand side is solved with it by :func:`_qr_solve`; the two do, in the same order, the
    arithmetic of one QR least-squares solve.
    """
    rows = nr + m
    rmax = nr + n
    slot[0] = m
    for k in range(m):
        slot[1 + k] = free[k]
    o_skip = 1 + n
    o_fac = 1 + 2 * n
    o_m = 1 + 3 * n  # M[i, k] at o_m + i * n + k
    o_v = o_m + rmax * n  # v of column k, entry i, at o_v + k * rmax + i
    for i in range(rows):
        for k in range(m):
            slot[o_m + i * n + k] = 0.0
    for i in range(nr):
        for k in range(m):
            slot[o_m + i * n + k] = WA[i * n + int(free[k])]
    for k in range(m):
        slot[o_m + (nr + k) * n + k] = sqrt_eps
    slot[o_v + n * rmax] = np.nan  # no right-hand side solved yet
    for k in range(m):
        slot[o_skip + k] = 1.0
        norm = 0.0
        for i in range(k, rows):
            x = slot[o_m + i * n + k]
            norm += x * x
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if slot[o_m + k * n + k] >= 0.0 else norm
        v = o_v + k * rmax
        vnorm2 = 0.0
        for i in range(k, rows):
            slot[v + i] = slot[o_m + i * n + k]
        slot[v + k] -= alpha
        for i in range(k, rows):
            vnorm2 += slot[v + i] * slot[v + i]
        if vnorm2 == 0.0:
            continue
        slot[o_skip + k] = 0.0
        c = 2.0 / vnorm2
        slot[o_fac + k] = c
        for j in range(k, m):
            s = 0.0
            for i in range(k, rows):
                s += slot[v + i] * slot[o_m + i * n + j]
            s *= c
            for i in range(k, rows):
                slot[o_m + i * n + j] -= s * slot[v + i]


@kernel
def _qr_solve(slot: np.ndarray, nr: int, n: int, r: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """Least squares ``min |WA[:, free] x - r|^2 + eps |x|^2`` with the factorisation in ``slot`` (:func:`_qr_factor`):
    ``out[:m]`` the free columns' values; ``y`` is scratch (nr + n)."""
    m = int(slot[0])
    rows = nr + m
    rmax = nr + n
    o_skip = 1 + n
    o_fac = 1 + 2 * n
    o_m = 1 + 3 * n
    o_v = o_m + rmax * n
    o_r = o_v + n * rmax  # the last right-hand side, then its solution
    same = True
    for i in range(nr):
        if not same_float(slot[o_r + i], r[i]):
            same = False
            break
    if same:  # solved already: the same numbers again
        for k in range(m):
            out[k] = slot[o_r + nr + k]
        return
    for i in range(rows):
        y[i] = r[i] if i < nr else 0.0
    for k in range(m):
        if slot[o_skip + k] != 0.0:
            continue
        v = o_v + k * rmax
        s = 0.0
        for i in range(k, rows):
            s += slot[v + i] * y[i]
        s *= slot[o_fac + k]
        for i in range(k, rows):
            y[i] -= s * slot[v + i]
    for k in range(m - 1, -1, -1):
        s = y[k]
        for j in range(k + 1, m):
            s -= slot[o_m + k * n + j] * out[j]
        out[k] = s / slot[o_m + k * n + k]
    for i in range(nr):
        slot[o_r + i] = r[i]
    for k in range(m):
        slot[o_r + nr + k] = out[k]


@kernel
def _lstsq_cached(WA: np.ndarray, nr: int, n: int, r: np.ndarray, free: np.ndarray, m: int, sqrt_eps: float,
                  work: np.ndarray, out: np.ndarray) -> None:
    """:func:`_qr_factor` then :func:`_qr_solve`, the factorisation taken from a slot of ``work`` when it holds
    the one of these free columns (all: slot 0, others: slot 1) for this ``WA`` (the caller clears both slots
    when ``WA`` changes)."""
    o = _offsets(nr, n)
    slot = work[o[7]:o[8]] if m == n else work[o[8]:o[9]]
    hit = slot[0] == m
    if hit:
        for k in range(m):
            if slot[1 + k] != free[k]:
                hit = False
                break
    if not hit:
        _qr_factor(WA, nr, n, free, m, sqrt_eps, slot)
    _qr_solve(slot, nr, n, r, work[o[6]:o[7]], out)


@njit(cache=True, fastmath=False)
def allocate_kernel(A: np.ndarray, w: np.ndarray, weights: np.ndarray, f_max: np.ndarray,
                    f: np.ndarray) -> int:
    """Box-constrained weighted least squares for ``A f = w``; writes ``f``, returns iterations used.

    ``A`` is 4 x n, ``weights`` 4, ``f_max`` n (0 for a rotor that must stay off).
    """
    return allocate_kernel_work(A, w, weights, f_max, f, new_alloc_work(A.shape[0], A.shape[1]))


@kernel
def allocate_kernel_work(A: np.ndarray, w: np.ndarray, weights: np.ndarray, f_max: np.ndarray,
                         f: np.ndarray, work: np.ndarray) -> int:
    """:func:`allocate_kernel` with its scratch in ``work`` (:func:`new_alloc_work`). Kept from call to call, it
    also keeps the QR factorisations of the last matrices and free sets, which depend only on ``weights`` and
    ``A`` (checked on every call): the same numbers as factorising each time, without the work."""
    nr, n = A.shape
    o = _offsets(nr, n)
    WA = work[o[0]:o[1]]  # W A, row by row
    Ww = work[o[1]:o[2]]
    rhs = work[o[2]:o[3]]
    sol = work[o[3]:o[4]]
    state = work[o[4]:o[5]]  # 0 free, -1 at the lower bound (0), +1 at the upper bound
    free = work[o[5]:o[6]]
    changed = False
    for r in range(nr):
        for i in range(n):
            x = weights[r] * A[r, i]
            if not same_float(WA[r * n + i], x):
                changed = True
            WA[r * n + i] = x
        Ww[r] = weights[r] * w[r]
    if changed:  # another matrix: the factorisations kept are for the old one
        work[o[7]] = -1.0
        work[o[8]] = -1.0
    sqrt_eps = np.sqrt(_EPS)
    for i in range(n):
        state[i] = 0.0
        free[i] = i
    # start from the unconstrained optimum, clipped
    _lstsq_cached(WA, nr, n, Ww, free, n, sqrt_eps, work, sol)
    for i in range(n):
        if f_max[i] <= 0.0 or sol[i] <= 0.0:
            f[i] = 0.0
            state[i] = -1.0
        elif sol[i] >= f_max[i]:
            f[i] = f_max[i]
            state[i] = 1.0
        else:
            f[i] = sol[i]
    it = 0
    while it < _MAX_ITER:
        it += 1
        m = 0
        for i in range(n):
            if state[i] == 0.0:
                free[m] = i
                m += 1
        if m > 0:
            # the free thrusts minimise with the others held at their bounds
            for r in range(nr):
                s = Ww[r]
                for j in range(n):
                    if state[j] != 0.0:
                        s -= WA[r * n + j] * f[j]
                rhs[r] = s
            _lstsq_cached(WA, nr, n, rhs, free, m, sqrt_eps, work, sol)
            # largest step toward that optimum that keeps every bound
            alpha = 1.0
            block = -1
            for k in range(m):
                i = int(free[k])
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
                i = int(free[k])
                f[i] += alpha * (sol[k] - f[i])
            if block >= 0:
                if f[block] <= 0.5 * f_max[block]:
                    f[block] = 0.0
                    state[block] = -1.0
                else:
                    f[block] = f_max[block]
                    state[block] = 1.0
                continue
        # optimal on this face: release the bound whose multiplier has the wrong sign, if any
        for r in range(nr):
            s = -Ww[r]
            for j in range(n):
                s += WA[r * n + j] * f[j]
            rhs[r] = s  # weighted residual
        worst = 1e-13
        release = -1
        for i in range(n):
            if state[i] == 0.0 or f_max[i] <= 0.0:
                continue
            grad = _EPS * f[i]
            for r in range(nr):
                grad += WA[r * n + i] * rhs[r]
            # at the lower bound the gradient must be >= 0, at the upper bound <= 0
            viol = -grad if state[i] == -1.0 else grad
            if viol > worst:
                worst = viol
                release = i
        if release < 0:
            break
        state[release] = 0.0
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
