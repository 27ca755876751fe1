"""Activations with safe higher-order derivatives."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class StableMish(nn.Module):
    """Mish written as ``x * tanh(softplus(x))`` (any ``(...)`` tensor, shape preserved).

    Same values as ``nn.Mish``, but finite second derivatives for large inputs: PyTorch's
    fused Mish returns NaN in its double backward above about 88 (``exp`` overflows), and the
    WGAN-div penalty differentiates the critic twice. Used by every block the critic is built
    from.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.tanh(F.softplus(x))
