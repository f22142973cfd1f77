"""Summaries, 95 % intervals (Student t, Wilson) and paired tests (t, McNemar) of the tables."""

from __future__ import annotations

import numpy as np
from scipy import stats


def summary(values) -> dict:
    """{"mean", "std", "runs"} of per-run values (std over runs, ddof 1; 0 for one run)."""
    v = np.asarray(values, np.float64)
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
        "runs": [float(x) for x in v],
    }


def paired_t_pvalue(a, b) -> float:
    """Two-sided paired t-test over matched tests; 1.0 when the two are identical."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired test needs matched samples, got {a.shape} and {b.shape}")
    if np.allclose(a, b):
        return 1.0
    return float(stats.ttest_rel(a, b).pvalue)


def mcnemar_pvalue(a, b) -> float:
    """Exact two-sided McNemar test of two matched success vectors (binomial on discordant
    pairs); 1.0 when no pair disagrees."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape:
        raise ValueError(f"McNemar needs matched samples, got {a.shape} and {b.shape}")
    only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
    if only_a + only_b == 0:
        return 1.0
    return float(stats.binomtest(min(only_a, only_b), only_a + only_b, 0.5).pvalue)


def t_interval(values, level: float = 0.95) -> tuple[float, float] | None:
    """Student-t interval of the mean of `values` (ddof 1, n - 1 degrees of freedom); None for
    fewer than two values, whose spread is unknown."""
    v = np.ravel(np.asarray(values, np.float64))
    if len(v) < 2:
        return None
    half = stats.t.ppf(0.5 + level / 2, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
    return float(v.mean() - half), float(v.mean() + half)


def wilson_interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate (fractions in [0, 1]); unlike the normal
    approximation it stays inside [0, 1] and is not empty at 0 or n successes."""
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n >= 1, got {successes} of {n}")
    z = stats.norm.ppf(0.5 + level / 2)
    p = successes / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    # clipped for rounding only: at 0 or n successes one bound is 0 or 1 up to the last bit, on
    # either side of it (3.5e-16 above 0 at 0 of 100), and the interval always holds p
    return float(min(p, max(0.0, centre - half))), float(max(p, min(1.0, centre + half)))


def error_interval(per_test) -> dict:
    """{"n", "ci95"} of per-test errors [runs][tests], pooled over runs (Student t; no "ci95"
    for one test)."""
    v = np.ravel(np.asarray(per_test, np.float64))
    ci = t_interval(v)
    return {"n": len(v)} | ({"ci95": list(ci)} if ci else {})


def success_interval(per_test) -> dict:
    """{"n", "ci95"} in percent of per-test successes [runs][tests], pooled over runs (Wilson)."""
    v = np.ravel(np.asarray(per_test, bool))
    lo, hi = wilson_interval(int(v.sum()), len(v))
    return {"n": len(v), "ci95": [100 * lo, 100 * hi]}
