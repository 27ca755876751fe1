"""Pretrained speech-feature slot: a projection of cached per-frame speech features.

The features (wav2vec 2.0 hidden states or a Whisper encoder, resampled to the motion frame
rate) are computed by ``prepare`` from a local model folder; this module only projects them.
:class:`FrameProjection` is the generic per-frame projection (also used for the frozen VQ_A
frame latents); :class:`SpeechEncoder` is its name in the speech slot.
"""

from __future__ import annotations

from torch import Tensor, nn

from gesturegen.modules.activations import Mish


class FrameProjection(nn.Module):
    """Per-frame features ``(B, T, Ds)`` -> ``(B, T, D)``: Dropout, Linear, Mish, LayerNorm.

    Args:
        feature_dim: cached feature width Ds.
        out_dim: output width D.
        dropout: input dropout.
    """

    def __init__(self, feature_dim: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.feature_dim = feature_dim
        self.out_dim = out_dim
        self.net = nn.Sequential(
            nn.Dropout(dropout),
            nn.Linear(feature_dim, out_dim),
            Mish(),
            nn.LayerNorm(out_dim),
        )

    def forward(self, features: Tensor) -> Tensor:
        """Project speech features.

        Args:
            features: ``(B, T, Ds)``.

        Returns:
            ``(B, T, D)``.
        """
        if features.dim() != 3 or features.shape[-1] != self.feature_dim:
            raise ValueError(f"expected (B, T, {self.feature_dim}), got {tuple(features.shape)}")
        return self.net(features)


class SpeechEncoder(FrameProjection):
    """Cached pretrained speech features ``(B, T, Ds)`` -> ``(B, T, D)`` (see FrameProjection)."""
