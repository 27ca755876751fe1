"""Fréchet distance between Gaussians fitted to feature sets, and FGD on embedder features.

d^2 = |mu_a - mu_b|^2 + Tr(S_a + S_b - 2 (S_a S_b)^(1/2))  (Dowson & Landau 1982; FGD: Yoon et al.
2020, the same formula as pytorch-fid, ``peers-and-metrics.md`` §3.1).

The trace of the matrix square root is computed in the symmetric form
``Tr((S_a S_b)^(1/2)) = Tr((A S_b A)^(1/2))`` with ``A = S_a^(1/2)``. ``A S_b A`` is symmetric
positive semi-definite, so both square roots come from ``eigh`` with negative round-off
eigenvalues clipped to 0: the result is always real and finite, also for rank-deficient
covariances (fewer samples than dimensions), where ``scipy.linalg.sqrtm`` of the non-symmetric
product can turn complex or non-finite and the reference falls back to an eps-diagonal (and to a
``1e10`` sentinel; reference-implementation.md §5). Both forms agree: ``S_a S_b`` is similar to
``A S_b A`` whenever ``S_a`` is invertible, and by continuity otherwise.
"""

from __future__ import annotations

import numpy as np


def _as_features(feats: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(feats, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"{name}: expected features of shape (N, D), got {x.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"{name}: need at least 2 samples, got {x.shape[0]}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name}: features contain NaN or inf")
    return x


def gaussian_stats(feats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of a feature set.

    Args:
        feats: ``(N, D)`` features, N >= 2.

    Returns:
        ``mu`` ``(D,)`` and ``sigma`` ``(D, D)`` float64; the covariance is
        ``np.cov(feats, rowvar=False)`` (unbiased, divides by N - 1).

    Raises:
        ValueError: on a wrong shape, fewer than 2 samples or non-finite values.
    """
    x = _as_features(feats, "feats")
    mu = x.mean(axis=0)
    sigma = np.atleast_2d(np.cov(x, rowvar=False))
    return mu, sigma


def _sqrt_psd(m: np.ndarray) -> np.ndarray:
    """Square root of a symmetric PSD matrix ``(D, D)`` via eigh (negative eigenvalues -> 0)."""
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def trace_sqrt_product(sigma_a: np.ndarray, sigma_b: np.ndarray) -> float:
    """``Tr((S_a S_b)^(1/2))`` for two symmetric PSD ``(D, D)`` matrices, always real.

    Computed as ``sum(sqrt(eig(A S_b A)))`` with ``A = S_a^(1/2)``.
    """
    root_a = _sqrt_psd(np.asarray(sigma_a, dtype=np.float64))
    inner = root_a @ np.asarray(sigma_b, dtype=np.float64) @ root_a
    w = np.linalg.eigvalsh(0.5 * (inner + inner.T))
    return float(np.sqrt(np.clip(w, 0.0, None)).sum())


def frechet_from_stats(
    mu_a: np.ndarray, sigma_a: np.ndarray, mu_b: np.ndarray, sigma_b: np.ndarray
) -> float:
    """Fréchet distance between N(mu_a, sigma_a) and N(mu_b, sigma_b).

    Args:
        mu_a: ``(D,)`` mean of the first set.
        sigma_a: ``(D, D)`` covariance of the first set.
        mu_b: ``(D,)`` mean of the second set.
        sigma_b: ``(D, D)`` covariance of the second set.

    Returns:
        The squared Fréchet distance (in squared feature units), a finite float >= 0
        (tiny negative round-off is clipped to 0).

    Raises:
        ValueError: on mismatched shapes or non-finite statistics.
    """
    mu_a, mu_b = (
        np.atleast_1d(np.asarray(mu_a, np.float64)),
        np.atleast_1d(np.asarray(mu_b, np.float64)),
    )
    sigma_a = np.atleast_2d(np.asarray(sigma_a, np.float64))
    sigma_b = np.atleast_2d(np.asarray(sigma_b, np.float64))
    d = mu_a.shape[0]
    if (
        mu_a.shape != (d,)
        or mu_b.shape != (d,)
        or sigma_a.shape != (d, d)
        or sigma_b.shape != (d, d)
    ):
        raise ValueError(
            f"mismatched Gaussian statistics: mu {mu_a.shape} / {mu_b.shape}, "
            f"sigma {sigma_a.shape} / {sigma_b.shape}"
        )
    for name, arr in (("mu_a", mu_a), ("sigma_a", sigma_a), ("mu_b", mu_b), ("sigma_b", sigma_b)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} contains NaN or inf")
    diff = mu_a - mu_b
    value = (
        diff @ diff
        + np.trace(sigma_a)
        + np.trace(sigma_b)
        - 2.0 * trace_sqrt_product(sigma_a, sigma_b)
    )
    return max(float(value), 0.0)


def frechet_distance(feats_a: np.ndarray, feats_b: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to two feature sets.

    Args:
        feats_a: ``(N, D)`` features, N >= 2.
        feats_b: ``(M, D)`` features, M >= 2, same D.

    Returns:
        ``|mu_a - mu_b|^2 + Tr(S_a + S_b - 2 (S_a S_b)^(1/2))``, finite and >= 0.

    Raises:
        ValueError: on wrong shapes, different D, fewer than 2 samples or non-finite values.
    """
    a = _as_features(feats_a, "feats_a")
    b = _as_features(feats_b, "feats_b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"feature dimensions differ: {a.shape[1]} vs {b.shape[1]}")
    return frechet_from_stats(*gaussian_stats(a), *gaussian_stats(b))


def fgd(real_feats: np.ndarray, gen_feats: np.ndarray) -> float:
    """Fréchet Gesture Distance: :func:`frechet_distance` on motion-embedder features.

    The features must be the embedder's latent **means** (``mu``) of each clip, never
    reparameterised samples: the reference sampled them and so added noise to its FGD
    (reference-implementation.md §5, §7 item 9). FGD values are only comparable between runs
    with the same embedder checkpoint, representation, clip length and split
    (peers-and-metrics.md §3.1).

    Args:
        real_feats: ``(N, D)`` embedder means of ground-truth clips.
        gen_feats: ``(M, D)`` embedder means of generated clips.

    Returns:
        FGD, a finite float >= 0 (0 for identical sets).
    """
    return frechet_distance(real_feats, gen_feats)


def fgd_bootstrap(
    real_feats: np.ndarray,
    gen_feats: np.ndarray,
    n_resamples: int = 200,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap interval of :func:`fgd`.

    Each resample draws ``N`` real and ``M`` generated rows with replacement (the two sets
    independently, ``np.random.default_rng(seed)``) and computes the FGD; the interval is the
    ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of those values. Rows are treated as
    independent: windows that overlap in time (stride < window) are correlated, so the interval
    understates the uncertainty of an FGD over overlapping windows.

    Args:
        real_feats: ``(N, D)`` ground-truth features, N >= 2.
        gen_feats: ``(M, D)`` generated features, M >= 2.
        n_resamples: bootstrap resamples (>= 1).
        seed: seed of the resampling.
        level: coverage of the interval, in (0, 1).

    Returns:
        ``(lo, hi)``.
    """
    a = _as_features(real_feats, "real_feats")
    b = _as_features(gen_feats, "gen_feats")
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1, got {n_resamples}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    rng = np.random.default_rng(seed)
    values = np.empty(n_resamples)
    for i in range(n_resamples):
        ra = a[rng.integers(0, len(a), size=len(a))]
        rb = b[rng.integers(0, len(b), size=len(b))]
        values[i] = frechet_from_stats(*gaussian_stats(ra), *gaussian_stats(rb))
    lo, hi = np.quantile(values, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)
