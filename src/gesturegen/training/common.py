"""Pieces every stage shares: the optimiser, and one guarded optimiser update."""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from gesturegen.config import StageConfig

if TYPE_CHECKING:
    import lightning as L

    from gesturegen.training.state import LoopState

log = logging.getLogger(__name__)


def make_optimizer(params: Iterable[nn.Parameter], cfg: StageConfig) -> torch.optim.Optimizer:
    """AdamW with the stage's learning rate, betas and weight decay (trainable ``params`` only)."""
    params = [p for p in params if p.requires_grad]
    return torch.optim.AdamW(
        params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay
    )


def clip_and_step(
    fabric: L.Fabric,
    optimizer: torch.optim.Optimizer,
    modules: Sequence[nn.Module],
    max_norm: float,
) -> bool:
    """Clip the gradient norm of each module to ``max_norm`` (0 = off), then step.

    A non-finite gradient (an overflow in some backward) skips the update: the gradients are
    dropped and the weights stay finite. Under DDP the gradients are already all-reduced, so
    every rank takes the same decision.

    Returns:
        True when the optimiser stepped, False when the update was skipped.
    """
    finite = True
    for m in modules:
        if max_norm > 0:
            norm = fabric.clip_gradients(m, optimizer, max_norm=max_norm, error_if_nonfinite=False)
        else:
            grads = [p.grad.detach().norm() for p in m.parameters() if p.grad is not None]
            norm = torch.stack(grads).norm() if grads else torch.zeros(())
        finite = finite and bool(torch.isfinite(norm))
    if not finite:
        optimizer.zero_grad(set_to_none=True)
        return False
    optimizer.step()
    return True


class OptimizerStep:
    """One optimiser's update: zero the gradients, backward, clip, step (or skip).

    An update with a non-finite gradient norm is skipped (:func:`clip_and_step`) and counted
    in ``state.skipped_updates[name]`` of the loop state, so the count is checkpointed and
    resumed with it. The 1st, 2nd, 4th, 8th, ... skip is logged.

    Args:
        fabric: the Fabric the modules and the optimiser were set up with.
        name: the optimiser's name (the key of its skip count).
        optimizer: the Fabric-wrapped optimiser.
        modules: the Fabric-wrapped modules it updates (gradients clipped one module at a time).
        max_norm: gradient-norm clip (0 = off).
        state: the loop state of the stage (holds the skip counts).
    """

    def __init__(
        self,
        fabric: L.Fabric,
        name: str,
        optimizer: torch.optim.Optimizer,
        modules: Sequence[nn.Module],
        max_norm: float,
        state: LoopState,
    ) -> None:
        self.fabric = fabric
        self.name = name
        self.optimizer = optimizer
        self.modules = list(modules)
        self.max_norm = max_norm
        self.state = state

    @property
    def skipped(self) -> int:
        """Updates skipped so far in this stage for a non-finite gradient."""
        return self.state.skipped_updates.get(self.name, 0)

    def __call__(self, loss: Tensor) -> bool:
        """Back-propagate the scalar ``loss`` and update; False when the update was skipped."""
        self.optimizer.zero_grad(set_to_none=True)
        self.fabric.backward(loss)
        if clip_and_step(self.fabric, self.optimizer, self.modules, self.max_norm):
            return True
        n = self.skipped + 1
        self.state.skipped_updates[self.name] = n
        if n & (n - 1) == 0:  # 1st, 2nd, 4th, 8th, ... skip
            log.warning("%s: non-finite gradient, optimiser step skipped (%d so far)", self.name, n)
        return False
