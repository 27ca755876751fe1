"""The motion space as a torch module: normalise, denormalise and rebuild positions on device.

:class:`MotionSpaceModule` is the torch side of
:class:`gesturegen.data.motion_space.MotionSpace` (build it with ``MotionSpace.as_module()``):
the dataset statistics are buffers, so the module moves with ``.to(device)`` and the position
losses see the same conversion as inference.
"""

from __future__ import annotations

import numpy as np
import torch

from gesturegen.modules.kinematics import directions_to_positions_torch
from gesturegen.skeleton import Skeleton, mirror_directions


def rescale_bones_torch(directions: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Torch twin of :func:`gesturegen.skeleton.rescale_bones` over ``(..., J, 3)``.

    Every vector gets its template bone length; zero vectors stay zero.
    """
    lengths = torch.as_tensor(
        skeleton.bone_lengths, dtype=directions.dtype, device=directions.device
    )
    norm = directions.norm(dim=-1, keepdim=True)
    scale = torch.where(norm > 1e-12, lengths[:, None] / norm.clamp_min(1e-12), 0.0)
    return directions * scale


def decode_positions(raw: torch.Tensor, skeleton: Skeleton, rebone: bool = False) -> torch.Tensor:
    """Raw direction vectors ``(..., J, 3)`` -> positions ``(..., J, 3)`` (differentiable).

    Args:
        raw: denormalised child - parent vectors, root absolute.
        skeleton: the kinematic tree.
        rebone: rescale every vector to its template bone length first.
    """
    if rebone:
        raw = rescale_bones_torch(raw, skeleton)
    return directions_to_positions_torch(raw, skeleton.parents)


class MotionSpaceModule(torch.nn.Module):
    """Mean and std ``(J, 3)`` as non-persistent buffers, plus the skeleton.

    ``forward(x)`` denormalises (``x * std + mean`` over ``(..., J, 3)``), so the module can be
    passed wherever a ``denorm`` callable is expected; :meth:`decode` rebuilds positions.

    Args:
        mean: ``(J, 3)`` mean of the training directions.
        std: ``(J, 3)`` scale of the training directions.
        skeleton: the kinematic tree.
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, mean: np.ndarray, std: np.ndarray, skeleton: Skeleton) -> None:
        super().__init__()
        self.skeleton = skeleton
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32), False)
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32), False)

    def normalize(self, directions: torch.Tensor) -> torch.Tensor:
        """Raw directions ``(..., J, 3)`` -> model space."""
        return (directions - self.mean) / self.std

    def denormalize(self, normalized: torch.Tensor) -> torch.Tensor:
        """Model space ``(..., J, 3)`` -> raw directions."""
        return normalized * self.std + self.mean

    def forward(self, normalized: torch.Tensor) -> torch.Tensor:
        """Same as :meth:`denormalize`."""
        return self.denormalize(normalized)

    def decode(self, normalized: torch.Tensor, rebone: bool = False) -> torch.Tensor:
        """Model space ``(..., J, 3)`` -> positions ``(..., J, 3)`` (differentiable)."""
        return decode_positions(self.denormalize(normalized), self.skeleton, rebone)


class MotionMirror(torch.nn.Module):
    """Left-right mirror of model-space motion and its label rows (training augmentation).

    ``forward(motion, labels)``: ``motion (B, T, J, 3)`` normalised directions -> those of the
    mirror image (:func:`gesturegen.skeleton.mirror_directions` between ``space``'s
    denormalise and normalise); ``labels (B, G, T)`` -> rows permuted by ``label_order``
    (left/right groups exchanged).
    """

    label_order: torch.Tensor

    def __init__(self, space: MotionSpaceModule, label_order: np.ndarray) -> None:
        super().__init__()
        self.space = space
        self.register_buffer("label_order", torch.as_tensor(label_order, dtype=torch.long), False)

    def forward(
        self, motion: torch.Tensor, labels: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        raw = mirror_directions(self.space.denormalize(motion), self.space.skeleton)
        return self.space.normalize(raw), labels[:, self.label_order]
