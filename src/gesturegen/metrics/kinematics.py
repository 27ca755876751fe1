"""Kinematic statistics of motion: joint speed, jerk, bone-length error, velocity at chunk joins.

Positions are ``(..., T, J, 3)`` in the motion's units (metres-like), time in frames at ``fps``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from gesturegen.skeleton import UPPER_BODY, Skeleton, bone_lengths


def _positions(positions: np.ndarray, min_frames: int) -> np.ndarray:
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim < 3 or x.shape[-1] != 3:
        raise ValueError(f"expected positions of shape (..., T, J, 3), got {x.shape}")
    if x.shape[-3] < min_frames:
        raise ValueError(f"need at least {min_frames} frames, got {x.shape[-3]}")
    return x


def joint_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """Per-frame, per-joint speed ``(..., T, J)`` in units/s.

    Velocity by central differences ``(p[t+1] - p[t-1]) / (2 dt)`` inside, forward and backward
    differences at the two ends (as EMAGE's beat detector, ``peers-and-metrics.md`` §3.2), then
    the Euclidean norm over xyz.

    Args:
        positions: ``(..., T, J, 3)``, T >= 2.
        fps: frame rate.
    """
    x = _positions(positions, 2)
    vel = np.gradient(x, 1.0 / fps, axis=-3)  # central inside, one-sided at the ends
    return np.linalg.norm(vel, axis=-1)


def mean_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """Mean speed of every joint ``(J,)`` in units/s, over time and any leading axes.

    Args:
        positions: ``(..., T, J, 3)``, T >= 2.
        fps: frame rate.
    """
    speed = joint_speed(positions, fps)
    return speed.reshape(-1, speed.shape[-1]).mean(axis=0)


def dataset_mean_speed(clips: Iterable[np.ndarray], fps: float) -> np.ndarray:
    """Frame-weighted mean per-joint speed ``(J,)`` over clips of different lengths.

    This is the normaliser of the EMAGE-style beat consistency (``mean_speed`` argument of
    :func:`gesturegen.metrics.beat.motion_beats`); compute it on ground-truth motion. Clips are
    differentiated separately, never across clip boundaries.

    Args:
        clips: ``(T_i, J, 3)`` position arrays at ``fps`` (clips with T_i < 2 are skipped).
        fps: frame rate of all clips.
    """
    total, frames = None, 0
    for clip in clips:
        x = np.asarray(clip, dtype=np.float64)
        if x.shape[0] < 2:
            continue
        s = joint_speed(x, fps).sum(axis=0)
        total = s if total is None else total + s
        frames += x.shape[0]
    if total is None:
        raise ValueError("no clip with at least 2 frames")
    return total / frames


def jerk(positions: np.ndarray, fps: float) -> float:
    """Mean jerk magnitude in units/s^3: ``mean ||d^3 p / dt^3||`` by third finite differences.

    Args:
        positions: ``(..., T, J, 3)``, T >= 4.
        fps: frame rate.
    """
    x = _positions(positions, 4)
    third = np.diff(x, n=3, axis=-3) * fps**3
    return float(np.linalg.norm(third, axis=-1).mean())


def bone_length_error(
    positions: np.ndarray,
    skeleton: Skeleton = UPPER_BODY,
    reference_lengths: np.ndarray | None = None,
) -> float:
    """Mean relative bone-length error ``mean |l - l_ref| / l_ref`` over frames and bones.

    The root (whose "bone" is its offset from the origin) is excluded.

    Args:
        positions: ``(..., T, J, 3)`` (or ``(..., J, 3)``) positions on ``skeleton``.
        skeleton: the kinematic tree (default the 53-joint upper body).
        reference_lengths: ``(J,)`` lengths to compare with; default the skeleton's template
            lengths (pass e.g. a ground-truth clip's mean lengths when the units differ).

    Returns:
        Dimensionless relative error (0 for exact lengths).
    """
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim < 2 or x.shape[-2:] != (skeleton.n_joints, 3):
        raise ValueError(f"expected positions (..., {skeleton.n_joints}, 3), got {x.shape}")
    ref = skeleton.bone_lengths if reference_lengths is None else reference_lengths
    ref = np.asarray(ref, dtype=np.float64)
    bones = skeleton.parents >= 0
    if (ref[bones] <= 0).any():
        raise ValueError("reference bone lengths must be > 0")
    lengths = bone_lengths(x, skeleton)[..., bones]
    return float((np.abs(lengths - ref[bones]) / ref[bones]).mean())


def velocity_at_joins(
    positions: np.ndarray, join_frames: Sequence[int], fps: float = 1.0
) -> tuple[float, float]:
    """Velocity across chunk joins vs. inside chunks, for the long-form seam test.

    The step speed of frame ``t`` is ``max_j ||p[t+1, j] - p[t, j]|| * fps`` (the fastest joint,
    so a single popping joint shows). A join at frame ``k`` (the first frame of a new chunk) is
    the step ``k-1 -> k``; all other steps are "inside".

    Args:
        positions: ``(T, J, 3)`` one long generated sequence.
        join_frames: first frame index of every chunk after the first, each in ``1..T-1``.
        fps: frame rate; the default 1 gives units per frame.

    Returns:
        ``(max step speed at the joins, 99th percentile of the step speed inside)``.
    """
    x = _positions(positions, 2)
    if x.ndim != 3:
        raise ValueError(f"expected one sequence (T, J, 3), got {x.shape}")
    steps = np.linalg.norm(np.diff(x, axis=0), axis=-1).max(axis=-1) * fps  # (T-1,)
    joins = np.asarray(sorted(set(int(k) for k in join_frames)), dtype=np.int64)
    if joins.size == 0:
        raise ValueError("no join frames given")
    if joins.min() < 1 or joins.max() > x.shape[0] - 1:
        raise ValueError(f"join frames must lie in 1..{x.shape[0] - 1}, got {joins.tolist()}")
    is_join = np.zeros(steps.shape[0], dtype=bool)
    is_join[joins - 1] = True
    if is_join.all():
        raise ValueError("every step is a join; nothing inside to compare with")
    return float(steps[is_join].max()), float(np.percentile(steps[~is_join], 99))
