"""Differentiable forward kinematics over the project's one skeleton tree (torch).

``directions_to_positions_torch`` is the torch twin of
:func:`gesturegen.skeleton.directions_to_positions`: each joint's position is its parent's
position plus its direction vector; the root keeps its vector as its position. The tree is
processed one depth level at a time (all joints of a level in one gather + add), so the cost is
``depth`` vectorised steps, not ``J`` Python steps.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F

from gesturegen.skeleton import Skeleton


@lru_cache(maxsize=8)
def _levels(parents: tuple[int, ...]) -> tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]:
    """Joints grouped by depth: ``((joints, their parents), ...)`` for depth 1, 2, ..."""
    depth = [-1] * len(parents)
    for _ in range(len(parents)):
        for j, p in enumerate(parents):
            if depth[j] < 0 and (p < 0 or depth[p] >= 0):
                depth[j] = 0 if p < 0 else depth[p] + 1
    if min(depth) < 0:
        raise ValueError("parents do not form a tree rooted at a joint with parent -1")
    out = []
    for d in range(1, max(depth) + 1):
        joints = tuple(j for j in range(len(parents)) if depth[j] == d)
        out.append((joints, tuple(parents[j] for j in joints)))
    return tuple(out)


def directions_to_positions_torch(
    dirs: torch.Tensor, parents: np.ndarray | torch.Tensor | tuple[int, ...]
) -> torch.Tensor:
    """Direction vectors ``(..., J, 3)`` -> positions ``(..., J, 3)`` (differentiable).

    Args:
        dirs: child - parent vectors per joint; roots (parent -1) hold absolute positions.
        parents: ``(J,)`` parent index per joint, ``-1`` for the root.

    Returns:
        Joint positions, same shape and dtype as ``dirs``.
    """
    par = tuple(int(p) for p in (parents.tolist() if hasattr(parents, "tolist") else parents))
    if dirs.shape[-2] != len(par):
        raise ValueError(f"dirs have {dirs.shape[-2]} joints, parents {len(par)}")
    pos = dirs
    for joints, pj in _levels(par):
        idx = torch.tensor(joints, device=dirs.device)
        pidx = torch.tensor(pj, device=dirs.device)
        pos = pos.index_copy(-2, idx, pos.index_select(-2, pidx) + dirs.index_select(-2, idx))
    return pos


def hand_frame_keypoints(pos: torch.Tensor, skeleton: Skeleton, side: str) -> torch.Tensor:
    """One hand's keypoints relative to its wrist, in the hand's own frame (differentiable).

    The frame: the finger axis (wrist -> middle knuckle), the lateral axis (pinky -> index
    knuckle, made orthogonal to the first) and their cross product. So the result describes
    the hand's shape whatever way the hand points.

    Args:
        pos: ``(..., J, 3)`` joint positions.
        skeleton: the kinematic tree; its part ``{side}_hand`` (the K keypoints) and joints
            ``{side}_wrist``, ``{side}_middle_1``, ``{side}_index_1``, ``{side}_pinky_1``.
        side: ``"left"`` or ``"right"``.

    Returns:
        ``(..., K, 3)`` keypoint coordinates along (finger axis, lateral axis, normal).
    """
    idx = skeleton.index
    wrist, middle = idx(f"{side}_wrist"), idx(f"{side}_middle_1")
    index, pinky = idx(f"{side}_index_1"), idx(f"{side}_pinky_1")
    hand = list(range(skeleton.n_joints)[skeleton.parts[f"{side}_hand"]])
    origin = pos[..., wrist, :]
    frame = hand_frame(pos[..., middle, :] - origin, pos[..., index, :] - pos[..., pinky, :])
    rel = pos[..., hand, :] - origin[..., None, :]
    return torch.einsum("...kc,...cf->...kf", rel, frame)


def hand_frame(finger: torch.Tensor, lateral: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` a hand's own frame, its columns the finger axis, the lateral axis and
    their normal: ``finger`` (wrist -> middle knuckle) normalised, ``lateral`` (pinky ->
    index knuckle, ``(..., 3)``) made orthogonal to it and normalised, and their cross product.
    The one convention of the hand-frame loss, the recogniser's hand features and the finger
    head."""
    axis = F.normalize(finger, dim=-1)
    lateral = F.normalize(lateral - (lateral * axis).sum(-1, keepdim=True) * axis, dim=-1)
    return torch.stack([axis, lateral, torch.cross(axis, lateral, dim=-1)], -1)


def axis_angle_matrix(omega: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` rotation matrices of axis-angle vectors ``omega (..., 3)`` (the exponential
    of their skew matrices; zero: the identity). The turns of the finger head and the arm head."""
    x, y, z = omega.unbind(-1)
    zero = torch.zeros_like(x)
    skew = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1)
    return torch.linalg.matrix_exp(skew.view(*omega.shape[:-1], 3, 3))
