"""Activations, and the factory type the blocks that take an activation accept."""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

ActivationFactory = Callable[[], nn.Module]
"""A zero-argument callable that makes a fresh activation module (e.g. ``nn.Mish``)."""


class StableMish(nn.Module):
    """Mish written as ``x * tanh(softplus(x))`` (any ``(...)`` tensor, shape preserved).

    The values of ``nn.Mish``, but finite second derivatives for large inputs: the double
    backward of PyTorch's fused Mish returns NaN above about 88 (``exp`` overflows). The WGAN-div
    penalty differentiates the critic twice, so the critic is built with this one
    (``critic.activation``); everything else keeps the fused ``nn.Mish``.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(...) -> (...)``."""
        return x * torch.tanh(F.softplus(x))
