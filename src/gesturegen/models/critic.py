"""MotionCritic: the conditional WGAN-div critic over motion windows.

Every frame gets one feature vector: the sum of linear projections of the motion frame
``(J * 3)``, the frame's audio and text features, and a small MLP over the frame's labels
(``[value, annotated]`` per group, where unannotated ``-1`` values become 0 with mask 0), plus a
learned position embedding per frame. Dilated residual temporal convolutions (dilations 1, 2,
4, ...) mix the frames, and an MLP over the flattened sequence gives one unbounded score.

No BatchNorm and no RNN: the WGAN-div penalty differentiates the critic's input gradient
again (double backward), which cuDNN RNNs do not support and BatchNorm would couple samples.
For the same reason every activation comes from one ``activation`` factory: the builder passes
:class:`~gesturegen.modules.activations.StableMish` (``critic.activation``), whose second
derivatives stay finite where the fused ``nn.Mish`` gives NaN.

Conditions must be frame-aligned by the caller: ``audio_feats`` and ``text_feats`` are
``(B, T, ·)`` at the motion frame rate (e.g. :meth:`AudioCodec.frame_latents` and the per-frame
text features), ``labels`` the ``(B, G, T)`` label rows of the same window.
"""

from __future__ import annotations

import torch
from torch import nn

from gesturegen.config import CriticConfig
from gesturegen.modules.activations import ActivationFactory
from gesturegen.modules.conv import ResStack1d


class MotionCritic(nn.Module):
    """Conditional critic ``D(motion | audio, text, labels) -> (B,)``.

    Args:
        cfg: layer sizes.
        n_joints: joints ``J``.
        window_frames: frames ``T`` per window (fixed: the head sees the whole sequence).
        audio_dim: per-frame audio feature size (0: no audio input).
        text_dim: per-frame text feature size (0: no text input).
        label_dim: label groups ``G`` (0: no label input).
        activation: factory of every activation of the critic (conv blocks included).
    """

    def __init__(
        self,
        cfg: CriticConfig,
        n_joints: int,
        window_frames: int,
        audio_dim: int,
        text_dim: int,
        label_dim: int,
        *,
        activation: ActivationFactory,
    ) -> None:
        super().__init__()
        c = cfg.channels
        self.n_joints = n_joints
        self.window_frames = window_frames
        self.audio_dim = audio_dim
        self.text_dim = text_dim
        self.label_dim = label_dim
        self.motion_in = nn.Linear(n_joints * 3, c)
        self.audio_in = nn.Linear(audio_dim, c, bias=False) if audio_dim > 0 else None
        self.text_in = nn.Linear(text_dim, c, bias=False) if text_dim > 0 else None
        self.label_in = (
            nn.Sequential(
                nn.Linear(2 * label_dim, cfg.label_hidden),
                activation(),
                nn.Linear(cfg.label_hidden, c, bias=False),
            )
            if label_dim > 0
            else None
        )
        self.position = nn.Parameter(torch.zeros(window_frames, c))
        nn.init.normal_(self.position, std=0.02)
        self.temporal = nn.Sequential(
            ResStack1d(
                c, cfg.res_channels, cfg.n_blocks, cfg.kernel_size, 2, cfg.dropout, activation
            ),
            activation(),
        )
        self.head = nn.Sequential(
            nn.Flatten(1),
            nn.Linear(c * window_frames, cfg.head_hidden),
            activation(),
            nn.Linear(cfg.head_hidden, 1),
        )

    def forward(
        self,
        motion: torch.Tensor,
        audio_feats: torch.Tensor | None,
        text_feats: torch.Tensor | None,
        labels: torch.Tensor | None,
    ) -> torch.Tensor:
        """Score motion windows.

        Args:
            motion: ``(B, T, J, 3)`` model-space motion, ``T = window_frames``.
            audio_feats: ``(B, T, audio_dim)`` frame-aligned audio features (None if 0-d).
            text_feats: ``(B, T, text_dim)`` frame-aligned text features (None if 0-d).
            labels: ``(B, G, T)`` labels, ``-1`` unannotated (None if ``label_dim`` is 0).

        Returns:
            ``(B,)`` unbounded critic scores (higher = more real).
        """
        b, t = motion.shape[:2]
        if motion.shape[1:] != (self.window_frames, self.n_joints, 3):
            raise ValueError(
                f"expected motion (B, {self.window_frames}, {self.n_joints}, 3), "
                f"got {tuple(motion.shape)}"
            )
        h = self.motion_in(motion.reshape(b, t, -1)) + self.position
        if self.audio_in is not None:
            h = h + self.audio_in(self._frames(audio_feats, b, t, self.audio_dim, "audio_feats"))
        if self.text_in is not None:
            h = h + self.text_in(self._frames(text_feats, b, t, self.text_dim, "text_feats"))
        if self.label_in is not None:
            if labels is None or labels.shape != (b, self.label_dim, t):
                got = None if labels is None else tuple(labels.shape)
                raise ValueError(f"expected labels (B, {self.label_dim}, {t}), got {got}")
            lab = labels.transpose(1, 2).to(h.dtype)  # (B, T, G)
            annotated = (lab >= 0).to(h.dtype)
            h = h + self.label_in(torch.cat([lab * annotated, annotated], dim=-1))
        y = self.temporal(h.transpose(1, 2))  # (B, C, T)
        return self.head(y).squeeze(-1)

    @staticmethod
    def _frames(x: torch.Tensor | None, b: int, t: int, dim: int, name: str) -> torch.Tensor:
        if x is None or x.shape != (b, t, dim):
            got = None if x is None else tuple(x.shape)
            raise ValueError(f"expected {name} (B, {t}, {dim}) aligned to frames, got {got}")
        return x
