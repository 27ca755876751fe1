"""Stage 1: the motion codec VQ_G (and the audio codec VQ_A) by reconstruction + commitment.

With ``loss.codec_gan > 0`` VQ_G is trained as the paper pre-trains it, with a WGAN-div term:
an unconditional critic (:func:`~gesturegen.models.builders.build_codec_critic`) scores the
real training crops against their reconstructions, one critic update per step, and the codec
adds ``codec_gan`` times the generator's adversarial term to its loss. Model selection stays on
the validation reconstruction; the critic is not saved with the run.

Training windows overlap (a new window every ``data.stride`` frames), so each window's full
audio would show every sample to the audio codec ``T / stride`` times per epoch. The audio
codec, which treats 0.25 s chunks independently, is therefore trained on the whole chunks that
fit in the first ``data.stride`` frames of each window (at least one chunk): about one pass over
the corpus audio per epoch, several times cheaper, and without the zero-padded partial chunk
at the window end. The motion codec sees the whole window.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from gesturegen.config import ExperimentConfig
from gesturegen.data.batch import GestureBatch
from gesturegen.data.dataset import load_normalizer
from gesturegen.data.motion_space import MotionSpace
from gesturegen.losses import huber, spectral_loss, velocity_loss
from gesturegen.losses.reconstruction import codec_loss, position_losses
from gesturegen.models import builders
from gesturegen.models.generator import CriticConditions
from gesturegen.skeleton import UPPER_BODY
from gesturegen.training.adversarial import WGANDivCritic
from gesturegen.training.common import OptimizerStep, make_optimizer
from gesturegen.training.data import TrainingData
from gesturegen.training.stage import Stage
from gesturegen.training.state import LoopState

if TYPE_CHECKING:
    import lightning as L

CRITIC = "codec_critic"  # the codec critic's module and optimiser name (loss.codec_gan > 0)
_UNCONDITIONAL = CriticConditions(audio=None, text=None, labels=None)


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


class CodecStage(Stage):
    """Stage 1: the motion codec (and the audio codec) by reconstruction + commitment.

    One optimiser (``codec``) updates both codecs; model selection on the validation motion
    reconstruction (what the aligner depends on). Saves ``codec`` and ``audio_codec``.
    """

    name = "codec"

    def __init__(self, fabric: L.Fabric, data: TrainingData, cfg: ExperimentConfig) -> None:
        super().__init__(fabric)
        self.cfg = cfg
        self.config = cfg.train.codec
        dims = data.dims()
        self.codec = builders.build_codec(cfg, dims)
        self._modules: dict[str, nn.Module] = {"codec": self.codec}
        if cfg.generator.use_audio_codec:
            self._modules["audio_codec"] = builders.build_audio_codec(cfg, dims)
        params = [p for m in self._modules.values() for p in m.parameters()]
        self._optimizers = {"codec": make_optimizer(params, self.config)}
        self.adversary: WGANDivCritic | None = None
        # the position term denormalises with the dataset's motion space
        self.space = (
            MotionSpace(load_normalizer(data.root)).as_module().to(fabric.device)
            if cfg.loss.codec_position > 0
            else None
        )
        if cfg.loss.codec_gan > 0:
            frames = dims.window_frames - dims.window_frames % self.codec.window
            critic = builders.build_codec_critic(cfg, dims, frames)
            self._modules[CRITIC] = critic
            self._optimizers[CRITIC] = make_optimizer(critic.parameters(), self.config)

    def modules(self) -> dict[str, nn.Module]:
        return self._modules

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self._optimizers

    def outputs(self) -> dict[str, nn.Module]:
        """The codecs (the codec critic is training machinery, not a run output)."""
        return {k: m for k, m in self._modules.items() if k != CRITIC}

    def bind(self, modules: dict[str, nn.Module], updates: dict[str, OptimizerStep]) -> None:
        self.wrapped = modules
        self.update = updates["codec"]
        if CRITIC in modules:
            loss = self.cfg.loss
            self.adversary = WGANDivCritic(
                modules[CRITIC], updates[CRITIC], loss.penalty_k, loss.penalty_p
            )

    def losses(self, batch: GestureBatch, adversarial: bool = False) -> dict[str, Tensor]:
        """Every (unweighted) reconstruction term and their weighted sum ``loss``.

        With ``adversarial`` (training with ``loss.codec_gan > 0``) the critic is updated on
        the batch first, and its generator term (``motion_adversarial``) joins the loss.
        """
        loss_cfg = self.cfg.loss
        motion = _crop(batch.motion, self.codec.window)
        out = self.wrapped["codec"](motion)
        rec = codec_loss(
            out.recon,
            motion,
            out.commit_loss,
            0.0,
            UPPER_BODY.parts,
            loss_cfg.hand_weight,
            loss_cfg.huber_delta,
        )
        vel = velocity_loss(out.recon, motion, loss_cfg.huber_delta)
        terms = {"motion_recon": rec, "motion_velocity": vel, "motion_commit": out.commit_loss}
        total = (
            loss_cfg.codec_recon * rec
            + loss_cfg.codec_velocity * vel
            + loss_cfg.codec_commitment * out.commit_loss
        )
        if self.space is not None:
            pos = position_losses(
                out.recon, motion, self.space.denormalize, UPPER_BODY, loss_cfg.huber_delta
            )["position"]
            terms["motion_position"] = pos
            total = total + loss_cfg.codec_position * pos
        if adversarial and self.adversary is not None:
            critic = self.adversary.update(motion, out.recon, _UNCONDITIONAL)["critic"]
            adv = self.adversary.generator_loss(out.recon, _UNCONDITIONAL)
            terms.update(motion_adversarial=adv, codec_critic=torch.tensor(critic))
            total = total + loss_cfg.codec_gan * adv
        if "audio_codec" in self.wrapped:
            chunk = self._modules["audio_codec"].chunk
            a = self.wrapped["audio_codec"](audio_crop(batch.audio, self.cfg, chunk))
            a_rec = huber(a.recon, a.target, loss_cfg.huber_delta)
            a_spec = spectral_loss(a.recon, a.target)
            terms.update(audio_recon=a_rec, audio_spectral=a_spec, audio_commit=a.commit_loss)
            total = (
                total
                + loss_cfg.audio_recon * a_rec
                + loss_cfg.audio_spectral * a_spec
                + loss_cfg.audio_commitment * a.commit_loss
            )
        terms["loss"] = total
        return terms

    def train_step(self, batch: GestureBatch, state: LoopState) -> dict[str, float]:
        terms = self.losses(batch, adversarial=True)
        self.update(terms["loss"])
        return {k: float(v.detach()) for k, v in terms.items()}

    def val_step(self, batch: GestureBatch) -> dict[str, Tensor]:
        terms = self.losses(batch)
        # model selection on the motion reconstruction (what the aligner depends on)
        return {"loss": terms["motion_recon"], **{k: v for k, v in terms.items() if k != "loss"}}
