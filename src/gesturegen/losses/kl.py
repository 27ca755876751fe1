"""KL divergence of a diagonal Gaussian from the standard normal."""

from __future__ import annotations

import torch


def gaussian_kl(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """``-0.5 * mean(1 + logvar - mu^2 - exp(logvar))``.

    The mean runs over **all** elements (batch, time and latent dims alike), as in the
    reference, so the value is the per-dimension KL; multiply by the latent size for the
    per-sample KL.

    Args:
        mu, logvar: ``(..., D)`` posterior mean and log-variance (same shape).
    """
    return -0.5 * torch.mean(1.0 + logvar - mu.pow(2) - logvar.exp())
