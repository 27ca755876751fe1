"""Stage 3: the evaluation networks (FGD motion embedder + control label recogniser).

* **Embedder** (:class:`~gesturegen.models.motion_embedder.MotionEmbedder`): trained on the
  training windows of **all** corpora. The encoder reads the ``N`` generated frames of a window,
  the decoder gets the latent and the ``M`` seed frames and reconstructs all ``M + N`` frames
  (:func:`~gesturegen.losses.embedder.embedder_loss`: L1/Huber + ``kl_weight`` * KL). Model
  selection: the validation reconstruction, averaged per corpus. Saved as
  ``RUN/embedder.safetensors``; its latent mean is the FGD/Diversity feature space.
* **Recogniser** (:class:`~gesturegen.models.label_recognizer.LabelRecognizer`): trained on the
  ground-truth windows of the **annotated** training split only (per-frame cross-entropy of
  every categorical group, unannotated frames ignored), with its own optimisation settings
  ``cfg.train.recognizer``; with ``recognizer.mirror`` every batch is also seen left-right
  mirrored with its hand groups swapped (twice the data, both hands alike); with
  ``recognizer.features`` its gesture features take the dataset's normaliser and are
  standardised on annotated training windows (up to ``FEATURE_FIT_WINDOWS``) before the first
  step, and the recogniser's weights carry both. Model selection: the validation
  cross-entropy of the annotated corpora. Saved as ``RUN/recognizer.safetensors``; without an
  annotated training corpus it is skipped with a logged note (control accuracy is then not
  available).

They are two loop stages (:class:`EmbedderStage`, :class:`RecognizerStage`) run one after the
other by ``--stage embedder``, with the optimisation settings of ``cfg.train.embedder`` and
``cfg.train.recognizer`` and the
shared :class:`~gesturegen.training.loop.StageLoop` (progress, CSV/TensorBoard logs, early
stopping with restore of the best epoch, exact resume). They keep separate loop states
(``state/embedder.pt``, ``state/recognizer.pt``) and logs (``logs/embedder.csv``,
``logs/recognizer.csv``); ``meta.json`` records both under ``stages.embedder`` (the recogniser
under its key ``recognizer``, None when skipped). Neither network depends on the generator or
on the ablation flags, so one trained pair serves every variant of an ablation.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor, nn

from gesturegen.config import ExperimentConfig
from gesturegen.data import dataset as ds
from gesturegen.data.batch import GestureBatch
from gesturegen.data.motion_space import MotionSpace
from gesturegen.labels import load_schema
from gesturegen.losses.embedder import embedder_loss
from gesturegen.losses.recognizer import recognizer_loss
from gesturegen.models.builders import (
    EMBEDDER,
    GUIDE,
    RECOGNIZER,
    build_embedder,
    build_recognizer,
    guide_names,
)
from gesturegen.modules.motion_space import MotionMirror
from gesturegen.skeleton import UPPER_BODY
from gesturegen.training.common import OptimizerStep, make_optimizer
from gesturegen.training.data import TrainingData
from gesturegen.training.judge_data import JudgeTrainingData, judge_windows
from gesturegen.training.stage import Stage
from gesturegen.training.state import LoopState

if TYPE_CHECKING:
    import lightning as L

log = logging.getLogger(__name__)


class EmbedderStage(Stage):
    """The FGD motion embedder on the training windows of all corpora. Saves ``embedder``.

    Its summary carries ``recognizer: None`` until :class:`RecognizerStage` records its own.
    """

    name = EMBEDDER

    def __init__(self, fabric: L.Fabric, data: TrainingData, cfg: ExperimentConfig) -> None:
        super().__init__(fabric)
        self.cfg = cfg
        self.config = cfg.train.embedder
        self.seed_frames, self.gen_frames = cfg.data.seed_frames, cfg.data.gen_frames
        self.embedder = build_embedder(cfg, data.dims().n_joints)
        self._optimizers = {EMBEDDER: make_optimizer(self.embedder.parameters(), self.config)}

    def modules(self) -> dict[str, nn.Module]:
        return {EMBEDDER: self.embedder}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self._optimizers

    def bind(self, modules: dict[str, nn.Module], updates: dict[str, OptimizerStep]) -> None:
        self.wrapped = modules[EMBEDDER]
        self.update = updates[EMBEDDER]

    def losses(self, batch: GestureBatch) -> tuple[Tensor, dict[str, Tensor]]:
        """The embedder loss and its terms (``recon``, ``kl``) on the first ``M + N`` frames."""
        m = self.seed_frames
        motion = batch.motion[:, : m + self.gen_frames]  # (B, M + N, J, 3)
        out = self.wrapped(motion[:, :m], motion[:, m:])
        return embedder_loss(
            out, motion, self.cfg.embedder.kl_weight, self.cfg.embedder.huber_delta
        )

    def train_step(self, batch: GestureBatch, state: LoopState) -> dict[str, float]:
        loss, terms = self.losses(batch)
        self.update(loss)
        return {k: float(v) for k, v in terms.items()}

    def val_step(self, batch: GestureBatch) -> dict[str, Tensor]:
        _, terms = self.losses(batch)
        # model selection on the reconstruction (eval mode decodes exactly mu)
        return {"loss": terms["recon"], "kl": terms["kl"]}

    def summary(self, state: LoopState) -> dict:
        return {**state.summary(), RECOGNIZER: None}


FEATURE_FIT_WINDOWS = 512  # annotated training windows the gesture-feature statistics use


def annotated_training_windows(
    root: str | Path, limit: int = FEATURE_FIT_WINDOWS
) -> tuple[Tensor, Tensor]:
    """``(motion (N, T, J, 3), labels (N, G, T))`` of up to ``limit`` annotated training
    windows, evenly spaced over the split (both empty when there are none). The recogniser's
    gesture features are standardised on them and the generator's finger head fits its shape
    library on them."""
    dataset = ds.PreparedDataset(root, "train")
    index = np.flatnonzero(dataset.annotated_mask())
    if len(index) > limit:
        index = index[np.linspace(0, len(index) - 1, limit).round().astype(int)]
    items = [dataset[int(i)] for i in index]
    if not items:
        return torch.zeros(0), torch.zeros(0)
    motion = torch.from_numpy(np.stack([it["motion"] for it in items]))
    return motion, torch.from_numpy(np.stack([it["labels"] for it in items]))


def attacked(
    recognizer: nn.Module, motion: Tensor, labels: Tensor, rows: list[int], eps: float
) -> Tensor:
    """``motion (B, T, J, 3)`` moved inside the L-infinity ball of radius ``eps`` to raise the
    recogniser's loss against ``labels (B, G, T)`` (categorical ``rows``): a random start, then
    one signed-gradient step of 1.25 x ``eps``, clipped to the ball. Detached; the
    recogniser's parameters get no gradient."""
    delta = ((torch.rand_like(motion) * 2 - 1) * eps).requires_grad_(True)
    loss = recognizer_loss(recognizer(motion + delta), labels, rows)
    (grad,) = torch.autograd.grad(loss, delta)
    return (motion + (delta + 1.25 * eps * grad.sign()).clamp(-eps, eps)).detach()


class RecognizerStage(Stage):
    """The control label recogniser (the judge) on the annotated training windows, and those
    of ``recognizer.corpus`` when it names a corpus. Saves ``recognizer``.

    Recorded inside the embedder's ``meta.json`` entry (``stages.embedder.recognizer``).
    """

    name = RECOGNIZER
    annotated_only = True
    part_of = EMBEDDER
    corpus_key = "corpus"  # the recognizer.* key naming this recogniser's extra corpus

    def __init__(self, fabric: L.Fabric, data: TrainingData, cfg: ExperimentConfig) -> None:
        super().__init__(fabric)
        self.cfg = cfg
        self.config = cfg.train.recognizer
        schema = load_schema()
        self.categorical_rows = [g.index for g in schema.categorical_groups]
        self.recognizer = build_recognizer(cfg, data.dims().n_joints, schema)
        normalizer = ds.load_normalizer(data.root)
        if self.recognizer.features is not None:
            self.recognizer.features.fit(
                normalizer.mean, normalizer.std, annotated_training_windows(data.root)[0]
            )
        self._optimizers = {self.name: make_optimizer(self.recognizer.parameters(), self.config)}
        self.noise = 0.0  # std of the Gaussian noise on the training motion (the guide's)
        self.extra_corpus = getattr(cfg.recognizer, self.corpus_key)
        self.mirror = None
        if cfg.recognizer.mirror:
            space = MotionSpace(normalizer, UPPER_BODY).as_module()
            self.mirror = MotionMirror(space, schema.mirror_order).to(fabric.device)

    def training_data(self, data: TrainingData):
        """The dataset, or with an extra corpus (``recognizer.corpus`` for the judge,
        ``recognizer.guide_corpus`` for the guide) the dataset's annotated training windows and
        that corpus's (:mod:`~gesturegen.training.judge_data`)."""
        if not self.extra_corpus:
            return data
        motion, labels = judge_windows(
            self.extra_corpus,
            self.cfg,
            ds.load_normalizer(data.root),
            load_schema(),
            key=f"recognizer.{self.corpus_key}",
        )
        log.info(
            "%s: %d training windows of %s beside the dataset's",
            self.name,
            len(motion),
            self.extra_corpus,
        )
        return JudgeTrainingData(data, motion, labels)

    def _augmented(self, batch: GestureBatch) -> tuple[Tensor, Tensor]:
        """``(motion, labels)`` of the batch, followed by its mirror image when enabled."""
        if self.mirror is None:
            return batch.motion, batch.labels
        motion, labels = self.mirror(batch.motion, batch.labels)
        return torch.cat([batch.motion, motion]), torch.cat([batch.labels, labels])

    def modules(self) -> dict[str, nn.Module]:
        return {self.name: self.recognizer}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self._optimizers

    def bind(self, modules: dict[str, nn.Module], updates: dict[str, OptimizerStep]) -> None:
        self.wrapped = modules[self.name]
        self.update = updates[self.name]

    def training_batch(self, batch: GestureBatch) -> tuple[Tensor, Tensor]:
        """``(motion, labels)`` one step trains on: the batch (and its mirror image), with
        the noise of ``self.noise`` when it is > 0."""
        motion, labels = self._augmented(batch)
        if self.noise > 0:
            motion = motion + self.noise * torch.randn_like(motion)
        return motion, labels

    def train_step(self, batch: GestureBatch, state: LoopState) -> dict[str, float]:
        motion, labels = self.training_batch(batch)
        loss = recognizer_loss(self.wrapped(motion), labels, self.categorical_rows)
        self.update(loss)
        return {"loss": float(loss.detach())}

    def val_step(self, batch: GestureBatch) -> dict[str, Tensor]:
        logits = self.wrapped(batch.motion)
        loss = recognizer_loss(logits, batch.labels, self.categorical_rows)
        accuracy = []
        for group_logits, row in zip(logits, self.categorical_rows):
            target = batch.labels[:, row]
            mask = target >= 0
            if mask.any():
                hit = group_logits.argmax(-1)[mask] == target[mask].round().long()
                accuracy.append(hit.float().mean())
        return {"loss": loss, "accuracy": torch.stack(accuracy).mean() if accuracy else loss * 0}


class GuideStage(RecognizerStage):
    """A second recogniser, the generator's guide (``loss.control > 0``). Saves ``guide``.

    Same architecture, data and schedule as :class:`RecognizerStage`, built after it (so from
    another RNG state: other initial weights, batch order and dropout). The generator's control
    term is trained against this one, while evaluation scores control with the other, so a
    generator that learnt to please its guide is judged by a network it never saw. Recorded in
    ``meta.json`` as ``stages.embedder.guide``; with ``recognizer.guides`` = n > 1 the further
    guides (``index`` 1 .. n-1) are ``guide_2`` .. ``guide_n``, each built after the one before.
    """

    name = GUIDE
    corpus_key = "guide_corpus"  # its own extra corpus, disjoint from the judge's

    def __init__(
        self, fabric: L.Fabric, data: TrainingData, cfg: ExperimentConfig, index: int = 0
    ) -> None:
        # the index-th of recognizer.guides: guide, guide_2, ... (meta: stages.embedder.NAME)
        self.name = guide_names(index + 1)[-1]
        super().__init__(fabric, data, cfg)
        if cfg.recognizer.guide_epochs > 0:  # else the judge's schedule
            self.config = dataclasses.replace(self.config, epochs=cfg.recognizer.guide_epochs)
        # the control term reads generated motion through the same noise
        self.noise = cfg.train.control_noise
        self.adversarial = cfg.train.control_adversarial

    def training_batch(self, batch: GestureBatch) -> tuple[Tensor, Tensor]:
        """As the judge's, and with ``train.control_adversarial > 0`` the attacked copy beside
        it (twice the windows)."""
        motion, labels = super().training_batch(batch)
        if self.adversarial <= 0:
            return motion, labels
        moved = attacked(self.wrapped, motion, labels, self.categorical_rows, self.adversarial)
        return torch.cat([motion, moved]), torch.cat([labels, labels])
