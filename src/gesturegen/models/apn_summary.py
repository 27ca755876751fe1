"""aPN summary: the aPN's label probabilities over the seed frames -> one summary vector."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from gesturegen.modules.activations import Mish


class LabelPredictorSummary(nn.Module):
    """aPN probabilities over the seed ``(B, M, P)`` -> ``(B, D)`` summary vector.

    A bidirectional GRU over the M seed frames; its two final states go through
    Linear + Mish + LayerNorm.

    Args:
        prob_dim: probability width P of the label predictor.
        out_dim: output width D.
        dropout: input dropout.
    """

    def __init__(self, prob_dim: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.prob_dim = prob_dim
        self.out_dim = out_dim
        self.dropout = nn.Dropout(dropout)
        self.gru = nn.GRU(prob_dim, out_dim, batch_first=True, bidirectional=True)
        self.head = nn.Sequential(nn.Linear(2 * out_dim, out_dim), Mish(), nn.LayerNorm(out_dim))

    def forward(self, probabilities: Tensor) -> Tensor:
        """Summarise probabilities ``(B, M, P)`` into ``(B, D)``."""
        _, h = self.gru(self.dropout(probabilities))  # h: (2, B, D)
        return self.head(torch.cat([h[0], h[1]], dim=-1))
