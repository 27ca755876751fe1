"""Diversity of generated gestures: mean distance between random pairs of embedder features.

The paper (AQ-GT-A §5, after Lee et al. 2019) scores diversity as the absolute distance between
random pairs of generated samples in the FGD latent space. The TED-family code it descends from
(Trimodal, HA2G, AQ-GT ``get_diversity_scores``) uses the **L1 distance** ``sum_d |f_i - f_j|``
between latents (``peers-and-metrics.md`` §3.3), so ``metric="l1"`` is the default and the
field's definition. ``metric="l2"`` (Euclidean) is offered only for comparison; the survey found
no Euclidean variant among the gesture peers. The scale depends on the embedder (~44 on BiGe for
AQ-GT-A, ~105 on TED for HA2G), so numbers are comparable only with the same embedder.

BEAT/EMAGE "L1Div" is a different quantity on joint positions: :func:`l1div`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_METRICS = ("l1", "l2")


def _random_pairs(n: int, n_pairs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n_pairs`` index pairs ``(i, j)`` with ``i != j``, uniform over ordered pairs."""
    rng = np.random.default_rng(seed)
    i = rng.integers(0, n, size=n_pairs)
    j = (i + rng.integers(1, n, size=n_pairs)) % n  # uniform over the n - 1 others
    return i, j


def diversity(feats: np.ndarray, n_pairs: int = 1000, seed: int = 0, metric: str = "l1") -> float:
    """Mean distance between ``n_pairs`` random pairs of distinct samples.

    Pairs are drawn with replacement by ``np.random.default_rng(seed)``: ``i`` uniform, ``j``
    uniform among the other ``N - 1`` samples, so the value is reproducible for a fixed seed.

    Args:
        feats: ``(N, D)`` embedder means of generated clips, N >= 2.
        n_pairs: number of random pairs (the paper: 1000).
        seed: seed of the pair sampler.
        metric: ``"l1"`` (sum of absolute differences, the field's definition) or ``"l2"``.

    Returns:
        Mean pair distance in feature units (0 when all samples are identical).

    Raises:
        ValueError: on a wrong shape, fewer than 2 samples, ``n_pairs < 1`` or unknown metric.
    """
    x = np.asarray(feats, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"expected features of shape (N, D), got {x.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"need at least 2 samples for diversity, got {x.shape[0]}")
    if n_pairs < 1:
        raise ValueError(f"n_pairs must be >= 1, got {n_pairs}")
    if metric not in _METRICS:
        raise ValueError(f"unknown diversity metric {metric!r} (known: {', '.join(_METRICS)})")
    i, j = _random_pairs(x.shape[0], n_pairs, seed)
    delta = x[i] - x[j]
    dist = np.abs(delta).sum(axis=1) if metric == "l1" else np.linalg.norm(delta, axis=1)
    return float(dist.mean())


def diversity_spread(
    feats: np.ndarray,
    n_pairs: int = 1000,
    seeds: Sequence[int] | int = 10,
    metric: str = "l1",
) -> tuple[float, float]:
    """Mean and standard deviation of :func:`diversity` over repeats with different seeds.

    The paper reports the average of many repeated measurements because one random pairing
    varies; this gives that average and its spread.

    Args:
        feats: ``(N, D)`` features, N >= 2.
        n_pairs: pairs per repeat.
        seeds: the seeds, or a count ``k`` meaning seeds ``0..k-1``.
        metric: ``"l1"`` or ``"l2"``.

    Returns:
        ``(mean, std)`` over repeats (population std, ``ddof=0``; 0 for one repeat).
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    if not seed_list:
        raise ValueError("need at least one seed")
    values = np.array([diversity(feats, n_pairs, s, metric) for s in seed_list])
    return float(values.mean()), float(values.std())


def take_diversity(takes: np.ndarray, metric: str = "l1") -> float:
    """Mean distance between the takes of the same input (diversity across seeds).

    For every window, the mean distance over all pairs of its ``K`` takes (generated from the
    same speech and labels with different seeds), averaged over windows. Deterministic
    generation gives exactly 0.

    Args:
        takes: ``(K, W, D)`` embedder features of ``K >= 2`` takes of the same ``W`` windows.
        metric: ``"l1"`` (the field's diversity distance) or ``"l2"``.

    Returns:
        The mean pairwise distance.
    """
    takes = np.asarray(takes, np.float64)
    if takes.ndim != 3 or takes.shape[0] < 2:
        raise ValueError(f"takes must be (K >= 2, W, D), got {takes.shape}")
    if metric not in _METRICS:
        raise ValueError(f"metric must be one of {_METRICS}, got {metric!r}")
    i, j = np.triu_indices(takes.shape[0], k=1)
    diff = takes[i] - takes[j]  # (pairs, W, D)
    dist = np.abs(diff).sum(-1) if metric == "l1" else np.sqrt((diff**2).sum(-1))
    return float(dist.mean())


def l1div(positions: np.ndarray) -> float:
    """BEAT/EMAGE "L1Div" of one generated sequence (``peers-and-metrics.md`` §3.3).

    ``sum_{t,j,c} |x_tjc - mean_t(x)_jc| / T``: the summed absolute deviation from the
    sequence's mean pose, per frame. Higher means more varied motion. Not comparable with
    :func:`diversity`.

    Args:
        positions: ``(T, J, 3)`` (or ``(T, F)``) joint positions of one sequence.

    Returns:
        L1Div in position units.
    """
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim < 2 or x.shape[0] < 1:
        raise ValueError(f"expected positions of shape (T, J, 3), got {x.shape}")
    return float(np.abs(x - x.mean(axis=0)).sum() / x.shape[0])
