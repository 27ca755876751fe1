"""Stage 3: the AQ-GT-A generator against a WGAN-div critic, with frozen VQ_G, VQ_A and aPN.

Per step: one generator forward; when the GAN term is active, ``critic_steps`` critic updates
on (real, detached fake) with the WGAN-div penalty, then the generator loss (regression,
velocity, acceleration, position-space terms, KL terms, contrastive speaker loss, onset BCE
and the adversarial term) and its update. The dropout schedule (+``dropout_step`` every
``dropout_every`` epochs up to ``dropout_max``) runs at the start of every epoch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.data.dataset import load_normalizer
from gesturegen.losses import (
    acceleration_loss,
    critic_loss,
    generator_adversarial_loss,
    joint_huber,
    position_losses,
    supervised_contrastive_loss,
    velocity_loss,
    wgan_div_penalty,
)
from gesturegen.models import builders
from gesturegen.models.generator import GeneratorInputs
from gesturegen.skeleton import UPPER_BODY
from gesturegen.training.codec_stage import _summary
from gesturegen.training.common import (
    Denormalizer,
    clip_and_step,
    load_frozen,
    make_optimizer,
    with_safe_mish,
)
from gesturegen.training.data import TrainingData, per_corpus_mean
from gesturegen.training.loop import StageLoop


def dropout_at(cfg: ExperimentConfig, epoch: int) -> float:
    """The paper's schedule: start value + ``dropout_step`` every ``dropout_every`` epochs."""
    t = cfg.train
    steps = epoch // t.dropout_every if t.dropout_every > 0 else 0
    return min(t.dropout_max, cfg.generator.dropout + t.dropout_step * steps)


def generator_losses(out, batch, denorm, cfg: ExperimentConfig) -> dict[str, torch.Tensor]:
    """Every non-adversarial generator term (unweighted) and their weighted sum ``total``."""
    lw = cfg.loss
    target = batch.motion
    terms = {
        "regression": joint_huber(
            out.motion, target, UPPER_BODY.parts, lw.hand_weight, lw.huber_delta
        ),
        "velocity": velocity_loss(out.motion, target, lw.huber_delta),
        "acceleration": acceleration_loss(out.motion, target, lw.huber_delta),
        **position_losses(out.motion, target, denorm, UPPER_BODY, lw.huber_delta),
        "label_kl": out.label_kl,
        "speaker_kl": out.speaker_kl,
        "onset": F.binary_cross_entropy_with_logits(out.onset_logits, batch.onsets),
        "speaker_contrastive": supervised_contrastive_loss(
            out.speaker_embedding, batch.speaker, lw.contrastive_temperature
        ),
    }
    weights = {
        "regression": lw.regression,
        "velocity": lw.velocity,
        "acceleration": lw.acceleration,
        "position": lw.position,
        "bone_length": lw.bone_length,
        "lr_distance": lw.lr_distance,
        "hand_distance": lw.hand_distance,
        "label_kl": lw.label_kl,
        "speaker_kl": lw.speaker_kl,
        "onset": lw.onset,
        "speaker_contrastive": lw.speaker_contrastive,
    }
    terms["total"] = sum(weights[k] * terms[k] for k in weights)
    return terms


def run_generator_stage(
    fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig, resume: bool
) -> dict:
    dims = data.dims()
    st, lw, tc = cfg.train.generator, cfg.loss, cfg.train
    data.reset_consumed()
    codec, audio_codec, predictor = load_frozen(run, cfg, dims, "generator")
    generator = builders.build_generator(cfg, dims, codec, predictor, audio_codec)
    critic = builders.build_critic(cfg, dims)
    with_safe_mish(critic)  # finite double backward (WGAN-div penalty) for large activations
    opt_g = make_optimizer(generator.trainable_parameters(), st)
    opt_d = make_optimizer(critic.parameters(), st)
    gen_w = fabric.setup_module(generator)
    critic_w = fabric.setup_module(critic)
    opt_g, opt_d = fabric.setup_optimizers(opt_g, opt_d)
    norm = load_normalizer(data.root)
    denorm = Denormalizer(norm.mean, norm.std).to(fabric.device)
    loop = StageLoop(
        fabric,
        run,
        "generator",
        st,
        {"generator": generator, "critic": critic},
        {"generator": opt_g, "critic": opt_d},
    )
    if resume:
        loop.try_resume()
    m = cfg.data.seed_frames
    step = GeneratorStep(fabric, generator, gen_w, critic, critic_w, opt_g, opt_d, denorm, cfg)

    def train_step(batch, state):
        gan_on = (
            lw.gan > 0
            and state.epoch >= tc.gan_warmup_epochs
            and state.step % max(1, tc.gan_every) == 0
        )
        return step(batch, gan_on)

    val_loaders = data.val_batches(st)

    def validate():
        def fn(batch):
            out = gen_w(GeneratorInputs.from_batch(batch, m))
            terms = generator_losses(out, batch, denorm, cfg)
            gen_only = slice(m, None)
            rec_gen = joint_huber(
                out.motion[:, gen_only],
                batch.motion[:, gen_only],
                UPPER_BODY.parts,
                lw.hand_weight,
                lw.huber_delta,
            )
            return {
                "loss": terms["regression"],
                "regression_generated": rec_gen,
                "position": terms["position"],
                "total": terms["total"],
            }

        return per_corpus_mean(fn, val_loaders, st.val_batches, fabric.device)

    def on_epoch_start(epoch: int) -> None:
        generator.set_dropout(dropout_at(cfg, epoch))

    loop.fit(
        lambda e, s: data.train_loader(st, e, s),
        data.steps_per_epoch(st),
        train_step,
        validate,
        on_epoch_start,
    )
    loop.restore_best()
    loop.write_rank_record(data.consumed)
    if fabric.global_rank == 0:
        run.save_weights("generator", generator)
        run.save_weights("critic", critic)
        run.update_stage("generator", _summary(loop))
    fabric.barrier()
    return _summary(loop)


class GeneratorStep:
    """One optimisation step of the generator stage (also used by ``benchmarks/train_step.py``).

    One generator forward; when ``gan_on``, ``train.critic_steps`` critic updates on (real,
    detached fake) with the WGAN-div penalty, then the adversarial term through the *raw*
    critic module (outside DDP, with the critic's weights excluded from autograd); then the
    generator update.

    Args:
        fabric: the Fabric the modules and optimisers were set up with.
        generator: the raw generator (for ``critic_conditions``).
        gen_w: the generator as returned by ``fabric.setup_module``.
        critic: the raw critic.
        critic_w: the critic as returned by ``fabric.setup_module``.
        opt_g: generator optimiser (set up by Fabric).
        opt_d: critic optimiser (set up by Fabric).
        denorm: :class:`Denormalizer` for the position-space terms.
        cfg: experiment config (loss weights, seed frames, grad clip, critic steps).
    """

    def __init__(
        self,
        fabric,
        generator,
        gen_w,
        critic,
        critic_w,
        opt_g,
        opt_d,
        denorm: Denormalizer,
        cfg: ExperimentConfig,
    ) -> None:
        self.fabric, self.generator, self.gen_w = fabric, generator, gen_w
        self.critic, self.critic_w = critic, critic_w
        self.opt_g, self.opt_d = opt_g, opt_d
        self.denorm, self.cfg = denorm, cfg
        self.critic_skipped = 0  # critic updates skipped for a non-finite gradient
        self.generator_skipped = 0

    def critic_step(self, real: torch.Tensor, fake: torch.Tensor, cond) -> float:
        """One WGAN-div critic update on ``(B, T, J, 3)`` real and (detached) fake motion."""
        lw, st = self.cfg.loss, self.cfg.train.generator
        real = real.detach().requires_grad_(True)
        fake = fake.detach().requires_grad_(True)
        both = torch.cat([real, fake])
        rep = lambda x: None if x is None else torch.cat([x, x])  # noqa: E731
        scores = self.critic_w(both, rep(cond.audio), rep(cond.text), rep(cond.labels))
        real_s, fake_s = scores.chunk(2)
        loss = critic_loss(real_s, fake_s) + wgan_div_penalty(
            real_s, real, fake_s, fake, lw.penalty_k, lw.penalty_p
        )
        self.opt_d.zero_grad(set_to_none=True)
        self.fabric.backward(loss)
        self.critic_skipped += not clip_and_step(
            self.fabric, self.opt_d, [self.critic_w], st.grad_clip
        )
        return float(loss.detach())

    def __call__(self, batch, gan_on: bool) -> dict[str, float]:
        """Train on one :class:`GestureBatch`; returns the (unweighted) terms as floats."""
        cfg, lw = self.cfg, self.cfg.loss
        batch = batch.to(self.fabric.device)
        inputs = GeneratorInputs.from_batch(batch, cfg.data.seed_frames)
        out = self.gen_w(inputs)
        terms = generator_losses(out, batch, self.denorm, cfg)
        loss = terms["total"]
        metrics = {k: float(v.detach()) for k, v in terms.items()}
        if gan_on:
            cond = self.generator.critic_conditions(inputs, out)
            for _ in range(max(1, cfg.train.critic_steps)):
                metrics["critic"] = self.critic_step(batch.motion, out.motion, cond)
            self.critic.requires_grad_(False)  # no critic weight grads from the generator term
            try:
                fake_scores = self.critic(out.motion, cond.audio, cond.text, cond.labels)
            finally:
                self.critic.requires_grad_(True)
            adv = generator_adversarial_loss(fake_scores)
            loss = loss + lw.gan * adv
            metrics["adversarial"] = float(adv.detach())
        self.opt_g.zero_grad(set_to_none=True)
        self.fabric.backward(loss)
        self.generator_skipped += not clip_and_step(
            self.fabric, self.opt_g, [self.gen_w], cfg.train.generator.grad_clip
        )
        metrics["loss"] = float(loss.detach())
        metrics["skipped_critic_updates"] = float(self.critic_skipped)
        metrics["skipped_generator_updates"] = float(self.generator_skipped)
        return metrics
