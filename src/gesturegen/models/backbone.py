"""GRU-Transformer backbone over the fused per-frame features (reference §2.4, sized by config).

Branches (H = hidden):

* input: ``Dropout -> Linear(Din, H) -> Mish`` (the reference ran T1 at the 1064-wide fusion);
* **T1**: transformer stack (``first_transformer_layers``) on the projected input -> ``o1``;
* **G1**: bidirectional GRU (``first_gru_layers``) on the projected input, directions
  summed, Mish -> ``g1``;
* **T2**: transformer stack (``transformer_layers``) on ``dropout(o1)`` -> ``o2``;
* **G2**: bidirectional GRU (``gru_layers``) on ``dropout([g1, o2])``, directions summed,
  Mish -> ``g2``;
* output: ``[g2, o1, o2, g1, skip]`` -> Dropout -> LayerNorm -> Linear(-> 2H) + Mish ->
  Dropout -> Linear(2H -> H) + Mish -> Linear(H -> H) + Mish, where ``skip`` are optional
  per-frame features passed around the core (the reference re-injected audio and text here).

Positional encodings are added once per transformer stack (standard sinusoidal).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from gesturegen.modules.activations import Mish, mish
from gesturegen.modules.lanes import run_pair
from gesturegen.modules.packed_linear import PackedLinear, pack_linear
from gesturegen.modules.recurrent import FastGRU
from gesturegen.modules.transformer import TransformerStack
from gesturegen.modules.weight_cache import WeightCache


class _BiGRU(nn.Module):
    """Bidirectional GRU whose two directions are summed, then Mish."""

    def __init__(self, in_dim: int, hidden: int, n_layers: int, dropout: float) -> None:
        super().__init__()
        self.hidden = hidden
        self.gru = nn.GRU(
            in_dim,
            hidden,
            num_layers=n_layers,
            batch_first=True,
            bidirectional=True,
            dropout=dropout if n_layers > 1 else 0.0,
        )
        self.act = Mish()
        self._fast = FastGRU(self.gru)

    def forward(self, x: Tensor) -> Tensor:
        out, _ = self.gru(x)
        return self.act(out[..., : self.hidden] + out[..., self.hidden :])

    def infer(self, x: Tensor) -> Tensor:
        """Eval-mode :meth:`forward` through :class:`FastGRU` (both directions per step)."""
        out, _ = self._fast(x)
        return self.act(out[..., : self.hidden] + out[..., self.hidden :])


class GRUTransformer(nn.Module):
    """Fused features ``(B, T, Din)`` [+ skip ``(B, T, Ds)``] -> ``(B, T, H)``.

    Args:
        in_dim: fused input width Din.
        hidden: width H.
        n_heads: attention heads (divides H).
        first_transformer_layers: layers of T1.
        transformer_layers: layers of T2.
        first_gru_layers: layers of G1.
        gru_layers: layers of G2.
        ff_dim: transformer feed-forward width.
        dropout: dropout between all layers.
        skip_dim: width of the optional skip features joined at the output (0 = none).
    """

    def __init__(
        self,
        in_dim: int,
        hidden: int,
        n_heads: int,
        first_transformer_layers: int,
        transformer_layers: int,
        first_gru_layers: int,
        gru_layers: int,
        ff_dim: int,
        dropout: float,
        skip_dim: int = 0,
    ) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.out_dim = hidden
        self.skip_dim = skip_dim
        self.input = nn.Sequential(nn.Dropout(dropout), nn.Linear(in_dim, hidden), Mish())
        self.t1 = TransformerStack(hidden, first_transformer_layers, n_heads, ff_dim, dropout)
        self.g1 = _BiGRU(hidden, hidden, first_gru_layers, dropout)
        self.t2 = TransformerStack(hidden, transformer_layers, n_heads, ff_dim, dropout)
        self.g2 = _BiGRU(2 * hidden, hidden, gru_layers, dropout)
        self.act = Mish()
        self.dropout = nn.Dropout(dropout)
        fused = 4 * hidden + skip_dim
        self.head = nn.Sequential(
            nn.Dropout(dropout),
            nn.LayerNorm(fused),
            nn.Linear(fused, 2 * hidden),
            Mish(),
            nn.Dropout(dropout),
            nn.Linear(2 * hidden, hidden),
            Mish(),
            nn.Linear(hidden, hidden),
            Mish(),
        )
        self._packed: WeightCache[list[PackedLinear]] = WeightCache()

    def _pack(self) -> list[PackedLinear]:
        """The input projection and the head's three linears, packed."""
        linears = [self.input[1]] + [m for m in self.head if isinstance(m, nn.Linear)]
        return [pack_linear(m) for m in linears]

    def forward(self, x: Tensor, skip: Tensor | None = None) -> Tensor:
        """Run the backbone.

        Args:
            x: ``(B, T, Din)`` fused (normalised) per-frame features.
            skip: ``(B, T, Ds)`` features joined at the output; required iff ``skip_dim > 0``.

        Returns:
            ``(B, T, H)`` per-frame features.
        """
        if x.dim() != 3 or x.shape[-1] != self.in_dim:
            raise ValueError(f"expected (B, T, {self.in_dim}), got {tuple(x.shape)}")
        h = self.input(x)
        o1 = self.act(self.t1(h))
        g1 = self.g1(h)
        o2 = self.act(self.t2(self.dropout(o1)))
        g2 = self.g2(self.dropout(torch.cat([g1, o2], dim=-1)))
        parts = [g2, o1, o2, g1]
        if self.skip_dim:
            if skip is None or skip.shape[-1] != self.skip_dim:
                got = None if skip is None else tuple(skip.shape)
                raise ValueError(f"skip features (B, T, {self.skip_dim}) required, got {got}")
            parts.append(skip)
        return self.head(torch.cat(parts, dim=-1))

    def _transformers(self, h: Tensor) -> tuple[Tensor, Tensor]:
        """``(o1, o2)`` of the eval-mode path, each ``(B, T, H)``, from the projection ``h``."""
        o1 = self.act(self.t1.infer(h))
        return o1, self.act(self.t2.infer(o1))

    def infer(self, x: Tensor, skip: Tensor | None = None) -> Tensor:
        """Eval-mode :meth:`forward` (dropout is off; the transformer stacks run their fused
        :meth:`~gesturegen.modules.transformer.TransformerStack.infer`, beside the first GRU
        when :mod:`~gesturegen.modules.lanes` gives a second lane).

        Args:
            x: ``(B, T, Din)`` fused (normalised) per-frame features.
            skip: ``(B, T, Ds)`` features joined at the output; required iff ``skip_dim > 0``.

        Returns:
            ``(B, T, H)``, equal to ``forward(x, skip)`` up to float rounding.

        Raises:
            RuntimeError: the backbone is in training mode.
        """
        if self.training:
            raise RuntimeError("GRUTransformer.infer is the eval-mode path; call .eval()")
        if x.dim() != 3 or x.shape[-1] != self.in_dim:
            raise ValueError(f"expected (B, T, {self.in_dim}), got {tuple(x.shape)}")
        proj, head1, head2, head3 = self._packed.get(self, self._pack)
        h = mish(proj(x))
        # the transformer stacks and the first GRU are independent: two lanes on a CPU
        g1, (o1, o2) = run_pair(lambda: self.g1.infer(h), lambda: self._transformers(h))
        g2 = self.g2.infer(torch.cat([g1, o2], dim=-1))
        parts = [g2, o1, o2, g1]
        if self.skip_dim:
            if skip is None or skip.shape[-1] != self.skip_dim:
                got = None if skip is None else tuple(skip.shape)
                raise ValueError(f"skip features (B, T, {self.skip_dim}) required, got {got}")
            parts.append(skip)
        y = self.head[1](torch.cat(parts, dim=-1))  # LayerNorm
        return mish(head3(mish(head2(mish(head1(y))))))
