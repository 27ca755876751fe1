"""Stage 2: the label predictor (aPN) over frozen codec ids of the seed frames."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.data.batch import GestureBatch
from gesturegen.errors import UserError
from gesturegen.labels import OCCURRENCE, load_schema
from gesturegen.losses import label_prediction_loss
from gesturegen.models import builders
from gesturegen.models.loaders import load_codec
from gesturegen.models.outputs import LabelPredictorOutput
from gesturegen.training.common import OptimizerStep, make_optimizer
from gesturegen.training.data import TrainingData
from gesturegen.training.stage import Stage
from gesturegen.training.state import LoopState

if TYPE_CHECKING:
    import lightning as L


class ApnStage(Stage):
    """Stage 2: the aPN learns the seed frames' labels from their frozen codec ids.

    Trains on the annotated windows only; model selection on the validation label loss of the
    annotated corpora. Saves ``apn``.

    Raises:
        UserError: no annotated corpus in the training split, or no trained codec in ``run``.
    """

    name = "apn"
    annotated_only = True

    def __init__(
        self, fabric: L.Fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig
    ) -> None:
        super().__init__(fabric)
        if not data.has_annotated("train"):
            raise UserError(
                f"{data.root}: the apn stage needs an annotated corpus in the training "
                "split (or set generator.use_apn=false)"
            )
        self.cfg = cfg
        self.config = cfg.train.apn
        dims = data.dims()
        self.codec = load_codec(run, cfg, dims, needed_by="the apn stage").to(fabric.device)
        self.apn = builders.build_apn(cfg, dims, self.codec)
        self._optimizers = {"apn": make_optimizer(self.apn.parameters(), self.config)}
        schema = load_schema()
        self.categorical_rows = [g.index for g in schema.categorical_groups]
        self.occurrence_row = schema.group(OCCURRENCE).index
        self.seed_frames = cfg.data.seed_frames

    def modules(self) -> dict[str, nn.Module]:
        return {"apn": self.apn}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self._optimizers

    def bind(self, modules: dict[str, nn.Module], updates: dict[str, OptimizerStep]) -> None:
        self.wrapped = modules["apn"]
        self.update = updates["apn"]

    def predict(self, batch: GestureBatch) -> LabelPredictorOutput:
        """The aPN's label predictions from the frozen codec ids of the seed frames."""
        with torch.no_grad():
            top, bottom = self.codec.encode(batch.motion[:, : self.seed_frames])
        return self.wrapped(top, bottom)

    def loss(self, out: LabelPredictorOutput, batch: GestureBatch) -> Tensor:
        """The label loss of the seed frames (unweighted)."""
        return label_prediction_loss(
            out,
            batch.labels[:, :, : self.seed_frames],
            self.categorical_rows,
            self.occurrence_row,
            self.cfg.loss.label_occurrence,
        )

    def train_step(self, batch: GestureBatch, state: LoopState) -> dict[str, float]:
        loss = self.cfg.loss.label_ce * self.loss(self.predict(batch), batch)
        self.update(loss)
        return {"loss": float(loss.detach())}

    def val_step(self, batch: GestureBatch) -> dict[str, Tensor]:
        out = self.predict(batch)
        m = self.seed_frames
        accuracy = []
        for logits, row in zip(out.logits, self.categorical_rows):
            target = batch.labels[:, row, :m]
            mask = target >= 0
            if mask.any():
                hit = logits.argmax(-1)[mask] == target[mask].long()
                accuracy.append(hit.float().mean())
        loss = self.loss(out, batch)
        return {"loss": loss, "accuracy": torch.stack(accuracy).mean() if accuracy else loss * 0}
