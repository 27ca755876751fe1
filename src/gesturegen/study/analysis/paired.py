"""Paired tests between conditions over raters (each rater saw every condition).

A rater's answers for one condition are averaged first (one number per rater and condition), so
raters, not answers, are the independent units; then every pair of conditions gets a paired
t test over the raters who have both, Holm-adjusted together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

from gesturegen.study.analysis.multiple import adjust_pvalues


@dataclass(frozen=True)
class PairedComparison:
    """Paired t test of condition ``a`` minus ``b`` (indices) over ``n`` raters."""

    a: int
    b: int
    difference: float
    low: float
    high: float
    t: float
    n: int
    p: float
    p_adjusted: float


def rater_means(sums: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Shape ``(n_raters, k)`` per-rater means (NaN where a rater has no answer)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.where(counts > 0, counts, 1.0), np.nan)


def paired_tests(means: np.ndarray, *, adjust: str = "holm") -> list[PairedComparison]:
    """Paired t tests of every pair of columns ``a < b`` of ``means`` (shape ``(R, k)``).

    Returns:
        One :class:`PairedComparison` per pair, with a 95 % interval of the mean difference
        (NaN with fewer than 2 raters or no spread).
    """
    k = means.shape[1]
    rows = []
    for a in range(k):
        for b in range(a + 1, k):
            d = means[:, a] - means[:, b]
            d = d[~np.isnan(d)]
            n = len(d)
            if n < 2:
                rows.append(
                    (a, b, float(np.mean(d)) if n else np.nan, np.nan, np.nan, np.nan, n, np.nan)
                )
                continue
            mean, sd = float(d.mean()), float(d.std(ddof=1))
            se = sd / np.sqrt(n)
            q = float(student_t.ppf(0.975, n - 1))
            if se > 0:
                t = mean / se
                p = float(2.0 * student_t.sf(abs(t), n - 1))
            else:
                t, p = (np.nan, np.nan) if mean == 0 else (np.copysign(np.inf, mean), 0.0)
            rows.append((a, b, mean, mean - q * se, mean + q * se, float(t), n, p))
    adjusted = adjust_pvalues([r[7] for r in rows], adjust)
    return [PairedComparison(*r, float(q)) for r, q in zip(rows, adjusted, strict=True)]
