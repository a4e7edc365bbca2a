"""The statistics of Table I, written out because scipy is not a dependency.

* :func:`describe`: mean, sample standard deviation (ddof 1), count, min and max of the finite
  values;
* :func:`paired_t`: the paired t-test, its p from the regularized incomplete beta function
  (:func:`betainc`, evaluated by its continued fraction);
* :func:`wilcoxon_signed_rank`: the exact Wilcoxon signed-rank test (the signed-rank sum's null
  distribution counted over all 2^n sign patterns, midranks for ties, zero differences dropped).
"""

from __future__ import annotations

import math

import numpy as np


def describe(values) -> dict:
    """``{"mean", "std", "n", "min", "max"}`` of the finite ``values`` (NaN where undefined;
    ``std`` needs two values)."""
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return {"mean": math.nan, "std": math.nan, "n": 0, "min": math.nan, "max": math.nan}
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if len(v) > 1 else math.nan,
        "n": len(v),
        "min": float(v.min()),
        "max": float(v.max()),
    }


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz evaluation)."""
    tiny, eps = 1e-300, 1e-15
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        for num in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < eps:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b), for a, b > 0 and 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(log_front) * _betacf(b, a, 1.0 - x) / b


def paired_t(d) -> tuple[float, int, float]:
    """Paired t-test on differences ``d``: (t, degrees of freedom, two-sided p)."""
    d = np.asarray(d, dtype=float)
    n = len(d)
    if n < 2:
        return math.nan, max(n - 1, 0), math.nan
    sd = float(np.std(d, ddof=1))
    mean = float(np.mean(d))
    if sd == 0.0:  # every difference equal: certain unless all are zero
        return (math.copysign(math.inf, mean) if mean else math.nan), n - 1, float(mean == 0)
    t = mean / (sd / math.sqrt(n))
    df = n - 1
    return t, df, betainc(df / 2.0, 0.5, df / (df + t * t))


def wilcoxon_signed_rank(d) -> tuple[float, int, float]:
    """Exact Wilcoxon signed-rank test: (W+, pairs used, two-sided p).

    Zero differences are dropped; tied magnitudes get their mean rank; the null distribution
    of W+ is counted exactly over all 2^n sign patterns (a sum-count recursion).
    """
    d = np.asarray(d, dtype=float)
    d = d[d != 0.0]
    n = len(d)
    if n == 0:
        return 0.0, 0, 1.0
    magnitude = np.abs(d)
    order = np.argsort(magnitude, kind="stable")
    ranks = np.empty(n)
    i = 0
    while i < n:  # midranks over runs of equal magnitudes
        j = i
        while j + 1 < n and magnitude[order[j + 1]] == magnitude[order[i]]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    doubled = np.rint(2 * ranks).astype(int)  # midranks are halves: count in half units
    counts = np.zeros(int(doubled.sum()) + 1)
    counts[0] = 1.0
    for r in doubled:
        counts[r:] = counts[r:] + counts[: len(counts) - r].copy()
    probabilities = counts / counts.sum()
    w = int(doubled[d > 0].sum())
    low, high = probabilities[: w + 1].sum(), probabilities[w:].sum()
    return w / 2.0, n, float(min(1.0, 2.0 * min(low, high)))
