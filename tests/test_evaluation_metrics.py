"""Closed-form tests of the join, FGD-interval and beat-normaliser metrics."""

from __future__ import annotations

import numpy as np
import pytest

from gesturegen.metrics import (
    beat_normalisers,
    dataset_mean_angle_change,
    dataset_mean_speed,
    fgd,
    fgd_bootstrap,
    jerk,
    join_kinematics,
    merge_beat_normalisers,
    pooled_rest_reversion,
    rest_distance,
    rest_reversion_distances,
    span_jerks,
    velocity_at_joins,
)
from gesturegen.skeleton import UPPER_BODY


def _line(values: np.ndarray, joints: int = 2) -> np.ndarray:
    """``(T, J, 3)`` positions whose x coordinate is ``values`` for every joint."""
    x = np.zeros((len(values), joints, 3))
    x[:, :, 0] = np.asarray(values, float)[:, None]
    return x


def test_join_kinematics_on_a_jump():
    # constant velocity 1 unit/frame, plus a jump of 5 at frame 6 (the join)
    values = np.arange(12, dtype=float)
    values[6:] += 5.0
    pos = _line(values)
    k = join_kinematics(pos, [6], fps=10.0)
    np.testing.assert_allclose(k.join_speed, [60.0])  # (1 + 5) units per frame * 10 fps
    np.testing.assert_allclose(k.inside_speed, np.full(10, 10.0))
    # the span centred on the jump step: x[4..7] = 4, 5, 11, 12 -> 12 - 3*11 + 3*5 - 4 = -10
    np.testing.assert_allclose(k.join_jerk, [10.0 * 1000])
    np.testing.assert_allclose(k.inside_jerk, 0.0, atol=1e-9)
    assert len(k.inside_jerk) == 9 - 3  # 9 spans, 3 touch the join step
    # the same as the existing kinematics helpers
    assert k.join_speed.max() == pytest.approx(velocity_at_joins(pos, [6], 10.0)[0])
    assert k.join_jerk[0] == pytest.approx(jerk(pos[4:8], 10.0))
    spans = span_jerks(pos, 10.0)
    assert spans[2] == pytest.approx(jerk(pos[2:6], 10.0))


def test_join_kinematics_skips_jerk_at_the_edges_and_checks_joins():
    pos = _line(np.arange(6.0))
    k = join_kinematics(pos, [1, 5], fps=1.0)
    assert len(k.join_speed) == 2 and len(k.join_jerk) == 0
    with pytest.raises(ValueError):
        join_kinematics(pos, [6], fps=1.0)
    with pytest.raises(ValueError):
        join_kinematics(pos[:, 0], [2], fps=1.0)


def test_rest_reversion_closed_form():
    rest = np.zeros((2, 3))
    # distance 4 before the join at frame 4, then 1 (the chunk starts near the rest pose)
    pos = _line([4, 4, 4, 4, 1, 1, 1, 1, 2, 2])
    np.testing.assert_allclose(rest_distance(pos, rest), [4, 4, 4, 4, 1, 1, 1, 1, 2, 2])
    before, after = rest_reversion_distances(pos, [4, 8], rest, frames=2)
    np.testing.assert_allclose(before, [4.0, 1.0])
    np.testing.assert_allclose(after, [1.0, 2.0])
    assert pooled_rest_reversion(before, after) == pytest.approx(5.0 / 3.0)
    # frames=3: the join at 8 has only 2 frames after it and is skipped
    before, after = rest_reversion_distances(pos, [4, 8], rest, frames=3)
    np.testing.assert_allclose(before, [4.0])
    np.testing.assert_allclose(after, [1.0])
    # a continuous sequence gives 1
    flat = _line(np.full(8, 3.0))
    assert pooled_rest_reversion(*rest_reversion_distances(flat, [4], rest, 2)) == 1.0
    assert np.isnan(pooled_rest_reversion(np.zeros(0), np.zeros(0)))
    with pytest.raises(ValueError):
        rest_reversion_distances(pos, [4], np.zeros((3, 3)), 2)


def test_fgd_bootstrap_interval():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(300, 3)), rng.normal(0.5, 1.0, size=(300, 3))
    lo, hi = fgd_bootstrap(a, b, n_resamples=200, seed=1)
    assert lo < fgd(a, b) < hi
    assert (lo, hi) == fgd_bootstrap(a, b, n_resamples=200, seed=1)  # seeded
    assert fgd_bootstrap(a, a[::-1].copy(), n_resamples=50)[0] >= 0.0
    same = np.tile([[1.0, 2.0]], (5, 1))
    assert fgd_bootstrap(same, same, n_resamples=10) == (0.0, 0.0)
    with pytest.raises(ValueError):
        fgd_bootstrap(a, b, level=1.0)


def test_beat_normalisers_equal_the_dataset_means_and_merge():
    rng = np.random.default_rng(0)
    clips = [rng.normal(size=(t, UPPER_BODY.n_joints, 3)) for t in (5, 9, 1)]
    n = beat_normalisers(clips, fps=15.0)
    np.testing.assert_allclose(n.mean_speed, dataset_mean_speed(clips, 15.0))
    np.testing.assert_allclose(n.mean_angle_change, dataset_mean_angle_change(clips))
    assert (n.n_frames, n.n_steps) == (14, 12)
    merged = merge_beat_normalisers([beat_normalisers([c], 15.0) for c in clips[:2]])
    np.testing.assert_allclose(merged.mean_speed, n.mean_speed)
    np.testing.assert_allclose(merged.mean_angle_change, n.mean_angle_change)
    with pytest.raises(ValueError):
        beat_normalisers(clips[2:], 15.0)
