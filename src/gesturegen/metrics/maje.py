"""Joint-position errors against ground truth: MAJE (reference) and the Euclidean MPJPE.

The report's **MAJE** is :func:`maje`, exactly the reference's validation ``joint_mae``
(reference-implementation.md §5): after converting both motions to positions, the mean
absolute difference **per coordinate** over the generated (non-seed) frames and all joints,
``mean |p - q|`` over (clip, frame, joint, xyz). It is an L1 per coordinate, not a per-joint
Euclidean distance. :func:`mean_joint_position_error` is that Euclidean variant (MPJPE), offered
beside it and never labelled MAJE. Both are in position units of the inputs (the paper's 0.0081
is in the reference's normalised skeleton units, so compare only on the same scale).
"""

from __future__ import annotations

import numpy as np


def _select(
    pred_positions: np.ndarray, target_positions: np.ndarray, frames: slice | None
) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pred_positions, dtype=np.float64)
    q = np.asarray(target_positions, dtype=np.float64)
    if p.shape != q.shape:
        raise ValueError(f"prediction {p.shape} and target {q.shape} shapes differ")
    if p.ndim < 3 or p.shape[-1] != 3:
        raise ValueError(f"expected positions of shape (..., T, J, 3), got {p.shape}")
    if frames is not None:
        p, q = p[..., frames, :, :], q[..., frames, :, :]
    if p.size == 0:
        raise ValueError("no frames selected")
    return p, q


def maje(
    pred_positions: np.ndarray, target_positions: np.ndarray, frames: slice | None = None
) -> float:
    """Mean absolute joint error per coordinate (the reference's MAJE).

    Args:
        pred_positions: ``(N, T, J, 3)`` (or any ``(..., T, J, 3)``) generated positions.
        target_positions: same shape, ground-truth positions.
        frames: time slice to score; the evaluation passes ``slice(seed_frames, None)`` so that
            only generated frames count (reference: frames 4..33). ``None`` scores all frames.

    Returns:
        ``mean |pred - target|`` over all selected samples, frames, joints and coordinates.
    """
    p, q = _select(pred_positions, target_positions, frames)
    return float(np.abs(p - q).mean())


def mean_joint_position_error(
    pred_positions: np.ndarray, target_positions: np.ndarray, frames: slice | None = None
) -> float:
    """Mean per-joint Euclidean error (MPJPE), the Euclidean alternative to :func:`maje`.

    Args:
        pred_positions: ``(..., T, J, 3)`` generated positions.
        target_positions: same shape, ground-truth positions.
        frames: time slice to score (see :func:`maje`); ``None`` scores all frames.

    Returns:
        ``mean ||pred - target||_2`` over all selected samples, frames and joints.
    """
    p, q = _select(pred_positions, target_positions, frames)
    return float(np.linalg.norm(p - q, axis=-1).mean())
