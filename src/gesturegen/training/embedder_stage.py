"""Stage 3: the evaluation networks (FGD motion embedder + control label recogniser).

* **Embedder** (:class:`~gesturegen.models.motion_embedder.MotionEmbedder`): trained on the
  training windows of **all** corpora. The encoder reads the ``N`` generated frames of a window,
  the decoder gets the latent and the ``M`` seed frames and reconstructs all ``M + N`` frames
  (:func:`~gesturegen.losses.embedder.embedder_loss`: L1/Huber + ``kl_weight`` * KL). Model
  selection: the validation reconstruction, averaged per corpus. Saved as
  ``RUN/embedder.safetensors``; its latent mean is the FGD/Diversity feature space.
* **Recogniser** (:class:`~gesturegen.models.label_recognizer.LabelRecognizer`): trained on the
  ground-truth windows of the **annotated** training split only (per-frame cross-entropy of
  every categorical group, unannotated frames ignored). Model selection: the validation
  cross-entropy of the annotated corpora. Saved as ``RUN/recognizer.safetensors``; without an
  annotated training corpus it is skipped with a logged note (control accuracy is then not
  available).

Both use the optimisation settings of ``cfg.train.embedder`` and the shared
:class:`~gesturegen.training.loop.StageLoop` (progress, CSV/TensorBoard logs, early stopping
with restore of the best epoch, exact resume). They keep separate loop states
(``state/embedder.pt``, ``state/recognizer.pt``) and logs (``logs/embedder.csv``,
``logs/recognizer.csv``); the stage counts as finished (``meta.json`` ``stages.embedder``)
only after both are saved. Neither network depends on the generator or on the ablation flags,
so one trained pair serves every variant of an ablation.
"""

from __future__ import annotations

import logging

import torch

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.evaluation.models import EMBEDDER, RECOGNIZER, build_embedder, build_recognizer
from gesturegen.labels import load_schema
from gesturegen.losses.embedder import embedder_loss
from gesturegen.losses.recognizer import recognizer_loss
from gesturegen.training.codec_stage import _summary
from gesturegen.training.common import clip_and_step, make_optimizer
from gesturegen.training.data import TrainingData, per_corpus_mean
from gesturegen.training.loop import StageLoop

log = logging.getLogger(__name__)


def run_embedder_stage(
    fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig, resume: bool
) -> dict:
    """Train the embedder (all corpora) and the recogniser (annotated corpora) into ``run``.

    Returns:
        The embedder's loop summary (``step``, ``epochs``, ``best_epoch``, ``best_val_loss``,
        ``history``) with the recogniser's summary under ``"recognizer"`` (``None`` when
        skipped).
    """
    summary = _train_embedder(fabric, run, data, cfg, resume)
    if data.has_annotated("train"):
        summary["recognizer"] = _train_recognizer(fabric, run, data, cfg, resume)
    else:
        log.info(
            "embedder stage: no annotated corpus in the training split; the label "
            "recogniser is skipped (control accuracy will not be reported)"
        )
        summary["recognizer"] = None
    if fabric.global_rank == 0:
        run.update_stage("embedder", summary)
    fabric.barrier()
    return summary


def _train_embedder(
    fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig, resume: bool
) -> dict:
    st = cfg.train.embedder
    ec = cfg.embedder
    m, n = cfg.data.seed_frames, cfg.data.gen_frames
    embedder = build_embedder(cfg, data.dims().n_joints)
    opt = make_optimizer(embedder.parameters(), st)
    wrapped = fabric.setup_module(embedder)
    opt = fabric.setup_optimizers(opt)
    loop = StageLoop(fabric, run, EMBEDDER, st, {EMBEDDER: embedder}, {EMBEDDER: opt})
    if resume:
        loop.try_resume()

    def losses(batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        motion = batch.motion[:, : m + n]  # (B, M + N, J, 3)
        out = wrapped(motion[:, :m], motion[:, m:])
        return embedder_loss(out, motion, ec.kl_weight, ec.huber_delta)

    def train_step(batch, state):
        loss, parts = losses(batch.to(fabric.device))
        opt.zero_grad(set_to_none=True)
        fabric.backward(loss)
        clip_and_step(fabric, opt, [wrapped], st.grad_clip)
        return {k: float(v) for k, v in parts.items()}

    val_loaders = data.val_batches(st)

    def validate():
        def fn(batch):
            _, parts = losses(batch)
            # model selection on the reconstruction (eval mode decodes exactly mu)
            return {"loss": parts["recon"], "kl": parts["kl"]}

        return per_corpus_mean(fn, val_loaders, st.val_batches, fabric.device)

    loop.fit(
        lambda e, s: data.train_loader(st, e, s), data.steps_per_epoch(st), train_step, validate
    )
    loop.restore_best()
    if fabric.global_rank == 0:
        run.save_weights(EMBEDDER, embedder)
    fabric.barrier()
    return _summary(loop)


def _train_recognizer(
    fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig, resume: bool
) -> dict:
    st = cfg.train.embedder
    schema = load_schema()
    cat_index = [g.index for g in schema.categorical_groups]
    recognizer = build_recognizer(cfg, data.dims().n_joints, schema)
    opt = make_optimizer(recognizer.parameters(), st)
    wrapped = fabric.setup_module(recognizer)
    opt = fabric.setup_optimizers(opt)
    loop = StageLoop(fabric, run, RECOGNIZER, st, {RECOGNIZER: recognizer}, {RECOGNIZER: opt})
    if resume:
        loop.try_resume()

    def train_step(batch, state):
        batch = batch.to(fabric.device)
        loss = recognizer_loss(wrapped(batch.motion), batch.labels, cat_index)
        opt.zero_grad(set_to_none=True)
        fabric.backward(loss)
        clip_and_step(fabric, opt, [wrapped], st.grad_clip)
        return {"loss": float(loss.detach())}

    annotated = {c["name"] for c in data.corpora() if c["annotated"]}
    val_loaders = {k: v for k, v in data.val_batches(st).items() if k in annotated}

    def validate():
        def fn(batch):
            logits = wrapped(batch.motion)
            loss = recognizer_loss(logits, batch.labels, cat_index)
            acc = []
            for lg, row in zip(logits, cat_index):
                target = batch.labels[:, row]
                mask = target >= 0
                if mask.any():
                    hit = lg.argmax(-1)[mask] == target[mask].round().long()
                    acc.append(hit.float().mean())
            return {"loss": loss, "accuracy": torch.stack(acc).mean() if acc else loss * 0}

        return per_corpus_mean(fn, val_loaders, st.val_batches, fabric.device)

    loop.fit(
        lambda e, s: data.train_loader(st, e, s, annotated_only=True),
        data.steps_per_epoch(st, annotated_only=True),
        train_step,
        validate,
    )
    loop.restore_best()
    if fabric.global_rank == 0:
        run.save_weights(RECOGNIZER, recognizer)
    fabric.barrier()
    return _summary(loop)
