"""Activations, and the factory type the blocks that take an activation accept."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import torch
import torch.nn.functional as F
from torch import nn

ActivationFactory = Callable[[], nn.Module]
"""A zero-argument callable that makes a fresh activation module (e.g. :class:`Mish`)."""

_MISH_CLAMP = 20.0  # above it tanh(softplus(x)) is 1 in float32 (1 - 2 e^-40)
_exact = threading.local()  # .on: this thread computes F.mish even under inference mode


@contextmanager
def exact_mish() -> Iterator[None]:
    """Within the block, :func:`mish` is ``F.mish`` on this thread, inference mode or not.

    For the codecs' encoders: their latents go to a nearest-code ``argmin``, where a rounding
    difference of 1e-6 could pick another code of a near tie and change the motion by far
    more than the fast path's 1e-4 bound. They compute what training computed.
    """
    before = getattr(_exact, "on", False)
    _exact.on = True
    try:
        yield
    finally:
        _exact.on = before


def mish(x: torch.Tensor) -> torch.Tensor:
    """Mish, ``x * tanh(softplus(x))`` (any ``(...)`` tensor, shape preserved).

    While autograd may record (training, ``no_grad``), and inside :func:`exact_mish`, this is
    PyTorch's fused ``F.mish``.
    Under ``torch.inference_mode`` (the generator's ``infer``, the pipeline) it is the closed
    form ``tanh(softplus(x)) = 1 - 2 / (n + 2)`` with ``n = e^x (e^x + 2)``, computed in
    place in one buffer: it agrees with ``F.mish`` to about 1e-6 (and on inf and NaN) and
    runs 2.0-2.9x faster on one CPU thread (``benchmarks/activations.py`` prints both).
    """
    if not torch.is_inference_mode_enabled() or getattr(_exact, "on", False):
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
