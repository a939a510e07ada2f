"""The statistics of campaigns: binomial intervals, the lowest safe failure height, distributions.

One place for them: the campaign report uses these, and a benchmark that states a rate or a percentile
should too.

- :func:`wilson`: the Wilson score interval of a proportion (two-sided, ``confidence``);
- :func:`clopper_pearson`: the exact (Clopper-Pearson) interval; :func:`upper_bound` its one-sided upper end;
- :func:`lowest_safe_height`: the lowest tested failure height from which, at that height and every tested
  height above it, the one-sided exact upper bound of P(unsafe) at ``confidence`` is at most ``risk``;
- :func:`flights_needed`: how many flights without an unsafe one make that bound reach ``risk``;
- :func:`summary`, :func:`ecdf`: median / p95 / max and the empirical distribution of a sample;
- :func:`compare_samples`, :func:`compare_rates`: whether two samples (two-sample Kolmogorov-Smirnov and
  Mann-Whitney tests, and the median difference against a stated tolerance) or two success rates (Fisher's
  exact test; McNemar's exact test where the flights are paired) differ.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
from scipy import stats as sps


def _check(k: int, n: int, confidence: float) -> None:
    if not (0 <= k <= n):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be strictly between 0 and 1, got {confidence}")


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float, float]:
    """(estimate, low, high) of a proportion ``k/n``, Wilson score interval; (nan, 0, 1) for n = 0."""
    _check(k, n, confidence)
    if n == 0:
        return math.nan, 0.0, 1.0
    z = float(sps.norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # at k = 0 and k = n the bound is exactly 0 or 1; rounding would put it a hair beyond the estimate
    return p, 0.0 if k == 0 else max(0.0, centre - half), 1.0 if k == n else min(1.0, centre + half)


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float, float]:
    """(estimate, low, high) of ``k/n``, the exact two-sided interval; (nan, 0, 1) for n = 0."""
    _check(k, n, confidence)
    if n == 0:
        return math.nan, 0.0, 1.0
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(sps.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(sps.beta.ppf(1 - a / 2, k + 1, n - k))
    return k / n, lo, hi


def upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided exact upper bound of a proportion: P(true p <= bound) >= ``confidence``; 1 for n = 0."""
    _check(k, n, confidence)
    if n == 0 or k == n:
        return 1.0
    return float(sps.beta.ppf(confidence, k + 1, n - k))


def flights_needed(risk: float, confidence: float = 0.95) -> int:
    """Flights, none unsafe, for the one-sided bound to reach ``risk``: the smallest n with
    (1 - risk)^n <= 1 - confidence."""
    return int(math.ceil(math.log(1.0 - confidence) / math.log(1.0 - risk)))


def lowest_safe_height(by_height: dict[float, tuple[int, int]], risk: float, confidence: float = 0.95
                       ) -> float | None:
    """The lowest height ``h`` of ``by_height`` ({height: (unsafe flights, flights)}) such that at ``h`` and at
    every height above it the one-sided upper bound of P(unsafe) at ``confidence`` is at most ``risk``;
    None when even the highest height is not shown safe."""
    heights = sorted(by_height)
    lowest = None
    for h in reversed(heights):
        k, n = by_height[h]
        if n == 0 or upper_bound(k, n, confidence) > risk:
            break
        lowest = h
    return lowest


def clean(values: Iterable[float | None]) -> np.ndarray:
    return np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)


def summary(values: Iterable[float | None], digits: int = 4) -> dict:
    """median, p95, max and n of the finite values (None when there are none)."""
    a = clean(values)
    if a.size == 0:
        return {"median": None, "p95": None, "max": None, "n": 0}
    return {"median": round(float(np.median(a)), digits), "p95": round(float(np.percentile(a, 95)), digits),
            "max": round(float(a.max()), digits), "n": int(a.size)}


def ecdf(values: Sequence[float | None]) -> tuple[np.ndarray, np.ndarray]:
    """(sorted values, fraction <= each): the empirical distribution function of the finite values."""
    a = np.sort(clean(values))
    return a, np.arange(1, a.size + 1) / max(1, a.size)


def compare_samples(a: Iterable[float | None], b: Iterable[float | None], tolerance: float,
                    alpha: float = 0.05) -> dict:
    """Two samples: medians, their difference (b - a), the two-sample Kolmogorov-Smirnov and Mann-Whitney U
    p-values (two-sided); ``same`` when neither test rejects at ``alpha`` and the median difference is within
    ``tolerance``."""
    x, y = clean(a), clean(b)
    out = {"n": [int(x.size), int(y.size)], "median": [None, None], "median_difference": None,
           "tolerance": tolerance, "ks_p": None, "mann_whitney_p": None, "same": None}
    if x.size == 0 or y.size == 0:
        return out
    mx, my = float(np.median(x)), float(np.median(y))
    ks = float(sps.ks_2samp(x, y).pvalue)
    mw = float(sps.mannwhitneyu(x, y, alternative="two-sided").pvalue)
    out.update(median=[round(mx, 5), round(my, 5)], median_difference=round(my - mx, 5), ks_p=round(ks, 4),
               mann_whitney_p=round(mw, 4), same=bool(ks > alpha and mw > alpha and abs(my - mx) <= tolerance))
    return out


def compare_rates(a: Sequence[bool], b: Sequence[bool], paired: bool = False, alpha: float = 0.05) -> dict:
    """Two success rates: Fisher's exact test (two-sided), and for ``paired`` flights (a[i] and b[i] the same
    flight) McNemar's exact test on the discordant pairs; ``same`` when the tests do not reject at ``alpha``."""
    ka, kb, na, nb = int(sum(map(bool, a))), int(sum(map(bool, b))), len(a), len(b)
    out: dict = {"successes": [ka, kb], "n": [na, nb], "rate": [ka / na if na else None, kb / nb if nb else None]}
    if na == 0 or nb == 0:
        return {**out, "fisher_p": None, "same": None}
    fisher = float(sps.fisher_exact([[ka, na - ka], [kb, nb - kb]]).pvalue)
    out["fisher_p"] = round(fisher, 4)
    same = fisher > alpha
    if paired:
        if na != nb:
            raise ValueError(f"paired rates need as many flights on each side, got {na} and {nb}")
        only_a = sum(bool(x) and not bool(y) for x, y in zip(a, b))
        only_b = sum(bool(y) and not bool(x) for x, y in zip(a, b))
        mcnemar = 1.0 if only_a + only_b == 0 else float(sps.binomtest(only_a, only_a + only_b, 0.5).pvalue)
        out.update(discordant=[only_a, only_b], mcnemar_p=round(mcnemar, 4))
        same = same and mcnemar > alpha
    out["same"] = bool(same)
    return out
