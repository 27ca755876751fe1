"""Kruskal-Wallis and Dunn's post-hoc test, closed form from ranks (Dunn 1964).

All ``N`` observations are ranked together (ties get their mean rank). For groups ``i, j`` with
sizes ``n_i, n_j`` and mean ranks ``R_i, R_j``:

    z_ij = (R_i - R_j) / sqrt((N (N + 1) / 12 - T / (12 (N - 1))) (1 / n_i + 1 / n_j)),

``T = sum_t (t^3 - t)`` over the sizes ``t`` of the groups of tied values; two-sided normal
p-values, then Holm or Bonferroni over the ``k (k - 1) / 2`` pairs. Kruskal-Wallis:
``H = (12 / (N (N + 1)) sum_i n_i R_i^2 - 3 (N + 1)) / (1 - T / (N^3 - N))`` against chi^2 with
``k - 1`` degrees of freedom.

Like the paper's analysis, this treats the observations as independent (it ignores that one
rater gives many answers); the GLMM is the analysis that models raters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2, norm, rankdata

from gesturegen.errors import UserError
from gesturegen.study.analysis.multiple import adjust_pvalues


@dataclass(frozen=True)
class KruskalResult:
    """The Kruskal-Wallis H test."""

    statistic: float
    df: int
    p: float


@dataclass(frozen=True)
class DunnComparison:
    """Dunn's z for groups ``a`` and ``b`` (indices), positive when ``a`` ranks higher."""

    a: int
    b: int
    mean_rank_a: float
    mean_rank_b: float
    z: float
    p: float
    p_adjusted: float


def _tie_term(ranks_input: np.ndarray) -> float:
    _, counts = np.unique(ranks_input, return_counts=True)
    return float((counts**3 - counts).sum())


@dataclass(frozen=True)
class _Pooled:
    """All observations ranked together: the tie term ``T``, ``N``, per-group sizes and rank
    sums (``(k,)``; empty groups 0)."""

    n: int
    ties: float
    sizes: np.ndarray
    rank_sums: np.ndarray


def _pooled_ranks(groups: list[np.ndarray]) -> _Pooled:
    allv = np.concatenate(groups)
    ranks = rankdata(allv)
    sizes = np.array([len(g) for g in groups])
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    sums = np.array([ranks[bounds[i] : bounds[i + 1]].sum() for i in range(len(groups))])
    return _Pooled(len(allv), _tie_term(allv), sizes, sums)


def kruskal_wallis(groups: list[np.ndarray]) -> KruskalResult:
    """Kruskal-Wallis H (tie-corrected) over ``k`` groups of shape ``(n_i,)``.

    Raises:
        UserError: fewer than 2 non-empty groups.
    """
    groups = [np.asarray(g, dtype=float) for g in groups]
    if sum(len(g) > 0 for g in groups) < 2:
        raise UserError("Kruskal-Wallis: needs at least 2 groups with observations")
    pool = _pooled_ranks(groups)
    n, sizes = pool.n, pool.sizes
    sum_term = sum(pool.rank_sums[i] ** 2 / sizes[i] for i in range(len(groups)) if sizes[i])
    h = 12.0 / (n * (n + 1)) * sum_term - 3.0 * (n + 1)
    correction = 1.0 - pool.ties / (n**3 - n)
    h = h / correction if correction > 0 else float("nan")
    df = int((sizes > 0).sum() - 1)
    return KruskalResult(float(h), df, float(chi2.sf(h, df)) if np.isfinite(h) else float("nan"))


def dunn_test(groups: list[np.ndarray], *, adjust: str = "holm") -> list[DunnComparison]:
    """Dunn's pairwise comparisons of mean ranks.

    Args:
        groups: ``k`` arrays of shape ``(n_i,)``, the observations of each group.
        adjust: ``holm``, ``bonferroni`` or ``none``.

    Returns:
        One :class:`DunnComparison` per pair ``a < b`` (NaN for pairs with an empty group).

    Raises:
        UserError: fewer than 2 groups, or all observations tied.
    """
    groups = [np.asarray(g, dtype=float) for g in groups]
    if len(groups) < 2:
        raise UserError("Dunn test: needs at least 2 groups")
    pool = _pooled_ranks(groups)
    n, sizes = pool.n, pool.sizes
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_ranks = np.where(sizes > 0, pool.rank_sums / sizes, np.nan)
    spread = n * (n + 1) / 12.0 - pool.ties / (12.0 * (n - 1)) if n > 1 else 0.0
    if spread <= 0:
        raise UserError("Dunn test: all observations are tied (nothing to rank)")
    rows = []
    for a in range(len(groups)):
        for b in range(a + 1, len(groups)):
            if sizes[a] == 0 or sizes[b] == 0:
                rows.append((a, b, mean_ranks[a], mean_ranks[b], np.nan, np.nan))
                continue
            z = (mean_ranks[a] - mean_ranks[b]) / np.sqrt(spread * (1 / sizes[a] + 1 / sizes[b]))
            rows.append((a, b, mean_ranks[a], mean_ranks[b], z, 2.0 * norm.sf(abs(z))))
    adjusted = adjust_pvalues([r[5] for r in rows], adjust)
    return [
        DunnComparison(a, b, float(ra), float(rb), float(z), float(p), float(q))
        for (a, b, ra, rb, z, p), q in zip(rows, adjusted, strict=True)
    ]
