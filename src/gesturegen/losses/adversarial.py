"""WGAN-div losses (pure functions): critic loss, divergence penalty, generator term.

Scores are ``(B,)`` critic outputs; the critic maximises ``real - fake``, so the losses below
are minimised by the respective optimiser.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


def critic_loss(real_scores: torch.Tensor, fake_scores: torch.Tensor) -> torch.Tensor:
    """``mean(fake) - mean(real)`` (Wasserstein estimate, negated)."""
    return fake_scores.mean() - real_scores.mean()


def generator_adversarial_loss(fake_scores: torch.Tensor) -> torch.Tensor:
    """``-mean(fake)``."""
    return -fake_scores.mean()


def _grad_norm(scores: torch.Tensor, inputs: torch.Tensor | Sequence[torch.Tensor]) -> torch.Tensor:
    """Per-sample L2 norm ``(B,)`` of ``d scores / d inputs`` over all non-batch dims."""
    inputs = [inputs] if isinstance(inputs, torch.Tensor) else list(inputs)
    grads = torch.autograd.grad(
        scores.sum(), inputs, create_graph=True, retain_graph=True, allow_unused=True
    )
    sq = torch.zeros(scores.shape[0], device=scores.device, dtype=scores.dtype)
    for g in grads:
        if g is not None:
            sq = sq + g.reshape(g.shape[0], -1).pow(2).sum(dim=1)
    return sq.sqrt()


def wgan_div_penalty(
    real_scores: torch.Tensor,
    real_inputs: torch.Tensor | Sequence[torch.Tensor],
    fake_scores: torch.Tensor,
    fake_inputs: torch.Tensor | Sequence[torch.Tensor],
    k: float = 2.0,
    p: float = 6.0,
) -> torch.Tensor:
    """WGAN-div penalty ``(k / 2) * mean(||grad_real||^p + ||grad_fake||^p)``.

    Gradients of the scores with respect to the inputs (which must require grad) are taken
    with ``create_graph=True``, so the penalty itself can be back-propagated into the critic.
    The norm is the L2 norm over all non-batch dimensions (over all tensors when a sequence is
    given).

    Args:
        real_scores, fake_scores: ``(B,)`` critic scores.
        real_inputs, fake_inputs: the critic inputs the scores were computed from.
        k, p: the WGAN-div constants (paper: 2 and 6).
    """
    n_real = _grad_norm(real_scores, real_inputs)
    n_fake = _grad_norm(fake_scores, fake_inputs)
    return 0.5 * k * (n_real.pow(p) + n_fake.pow(p)).mean()
