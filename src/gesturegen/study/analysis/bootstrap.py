"""Rater-level bootstrap: resample raters (with all their answers) and take percentile intervals.

Raters are the independent units of a study (a rater's answers share the rater's taste), so the
bootstrap draws ``R`` raters with replacement from the ``R`` raters and recomputes the statistic;
a resample is a weight vector (how often each rater was drawn). The interval is the 2.5 and 97.5
percentiles of the resampled statistic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm


@dataclass(frozen=True)
class BootstrapInterval:
    """Percentile intervals of a statistic of shape ``(k,)``.

    Attributes:
        low, high: shape ``(k,)``.
        samples: shape ``(n_boot, k)``, the resampled statistics (NaN where undefined).
    """

    low: np.ndarray
    high: np.ndarray
    samples: np.ndarray


def rater_weights(n_raters: int, n_boot: int, seed: int) -> np.ndarray:
    """Shape ``(n_boot, n_raters)``: how often each rater is drawn in each resample."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xB007])
    return rng.multinomial(n_raters, np.full(n_raters, 1.0 / n_raters), size=n_boot).astype(float)


def percentile_interval(samples: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval over axis 0 of ``samples`` (shape ``(B, ...)``), ignoring NaN."""
    tail = 100.0 * (1.0 - level) / 2.0
    with np.errstate(all="ignore"):
        if np.isnan(samples).all():
            nan = np.full(samples.shape[1:], np.nan)
            return nan, nan
        low, high = np.nanpercentile(samples, [tail, 100.0 - tail], axis=0)
    return low, high


def bootstrap(
    statistic: Callable[[np.ndarray], np.ndarray],
    n_raters: int,
    n_boot: int,
    seed: int,
    *,
    level: float = 0.95,
    progress: bool = False,
    desc: str = "bootstrap",
) -> BootstrapInterval:
    """Bootstrap any statistic of the raters.

    Args:
        statistic: rater weights (shape ``(n_raters,)``) -> statistic (shape ``(k,)``).
        n_raters: number of raters.
        n_boot: resamples.
        seed: the seed of the resampling.
        level: interval coverage.
        progress: show a progress bar.

    Returns:
        A :class:`BootstrapInterval`.
    """
    weights = rater_weights(n_raters, n_boot, seed)
    rows = [statistic(w) for w in tqdm(weights, desc=desc, disable=not progress, leave=False)]
    samples = np.asarray(rows, dtype=float).reshape(n_boot, -1)
    low, high = percentile_interval(samples, level)
    return BootstrapInterval(low, high, samples)


def per_rater_sums(
    rater: np.ndarray, group: np.ndarray, value: np.ndarray, n_raters: int, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """Sums and counts of ``value`` per (rater, group), each of shape ``(n_raters, k)``."""
    sums = np.zeros((n_raters, k))
    counts = np.zeros((n_raters, k))
    np.add.at(sums, (rater, group), value)
    np.add.at(counts, (rater, group), 1.0)
    return sums, counts


def bootstrap_means(
    sums: np.ndarray, counts: np.ndarray, n_boot: int, seed: int, *, level: float = 0.95
) -> BootstrapInterval:
    """Bootstrap the pooled mean per group, ``sum_r w_r s_rg / sum_r w_r n_rg`` (vectorised).

    Args:
        sums, counts: shape ``(n_raters, k)``, from :func:`per_rater_sums`.

    Returns:
        Intervals of the ``k`` group means.
    """
    weights = rater_weights(sums.shape[0], n_boot, seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        samples = (weights @ sums) / (weights @ counts)
    low, high = percentile_interval(samples, level)
    return BootstrapInterval(low, high, samples)


def clustered_mean_se(sums: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pooled means per group and their rater-clustered standard errors (closed form).

    The linearised variance of a ratio estimator: ``R / (R - 1) * sum_r (s_r - m n_r)^2 /
    (sum_r n_r)^2`` over the ``R`` raters with answers in the group.

    Args:
        sums, counts: shape ``(n_raters, k)``.

    Returns:
        ``(means, se)``, shape ``(k,)`` each (NaN where a group has fewer than 2 raters).
    """
    total = counts.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = sums.sum(axis=0) / total
        resid = sums - mean[None, :] * counts
        r = (counts > 0).sum(axis=0)
        var = r / (r - 1) * (resid**2).sum(axis=0) / total**2
    se = np.where(r >= 2, np.sqrt(var), np.nan)
    return mean, se


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The median of ``values`` (shape ``(n,)``) repeated ``weights`` (shape ``(n,)``) times
    (the mean of the two middle values for an even total); NaN when the weights sum to 0."""
    keep = weights > 0
    values, weights = values[keep], weights[keep]
    if len(values) == 0:
        return float("nan")
    order = np.argsort(values, kind="stable")
    values, cum = values[order], np.cumsum(weights[order])
    total = cum[-1]
    lo = values[np.searchsorted(cum, total / 2.0, side="left")]
    hi = values[np.searchsorted(cum, total / 2.0, side="right")] if total % 2 == 0 else lo
    return float((lo + hi) / 2.0)
