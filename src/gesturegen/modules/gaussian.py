"""Diagonal Gaussian latents: the reparameterised sample and the KL from the standard normal.

Used by every network with a Gaussian code (label encoder, speaker encoder, motion embedder)
and by the embedder loss.
"""

from __future__ import annotations

import torch
from torch import Tensor


def reparameterise(
    mu: Tensor,
    logvar: Tensor,
    sample: bool,
    logvar_clamp: float | None = None,
    temperature: float = 1.0,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Reparameterised sample ``mu + temperature * eps * exp(logvar / 2)`` (``mu`` if not
    ``sample`` or at temperature 0).

    Args:
        mu: ``(..., D)`` means.
        logvar: ``(..., D)`` log variances.
        sample: draw noise (training, or sampling at inference) or return the mean.
        logvar_clamp: if given, ``logvar`` is clamped to ``[-clamp, clamp]`` for the sample
            (keeps ``exp`` finite); the returned mean is never affected.
        temperature: scale of the noise (1 in training).
        generator: torch RNG for ``eps`` (default: the global one).

    Returns:
        ``(..., D)`` sample.
    """
    if not sample or temperature == 0:
        return mu
    if logvar_clamp is not None:
        logvar = logvar.clamp(-logvar_clamp, logvar_clamp)
    std = torch.exp(0.5 * logvar)
    if generator is None:
        eps = torch.randn_like(std)
    else:
        eps = torch.randn(std.shape, generator=generator, device=std.device, dtype=std.dtype)
    return mu + (eps * std if temperature == 1 else temperature * eps * std)


def gaussian_kl(mu: Tensor, logvar: Tensor, mask: Tensor | None = None) -> Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)) per latent dimension, averaged over entries.

    Per entry the KL is averaged over the latent axis (the per-dimension KL; multiply by ``D``
    for the per-sample KL), then averaged over all entries, or over the entries where ``mask``
    is True. Without a mask this is the mean over all elements (batch, time and latent axes
    alike), as in the reference.

    Args:
        mu: ``(..., D)`` means.
        logvar: ``(..., D)`` log variances (same shape).
        mask: optional bool ``(...)``; only True entries are averaged (0 if none is True).

    Returns:
        Scalar tensor.
    """
    kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).mean(-1)
    if mask is None:
        return kl.mean()
    weight = mask.to(kl.dtype)
    return (kl * weight).sum() / weight.sum().clamp_min(1.0)
