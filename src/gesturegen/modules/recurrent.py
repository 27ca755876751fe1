"""Eval-mode fast path of ``nn.GRU``: both directions of a layer advance in one batched step.

``nn.GRU`` on the CPU runs a layer's forward direction over all T steps, then its reverse
direction, each step a matrix-vector product with the recurrent weights plus a dozen small
gate operations. At batch 1 those steps are latency-bound, not FLOP-bound. Here the two
directions of a layer are stacked on a leading axis ``D``: the input projections of both run
as one matrix product over all steps, and each of the T steps is one batched ``baddbmm`` for
both directions followed by fused gate updates (``addcmul``, ``lerp``), so a bidirectional
layer takes T steps of about ten operations instead of 2T steps of a dozen. The input
projection runs through :mod:`~gesturegen.modules.packed_linear` (oneDNN, weights reordered
once). It measured faster than ``nn.GRU`` at every batch size on the idle 2-core machine (4
layers of the paper backbone, one thread: 14.8 / 48.0 / 74.3 / 132.1 ms at batch 1 / 4 / 8 /
16 against 22.7 / 65.4 / 108.5 / 195.0 ms; ``benchmarks/gru_speed.py``). An earlier
measurement on a shared machine had the batched step slower at batch 8, and batches of more
than one sequence ran ``nn.GRU``; they no longer do.

**Two lanes.** When :func:`gesturegen.modules.lanes.active` (one intra-op thread, two CPUs)
and the hidden width is at least :data:`~gesturegen.modules.lanes.MIN_WIDTH`, the two
directions of a bidirectional layer run at once instead, each on its own lane with its own
input projection and ``(B, H) x (H, 3H)`` steps: measured on the paper-size backbone
(34 steps, H 500), a layer's 34 steps took 1.30 ms on two lanes against 2.12 ms batched on one
thread, and the input projection halves per lane; the paper backbone's 4-layer GRU took 9.3 /
25.8 / 39.3 / 69.5 ms on two lanes at batch 1 / 4 / 8 / 16 (``benchmarks/gru_speed.py``). The
lanes meet once per layer.

The gate equations are PyTorch's (``r``, ``z``, ``n`` order; ``n = tanh(W_in x + b_in + r *
(W_hn h + b_hn))``; ``h' = n + z * (h - n)``), so the result equals ``nn.GRU`` up to float
rounding. The rearranged weights are cached per set of weights (:class:`WeightCache`).

Shapes: B batch, T steps, I input width, H hidden width, D directions (1 or 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import torch
from torch import Tensor, nn

from gesturegen.modules import lanes
from gesturegen.modules.packed_linear import PackedLinear, pack_weight
from gesturegen.modules.weight_cache import WeightCache


@dataclass
class _LayerWeights:
    """One layer, both directions stacked.

    Attributes:
        ih: input projection of the directions, concatenated: ``(..., I) -> (..., D * 3H)``.
        w_hh: ``(D, H, 3H)`` recurrent weights, transposed for ``baddbmm``.
        b_hh: ``(D, 1, 3H)`` recurrent biases.
    """

    ih: PackedLinear
    w_hh: Tensor
    b_hh: Tensor


def _layer_weights(gru: nn.GRU, suffixes: tuple[str, ...] | None = None) -> list[_LayerWeights]:
    """The rearranged weights of every layer of ``gru`` (biases zero when it has none).

    Args:
        gru: the module.
        suffixes: the directions stacked (``""`` forward, ``"_reverse"``); default: all.
    """
    if suffixes is None:
        suffixes = ("", "_reverse") if gru.bidirectional else ("",)
    h3 = 3 * gru.hidden_size
    layers = []
    for layer in range(gru.num_layers):
        w_ih, b_ih, w_hh, b_hh = [], [], [], []
        for s in suffixes:
            wi = getattr(gru, f"weight_ih_l{layer}{s}")
            wh = getattr(gru, f"weight_hh_l{layer}{s}")
            zero = wi.new_zeros(h3)
            w_ih.append(wi)
            w_hh.append(wh.t())
            b_ih.append(getattr(gru, f"bias_ih_l{layer}{s}") if gru.bias else zero)
            b_hh.append(getattr(gru, f"bias_hh_l{layer}{s}") if gru.bias else zero)
        layers.append(
            _LayerWeights(
                ih=pack_weight(torch.cat(w_ih).contiguous(), torch.cat(b_ih).contiguous()),
                w_hh=torch.stack(w_hh).contiguous(),
                b_hh=torch.stack(b_hh)[:, None].contiguous(),
            )
        )
    return layers


class FastGRU:
    """Eval-mode runner of one ``nn.GRU`` (``batch_first``, no initial state), cached weights.

    Args:
        gru: the module to run; its weights are read at every call (rearranged once per set
            of weights).
    """

    def __init__(self, gru: nn.GRU) -> None:
        if not gru.batch_first:
            raise ValueError("FastGRU runs batch_first GRUs")
        if gru.proj_size:
            raise ValueError("FastGRU does not run GRUs with a projection")
        self.gru = gru
        self._weights: WeightCache[list[_LayerWeights]] = WeightCache()
        # the two lanes' weights: per direction, built on first use of two lanes
        self._forward: WeightCache[list[_LayerWeights]] = WeightCache()
        self._reverse: WeightCache[list[_LayerWeights]] = WeightCache()

    def __call__(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Run the GRU from a zero state (no autograd; call it in eval mode).

        Args:
            x: ``(B, T, I)`` input sequence.

        Returns:
            ``output (B, T, D * H)`` (the directions concatenated, as ``nn.GRU``) and the final
            states ``h_n (layers * D, B, H)``.
        """
        gru = self.gru
        if x.dim() != 3 or x.shape[-1] != gru.input_size:
            raise ValueError(f"expected (B, T, {gru.input_size}), got {tuple(x.shape)}")
        if gru.bidirectional and gru.hidden_size >= lanes.MIN_WIDTH and lanes.active():
            return self._two_lanes(x)
        layers = self._weights.get(gru, lambda: _layer_weights(gru))
        finals = []
        for weights in layers:
            x, h_n = _run_layer(x, weights, gru.hidden_size)
            finals.append(h_n)
        return x, torch.cat(finals)

    def _two_lanes(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """:meth:`__call__` of a bidirectional GRU, each direction of a layer on its own lane
        (``x`` ``(B, T, I)``)."""
        gru = self.gru
        fwd = self._forward.get(gru, lambda: _layer_weights(gru, ("",)))
        rev = self._reverse.get(gru, lambda: _layer_weights(gru, ("_reverse",)))
        finals = []
        for wf, wr in zip(fwd, rev):
            (yf, hf), (yr, hr) = lanes.run_pair(
                partial(_run_layer, x, wf, gru.hidden_size),
                partial(_run_layer, x.flip(1), wr, gru.hidden_size),
            )
            x = torch.cat([yf, yr.flip(1)], dim=-1)
            finals += [hf, hr]
        return x, torch.cat(finals)


def _run_layer(x: Tensor, w: _LayerWeights, hidden: int) -> tuple[Tensor, Tensor]:
    """One layer, all directions at once: ``(B, T, I)`` -> ``(B, T, D * H)``, ``(D, B, H)``."""
    b, t, _ = x.shape
    d, h3 = w.w_hh.shape[0], 3 * hidden
    gates = w.ih(x).view(b, t, d, h3).permute(1, 2, 0, 3)  # (T, D, B, 3H)
    if d == 2:  # the reverse direction reads the sequence back to front
        gates = torch.stack([gates[:, 0], gates[:, 1].flip(0)], dim=1)
    else:
        gates = gates.contiguous()
    # Every step writes into buffers whose views are made once: six operator calls per step
    # (each a release and a retake of the GIL, which the other lane may be waiting for).
    gates_rz = gates[..., : 2 * hidden].unbind(0)  # T x (D, B, 2H)
    gates_n = gates[..., 2 * hidden :].unbind(0)  # T x (D, B, H)
    recurrent = x.new_empty(d, b, h3)
    rec_rz, rec_n = recurrent[..., : 2 * hidden], recurrent[..., 2 * hidden :]
    r, z = rec_rz[..., :hidden], rec_rz[..., hidden:]
    n = x.new_empty(d, b, hidden)
    out = x.new_empty(t, d, b, hidden)
    states = out.unbind(0)
    state = x.new_zeros(d, b, hidden)
    for step in range(t):
        torch.baddbmm(w.b_hh, state, w.w_hh, out=recurrent)  # (D, B, 3H)
        rec_rz.add_(gates_rz[step]).sigmoid_()  # r, z
        torch.addcmul(gates_n[step], r, rec_n, out=n).tanh_()
        state = torch.lerp(n, state, z, out=states[step])  # n + z * (h - n)
    if d == 2:
        y = torch.cat([out[:, 0], out[:, 1].flip(0)], dim=-1)  # (T, B, 2H)
    else:
        y = out[:, 0]
    return y.transpose(0, 1), state
