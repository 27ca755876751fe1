"""Sinusoidal positions and a pre-norm transformer encoder stack (no task knowledge).

The positional encoding is the standard one of Vaswani et al. (2017), added **once** to the
input of the stack (the reference re-added a non-standard variant at every layer, §2.4).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gesturegen.modules.packed_linear import PackedLinear, pack_linear, pack_weight
from gesturegen.modules.weight_cache import WeightCache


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
        self._packed: WeightCache[list[tuple[PackedLinear, ...]]] = WeightCache()

    def _pack(self) -> list[tuple[PackedLinear, ...]]:
        """Per layer: packed QKV, output, feed-forward in and out projections."""
        return [
            (
                pack_weight(layer.self_attn.in_proj_weight, layer.self_attn.in_proj_bias),
                pack_linear(layer.self_attn.out_proj),
                pack_linear(layer.linear1),
                pack_linear(layer.linear2),
            )
            for layer in self.layers
        ]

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

    def infer(self, x: Tensor) -> Tensor:
        """Eval-mode :meth:`forward` without a padding mask, in plain functional ops.

        ``nn.TransformerEncoderLayer`` has a fused eval path, but not for an odd head count
        (the paper's 5 heads); its general path goes through ``nn.MultiheadAttention``'s
        argument checks on every call. This runs the same pre-norm layer (fused QKV
        projection, ``scaled_dot_product_attention``, GELU feed-forward) directly, its four
        linears through oneDNN with weights reordered once
        (:mod:`~gesturegen.modules.packed_linear`).

        Args:
            x: ``(B, T, D)`` input features.

        Returns:
            ``(B, T, D)``, equal to ``forward(x)`` up to float rounding.

        Raises:
            RuntimeError: the stack is in training mode.
        """
        if self.training:
            raise RuntimeError("TransformerStack.infer is the eval-mode path; call .eval()")
        if x.dim() != 3 or x.shape[-1] != self.dim:
            raise ValueError(f"expected (B, T, {self.dim}), got {tuple(x.shape)}")
        b, t, d = x.shape
        packed = self._packed.get(self, self._pack)
        h = x + sinusoidal_positions(t, d, x.device, x.dtype)
        for layer, (qkv_proj, out_proj, ff_in, ff_out) in zip(self.layers, packed):
            attn = layer.self_attn
            if not (layer.norm_first and layer.activation is F.gelu and attn.batch_first):
                h = layer(h)  # a layer this stack does not build: its own eval path
                continue
            heads = attn.num_heads
            y = F.layer_norm(h, (d,), layer.norm1.weight, layer.norm1.bias, layer.norm1.eps)
            qkv = qkv_proj(y)  # (B, T, 3D)
            q, k, v = qkv.view(b, t, 3, heads, d // heads).permute(2, 0, 3, 1, 4)  # (B, nh, T, hd)
            y = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b, t, d)
            h = h + out_proj(y)
            y = F.layer_norm(h, (d,), layer.norm2.weight, layer.norm2.bias, layer.norm2.eps)
            h = h + ff_out(F.gelu(ff_in(y)))
        return self.norm(h)
