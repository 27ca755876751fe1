"""LabelRecognizer: motion -> per-frame class of every categorical label group.

Used for **control accuracy**: trained on ground-truth motion of the annotated training split,
then applied to generated motion and compared with the requested labels
(:mod:`gesturegen.metrics.control`).

Every frame's input is its normalised direction vectors and their velocity (first difference
over time, computed here; the first frame repeats the second frame's velocity). A 1x1
projection, a stack of dilated residual temporal convolutions (no normalisation across the
batch; dilations 1, 2, 4, ...; "same" padding, non-causal), a per-frame LayerNorm and one
linear head per categorical group give logits ``(B, T, C_g + 1)`` (class 0 = "none").
Heads return logits: the loss applies ``cross_entropy`` once.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from einops import rearrange
from torch import nn

from gesturegen.config import RecognizerConfig
from gesturegen.modules.conv import ResStack1d


def frame_velocity(motion: torch.Tensor) -> torch.Tensor:
    """First differences over time, same length as the input.

    Args:
        motion: ``(B, T, J, 3)``.

    Returns:
        ``(B, T, J, 3)``: ``v[t] = x[t] - x[t - 1]`` for ``t >= 1``; ``v[0] = v[1]``
        (zeros when ``T == 1``).
    """
    if motion.shape[1] < 2:
        return torch.zeros_like(motion)
    v = torch.diff(motion, dim=1)
    return torch.cat([v[:, :1], v], dim=1)


class LabelRecognizer(nn.Module):
    """Dilated temporal convs over directions + velocities -> logits per categorical group.

    Args:
        cfg: layer sizes.
        n_joints: ``J`` joints per frame.
        class_counts: ``C_g + 1`` for every categorical group, schema order (see
            :func:`gesturegen.models.apn.categorical_class_counts`).
    """

    def __init__(self, cfg: RecognizerConfig, n_joints: int, class_counts: Sequence[int]) -> None:
        super().__init__()
        if n_joints < 1:
            raise ValueError("n_joints must be >= 1")
        if not class_counts or min(class_counts) < 2:
            raise ValueError("class_counts must list C_g + 1 >= 2 per categorical group")
        self.n_joints = n_joints
        self.class_counts = tuple(int(c) for c in class_counts)
        c = cfg.channels
        self.input_proj = nn.Conv1d(2 * n_joints * 3, c, 1)
        self.blocks = ResStack1d(
            c,
            cfg.res_channels,
            cfg.n_blocks,
            kernel_size=cfg.kernel_size,
            dilation_growth=2,
            dropout=cfg.dropout,
        )
        self.out_norm = nn.Sequential(nn.LayerNorm(c), nn.Mish(), nn.Dropout(cfg.dropout))
        self.heads = nn.ModuleList(nn.Linear(c, n) for n in self.class_counts)

    def forward(self, motion: torch.Tensor) -> list[torch.Tensor]:
        """Per-frame logits.

        Args:
            motion: ``(B, T, J, 3)`` normalised direction vectors.

        Returns:
            One ``(B, T, C_g + 1)`` logits tensor per categorical group (schema order).
        """
        if motion.ndim != 4 or motion.shape[2:] != (self.n_joints, 3):
            raise ValueError(
                f"motion must be (B, T, {self.n_joints}, 3), got {tuple(motion.shape)}"
            )
        x = torch.cat([motion, frame_velocity(motion)], dim=-1)  # (B, T, J, 6)
        x = rearrange(x, "b t j c -> b (j c) t")
        x = self.blocks(self.input_proj(x))
        x = self.out_norm(rearrange(x, "b c t -> b t c"))
        return [head(x) for head in self.heads]

    @torch.no_grad()
    def predict(self, motion: torch.Tensor) -> torch.Tensor:
        """Most likely class per group and frame (call ``eval()`` first for dropout-free output).

        Args:
            motion: ``(B, T, J, 3)``.

        Returns:
            ``(B, G_cat, T)`` int64 class ids ``0..C_g`` (``G_cat = len(class_counts)``).
        """
        return torch.stack([lg.argmax(dim=-1) for lg in self(motion)], dim=1)
