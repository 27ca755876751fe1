"""An exponential moving average of a stage's trainable weights (``train.<stage>.ema_decay``).

With ``ema_decay`` = d > 0 the loop keeps, beside the weights the optimiser updates, a shadow
copy of every trainable parameter, moved after each optimiser step by
``shadow += (1 - d_t) * (weight - shadow)`` with the warm-up ``d_t = min(d, (1 + t) / (10 + t))``
(t: updates so far), so the first updates are not averaged with the initial weights. The loop
validates, selects the best epoch and saves with the shadow weights in place
(:meth:`WeightAverage.applied`) and trains on with the live ones; frozen parameters and buffers
are never averaged. The shadow is part of the resumable state (:meth:`state_dict`).
A GAN generator's weights move every step against a moving critic; averaging them removes the
last steps' noise from the generator a user gets (docs/decisions.md, "An averaged generator").
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

import torch
from torch import nn

WARMUP = 10  # the warm-up constant of d_t above


def trainable(modules: Mapping[str, nn.Module]) -> dict[str, nn.Parameter]:
    """Every parameter with ``requires_grad`` of ``modules``, named ``<module>.<parameter>``."""
    return {
        f"{key}.{name}": p
        for key, module in modules.items()
        for name, p in module.named_parameters()
        if p.requires_grad
    }


def decay_at(decay: float, updates: int) -> float:
    """The decay used for update number ``updates`` (0-based): ``min(d, (1 + t) / (10 + t))``."""
    return min(decay, (1.0 + updates) / (WARMUP + updates))


class WeightAverage:
    """The moving average of the trainable parameters of ``modules``.

    Args:
        modules: the stage's modules by name (their trainable parameters are averaged).
        decay: d in (0, 1).
    """

    def __init__(self, modules: Mapping[str, nn.Module], decay: float) -> None:
        if not 0.0 < decay < 1.0:
            raise ValueError("ema_decay must be in (0, 1)")
        self.decay = decay
        self.params = trainable(modules)
        self.shadow = {k: p.detach().clone() for k, p in self.params.items()}
        self.updates = 0

    @torch.no_grad()
    def update(self) -> None:
        """Move the shadow toward the current weights (after an optimiser step)."""
        d = decay_at(self.decay, self.updates)
        for k, p in self.params.items():
            self.shadow[k].lerp_(p.detach(), 1.0 - d)
        self.updates += 1

    @contextmanager
    def applied(self) -> Iterator[None]:
        """The shadow weights in the modules inside the block, the live ones again after it."""
        live = {k: p.detach().clone() for k, p in self.params.items()}
        with torch.no_grad():
            for k, p in self.params.items():
                p.copy_(self.shadow[k])
        try:
            yield
        finally:
            with torch.no_grad():
                for k, p in self.params.items():
                    p.copy_(live[k])

    def state_dict(self) -> dict:
        """The shadow and the update count (plain tensors and ints)."""
        return {"updates": self.updates, "shadow": {k: v.clone() for k, v in self.shadow.items()}}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` (the same parameter names)."""
        missing = set(self.shadow) ^ set(state["shadow"])
        if missing:
            raise ValueError(f"weight average: parameters differ ({sorted(missing)[:3]})")
        self.updates = int(state["updates"])
        for k, v in state["shadow"].items():
            self.shadow[k].copy_(v)
