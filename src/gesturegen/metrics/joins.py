"""Chunk joins of long-form generation: seam kinematics and rest reversion (review item M9).

Long audio is generated chunk by chunk; a *join* is the first frame ``k`` of a chunk after the
first. These functions read one ``(T, J, 3)`` position sequence and the join frames; to judge
the model rather than the pipeline's join blending, pass the **unblended** sequence (the raw
generator output of every chunk, tiled without blending:
:func:`gesturegen.evaluation.joins.unblended_sequence`).

* Step speed of frame ``t``: ``max_j ||p[t+1, j] - p[t, j]|| * fps`` (the fastest joint, as
  :func:`~gesturegen.metrics.kinematics.velocity_at_joins`). The join step of ``k`` is
  ``k-1 -> k``; every other step is *inside*.
* Span jerk of frame ``t``: :func:`~gesturegen.metrics.kinematics.jerk` of the four frames
  ``t..t+3`` (third difference, norm over xyz, mean over joints, units/s^3). The join span of
  ``k`` is the one centred on its join step (``t = k - 2``); inside spans touch no join step.
* Rest reversion at join ``k`` with ``K`` frames: ``d_before / d_after``, where
  ``d_after`` is the mean distance to the rest pose (mean over joints of
  ``||p[t, j] - rest_j||``) of the first ``K`` frames of the new chunk (``k..k+K-1``) and
  ``d_before`` that of the previous chunk's last ``K`` frames (``k-K..k-1``). Pooled over joins
  as ``sum(d_before) / sum(d_after)``. **1: no reversion; > 1: chunks start closer to the rest
  pose than the previous chunk ended** (the paper's "reverting to a resting position", which the
  aPN is meant to prevent); < 1: chunks start farther from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gesturegen.metrics.kinematics import _positions


@dataclass(frozen=True)
class JoinKinematics:
    """Step speeds and span jerks of one sequence, split into joins and inside.

    Attributes:
        join_speed: ``(n_joins,)`` step speed at every join, units/s.
        inside_speed: ``(n_inside,)`` step speed of every other step, units/s.
        join_jerk: ``(n_jerk_joins,)`` jerk of the span centred on every join step (joins
            with at least 2 frames before and 1 after), units/s^3.
        inside_jerk: ``(n_inside_spans,)`` jerk of every span touching no join step.
    """

    join_speed: np.ndarray
    inside_speed: np.ndarray
    join_jerk: np.ndarray
    inside_jerk: np.ndarray


def _sequence(positions: np.ndarray, min_frames: int) -> np.ndarray:
    x = _positions(positions, min_frames)
    if x.ndim != 3:
        raise ValueError(f"expected one sequence (T, J, 3), got {x.shape}")
    return x


def _joins(join_frames: Sequence[int], n_frames: int) -> np.ndarray:
    joins = np.asarray(sorted(set(int(k) for k in join_frames)), dtype=np.int64)
    if joins.size and (joins.min() < 1 or joins.max() > n_frames - 1):
        raise ValueError(f"join frames must lie in 1..{n_frames - 1}, got {joins.tolist()}")
    return joins


def step_speeds(positions: np.ndarray, fps: float = 1.0) -> np.ndarray:
    """Step speed ``(T-1,)`` of the fastest joint: ``max_j ||p[t+1, j] - p[t, j]|| * fps``.

    Args:
        positions: ``(T, J, 3)``, T >= 2.
        fps: frame rate (the default 1 gives units per frame).
    """
    x = _sequence(positions, 2)
    return np.linalg.norm(np.diff(x, axis=0), axis=-1).max(axis=-1) * fps


def span_jerks(positions: np.ndarray, fps: float) -> np.ndarray:
    """Jerk ``(T-3,)`` of every four-frame span ``t..t+3``: ``jerk(positions[t:t+4], fps)``.

    Args:
        positions: ``(T, J, 3)``, T >= 4.
        fps: frame rate.
    """
    x = _sequence(positions, 4)
    third = np.diff(x, n=3, axis=0) * fps**3  # (T-3, J, 3)
    return np.linalg.norm(third, axis=-1).mean(axis=-1)


def join_kinematics(
    positions: np.ndarray, join_frames: Sequence[int], fps: float
) -> JoinKinematics:
    """Step speeds and span jerks at the joins and inside the chunks (module docstring).

    Args:
        positions: ``(T, J, 3)`` one sequence, T >= 4.
        join_frames: first frame of every chunk after the first, each in ``1..T-1``.
        fps: frame rate.

    Returns:
        The :class:`JoinKinematics`; pool several clips by concatenating its arrays.

    Raises:
        ValueError: on a wrong shape, fewer than 4 frames or a join outside ``1..T-1``.
    """
    x = _sequence(positions, 4)
    t = x.shape[0]
    joins = _joins(join_frames, t)
    speed = step_speeds(x, fps)  # (T-1,) step i: frame i -> i+1
    is_join_step = np.zeros(t - 1, dtype=bool)
    is_join_step[joins - 1] = True
    spans = span_jerks(x, fps)  # (T-3,) span i: steps i, i+1, i+2
    touches = is_join_step[:-2] | is_join_step[1:-1] | is_join_step[2:]
    centred = joins[(joins >= 2) & (joins <= t - 2)] - 2
    return JoinKinematics(
        join_speed=speed[is_join_step],
        inside_speed=speed[~is_join_step],
        join_jerk=spans[centred],
        inside_jerk=spans[~touches],
    )


def rest_distance(positions: np.ndarray, rest_pose: np.ndarray) -> np.ndarray:
    """Distance ``(T,)`` of every frame to the rest pose: mean over joints of ``||p - rest||``.

    Args:
        positions: ``(T, J, 3)``.
        rest_pose: ``(J, 3)`` (e.g. the dataset's mean pose).
    """
    x = _sequence(positions, 1)
    rest = np.asarray(rest_pose, dtype=np.float64)
    if rest.shape != x.shape[1:]:
        raise ValueError(f"rest pose {rest.shape} does not match positions {x.shape}")
    return np.linalg.norm(x - rest, axis=-1).mean(axis=-1)


def rest_reversion_distances(
    positions: np.ndarray, join_frames: Sequence[int], rest_pose: np.ndarray, frames: int
) -> tuple[np.ndarray, np.ndarray]:
    """Distances to the rest pose before and after every join (module docstring).

    Joins without ``frames`` frames on both sides (``frames <= k <= T - frames``) are skipped.

    Args:
        positions: ``(T, J, 3)`` one sequence.
        join_frames: first frame of every chunk after the first, each in ``1..T-1``.
        rest_pose: ``(J, 3)``.
        frames: K, frames averaged on each side, >= 1.

    Returns:
        ``(d_before, d_after)``, both ``(n,)``: the mean rest distance of frames ``k-K..k-1``
        and of frames ``k..k+K-1`` of every usable join ``k``.
    """
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    dist = rest_distance(positions, rest_pose)
    t = dist.shape[0]
    joins = _joins(join_frames, max(t, 2)) if t >= 2 else np.zeros(0, np.int64)
    joins = joins[(joins >= frames) & (joins <= t - frames)]
    csum = np.concatenate([[0.0], np.cumsum(dist)])
    before = (csum[joins] - csum[joins - frames]) / frames
    after = (csum[joins + frames] - csum[joins]) / frames
    return before, after


def pooled_rest_reversion(d_before: np.ndarray, d_after: np.ndarray) -> float:
    """``sum(d_before) / sum(d_after)`` over joins (> 1: chunks start nearer the rest pose).

    Returns NaN when there is no join or ``sum(d_after)`` is 0.
    """
    before, after = np.asarray(d_before, np.float64), np.asarray(d_after, np.float64)
    if before.shape != after.shape:
        raise ValueError(f"shapes differ: {before.shape} vs {after.shape}")
    total = after.sum()
    if before.size == 0 or total <= 0:
        return float("nan")
    return float(before.sum() / total)
