"""The reconfiguration table: which rotor tilts, and by how much, after each rotor failure.

After a total failure of rotor ``k`` the vehicle tilts one servo rotor ``j`` about its
arm by ``alpha`` and switches its allocation to ``failure_matrix(geometry,
FailureState(k, j, alpha))`` (Gaona et al., section II; Pose, Giribet & Mas 2020).
This module chooses ``j`` and ``alpha`` for every ``k`` and reads/validates the table
stored in the airframe file. Pure functions (numpy/scipy), no I/O. scipy is imported inside the
functions that need it: importing scipy.optimize costs about 2 s here, and every process that
only reads the table (the runner, the SITL, most CLI commands) would pay it at start-up.

Quality of a state: the **torque margin**. With the 4 x n matrix ``A`` of the state
(rows ``tau_x, tau_y, tau_z, f_z``, body FRD, CONVENTIONS.md), the attainable torque
set at hover thrust ``T`` is::

    Q(T) = { A_tau f : 0 <= f_i <= f_max (alive rotors), f_failed = 0, A_fz f = -T }

a convex polytope in torque space (N m): the image under ``A_tau`` of the slice of the
thrust box by the hover hyperplane. The margin is the signed Euclidean distance from
zero torque to the boundary of ``Q(T)``: the radius of the largest ball of torques
around zero that stays attainable while hovering (positive), or minus the distance
from zero torque to ``Q(T)`` when zero torque cannot be held (negative). A set with an
empty interior (flat) has margin ``<= 0``. As in the paper, only the four rows of ``A``
count: the sideways force of a tilted rotor (rows ``f_x, f_y`` of the full matrix) is
left to the attitude controller, which leans the vehicle slightly to cancel it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from onboard.constants import GRAVITY_M_S2
from onboard.flight.geometry import (
    N_ROTORS,
    FailureState,
    RotorGeometry,
    failure_matrix,
    rotor_number,
)
from onboard.params import ParamError, ParamSet

#: tilt grid points per candidate before the local refinement (odd, so 0 is on the grid)
TILT_GRID_POINTS = 41

#: two margins closer than this (N m) count as equal when choosing servos and tilts
TIE_TOLERANCE_N_M = 1e-7

_EPS_REL = 1e-12
_LP_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
#: margins smaller than this fraction of the torque set's size are rounding noise: 0
_ZERO_REL = 1e-12


def hover_thrust_n(airframe: ParamSet) -> float:
    """Total thrust (N) that holds the airframe's mass against standard gravity."""
    return float(airframe["mass_kg"]) * GRAVITY_M_S2


# --------------------------------------------------------------------------- the attainable set


def hover_thrust_vertices(matrix: np.ndarray, max_thrust_n: float, alive: np.ndarray,
                          total_thrust_n: float) -> np.ndarray:
    """Vertices (m, n) of the slice of the thrust box by the hover hyperplane, in N.

    The box is ``0 <= f_i <= max_thrust_n`` for alive rotors and ``f_i = 0`` for the
    others; the hyperplane is ``matrix[3] @ f = -total_thrust_n`` (``f_z`` is down).
    Every vertex of the slice lies on an edge of the box, so each edge is intersected
    with the hyperplane. Duplicates may occur; an empty array means the hover thrust
    cannot be produced.
    """
    n = matrix.shape[1]
    lift = -np.asarray(matrix[3], dtype=float)  # upward thrust per newton of each rotor
    idx = np.flatnonzero(alive)
    m = len(idx)
    if m == 0:
        return np.zeros((0, n))
    scale = max(total_thrust_n, max_thrust_n)
    # every corner of the box of the other m - 1 alive rotors (rows), in N
    corners = np.array(list(itertools.product((0.0, max_thrust_n), repeat=m - 1))).reshape(-1, m - 1)
    out = []
    for pos, i in enumerate(idx):
        others = np.delete(idx, pos)
        base = corners @ lift[others]
        if abs(lift[i]) * max_thrust_n <= _EPS_REL * scale:
            # edge parallel to the hyperplane: it lies in it or misses it
            on = np.abs(base - total_thrust_n) <= 1e-9 * scale
            for f_i in (0.0, max_thrust_n):
                f = np.zeros((int(on.sum()), n))
                f[:, others] = corners[on]
                f[:, i] = f_i
                out.append(f)
            continue
        f_i = (total_thrust_n - base) / lift[i]
        tol = 1e-12 * max_thrust_n
        ok = (f_i >= -tol) & (f_i <= max_thrust_n + tol)
        f = np.zeros((int(ok.sum()), n))
        f[:, others] = corners[ok]
        f[:, i] = np.clip(f_i[ok], 0.0, max_thrust_n)
        out.append(f)
    return np.concatenate(out, axis=0) if out else np.zeros((0, n))


def attainable_torques(geometry: RotorGeometry, state: FailureState,
                       total_thrust_n: float) -> np.ndarray:
    """Points (m, 3) in torque space (N m, body FRD) whose convex hull is the attainable set."""
    matrix = failure_matrix(geometry, state)
    f = hover_thrust_vertices(matrix, geometry.max_thrust_n, state.alive(geometry.n), total_thrust_n)
    return f @ matrix[:3].T


def _point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Euclidean distance from point ``p`` (3,) to each triangle of ``tri`` (t, 3, 3)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    # barycentric projection onto the plane, then clamp to edges (Ericson, Real-Time Collision Detection)
    d00 = np.einsum("ij,ij->i", ab, ab)
    d01 = np.einsum("ij,ij->i", ab, ac)
    d11 = np.einsum("ij,ij->i", ac, ac)
    d20 = np.einsum("ij,ij->i", ap, ab)
    d21 = np.einsum("ij,ij->i", ap, ac)
    denom = d00 * d11 - d01 * d01
    safe = np.where(np.abs(denom) > 0, denom, 1.0)
    v = (d11 * d20 - d01 * d21) / safe
    w = (d00 * d21 - d01 * d20) / safe
    inside = (v >= 0) & (w >= 0) & (v + w <= 1) & (np.abs(denom) > 0)
    best = np.full(len(tri), np.inf)
    if inside.any():
        q = a + v[:, None] * ab + w[:, None] * ac
        best = np.where(inside, np.linalg.norm(p - q, axis=1), best)
    for s, e in ((a, b), (b, c), (c, a)):
        se = e - s
        length2 = np.einsum("ij,ij->i", se, se)
        t = np.einsum("ij,ij->i", p - s, se) / np.where(length2 > 0, length2, 1.0)
        t = np.clip(t, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(p - (s + t[:, None] * se), axis=1))
    return best


def _distance_to_hull_lsq(points: np.ndarray) -> float:
    """Distance (same unit as ``points``) from the origin to their convex hull, any dimension.

    Solves ``min |points^T lam|`` with ``lam >= 0, sum lam = 1`` by non-negative least
    squares with the sum as a heavily weighted extra row; used only for flat sets.
    """
    from scipy.optimize import nnls
    scale = max(float(np.max(np.abs(points))), 1e-300)
    p = points / scale
    weight = 1e4
    a = np.vstack([p.T, weight * np.ones(len(p))])
    rhs = np.concatenate([np.zeros(p.shape[1]), [weight]])
    lam, _ = nnls(a, rhs)
    lam = lam / lam.sum()
    return float(np.linalg.norm(lam @ p)) * scale


def signed_margin_of_points(points: np.ndarray) -> float:
    """Signed distance (units of ``points``) from the origin to the boundary of their hull.

    Positive: radius of the largest ball about the origin inside the hull, the smallest
    ``-offset`` over the hull's facets (unit outward normals). Negative: minus the exact
    distance from the origin to the hull (nearest point on a boundary triangle). If the
    points span less than three dimensions the hull has no interior; the result is
    then minus the distance from the origin to the flat set (0 when it contains the
    origin, within 1e-9 of the points' size). Results within 1e-12 of the points' size
    of zero are returned as exactly 0 (rounding noise of a boundary through the origin).

    Either way the result equals ``min over unit u of max over the hull of u @ p``
    (the support function's minimum), which :func:`max_torque_along` can check.
    """
    from scipy.spatial import ConvexHull, QhullError
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        return -math.inf
    size = float(np.max(np.linalg.norm(points, axis=1)))
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False) if len(points) > 1 else np.zeros(1)
    spread = float(sv[0]) if len(sv) else 0.0
    full = len(points) >= 4 and len(sv) >= 3 and sv[2] > 1e-9 * max(spread, size, 1e-300)
    hull = None
    if full:
        try:
            hull = ConvexHull(points)
        except QhullError:
            hull = None
    if hull is None:
        d = _distance_to_hull_lsq(points)
        return 0.0 if d <= 1e-9 * max(size, 1e-300) else -d
    margin = float(np.min(-hull.equations[:, 3]))
    if abs(margin) <= _ZERO_REL * size:
        return 0.0
    if margin > 0.0:
        return margin
    return -float(np.min(_point_triangle_distance(np.zeros(3), points[hull.simplices])))


def torque_margin(geometry: RotorGeometry, state: FailureState, total_thrust_n: float) -> float:
    """Signed torque margin (N m) of ``state`` while producing ``total_thrust_n`` (N) upward.

    See the module docstring; ``-inf`` if the alive rotors cannot produce the thrust.
    """
    return signed_margin_of_points(attainable_torques(geometry, state, total_thrust_n))


def max_torque_along(geometry: RotorGeometry, state: FailureState, total_thrust_n: float,
                     direction: np.ndarray) -> float | None:
    """Support function: the largest ``direction @ tau`` (N m per unit of ``direction``) at hover.

    Solved as a linear program over the rotor thrusts, independent of the hull code.
    ``None`` if hovering is infeasible.
    """
    from scipy.optimize import linprog
    matrix = failure_matrix(geometry, state)
    alive = state.alive(geometry.n)
    bounds = [(0.0, geometry.max_thrust_n if a else 0.0) for a in alive]
    res = linprog(-(np.asarray(direction, float) @ matrix[:3]), A_eq=matrix[3:4],
                  b_eq=[-total_thrust_n], bounds=bounds, method="highs", options=_LP_OPTIONS)
    return float(-res.fun) if res.status == 0 else None


def yaw_authority(geometry: RotorGeometry, state: FailureState,
                  total_thrust_n: float) -> tuple[float, float] | None:
    """(min, max) yaw torque ``tau_z`` (N m, FRD: positive = nose to the right) at hover.

    With ``tau_x = tau_y = 0``: how much pure yaw the state can command either way.
    ``None`` if hovering without roll and pitch torque is impossible.
    """
    from scipy.optimize import linprog
    matrix = failure_matrix(geometry, state)
    alive = state.alive(geometry.n)
    bounds = [(0.0, geometry.max_thrust_n if a else 0.0) for a in alive]
    a_eq = np.vstack([matrix[0], matrix[1], matrix[3]])
    b_eq = [0.0, 0.0, -total_thrust_n]
    out = []
    for sign in (1.0, -1.0):
        res = linprog(sign * matrix[2], A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs",
                      options=_LP_OPTIONS)
        if res.status != 0:
            return None
        out.append(sign * float(res.fun))
    return out[0], out[1]


# --------------------------------------------------------------------------- the search


@dataclass(frozen=True)
class TiltChoice:
    """Best tilt of one servo rotor for one failure, and the torque margin it gives (N m)."""

    failed_rotor: int
    tilted_rotor: int
    tilt_rad: float
    margin_n_m: float

    @property
    def tilt_deg(self) -> float:
        return math.degrees(self.tilt_rad)


@dataclass(frozen=True)
class ReconfigEntry:
    """One row of the table: what to do after ``failed_rotor`` (1..6) stops.

    ``tilted_rotor`` is ``None`` (and the tilt 0) when no servo rotor can help this
    failure: a single servo rotor that itself failed, or one whose best tilt does not
    raise the margin. Margins in N m at hover thrust:
    ``margin_nominal_n_m`` of the vehicle without failure, ``margin_failed_untilted_n_m``
    after the failure with no tilt, ``margin_reconfigured_n_m`` after tilting.
    Yaw ranges are (min, max) pure yaw torque in N m (see :func:`yaw_authority`).
    A margin of ``-inf`` and a yaw range of ``None`` mean the state cannot hover.
    """

    failed_rotor: int
    tilted_rotor: int | None
    tilt_rad: float
    margin_nominal_n_m: float
    margin_failed_untilted_n_m: float
    margin_reconfigured_n_m: float
    yaw_range_failed_untilted_n_m: tuple[float, float] | None
    yaw_range_reconfigured_n_m: tuple[float, float] | None

    @property
    def tilt_deg(self) -> float:
        return math.degrees(self.tilt_rad)

    @property
    def state(self) -> FailureState:
        return FailureState(self.failed_rotor, self.tilted_rotor,
                            self.tilt_rad if self.tilted_rotor is not None else 0.0)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields; a margin of ``-inf`` (hover impossible) becomes ``None``."""
        return {
            "failed_rotor": self.failed_rotor,
            "tilted_rotor": self.tilted_rotor,
            "tilt_rad": self.tilt_rad,
            "tilt_deg": self.tilt_deg,
            "margin_nominal_n_m": _finite_or_none(self.margin_nominal_n_m),
            "margin_failed_untilted_n_m": _finite_or_none(self.margin_failed_untilted_n_m),
            "margin_reconfigured_n_m": _finite_or_none(self.margin_reconfigured_n_m),
            "yaw_range_failed_untilted_n_m": _list_or_none(self.yaw_range_failed_untilted_n_m),
            "yaw_range_reconfigured_n_m": _list_or_none(self.yaw_range_reconfigured_n_m),
        }


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _list_or_none(pair: tuple[float, float] | None) -> list[float] | None:
    return None if pair is None else [float(pair[0]), float(pair[1])]


@dataclass(frozen=True)
class ReconfigTable:
    """The chosen servo rotors and one :class:`ReconfigEntry` per failed rotor 1..6.

    ``total_thrust_n`` (N) is the hover thrust the margins were computed at;
    ``candidates`` holds the best tilt of every servo-capable rotor for every failure.
    """

    servo_rotors: tuple[int, ...]
    total_thrust_n: float
    tilt_max_rad: float
    entries: tuple[ReconfigEntry, ...]
    candidates: tuple[TiltChoice, ...]

    @property
    def worst_margin_n_m(self) -> float:
        """The smallest reconfigured margin over all failures (N m)."""
        return min(e.margin_reconfigured_n_m for e in self.entries)

    def entry(self, failed_rotor: int) -> ReconfigEntry:
        for e in self.entries:
            if e.failed_rotor == failed_rotor:
                return e
        raise KeyError(f"no entry for failed rotor {failed_rotor}")

    def states(self) -> dict[int, FailureState]:
        """Failure state per failed rotor (1-based), as :func:`table_from_airframe` returns."""
        return {e.failed_rotor: e.state for e in self.entries}


def best_tilt(geometry: RotorGeometry, failed_rotor: int, tilted_rotor: int, total_thrust_n: float,
              tilt_max_rad: float, grid_points: int = TILT_GRID_POINTS) -> TiltChoice:
    """The tilt (rad) of ``tilted_rotor`` in ``[-tilt_max_rad, tilt_max_rad]`` maximising the margin.

    A uniform grid (always containing 0), then a bounded scalar refinement between the
    neighbours of the best grid point. The margin often saturates (a plateau, where the
    bound in the other yaw direction takes over); then the smallest ``|tilt|`` that
    reaches the maximum (within ``TIE_TOLERANCE_N_M``) is returned, located by
    bisection: least servo travel, least side force and lift lost. On a tie in
    ``|tilt|`` the positive tilt wins.
    """

    from scipy.optimize import minimize_scalar

    def margin(alpha: float) -> float:
        return torque_margin(geometry, FailureState(failed_rotor, tilted_rotor, float(alpha)),
                             total_thrust_n)

    if tilt_max_rad <= 0.0:
        return TiltChoice(failed_rotor, tilted_rotor, 0.0, margin(0.0))
    grid_points = max(3, grid_points | 1)
    grid = np.linspace(-tilt_max_rad, tilt_max_rad, grid_points)
    grid[grid_points // 2] = 0.0
    values = np.array([margin(a) for a in grid])
    if not np.isfinite(values).any():
        return TiltChoice(failed_rotor, tilted_rotor, 0.0, -math.inf)  # cannot hover at any tilt
    i = int(np.argmax(values))
    best_alpha, best_value = float(grid[i]), float(values[i])
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid_points - 1)]
    floor = float(np.min(values[np.isfinite(values)])) - 1.0  # stands in for -inf in the optimiser
    res = minimize_scalar(lambda a: -max(margin(a), floor), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-7})
    if res.success:
        refined = margin(float(res.x))
        if refined > best_value:
            best_alpha, best_value = float(res.x), refined

    def good(alpha: float) -> bool:
        return margin(alpha) >= best_value - TIE_TOLERANCE_N_M

    order = sorted(range(grid_points), key=lambda g: (abs(grid[g]), -grid[g]))
    first = next((g for g in order if values[g] >= best_value - TIE_TOLERANCE_N_M), None)
    if first is not None and abs(grid[first]) <= abs(best_alpha):
        # the optimum is already reached at this grid tilt; its neighbour toward 0 is
        # not good (it comes earlier in ``order``), so the onset lies in between
        a_good = float(grid[first])
        if a_good != 0.0:
            a_bad = float(grid[first + (1 if a_good < 0 else -1)])
            while abs(a_good - a_bad) > 1e-7:
                mid = 0.5 * (a_bad + a_good)
                if good(mid):
                    a_good = mid
                else:
                    a_bad = mid
        best_alpha, best_value = a_good, margin(a_good)
    return TiltChoice(failed_rotor, tilted_rotor, best_alpha, best_value)


def compute_table(geometry: RotorGeometry, total_thrust_n: float, tilt_max_rad: float,
                  servo_count: int = 2, grid_points: int = TILT_GRID_POINTS) -> ReconfigTable:
    """Choose the servo rotors and, per failure, the tilted rotor and its tilt (radians).

    For every failure ``k`` and every rotor ``j != k`` the best tilt is found with
    :func:`best_tilt`. Then every set of ``servo_count`` rotors (1 or 2) is scored by its
    worst-case reconfigured margin over the six failures, each failure using the
    better of its servo rotors (a failed servo rotor cannot tilt); ties go to the
    larger mean margin, then to the lowest rotor numbers. Margins in N m at
    ``total_thrust_n`` (N) of upward thrust.

    Raises ``ValueError`` if the nominal vehicle cannot produce the hover thrust.
    """
    if servo_count not in (1, 2):
        raise ValueError(f"servo_count must be 1 or 2, got {servo_count!r}")
    n = geometry.n
    nominal = torque_margin(geometry, FailureState(), total_thrust_n)
    if not math.isfinite(nominal):
        raise ValueError(f"the rotors cannot produce the hover thrust {total_thrust_n:.2f} N "
                         f"({n} x {geometry.max_thrust_n:.2f} N at most)")
    numbers = [rotor_number(i) for i in range(n)]
    untilted = {k: torque_margin(geometry, FailureState(k), total_thrust_n) for k in numbers}
    choice: dict[tuple[int, int], TiltChoice] = {}
    for k in numbers:
        for j in numbers:
            if j != k:
                choice[k, j] = best_tilt(geometry, k, j, total_thrust_n, tilt_max_rad, grid_points)

    def pick(k: int, servos: Iterable[int]) -> TiltChoice | None:
        options = [choice[k, j] for j in servos if j != k]
        if not options:
            return None
        top = max(c.margin_n_m for c in options)
        return min((c for c in options if c.margin_n_m >= top - TIE_TOLERANCE_N_M),
                   key=lambda c: c.tilted_rotor)

    def reconfigured(k: int, servos: tuple[int, ...]) -> float:
        c = pick(k, servos)
        return untilted[k] if c is None else max(c.margin_n_m, untilted[k])

    def score(servos: tuple[int, ...]) -> tuple[float, float]:
        m = [reconfigured(k, servos) for k in numbers]
        return min(m), float(np.mean(m))

    sets = list(itertools.combinations(numbers, servo_count))
    scores = {s: score(s) for s in sets}
    top_worst = max(w for w, _ in scores.values())
    sets = [s for s in sets if scores[s][0] >= top_worst - TIE_TOLERANCE_N_M]
    top_mean = max(scores[s][1] for s in sets)
    servos = min(s for s in sets if scores[s][1] >= top_mean - TIE_TOLERANCE_N_M)

    entries = []
    for k in numbers:
        c = pick(k, servos)
        if c is not None and c.margin_n_m <= untilted[k] + TIE_TOLERANCE_N_M:
            c = None  # tilting does not help this failure: stay untilted
        failed_state = FailureState(k)
        state = failed_state if c is None else FailureState(k, c.tilted_rotor, c.tilt_rad)
        entries.append(ReconfigEntry(
            failed_rotor=k,
            tilted_rotor=None if c is None else c.tilted_rotor,
            tilt_rad=0.0 if c is None else c.tilt_rad,
            margin_nominal_n_m=nominal,
            margin_failed_untilted_n_m=untilted[k],
            margin_reconfigured_n_m=untilted[k] if c is None else c.margin_n_m,
            yaw_range_failed_untilted_n_m=yaw_authority(geometry, failed_state, total_thrust_n),
            yaw_range_reconfigured_n_m=yaw_authority(geometry, state, total_thrust_n),
        ))
    return ReconfigTable(servos, float(total_thrust_n), float(tilt_max_rad), tuple(entries),
                         tuple(choice.values()))


_TABLES: dict[tuple[str, int], ReconfigTable] = {}  # computed tables by airframe values (a pure function)


def compute_table_for_airframe(airframe: ParamSet, servo_count: int = 2) -> ReconfigTable:
    """:func:`compute_table` at the airframe's hover thrust and servo tilt limit.

    Remembered for the process by the airframe's values (it takes seconds: hundreds of linear
    programs, and ``ftground analyze allocation`` and the tests ask for the same one again)."""
    key = (repr(sorted(airframe.values.items())), servo_count)
    table = _TABLES.get(key)
    if table is None:
        table = compute_table(RotorGeometry.from_airframe(airframe), hover_thrust_n(airframe),
                              math.radians(airframe["tilt_servo_max_deg"]), servo_count)
        if len(_TABLES) >= 16:
            _TABLES.clear()
        _TABLES[key] = table
    return table


# --------------------------------------------------------------------------- the stored table

SECTION = "reconfiguration"


@dataclass(frozen=True)
class StoredTable:
    """The validated ``reconfiguration`` section of an airframe file (tilts in radians)."""

    servo_rotors: tuple[int, ...]
    states: Mapping[int, FailureState]


def _rotor_value(path: Any, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= N_ROTORS:
        raise ParamError(f"{path}: '{key}' must be a rotor number 1..{N_ROTORS}, got {value!r}")
    return value


def stored_table(airframe: ParamSet) -> StoredTable:
    """Read and validate the ``reconfiguration`` section of an airframe file.

    Expected shape (tilts in degrees, rotors 1..6)::

        reconfiguration:
          servo_rotors: [a, b]
          table:
            - {failed_rotor: 1, tilted_rotor: 4, tilt_deg: 23.4}
            ...

    Every rotor 1..6 must appear once as ``failed_rotor``; ``tilted_rotor`` must be one
    of ``servo_rotors`` and not the failed rotor (or ``null`` with no tilt, for a failed
    single servo rotor); ``|tilt_deg| <= tilt_servo_max_deg``. Raises ``ParamError``
    naming the file and the key.
    """
    path = airframe.path
    section = airframe.sections.get(SECTION)
    if section is None:
        raise ParamError(f"{path}: no '{SECTION}' section (generate it with "
                         f"`ftground analyze allocation --airframe {path}`)")
    if not isinstance(section, dict):
        raise ParamError(f"{path}: '{SECTION}' must be a mapping with 'servo_rotors' and 'table'")
    for key in ("servo_rotors", "table"):
        if key not in section:
            raise ParamError(f"{path}: '{SECTION}.{key}' is missing")
    servos_raw = section["servo_rotors"]
    if not isinstance(servos_raw, list) or not servos_raw:
        raise ParamError(f"{path}: '{SECTION}.servo_rotors' must be a non-empty list of rotor "
                         f"numbers 1..{N_ROTORS}, got {servos_raw!r}")
    servos = tuple(_rotor_value(path, f"{SECTION}.servo_rotors[{i}]", v)
                   for i, v in enumerate(servos_raw))
    if len(set(servos)) != len(servos):
        raise ParamError(f"{path}: '{SECTION}.servo_rotors' repeats a rotor: {list(servos)}")
    rows = section["table"]
    if not isinstance(rows, list):
        raise ParamError(f"{path}: '{SECTION}.table' must be a list of "
                         f"{{failed_rotor, tilted_rotor, tilt_deg}} entries")
    tilt_max_deg = float(airframe["tilt_servo_max_deg"])
    states: dict[int, FailureState] = {}
    for i, row in enumerate(rows):
        where = f"{SECTION}.table[{i}]"
        if not isinstance(row, dict):
            raise ParamError(f"{path}: '{where}' must be a mapping "
                             f"{{failed_rotor, tilted_rotor, tilt_deg}}, got {row!r}")
        unknown = sorted(set(row) - {"failed_rotor", "tilted_rotor", "tilt_deg"})
        if unknown:
            raise ParamError(f"{path}: '{where}' has unknown key '{unknown[0]}' "
                             f"(known: failed_rotor, tilted_rotor, tilt_deg)")
        for key in ("failed_rotor", "tilted_rotor", "tilt_deg"):
            if key not in row:
                raise ParamError(f"{path}: '{where}.{key}' is missing")
        failed = _rotor_value(path, f"{where}.failed_rotor", row["failed_rotor"])
        if failed in states:
            raise ParamError(f"{path}: '{where}.failed_rotor' = {failed} appears twice in "
                             f"'{SECTION}.table'")
        tilt_deg = row["tilt_deg"]
        if isinstance(tilt_deg, bool) or not isinstance(tilt_deg, (int, float)) \
                or not math.isfinite(tilt_deg):
            raise ParamError(f"{path}: '{where}.tilt_deg' must be a number of degrees, got {tilt_deg!r}")
        tilted = row["tilted_rotor"]
        if tilted is None:
            if tilt_deg != 0:
                raise ParamError(f"{path}: '{where}.tilt_deg' = {tilt_deg!r} but no tilted_rotor "
                                 f"is given; use 0 or name a servo rotor")
        else:
            tilted = _rotor_value(path, f"{where}.tilted_rotor", tilted)
            if tilted not in servos:
                raise ParamError(f"{path}: '{where}.tilted_rotor' = {tilted} is not one of "
                                 f"'{SECTION}.servo_rotors' {list(servos)}")
            if tilted == failed:
                raise ParamError(f"{path}: '{where}.tilted_rotor' = {tilted} is the failed rotor; "
                                 f"a failed rotor cannot be tilted")
        if abs(tilt_deg) > tilt_max_deg + 1e-9:
            raise ParamError(f"{path}: '{where}.tilt_deg' = {tilt_deg!r} is out of range: allowed "
                             f"[{-tilt_max_deg}, {tilt_max_deg}] deg (tilt_servo_max_deg)")
        states[failed] = FailureState(failed, tilted, math.radians(tilt_deg) if tilted is not None else 0.0)
    missing = [k for k in range(1, N_ROTORS + 1) if k not in states]
    if missing:
        raise ParamError(f"{path}: '{SECTION}.table' has no entry for failed rotor "
                         f"{', '.join(map(str, missing))} (every rotor 1..{N_ROTORS} needs one)")
    return StoredTable(servos, dict(sorted(states.items())))


def table_from_airframe(airframe: ParamSet) -> dict[int, FailureState]:
    """The failure state to switch to for each failed rotor (keys 1..6), from the airframe file.

    Tilts in radians (converted from the file's ``tilt_deg``). The servo rotors are in
    :func:`servo_rotors_from_airframe`. Raises ``ParamError`` for a missing or broken
    ``reconfiguration`` section (see :func:`stored_table`).
    """
    return dict(stored_table(airframe).states)


def servo_rotors_from_airframe(airframe: ParamSet) -> tuple[int, ...]:
    """The rotors (1..6) that carry a tilt servo, from the airframe's ``reconfiguration`` section."""
    return stored_table(airframe).servo_rotors


@dataclass(frozen=True)
class TableComparison:
    """How a stored table differs from a computed one (tilts compared in degrees)."""

    matches: bool
    differences: tuple[str, ...]


def _tilts(rotor: int | None) -> str:
    return "no tilt" if rotor is None else f"tilts rotor {rotor}"


def compare_tables(stored: StoredTable, computed: ReconfigTable,
                   tolerance_deg: float = 0.5) -> TableComparison:
    """Same servo rotors, same tilted rotor per failure and tilts within ``tolerance_deg``."""
    diffs = []
    if tuple(sorted(stored.servo_rotors)) != tuple(sorted(computed.servo_rotors)):
        diffs.append(f"servo rotors: stored {list(stored.servo_rotors)}, "
                     f"computed {list(computed.servo_rotors)}")
    for e in computed.entries:
        s = stored.states[e.failed_rotor]
        if s.tilted_rotor != e.tilted_rotor:
            diffs.append(f"rotor {e.failed_rotor} failed: stored {_tilts(s.tilted_rotor)}, "
                         f"computed {_tilts(e.tilted_rotor)}")
        elif abs(math.degrees(s.tilt_rad) - e.tilt_deg) > tolerance_deg:
            diffs.append(f"rotor {e.failed_rotor} failed: stored tilt {math.degrees(s.tilt_rad):.1f} deg, "
                         f"computed {e.tilt_deg:.1f} deg")
    return TableComparison(not diffs, tuple(diffs))


def table_yaml(table: ReconfigTable) -> str:
    """The ``reconfiguration`` section for an airframe file (tilts rounded to 0.01 deg)."""
    lines = [f"{SECTION}:", f"  servo_rotors: [{', '.join(map(str, table.servo_rotors))}]", "  table:"]
    for e in table.entries:
        tilted = "null" if e.tilted_rotor is None else str(e.tilted_rotor)
        lines.append(f"    - {{failed_rotor: {e.failed_rotor}, tilted_rotor: {tilted}, "
                     f"tilt_deg: {round(e.tilt_deg, 2)}}}")
    return "\n".join(lines) + "\n"


__all__ = [
    "GRAVITY_M_S2", "ReconfigEntry", "ReconfigTable", "StoredTable", "TableComparison", "TiltChoice",
    "attainable_torques", "best_tilt", "compare_tables", "compute_table", "compute_table_for_airframe",
    "hover_thrust_n", "hover_thrust_vertices", "max_torque_along", "servo_rotors_from_airframe",
    "signed_margin_of_points", "stored_table", "table_from_airframe", "table_yaml", "torque_margin",
    "yaw_authority",
]
