"""Values derived from a module's weights (eval-mode tables), rebuilt when a weight changes.

An inference fast path precomputes what is constant for fixed weights (a lookup table of a
sub-network's outputs, pre-arranged weight matrices). :class:`WeightCache` holds such a value
together with a key of the weights it was built from: the storage address and the in-place
version counter of every parameter and buffer. An optimiser step or ``load_state_dict``
(in-place writes), ``.to(...)`` or ``.data = ...`` (new storage) all change the key, so a stale
value is never used. The cache is a plain attribute, not a buffer: it is never part of a
``state_dict`` and does not change the checkpoint format.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

import torch
from torch import nn

T = TypeVar("T")


def weights_key(module: nn.Module) -> tuple[tuple[int, int], ...]:
    """``(storage address, version)`` of every parameter and buffer of ``module``."""
    tensors = [*module.parameters(), *module.buffers()]
    return tuple((t.data_ptr(), t._version) for t in tensors)


class WeightCache(Generic[T]):
    """One value built from the weights of a module, rebuilt whenever they change."""

    def __init__(self) -> None:
        self._key: tuple[tuple[int, int], ...] | None = None
        self._value: T | None = None

    def get(self, module: nn.Module, build: Callable[[], T]) -> T:
        """The cached value for ``module``'s current weights (``build()`` runs, without
        autograd, when there is none yet or a weight changed)."""
        key = weights_key(module)
        if self._value is None or key != self._key:
            with torch.inference_mode():
                self._value = build()
            self._key = key
        return self._value

    def __getstate__(self) -> dict:
        # a copy or pickle of the module rebuilds its tables (they hold no state of their own)
        return {"_key": None, "_value": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
