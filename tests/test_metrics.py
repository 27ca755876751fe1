"""Fréchet distance / FGD, diversity, MAJE and kinematic metrics against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from gesturegen.metrics import (
    bone_length_error,
    dataset_mean_speed,
    diversity,
    diversity_spread,
    fgd,
    frechet_distance,
    frechet_from_stats,
    gaussian_stats,
    jerk,
    l1div,
    maje,
    mean_joint_position_error,
    mean_speed,
    velocity_at_joins,
)
from gesturegen.skeleton import UPPER_BODY, template_pose


def _scipy_frechet(a: np.ndarray, b: np.ndarray) -> float:
    """The straightforward pytorch-fid style implementation."""
    mu1, mu2 = a.mean(0), b.mean(0)
    s1, s2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean = scipy.linalg.sqrtm(s1 @ s2)
    covmean = np.real(covmean)
    diff = mu1 - mu2
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def _features(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    mix = rng.normal(size=(d, d)) / np.sqrt(d)
    return rng.normal(size=(n, d)) @ mix + rng.normal(size=d)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dim", [8, 16, 32])
def test_frechet_matches_scipy_sqrtm(seed: int, dim: int) -> None:
    rng = np.random.default_rng(seed)
    a = _features(rng, 300, dim)
    b = _features(rng, 250, dim) * 1.3 + 0.2
    ours, ref = frechet_distance(a, b), _scipy_frechet(a, b)
    assert ours == pytest.approx(ref, rel=1e-6)
    mu_a, s_a = gaussian_stats(a)
    mu_b, s_b = gaussian_stats(b)
    assert frechet_from_stats(mu_a, s_a, mu_b, s_b) == pytest.approx(ours, rel=1e-12)


def test_frechet_identical_sets_is_zero() -> None:
    x = _features(np.random.default_rng(3), 200, 16)
    scale = np.trace(np.cov(x, rowvar=False))
    assert abs(frechet_distance(x, x)) < 1e-8 * scale
    assert fgd(x, x) == frechet_distance(x, x)


def test_frechet_constant_shift_is_squared_shift() -> None:
    rng = np.random.default_rng(4)
    x = _features(rng, 200, 12)
    shift = rng.normal(size=12) * 2.0
    assert frechet_distance(x, x + shift) == pytest.approx(float(shift @ shift), rel=1e-8)


def test_frechet_shifted_gaussians_closed_form() -> None:
    # N(m1, s1^2 I) vs N(m2, s2^2 I): |m1-m2|^2 + D (s1 - s2)^2 for the fitted statistics.
    d = 6
    mu1, mu2 = np.zeros(d), np.full(d, 0.5)
    s1, s2 = np.eye(d) * 4.0, np.eye(d) * 1.0
    expected = float((mu1 - mu2) @ (mu1 - mu2)) + d * (2.0 - 1.0) ** 2
    assert frechet_from_stats(mu1, s1, mu2, s2) == pytest.approx(expected, rel=1e-12)


def test_frechet_symmetric() -> None:
    rng = np.random.default_rng(5)
    a, b = _features(rng, 100, 10), _features(rng, 80, 10) + 1.0
    assert frechet_distance(a, b) == pytest.approx(frechet_distance(b, a), rel=1e-9)


@pytest.mark.parametrize("n", [3, 10])
def test_frechet_rank_deficient_is_finite_real_nonnegative(n: int) -> None:
    rng = np.random.default_rng(6)
    d = 24  # N < D: singular covariances
    a, b = rng.normal(size=(n, d)), rng.normal(size=(n, d)) * 1e-4
    low_rank = rng.normal(size=(50, 2)) @ rng.normal(size=(2, d))  # rank 2 of 24
    for x, y in ((a, b), (a, a), (low_rank, low_rank + 1e-9), (low_rank, a)):
        value = frechet_distance(x, y)
        assert isinstance(value, float)
        assert np.isfinite(value) and value >= 0.0
    assert frechet_distance(low_rank, low_rank) < 1e-8 * np.trace(np.cov(low_rank, rowvar=False))


def test_frechet_never_negative_on_near_identical_sets() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = _features(rng, 40, 32)
        assert frechet_distance(x, x + 1e-12) >= 0.0


def test_frechet_rejects_degenerate_input() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        frechet_distance(np.zeros((1, 4)), np.zeros((5, 4)))
    with pytest.raises(ValueError, match="dimensions differ"):
        frechet_distance(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="NaN"):
        frechet_distance(np.full((3, 2), np.nan), np.zeros((3, 2)))


def test_diversity_identical_samples_is_zero() -> None:
    x = np.tile(np.arange(8.0), (20, 1))
    assert diversity(x) == 0.0
    assert diversity(x, metric="l2") == 0.0


def test_diversity_two_points_closed_form() -> None:
    x = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 2.0]])
    assert diversity(x, n_pairs=50) == pytest.approx(5.0)  # L1: 1 + 2 + 2
    assert diversity(x, n_pairs=50, metric="l2") == pytest.approx(3.0)


def test_diversity_reproducible_and_pairs_distinct() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(30, 16))
    assert diversity(x, seed=3) == diversity(x, seed=3)
    assert diversity(x, seed=3) != diversity(x, seed=4)
    # the mean over many pairs approaches the exact mean over all ordered distinct pairs
    all_pairs = np.abs(x[:, None] - x[None, :]).sum(-1)
    exact = all_pairs.sum() / (30 * 29)
    assert diversity(x, n_pairs=200_000) == pytest.approx(exact, rel=0.01)


def test_diversity_scales_and_spread() -> None:
    x = np.random.default_rng(1).normal(size=(50, 8))
    assert diversity(2 * x) == pytest.approx(2 * diversity(x))
    mean, std = diversity_spread(x, n_pairs=1000, seeds=5)
    values = [diversity(x, 1000, s) for s in range(5)]
    assert mean == pytest.approx(np.mean(values)) and std == pytest.approx(np.std(values))
    assert std > 0
    with pytest.raises(ValueError):
        diversity(x[:1])
    with pytest.raises(ValueError):
        diversity(x, metric="cosine")


def test_l1div_closed_form() -> None:
    x = np.zeros((4, 2, 3))
    x[::2, 0, 0] = 1.0  # joint 0 x alternates 1, 0: deviation 0.5 every frame
    assert l1div(x) == pytest.approx(0.5)
    assert l1div(np.ones((5, 2, 3))) == 0.0


def test_maje_per_coordinate_vs_euclidean() -> None:
    target = np.zeros((2, 6, 3, 3))
    pred = target.copy()
    pred[..., 0] += 3.0
    pred[..., 1] += 4.0  # |d| per coordinate (3, 4, 0), Euclidean 5
    assert maje(pred, target) == pytest.approx(7.0 / 3.0)
    assert mean_joint_position_error(pred, target) == pytest.approx(5.0)
    seeded = pred.copy()
    seeded[:, :4] = target[:, :4]  # perfect seed frames
    assert maje(seeded, target, frames=slice(4, None)) == pytest.approx(7.0 / 3.0)
    assert maje(seeded, target) == pytest.approx(7.0 / 9.0)
    with pytest.raises(ValueError):
        maje(pred[:, :3], target)


def test_mean_speed_and_jerk_closed_forms() -> None:
    fps = 15.0
    t = np.arange(30) / fps
    x = np.zeros((30, 2, 3))
    x[:, 0, 0] = 0.5 * t  # constant velocity 0.5 units/s
    speed = mean_speed(x, fps)
    assert speed == pytest.approx([0.5, 0.0])
    assert jerk(x, fps) == pytest.approx(0.0, abs=1e-9)
    x[:, 1, 1] = t**3  # third derivative 6
    assert jerk(x, fps) == pytest.approx(3.0)  # mean over the two joints of (0, 6)
    pooled = dataset_mean_speed([x[:10], x[10:]], fps)
    assert pooled[0] == pytest.approx(0.5)


def test_bone_length_error() -> None:
    pose = template_pose(UPPER_BODY)
    assert bone_length_error(pose) == pytest.approx(0.0, abs=1e-6)
    scaled = pose * 1.1  # every bone 10 % long (the root offset is excluded)
    assert bone_length_error(scaled[None].repeat(3, 0)) == pytest.approx(0.1, rel=1e-5)


def test_velocity_at_joins_finds_a_seam() -> None:
    t = np.linspace(0, 4 * np.pi, 120)
    x = np.zeros((120, 3, 3))
    x[:, :, 0] = np.sin(t)[:, None]
    smooth_join, smooth_inside = velocity_at_joins(x, [40, 80], fps=15.0)
    assert smooth_join <= smooth_inside * 1.01
    x[80:] += 0.5  # a jump entering chunk 3
    jump_join, jump_inside = velocity_at_joins(x, [40, 80], fps=15.0)
    assert jump_join > 5 * jump_inside
    with pytest.raises(ValueError):
        velocity_at_joins(x, [0])


def test_take_diversity_closed_form():
    from gesturegen.metrics import take_diversity

    base = np.random.default_rng(0).normal(size=(5, 4))
    shift = np.array([1.0, -2.0, 0.5, 0.0])
    two = np.stack([base, base + shift])
    assert take_diversity(two) == pytest.approx(3.5)  # sum |shift|
    assert take_diversity(two, metric="l2") == pytest.approx(np.sqrt(5.25))
    three = np.stack([base, base + shift, base + 2 * shift])  # pairs: 1, 1, 2 shifts
    assert take_diversity(three) == pytest.approx(3.5 * 4 / 3)
    assert take_diversity(np.stack([base, base, base])) == 0.0
    with pytest.raises(ValueError):
        take_diversity(base[None])
