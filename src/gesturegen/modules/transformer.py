"""Sinusoidal positions and a pre-norm transformer encoder stack (no task knowledge).

The positional encoding is the standard one of Vaswani et al. (2017), added **once** to the
input of the stack (the reference re-added a non-standard variant at every layer, §2.4).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


def sinusoidal_positions(
    n_positions: int,
    dim: int,
    device: torch.device | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """Standard sinusoidal position table.

    ``pe[t, 2i] = sin(t / 10000^(2i/dim))`` and ``pe[t, 2i+1] = cos(t / 10000^(2i/dim))``.

    Args:
        n_positions: number of positions T.
        dim: feature width D (odd widths drop the last cosine column).
        device: device of the result.
        dtype: dtype of the result.

    Returns:
        ``(T, D)`` table.
    """
    position = torch.arange(n_positions, device=device, dtype=torch.float32)[:, None]
    freq = torch.exp(
        torch.arange(0, dim, 2, device=device, dtype=torch.float32) * (-math.log(10000.0) / dim)
    )
    pe = torch.zeros(n_positions, dim, device=device, dtype=torch.float32)
    pe[:, 0::2] = torch.sin(position * freq)
    pe[:, 1::2] = torch.cos(position * freq)[:, : dim // 2]
    return pe.to(dtype)


class TransformerStack(nn.Module):
    """Positional encoding (added once) + ``n_layers`` pre-norm transformer encoder layers.

    Args:
        dim: model width D.
        n_layers: number of encoder layers (0 gives positions + final norm only).
        n_heads: attention heads (must divide ``dim``).
        ff_dim: feed-forward width.
        dropout: dropout after the positional encoding and inside every layer.
    """

    def __init__(self, dim: int, n_layers: int, n_heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        if dim % n_heads:
            raise ValueError(f"n_heads ({n_heads}) must divide dim ({dim})")
        self.dim = dim
        self.input_dropout = nn.Dropout(dropout)
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(
                d_model=dim,
                nhead=n_heads,
                dim_feedforward=ff_dim,
                dropout=dropout,
                activation="gelu",
                batch_first=True,
                norm_first=True,
            )
            for _ in range(n_layers)
        )
        self.norm = nn.LayerNorm(dim)

    def forward(self, x: Tensor, padding_mask: Tensor | None = None) -> Tensor:
        """Encode a sequence.

        Args:
            x: ``(B, T, D)`` input features.
            padding_mask: optional ``(B, T)`` bool, True at padded positions.

        Returns:
            ``(B, T, D)`` encoded features.
        """
        if x.dim() != 3 or x.shape[-1] != self.dim:
            raise ValueError(f"expected (B, T, {self.dim}), got {tuple(x.shape)}")
        h = self.input_dropout(x + sinusoidal_positions(x.shape[1], self.dim, x.device, x.dtype))
        for layer in self.layers:
            h = layer(h, src_key_padding_mask=padding_mask)
        return self.norm(h)
