"""Eval-mode linear layers with their weights reordered once for oneDNN (CPU, float32).

``F.linear`` on the CPU calls the BLAS with the weight as stored. For the generator's skinny
products (34 rows per chunk, 500-2320 wide weights) oneDNN's matmul on a weight reordered to
its blocked layout once measured 10-40% faster on this project's CPU (``docs/performance.md``).
:func:`pack_linear` makes that reordered copy (the same as the layer up to float rounding);
where oneDNN is unavailable, or the tensors are not CPU float32, it keeps ``F.linear``, and
says so once in the log. Packed weights live in the callers' :class:`WeightCache`, never in a
``state_dict``.

Shapes: ``(..., I) -> (..., O)`` as ``nn.Linear``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

log = logging.getLogger(__name__)

_ONEDNN: bool | None = None  # whether the oneDNN linear works here (checked on first use)


def onednn_linear_available() -> bool:
    """Whether oneDNN's packed linear runs in this process (tried once, logged once)."""
    global _ONEDNN
    if _ONEDNN is None:
        try:
            w = torch.ones(3, 2)
            packed = torch.ops.mkldnn._reorder_linear_weight(w, None)
            y = torch.ops.mkldnn._linear_pointwise(torch.ones(1, 2), packed, None, "none", [], "")
            _ONEDNN = bool(torch.backends.mkldnn.is_available()) and bool((y == 2).all())
        except (AttributeError, RuntimeError) as exc:
            log.info("oneDNN packed linear unavailable (%s); using F.linear", exc)
            _ONEDNN = False
        else:
            log.info("inference linears: %s", "oneDNN packed" if _ONEDNN else "F.linear")
    return _ONEDNN


@dataclass
class PackedLinear:
    """A linear layer's weight, reordered for oneDNN when ``packed``.

    Attributes:
        weight: ``(O, I)`` weight, or oneDNN's reordered copy of it.
        bias: ``(O,)`` bias or None.
        packed: whether ``weight`` is a oneDNN copy (else ``F.linear`` runs).
    """

    weight: Tensor
    bias: Tensor | None
    packed: bool

    def __call__(self, x: Tensor) -> Tensor:
        """``(..., I) -> (..., O)`` (eval mode: no autograd through a packed weight)."""
        if self.packed and x.device.type == "cpu" and x.dtype == torch.float32:
            return torch.ops.mkldnn._linear_pointwise(
                x.contiguous(), self.weight, self.bias, "none", [], ""
            )
        if self.packed:
            raise RuntimeError("a packed linear runs on CPU float32 inputs only")
        return F.linear(x, self.weight, self.bias)


def pack_weight(weight: Tensor, bias: Tensor | None = None) -> PackedLinear:
    """:class:`PackedLinear` of a ``(O, I)`` weight and ``(O,)`` bias (call without autograd)."""
    cpu_float = weight.device.type == "cpu" and weight.dtype == torch.float32
    if cpu_float and onednn_linear_available():
        packed = torch.ops.mkldnn._reorder_linear_weight(weight.contiguous(), None)
        b = None if bias is None else bias.contiguous()
        return PackedLinear(packed, b, True)
    return PackedLinear(weight, bias, False)


def pack_linear(linear: nn.Linear) -> PackedLinear:
    """:class:`PackedLinear` of an ``nn.Linear``."""
    return pack_weight(linear.weight, linear.bias)
