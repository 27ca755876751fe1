"""Seed pose encoder: the M seed frames -> per-frame features over the whole window."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from gesturegen.modules.activations import Mish


class SeedPoseEncoder(nn.Module):
    """Seed frames ``(B, M, J, 3)`` -> ``(B, T, D)``: seed + constraint bit in rows ``< M``.

    Args:
        n_joints: joints J.
        hidden: MLP width.
        out_dim: output width D.
        dropout: dropout before each layer.
    """

    def __init__(self, n_joints: int, hidden: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.n_joints = n_joints
        self.out_dim = out_dim
        self.net = nn.Sequential(
            nn.Dropout(dropout),
            nn.Linear(n_joints * 3 + 1, hidden),
            Mish(),
            nn.Dropout(dropout),
            nn.Linear(hidden, out_dim),
            Mish(),
        )

    def forward(self, seed: Tensor, n_frames: int) -> Tensor:
        """Embed the seed, padded with zero rows (bit 0) to ``n_frames``.

        Args:
            seed: ``(B, M, J, 3)`` with ``M <= n_frames``.
            n_frames: T.

        Returns:
            ``(B, T, D)``.
        """
        b, m = seed.shape[:2]
        rows = torch.zeros(b, n_frames, self.n_joints * 3 + 1, device=seed.device, dtype=seed.dtype)
        rows[:, :m, :-1] = seed.reshape(b, m, -1)
        rows[:, :m, -1] = 1.0
        return self.net(rows)
