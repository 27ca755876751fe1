"""Stage 2: the label predictor (aPN) over frozen codec ids of the seed frames."""

from __future__ import annotations

import torch

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.errors import UserError
from gesturegen.labels import OCCURRENCE, load_schema
from gesturegen.losses import label_prediction_loss
from gesturegen.models import builders
from gesturegen.training.codec_stage import _summary
from gesturegen.training.common import clip_and_step, load_frozen, make_optimizer
from gesturegen.training.data import TrainingData, per_corpus_mean
from gesturegen.training.loop import StageLoop


def run_apn_stage(
    fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig, resume: bool
) -> dict:
    if not data.has_annotated("train"):
        raise UserError(
            f"{data.root}: the apn stage needs an annotated corpus in the training "
            "split (or set generator.use_apn=false)"
        )
    dims = data.dims()
    st, lw = cfg.train.apn, cfg.loss
    data.reset_consumed()
    codec, _, _ = load_frozen(run, cfg, dims, "apn")
    codec.to(fabric.device)
    predictor = builders.build_apn(cfg, dims, codec)
    opt = make_optimizer(predictor.parameters(), st)
    wrapped = fabric.setup_module(predictor)
    opt = fabric.setup_optimizers(opt)
    loop = StageLoop(fabric, run, "apn", st, {"apn": predictor}, {"apn": opt})
    if resume:
        loop.try_resume()
    schema = load_schema()
    cat_index = [g.index for g in schema.categorical_groups]
    occ_index = schema.group(OCCURRENCE).index
    m = cfg.data.seed_frames

    def loss_of(batch) -> torch.Tensor:
        with torch.no_grad():
            top, bottom = codec.encode(batch.motion[:, :m])
        out = wrapped(top, bottom)
        return label_prediction_loss(
            out, batch.labels[:, :, :m], cat_index, occ_index, lw.label_occurrence
        )

    def train_step(batch, state):
        batch = batch.to(fabric.device)
        loss = lw.label_ce * loss_of(batch)
        opt.zero_grad(set_to_none=True)
        fabric.backward(loss)
        clip_and_step(fabric, opt, [wrapped], st.grad_clip)
        return {"loss": float(loss.detach())}

    annotated = {c["name"] for c in data.corpora() if c["annotated"]}
    val_loaders = {k: v for k, v in data.val_batches(st).items() if k in annotated}

    def validate():
        def fn(batch):
            out = wrapped(*codec.encode(batch.motion[:, :m]))
            acc = []
            for logits, row in zip(out.logits, cat_index):
                target = batch.labels[:, row, :m]
                mask = target >= 0
                if mask.any():
                    acc.append((logits.argmax(-1)[mask] == target[mask].long()).float().mean())
            loss = label_prediction_loss(
                out, batch.labels[:, :, :m], cat_index, occ_index, lw.label_occurrence
            )
            return {"loss": loss, "accuracy": torch.stack(acc).mean() if acc else loss * 0}

        return per_corpus_mean(fn, val_loaders, st.val_batches, fabric.device)

    loop.fit(
        lambda e, s: data.train_loader(st, e, s, annotated_only=True),
        data.steps_per_epoch(st, annotated_only=True),
        train_step,
        validate,
    )
    loop.restore_best()
    loop.write_rank_record(data.consumed)
    if fabric.global_rank == 0:
        run.save_weights("apn", predictor)
        run.update_stage("apn", _summary(loop))
    fabric.barrier()
    return _summary(loop)
