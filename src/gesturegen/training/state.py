"""Where a training stage stands (:class:`LoopState`) and the one rule for "finished"."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gesturegen.config import StageConfig


def is_finished(cfg: StageConfig, epoch: int, step: int, bad_epochs: int) -> bool:
    """The one rule for "this stage is done" under the stage config ``cfg``.

    Done after ``cfg.epochs`` epochs, after ``patience`` epochs without improvement (when
    early stopping is on), or at ``max_steps`` optimiser steps (when set). A stage stopped by
    ``max_steps`` is therefore not finished for a config with a larger (or no) ``max_steps``:
    resuming continues it from its checkpoint.

    Args:
        cfg: the stage's optimisation settings.
        epoch: epochs completed.
        step: optimiser steps taken.
        bad_epochs: epochs since the best validation loss.
    """
    return (
        epoch >= cfg.epochs
        or bool(cfg.patience and bad_epochs >= cfg.patience)
        or bool(cfg.max_steps and step >= cfg.max_steps)
    )


@dataclass
class LoopState:
    """Where a stage stands; saved with every checkpoint and restored on resume."""

    epoch: int = 0  # current epoch (0-based) = epochs completed
    batch_in_epoch: int = 0  # batches of `epoch` already consumed
    step: int = 0  # optimiser steps done
    best_val: float = math.inf
    best_epoch: int = -1
    bad_epochs: int = 0
    history: list[dict] = field(default_factory=list)  # per-epoch validation summaries
    skipped_updates: dict[str, int] = field(default_factory=dict)  # optimiser -> non-finite skips
    # whether the best epoch is one the stage allows restoring (Stage.selectable); False only
    # while no selectable epoch has ended (the best epoch overall is then the fallback)
    best_selectable: bool = False
    counters: dict[str, int] = field(default_factory=dict)  # stage counts (adversarial steps)
    counters_at_best: dict[str, int] = field(default_factory=dict)  # `counters` at best_epoch

    def finished(self, cfg: StageConfig) -> bool:
        """:func:`is_finished` for this state."""
        return is_finished(cfg, self.epoch, self.step, self.bad_epochs)

    def summary(self) -> dict:
        """The stage's record in ``meta.json`` (1-based ``best_epoch``)."""
        return {
            "step": self.step,
            "epochs": self.epoch,
            "best_epoch": self.best_epoch + 1,
            "best_val_loss": self.best_val,
            "bad_epochs": self.bad_epochs,
            "history": self.history,
        }

    def to_checkpoint(self) -> dict:
        """The counters as plain Python values (``torch.load(weights_only=True)``-safe)."""
        return {
            "epoch": self.epoch,
            "batch_in_epoch": self.batch_in_epoch,
            "step": self.step,
            "best_val": self.best_val,
            "best_epoch": self.best_epoch,
            "bad_epochs": self.bad_epochs,
            "skipped_updates": {k: int(v) for k, v in self.skipped_updates.items()},
            "best_selectable": self.best_selectable,
            "counters": {k: int(v) for k, v in self.counters.items()},
            "counters_at_best": {k: int(v) for k, v in self.counters_at_best.items()},
        }

    def restore(self, loop: dict, history: list[dict]) -> None:
        """Set every field from a checkpoint, in place (what holds this state keeps it)."""
        self.epoch = int(loop["epoch"])
        self.batch_in_epoch = int(loop["batch_in_epoch"])
        self.step = int(loop["step"])
        self.best_val = float(loop["best_val"])
        self.best_epoch = int(loop["best_epoch"])
        self.bad_epochs = int(loop["bad_epochs"])
        self.history = list(history)
        self.skipped_updates = {k: int(v) for k, v in loop.get("skipped_updates", {}).items()}
        # a checkpoint from before selection rules: every epoch was selectable
        self.best_selectable = bool(loop.get("best_selectable", self.best_epoch >= 0))
        self.counters = {k: int(v) for k, v in loop.get("counters", {}).items()}
        self.counters_at_best = {k: int(v) for k, v in loop.get("counters_at_best", {}).items()}
