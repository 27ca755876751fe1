"""The WGAN-div adversary as one component: the critic, its update and the generator's term.

The maths (critic loss, divergence penalty, generator term) are the pure functions of
:mod:`gesturegen.losses.adversarial`; this class owns what is stateful around them: the
critic's optimiser step (with its count of updates skipped for a non-finite gradient), and the
``requires_grad`` toggling that keeps the critic's weights out of the generator's backward.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from gesturegen.losses.adversarial import critic_loss, generator_adversarial_loss, wgan_div_penalty
from gesturegen.models.generator import CriticConditions
from gesturegen.training.common import OptimizerStep


class WGANDivCritic:
    """A WGAN-div critic with its optimiser (Wu et al. 2018; paper constants k = 2, p = 6).

    Args:
        critic: the critic as set up by Fabric (``fabric.setup_module``), called with
            ``(motion (B, T, J, 3), audio, text, labels)`` and returning ``(B,)`` scores.
            Its updates go through it (DDP synchronises them); the generator's term goes
            through the raw module inside (``critic.module``), outside DDP.
        optimizer: the critic's optimiser step (Fabric-wrapped optimiser, gradient clip,
            skipped-update count).
        k, p: the WGAN-div penalty constants.
    """

    def __init__(self, critic: nn.Module, optimizer: OptimizerStep, k: float, p: float) -> None:
        self.critic = critic
        self.raw = getattr(critic, "module", critic)
        self.optimizer = optimizer
        self.k, self.p = k, p

    @property
    def skipped(self) -> int:
        """Critic updates skipped so far in this stage for a non-finite gradient."""
        return self.optimizer.skipped

    def update(self, real: Tensor, fake: Tensor, cond: CriticConditions) -> dict[str, float]:
        """One critic update on ``(B, T, J, 3)`` real and generated motion (detached here).

        Real and fake are scored in one batch of ``2B`` (the conditions repeated), the loss
        is ``mean(fake) - mean(real)`` plus the WGAN-div penalty on both.

        Returns:
            ``{"critic": loss}``.
        """
        real = real.detach().requires_grad_(True)
        fake = fake.detach().requires_grad_(True)

        def twice(x: Tensor | None) -> Tensor | None:
            return None if x is None else torch.cat([x, x])

        scores = self.critic(
            torch.cat([real, fake]), twice(cond.audio), twice(cond.text), twice(cond.labels)
        )
        real_scores, fake_scores = scores.chunk(2)
        loss = critic_loss(real_scores, fake_scores) + wgan_div_penalty(
            real_scores, real, fake_scores, fake, self.k, self.p
        )
        self.optimizer(loss)
        return {"critic": float(loss.detach())}

    def generator_loss(self, fake: Tensor, cond: CriticConditions) -> Tensor:
        """The generator's adversarial term ``-mean(critic(fake))``, differentiable in ``fake``.

        The critic's weights are excluded from autograd meanwhile, so the generator's backward
        leaves no gradients on them.
        """
        self.raw.requires_grad_(False)
        try:
            scores = self.raw(fake, cond.audio, cond.text, cond.labels)
        finally:
            self.raw.requires_grad_(True)
        return generator_adversarial_loss(scores)
