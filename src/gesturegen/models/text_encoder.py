"""Text encoder: per-frame word ids (and optional pretrained word vectors) -> per-frame features.

Word timing is kept: every motion frame carries the id of the word spoken at that frame
(0 = pad/silence, 1 = unknown), not one sentence vector per window as in the reference (§2.1).
When pretrained contextual word vectors are cached per frame (``text_feature_dim > 0``), their
projection is added to the learned embedding.
"""

from __future__ import annotations

from einops import rearrange
from torch import Tensor, nn

from gesturegen.modules.activations import Mish


class TextEncoder(nn.Module):
    """Word ids ``(B, T)`` [+ features ``(B, T, Dt)``] -> ``(B, T, D)``.

    Args:
        vocab_size: number of word ids (including 0 pad and 1 unknown).
        out_dim: output width D.
        dropout: dropout between layers.
        feature_dim: width Dt of optional pretrained per-frame word vectors (0 = none).
    """

    def __init__(self, vocab_size: int, out_dim: int, dropout: float, feature_dim: int = 0) -> None:
        super().__init__()
        self.vocab_size = vocab_size
        self.out_dim = out_dim
        self.feature_dim = feature_dim
        self.embedding = nn.Embedding(vocab_size, out_dim, padding_idx=0)
        self.feature_proj = (
            nn.Sequential(nn.Dropout(dropout), nn.Linear(feature_dim, out_dim), Mish())
            if feature_dim > 0
            else None
        )
        self.context = nn.Sequential(
            nn.Dropout(dropout),
            nn.Conv1d(out_dim, out_dim, 3, padding=1),
            Mish(),
        )
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, words: Tensor, features: Tensor | None = None) -> Tensor:
        """Encode words per frame.

        Args:
            words: ``(B, T)`` int64 word ids.
            features: ``(B, T, Dt)`` pretrained word vectors; required iff ``feature_dim > 0``.

        Returns:
            ``(B, T, D)`` text features.
        """
        if words.dim() != 2:
            raise ValueError(f"words must be (B, T), got {tuple(words.shape)}")
        h = self.embedding(words)
        if self.feature_proj is not None:
            if features is None or features.shape[:2] != words.shape:
                got = None if features is None else tuple(features.shape)
                raise ValueError(f"text features (B, T, {self.feature_dim}) required, got {got}")
            h = h + self.feature_proj(features)
        elif features is not None:
            raise ValueError("text features given but the encoder was built without them")
        h = h + rearrange(self.context(rearrange(h, "b t d -> b d t")), "b d t -> b t d")
        return self.norm(h)
