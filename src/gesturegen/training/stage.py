"""The contract between a training stage and the loop that runs it.

A stage says *what* is trained: its modules and optimisers, one training step, one validation
batch, and which weights it saves. :class:`~gesturegen.training.loop.StageLoop` does the rest,
the same way for every stage: Fabric set-up, resume, epochs and batches, validation per corpus,
early stopping, checkpoints, the "is it finished" rule, and the closing block (restore the
best epoch, per-rank record, save the outputs, record the summary in ``meta.json``).

Life cycle under :meth:`StageLoop.run <gesturegen.training.loop.StageLoop.run>`:

1. the stage is constructed: it builds (or loads) its modules and optimisers;
2. the loop sets :meth:`Stage.modules` and :meth:`Stage.optimizers` up with Fabric, restores
   their saved state on ``--resume``, and hands the Fabric-wrapped modules and one
   :class:`~gesturegen.training.common.OptimizerStep` per optimiser to :meth:`Stage.bind`;
3. every epoch: :meth:`Stage.on_epoch_start`, then :meth:`Stage.train_step` per training
   batch (modules in train mode), then :meth:`Stage.val_step` per validation batch (eval mode,
   no gradients);
4. at the end the loop saves :meth:`Stage.outputs` (the best epoch's weights) and records
   :meth:`Stage.summary`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from gesturegen.config import StageConfig
from gesturegen.data.batch import GestureBatch

if TYPE_CHECKING:
    import lightning as L

    from gesturegen.training.common import OptimizerStep
    from gesturegen.training.data import TrainingData
    from gesturegen.training.state import LoopState


class Stage:
    """Base class of the training stages (codec, apn, embedder, recognizer, generator).

    Attributes:
        name: the loop's name for the stage: ``state/<name>.pt``, ``logs/<name>.csv``,
            ``tb/<name>`` and its entry in ``meta.json`` ``stages``.
        config: the stage's optimisation settings (``cfg.train.<stage>``).
        annotated_only: train on the annotated training windows only and validate on the
            annotated corpora only (stages that learn labels).
        part_of: when set, the summary is recorded inside that stage's ``meta.json`` entry
            (``stages.<part_of>.<name>``), which then finishes only with this one: one
            ``--stage`` made of two loop stages.
        selection_rule: words for :meth:`selectable`, for the loop's warning.
        fabric: the Fabric of the run.
    """

    name: str
    config: StageConfig
    annotated_only: bool = False
    part_of: str | None = None
    selection_rule: str = "every epoch"

    def __init__(self, fabric: L.Fabric) -> None:
        self.fabric = fabric

    def training_data(self, data: TrainingData):
        """Where the loop draws this stage's training batches: ``data`` itself, or a stand-in
        with the same ``steps_per_epoch`` / ``train_loader`` (the recogniser's judge corpus,
        :class:`~gesturegen.training.judge_data.JudgeTrainingData`)."""
        return data

    # -- what is trained -------------------------------------------------------------------
    def modules(self) -> dict[str, nn.Module]:
        """The trainable modules by weight-file name (checkpointed with the loop state)."""
        raise NotImplementedError

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The optimisers by name (each updates some of :meth:`modules`)."""
        raise NotImplementedError

    def bind(self, modules: dict[str, nn.Module], updates: dict[str, OptimizerStep]) -> None:
        """Receive the Fabric-wrapped :meth:`modules` and one update per optimiser.

        Args:
            modules: ``fabric.setup_module`` of every module, by the same names (forward
                through these so that DDP synchronises the gradients).
            updates: by optimiser name: backward, clip and step (or skip) for one loss.
        """
        raise NotImplementedError

    def outputs(self) -> dict[str, nn.Module]:
        """The modules saved as ``RUN/<name>.safetensors`` at the end (default: all)."""
        return self.modules()

    # -- one step ----------------------------------------------------------------------------
    def on_epoch_start(self, epoch: int) -> None:
        """Called before the first batch of every epoch (a schedule, e.g. dropout)."""

    def train_step(self, batch: GestureBatch, state: LoopState) -> dict[str, float]:
        """One optimisation step on a batch already on the device.

        Args:
            batch: the training batch.
            state: the loop state before this step (``epoch``, ``step``, ...).

        Returns:
            Scalar metrics to log (``train/<key>``).
        """
        raise NotImplementedError

    def val_step(self, batch: GestureBatch) -> dict[str, Tensor]:
        """Metrics of one validation batch (eval mode, no gradients).

        Returns:
            Scalars including ``loss``, the model-selection criterion; the loop averages
            them per corpus (``val/<corpus>/<key>``) and ``val_loss`` over corpora.
        """
        raise NotImplementedError

    def selectable(self, state: LoopState) -> bool:
        """Whether the epoch that just ended (``state.epoch``) may be the restored one.

        The loop keeps the epoch with the lowest validation ``loss`` among selectable epochs;
        before the first selectable epoch it keeps the best epoch overall as a fallback (and
        warns if training ends there). Early stopping counts selectable epochs only.
        Default: every epoch.
        """
        return True

    def summary(self, state: LoopState) -> dict:
        """What ``meta.json`` records for the finished stage (default: the loop summary)."""
        return state.summary()
