"""Onset encoder: frame-aligned audio features -> per-motion-frame beat embedding + onset logits.

Replaces the reference's 90-sample dense beat windows (§2.1) by a clean per-frame encoder: a
temporal convolution at the audio-feature rate, a fold of the ``audio_frames_per_frame`` audio
frames of every motion frame into one vector, and a temporal convolution over motion frames. An
onset head predicts, from the per-frame embedding, one logit per audio frame; the training
stage adds a BCE loss against the onset target (``GestureBatch.onsets``) so the embedding
learns beats.
"""

from __future__ import annotations

from dataclasses import dataclass

from einops import rearrange
from torch import Tensor, nn

from gesturegen.modules.activations import Mish


def fold_audio_features(features: Tensor, audio_frames_per_frame: int) -> Tensor:
    """Stack the audio frames of every motion frame into one row per motion frame.

    Args:
        features: ``(B, T * audio_frames_per_frame, F)`` frame-aligned audio features.
        audio_frames_per_frame: audio feature frames per motion frame.

    Returns:
        ``(B, T, audio_frames_per_frame * F)``; row ``t`` holds the audio frames
        ``t * audio_frames_per_frame`` up to ``(t + 1) * audio_frames_per_frame - 1``, in order.
    """
    a = audio_frames_per_frame
    if features.dim() != 3 or features.shape[1] % a:
        raise ValueError(
            f"expected (B, Ta, F) with Ta a multiple of {a}, got {tuple(features.shape)}"
        )
    return rearrange(features, "b (t a) f -> b t (a f)", a=a)


@dataclass
class OnsetEncoderOutput:
    """Result of :class:`OnsetEncoder`.

    Attributes:
        embedding: ``(B, T, D)`` per-motion-frame beat embedding.
        logits: ``(B, Ta)`` onset logits per audio frame (``Ta = T * audio_frames_per_frame``),
            before a sigmoid.
    """

    embedding: Tensor
    logits: Tensor


class OnsetEncoder(nn.Module):
    """Audio features ``(B, Ta, F)`` -> ``(B, T, D)`` embedding and ``(B, Ta)`` onset logits.

    Args:
        feature_dim: audio feature channels F.
        audio_frames_per_frame: audio feature frames per motion frame.
        out_dim: embedding width D.
        channels: conv channels at the audio rate.
        kernel: temporal kernel at the audio rate (odd; motion-rate kernel is 3).
        dropout: dropout between layers.
    """

    def __init__(
        self,
        feature_dim: int,
        audio_frames_per_frame: int,
        out_dim: int,
        channels: int,
        kernel: int,
        dropout: float,
    ) -> None:
        super().__init__()
        if kernel % 2 != 1:
            raise ValueError(f"onset kernel must be odd, got {kernel}")
        self.feature_dim = feature_dim
        self.audio_frames_per_frame = audio_frames_per_frame
        self.out_dim = out_dim
        self.audio_conv = nn.Sequential(
            nn.Dropout(dropout),
            nn.Conv1d(feature_dim, channels, kernel, padding=kernel // 2),
            Mish(),
        )
        self.frame_conv = nn.Sequential(
            nn.Dropout(dropout),
            nn.Conv1d(channels * audio_frames_per_frame, out_dim, 3, padding=1),
            Mish(),
            nn.Dropout(dropout),
            nn.Conv1d(out_dim, out_dim, 3, padding=1),
            Mish(),
        )
        self.norm = nn.LayerNorm(out_dim)
        self.onset_head = nn.Linear(out_dim, audio_frames_per_frame)

    def forward(self, features: Tensor) -> OnsetEncoderOutput:
        """Encode audio features.

        Args:
            features: ``(B, Ta, F)`` with ``Ta`` a multiple of ``audio_frames_per_frame``.

        Returns:
            :class:`OnsetEncoderOutput` with ``(B, T, D)`` embedding and ``(B, Ta)`` logits.
        """
        if features.dim() != 3 or features.shape[-1] != self.feature_dim:
            raise ValueError(f"expected (B, Ta, {self.feature_dim}), got {tuple(features.shape)}")
        a = self.audio_frames_per_frame
        if features.shape[1] % a:
            raise ValueError(
                f"Ta={features.shape[1]} is not a multiple of audio_frames_per_frame={a}"
            )
        h = self.audio_conv(rearrange(features, "b t f -> b f t"))
        h = rearrange(h, "b c (t a) -> b (a c) t", a=a)
        h = rearrange(self.frame_conv(h), "b d t -> b t d")
        embedding = self.norm(h)
        logits = rearrange(self.onset_head(embedding), "b t a -> b (t a)")
        return OnsetEncoderOutput(embedding=embedding, logits=logits)
