"""Summaries and significance tests shared by the planning tables (paired t-test, McNemar)."""

from __future__ import annotations

import numpy as np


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
    from scipy import stats

    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired test needs matched samples, got {a.shape} and {b.shape}")
    if np.allclose(a, b):
        return 1.0
    return float(stats.ttest_rel(a, b).pvalue)


def mcnemar_pvalue(a, b) -> float:
    """Exact two-sided McNemar test of two matched success vectors (binomial on discordant
    pairs); 1.0 when no pair disagrees."""
    from scipy import stats

    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape:
        raise ValueError(f"McNemar needs matched samples, got {a.shape} and {b.shape}")
    only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
    if only_a + only_b == 0:
        return 1.0
    return float(stats.binomtest(min(only_a, only_b), only_a + only_b, 0.5).pvalue)
