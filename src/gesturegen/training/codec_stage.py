"""Stage 1: the motion codec VQ_G (and the audio codec VQ_A) by reconstruction + commitment.

Training windows overlap (a new window every ``data.stride`` frames), so each window's full
audio would show every sample to the audio codec ``T / stride`` times per epoch. The audio
codec, which treats 0.25 s chunks independently, is therefore trained on the whole chunks that
fit in the first ``data.stride`` frames of each window (at least one chunk): about one pass over
the corpus audio per epoch, several times cheaper, and without the zero-padded partial chunk
at the window end. The motion codec sees the whole window.
"""

from __future__ import annotations

import torch

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.losses import huber, spectral_loss, velocity_loss
from gesturegen.losses.reconstruction import codec_loss
from gesturegen.models import builders
from gesturegen.skeleton import UPPER_BODY
from gesturegen.training.common import clip_and_step, make_optimizer
from gesturegen.training.data import TrainingData, per_corpus_mean
from gesturegen.training.loop import StageLoop


def _crop(motion: torch.Tensor, window: int) -> torch.Tensor:
    """The longest prefix of whole codec windows: ``(B, T, J, 3) -> (B, T - T % w, J, 3)``."""
    t = motion.shape[1] - motion.shape[1] % window
    return motion[:, :t]


def audio_crop(audio: torch.Tensor, cfg: ExperimentConfig, chunk: int) -> torch.Tensor:
    """The audio-codec training crop of window audio: ``(B, S) -> (B, k * chunk)``.

    ``k = max(1, stride_samples // chunk)`` whole chunks from the window start, where
    ``stride_samples = data.stride * sample_rate / fps`` (never more than the window holds).
    """
    d = cfg.data
    stride_samples = d.stride * d.sample_rate // d.fps
    k = max(1, min(stride_samples, audio.shape[1]) // chunk)
    return audio[:, : k * chunk]


def run_codec_stage(
    fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig, resume: bool
) -> dict:
    dims = data.dims()
    st, lw = cfg.train.codec, cfg.loss
    data.reset_consumed()
    codec = builders.build_codec(cfg, dims)
    modules = {"codec": codec}
    if cfg.generator.use_audio_codec:
        modules["audio_codec"] = builders.build_audio_codec(cfg, dims)
    params = [p for m in modules.values() for p in m.parameters()]
    opt = make_optimizer(params, st)
    wrapped = {k: fabric.setup_module(m) for k, m in modules.items()}
    opt = fabric.setup_optimizers(opt)
    loop = StageLoop(fabric, run, "codec", st, modules, {"codec": opt})
    if resume:
        loop.try_resume()
    parts = UPPER_BODY.parts

    def losses(batch) -> dict[str, torch.Tensor]:
        motion = _crop(batch.motion, codec.window)
        out = wrapped["codec"](motion)
        rec = codec_loss(
            out.recon, motion, out.commit_loss, 0.0, parts, lw.hand_weight, lw.huber_delta
        )
        vel = velocity_loss(out.recon, motion, lw.huber_delta)
        terms = {"motion_recon": rec, "motion_velocity": vel, "motion_commit": out.commit_loss}
        total = (
            lw.codec_recon * rec + lw.codec_velocity * vel + lw.codec_commitment * out.commit_loss
        )
        if "audio_codec" in wrapped:
            a = wrapped["audio_codec"](audio_crop(batch.audio, cfg, modules["audio_codec"].chunk))
            a_rec = huber(a.recon, a.target, lw.huber_delta)
            a_spec = spectral_loss(a.recon, a.target)
            terms.update(audio_recon=a_rec, audio_spectral=a_spec, audio_commit=a.commit_loss)
            total = (
                total
                + lw.audio_recon * a_rec
                + lw.audio_spectral * a_spec
                + lw.audio_commitment * a.commit_loss
            )
        terms["loss"] = total
        return terms

    def train_step(batch, state):
        batch = batch.to(fabric.device)
        terms = losses(batch)
        opt.zero_grad(set_to_none=True)
        fabric.backward(terms["loss"])
        clip_and_step(fabric, opt, list(wrapped.values()), st.grad_clip)
        return {k: float(v.detach()) for k, v in terms.items()}

    val_loaders = data.val_batches(st)

    def validate():
        def fn(batch):
            t = losses(batch)
            # model selection on the motion reconstruction (what the aligner depends on)
            return {"loss": t["motion_recon"], **{k: v for k, v in t.items() if k != "loss"}}

        return per_corpus_mean(fn, val_loaders, st.val_batches, fabric.device)

    loop.fit(
        lambda e, s: data.train_loader(st, e, s), data.steps_per_epoch(st), train_step, validate
    )
    loop.restore_best()
    loop.write_rank_record(data.consumed)
    if fabric.global_rank == 0:
        for name, m in modules.items():
            run.save_weights(name, m)
        run.update_stage("codec", _summary(loop))
    fabric.barrier()
    return _summary(loop)


def _summary(loop: StageLoop) -> dict:
    s = loop.state
    return {
        "step": s.step,
        "epochs": s.epoch,
        "best_epoch": s.best_epoch + 1,
        "best_val_loss": s.best_val,
        "bad_epochs": s.bad_epochs,
        "history": s.history,
    }
