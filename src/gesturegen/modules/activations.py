"""Activations, and the factory type the blocks that take an activation accept."""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

ActivationFactory = Callable[[], nn.Module]
"""A zero-argument callable that makes a fresh activation module (e.g. :class:`Mish`)."""

_MISH_CLAMP = 20.0  # above it tanh(softplus(x)) is 1 in float32 (1 - 2 e^-40)


def mish(x: torch.Tensor) -> torch.Tensor:
    """Mish, ``x * tanh(softplus(x))`` (any ``(...)`` tensor, shape preserved).

    While autograd may record (training, ``no_grad``) this is PyTorch's fused ``F.mish``.
    Under ``torch.inference_mode`` (the generator's ``infer``, the pipeline) it is the closed
    form ``tanh(softplus(x)) = 1 - 2 / (n + 2)`` with ``n = e^x (e^x + 2)``, computed in
    place in one buffer: it agrees with ``F.mish`` to about 1e-6 (and on inf and NaN) and
    runs 2.0-2.9x faster on one CPU thread (``benchmarks/activations.py`` prints both).
    """
    if not torch.is_inference_mode_enabled():
        return F.mish(x)
    # one buffer, in place: n + 2 = (e^x + 1)^2 + 1; inf -> inf and NaN -> NaN as F.mish
    n2 = x.clamp(max=_MISH_CLAMP).exp_().add_(1.0).square_().add_(1.0)
    return n2.reciprocal_().mul_(-2.0).add_(1.0).mul_(x)


class Mish(nn.Module):
    """:func:`mish` as a module (``(...) -> (...)``), the project's ``nn.Mish``."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(...) -> (...)``."""
        return mish(x)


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
