"""Stage 4: the AQ-GT-A generator against a WGAN-div critic, with frozen VQ_G, VQ_A and aPN.

Per step: one generator forward; when the GAN term is active, ``critic_steps`` critic updates
on (real, detached fake) with the WGAN-div penalty, then the generator loss (regression,
velocity, acceleration, position-space terms, KL terms, contrastive speaker loss, onset BCE
and the adversarial term; with ``loss.control > 0`` the control term of
:mod:`~gesturegen.training.control_term`, which generates the annotated samples once more under
edited label tables) and its update. The dropout schedule (+``dropout_step`` every
``dropout_every`` epochs up to ``dropout_max``) runs at the start of every epoch.

Model selection: the lowest validation regression loss, but with ``loss.gan > 0`` only among
the epochs that end after the generator took adversarial steps (after the warm-up of
``train.gan_warmup_epochs``): a GAN term worsens the regression fit, so selecting over all
epochs would always restore a pre-GAN generator. If training ends inside the warm-up, the best
epoch overall is restored and the loop warns. ``meta.json`` records ``adversarial_steps``
and ``adversarial_steps_at_best`` (generator steps with the adversarial term up to and
including the restored epoch).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig, TrainConfig
from gesturegen.data.batch import GestureBatch
from gesturegen.data.dataset import load_normalizer
from gesturegen.data.motion_space import MotionSpace, MotionSpaceModule
from gesturegen.labels import load_schema
from gesturegen.losses import (
    acceleration_loss,
    hand_shape_loss,
    joint_huber,
    position_losses,
    supervised_contrastive_loss,
    velocity_loss,
)
from gesturegen.metrics.timing import MAX_LAG, lead_frames, speed_lag_profile
from gesturegen.models import builders
from gesturegen.models.critic import MotionCritic
from gesturegen.models.finger_head import distal_joints
from gesturegen.models.generator import GeneratorInputs, GeneratorOutput, GestureGenerator
from gesturegen.models.loaders import load_generator_parts, load_guides
from gesturegen.modules.motion_space import MotionMirror
from gesturegen.skeleton import UPPER_BODY
from gesturegen.training.adversarial import WGANDivCritic
from gesturegen.training.common import OptimizerStep, make_optimizer
from gesturegen.training.control_term import ControlTerm, control_on
from gesturegen.training.data import TrainingData
from gesturegen.training.embedder_stage import annotated_training_windows
from gesturegen.training.form_term import FORM_TERMS, FormTargets
from gesturegen.training.stage import Stage
from gesturegen.training.state import LoopState

if TYPE_CHECKING:
    import lightning as L

log = logging.getLogger(__name__)


DISTAL_JOINTS = distal_joints("left") + distal_joints("right")  # the finger head's bones
ADVERSARIAL_STEPS = "adversarial_steps"  # LoopState.counters key: steps with the GAN term
LEAD_BATCHES = 8  # validation batches per corpus the generator's lead is measured on


@torch.no_grad()
def measure_lead(
    generator: GestureGenerator,
    space: MotionSpaceModule,
    loaders: Iterable[Iterable[GestureBatch]],
    seed_frames: int,
    device: torch.device | str = "cpu",
    batches: int = LEAD_BATCHES,
) -> dict:
    """How many frames ``generator``'s wrists run ahead of the ground truth's on windows
    generated under their own inputs (eval mode; :mod:`gesturegen.metrics.timing`).

    Args:
        generator: the generator (its mode is restored afterwards).
        space: the motion space (model space -> positions).
        loaders: loaders of :class:`GestureBatch` (e.g. one per validation corpus); at most
            ``batches`` batches of each are read.
        seed_frames: M (the given frames, not scored).
        device: where the generator is.

    Returns:
        ``{"lead_frames": d, "speed_lag_profile": {lag: r}}``, or ``{}`` without windows long
        enough for the profile.
    """
    wrists = [UPPER_BODY.index(f"{side}_wrist") for side in ("left", "right")]
    m = seed_frames
    generated, target = [], []
    was_training = generator.training
    generator.eval()
    try:
        for loader in loaders:
            for i, batch in enumerate(loader):
                if i >= batches:
                    break
                batch = batch.to(device)
                out = generator(GeneratorInputs.from_batch(batch, m)).motion
                generated.append(space.decode(out)[:, m:, wrists].cpu().numpy())
                target.append(space.decode(batch.motion)[:, m:, wrists].cpu().numpy())
    finally:
        generator.train(was_training)
    if not generated or generated[0].shape[1] <= 2 * MAX_LAG + 2:
        return {}
    profile = speed_lag_profile(np.concatenate(generated), np.concatenate(target))
    return {"lead_frames": lead_frames(profile), "speed_lag_profile": profile}


def dropout_at(cfg: ExperimentConfig, epoch: int) -> float:
    """The paper's schedule: start value + ``dropout_step`` every ``dropout_every`` epochs."""
    t = cfg.train
    steps = epoch // t.dropout_every if t.dropout_every > 0 else 0
    return min(t.dropout_max, cfg.generator.dropout + t.dropout_step * steps)


def distal_free_target(motion: Tensor, target: Tensor) -> Tensor:
    """``target`` with the finger head's distal bones replaced by ``motion``'s (detached), so
    the body-frame terms leave them to the hand-frame ``hand_shape`` term: a body-frame
    target for them mixes the hand's shape with the palm's orientation, which the codec
    predicts (``models/finger_head.py``)."""
    out = target.clone()
    out[..., DISTAL_JOINTS, :] = motion[..., DISTAL_JOINTS, :].detach()
    return out


def generator_losses(
    out: GeneratorOutput, batch: GestureBatch, space: MotionSpaceModule, cfg: ExperimentConfig
) -> dict[str, Tensor]:
    """Every non-adversarial generator term (unweighted) and their weighted sum ``total``.

    Args:
        out: the generator's output for ``batch``.
        batch: the training batch (targets: motion, onsets, speaker).
        space: the dataset's motion space (the position-space terms denormalise with it).
        cfg: experiment config (loss weights).
    """
    loss_cfg = cfg.loss
    target = shape_target = batch.motion
    if cfg.generator.finger_head:  # the head's bones are judged in the hand frame only
        target = distal_free_target(out.motion, target)
    terms = {
        "regression": joint_huber(
            out.motion, target, UPPER_BODY.parts, loss_cfg.hand_weight, loss_cfg.huber_delta
        ),
        "velocity": velocity_loss(out.motion, target, loss_cfg.huber_delta),
        "acceleration": acceleration_loss(out.motion, target, loss_cfg.huber_delta),
        **position_losses(out.motion, target, space.denormalize, UPPER_BODY, loss_cfg.huber_delta),
        # two more forward-kinematics passes per step: only when the term counts
        "hand_shape": (
            hand_shape_loss(
                out.motion, shape_target, space.denormalize, UPPER_BODY, loss_cfg.huber_delta
            )
            if loss_cfg.hand_shape > 0
            else out.motion.new_zeros(())
        ),
        "label_kl": out.label_kl,
        "speaker_kl": out.speaker_kl,
        "onset": F.binary_cross_entropy_with_logits(out.onset_logits, batch.onsets),
        "speaker_contrastive": supervised_contrastive_loss(
            out.speaker_embedding, batch.speaker, loss_cfg.contrastive_temperature
        ),
    }
    weight_of = {
        "regression": loss_cfg.regression,
        "velocity": loss_cfg.velocity,
        "acceleration": loss_cfg.acceleration,
        "position": loss_cfg.position,
        "bone_length": loss_cfg.bone_length,
        "lr_distance": loss_cfg.lr_distance,
        "hand_distance": loss_cfg.hand_distance,
        "hand_shape": loss_cfg.hand_shape,
        "label_kl": loss_cfg.label_kl,
        "speaker_kl": loss_cfg.speaker_kl,
        "onset": loss_cfg.onset,
        "speaker_contrastive": loss_cfg.speaker_contrastive,
    }
    terms["total"] = sum(weight_of[k] * terms[k] for k in weight_of)
    return terms


@dataclasses.dataclass(frozen=True)
class MirrorRule:
    """How the generator stage mirrors its training samples (:meth:`GeneratorStage.mirrored`).

    Attributes:
        annotated: mirrored share of the samples of annotated clips (``train.mirror_prob``).
        unannotated: the share for the others (``train.mirror_unlabelled_prob``; unset, the
            annotated share).
        keep_speaker: a mirrored sample keeps its speaker id (``train.mirror_speaker: keep``)
            instead of becoming the unknown speaker 0.
    """

    annotated: float
    unannotated: float
    keep_speaker: bool

    @classmethod
    def from_config(cls, train: TrainConfig) -> MirrorRule:
        unlabelled = train.mirror_unlabelled_prob
        return cls(
            annotated=train.mirror_prob,
            unannotated=train.mirror_prob if unlabelled is None else unlabelled,
            keep_speaker=train.mirror_speaker == "keep",
        )


class GeneratorStage(Stage):
    """Stage 4: the generator against the WGAN-div critic, around the frozen earlier stages.

    Per step: one generator forward; when the adversarial term is on (:meth:`adversarial_on`),
    ``train.critic_steps`` critic updates on (real, detached fake), then the generator loss
    (:func:`generator_losses` + ``loss.gan`` * the adversarial term) and its update. Model
    selection on the validation regression loss, among post-warm-up epochs when the GAN term
    is on (:meth:`selectable`). Saves ``generator`` and ``critic``.

    Args:
        fabric: the Fabric of the run.
        cfg: experiment config.
        generator: the generator, built around the frozen codec, audio codec and aPN.
        critic: the critic.
        space: the dataset's motion space (moved to the Fabric device here).
        control: the control term (``loss.control > 0``), or None.
    """

    name = "generator"
    selection_rule = "epochs with adversarial steps, after train.gan_warmup_epochs"

    def __init__(
        self,
        fabric: L.Fabric,
        cfg: ExperimentConfig,
        generator: GestureGenerator,
        critic: MotionCritic,
        space: MotionSpaceModule,
        control: ControlTerm | None = None,
        data: TrainingData | None = None,
    ) -> None:
        super().__init__(fabric)
        self.cfg = cfg
        self.data = data  # the validation windows the lead is measured on (None: not measured)
        self.control = control
        if control is not None:
            for guide in control.guides:
                guide.to(fabric.device)
        self.config = cfg.train.generator
        self.generator, self.critic = generator, critic
        self.space = space.to(fabric.device)
        self.mirror_rule = MirrorRule.from_config(cfg.train)
        self.mirror = MotionMirror(self.space, load_schema().mirror_order).to(fabric.device)
        self._optimizers = {
            "generator": make_optimizer(generator.trainable_parameters(), self.config),
            "critic": make_optimizer(critic.parameters(), self.config),
        }

    @classmethod
    def from_run(
        cls, fabric: L.Fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig
    ) -> GeneratorStage:
        """A fresh generator and critic around the frozen parts trained into ``run``.

        Raises:
            UserError: a frozen part the config asks for has not been trained.
        """
        dims = data.dims()
        codec, audio_codec, apn = load_generator_parts(run, cfg, dims, "the generator stage")
        generator = builders.build_generator(cfg, dims, codec, apn, audio_codec)
        critic = builders.build_critic(cfg, dims)
        normalizer = load_normalizer(data.root)
        weighted = [key for key in FORM_TERMS if getattr(cfg.loss, key) > 0]
        windows = None  # the annotated training windows, read once for whoever fits on them
        if generator.finger_head is not None or (control_on(cfg) and weighted):
            windows = annotated_training_windows(data.root)
        if generator.finger_head is not None:
            generator.finger_head.fit(normalizer.mean, normalizer.std, *windows)
        if generator.arm_head is not None:
            generator.arm_head.fit(normalizer.mean, normalizer.std)
        space = MotionSpace(normalizer).as_module()
        control = None
        if not control_on(cfg):
            for key in weighted:
                log.warning(
                    "loss.%s has no effect without the control term (loss.control > 0)", key
                )
        if control_on(cfg):
            schema = load_schema()
            guides = load_guides(run, cfg, dims.n_joints, schema, "the control term (loss.control)")
            # the form terms, on the same edited generations (training/form_term.py)
            forms = {
                key: FormTargets.fit(
                    normalizer.mean,
                    normalizer.std,
                    *windows,
                    schema,
                    groups=FORM_TERMS[key],
                    fps=cfg.data.fps,
                ).to(fabric.device)
                for key in weighted
            }
            control = ControlTerm(
                guides,
                schema,
                cfg.data.seed_frames,
                cfg.train.control_edit_prob,
                cfg.train.control_scope,
                cfg.data.fps,
                cfg.train.control_noise,
                forms,
                cfg.train.control_rotate_guides,
            )
        return cls(fabric, cfg, generator, critic, space, control, data)

    def modules(self) -> dict[str, nn.Module]:
        return {"generator": self.generator, "critic": self.critic}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self._optimizers

    def bind(self, modules: dict[str, nn.Module], updates: dict[str, OptimizerStep]) -> None:
        self.wrapped = modules["generator"]
        self.update = updates["generator"]
        loss = self.cfg.loss
        self.adversary = WGANDivCritic(
            modules["critic"], updates["critic"], loss.penalty_k, loss.penalty_p
        )

    def on_epoch_start(self, epoch: int) -> None:
        self.generator.set_dropout(dropout_at(self.cfg, epoch))

    def adversarial_on(self, state: LoopState) -> bool:
        """Whether the step after ``state`` trains against the critic.

        On once ``train.gan_warmup_epochs`` epochs of pure regression are done, on every
        ``train.gan_every``-th step, and never with ``loss.gan = 0``.
        """
        schedule = self.cfg.train
        return (
            self.cfg.loss.gan > 0
            and state.epoch >= schedule.gan_warmup_epochs
            and state.step % max(1, schedule.gan_every) == 0
        )

    def mirrored(self, batch: GestureBatch) -> GestureBatch:
        """``batch`` with a share of its samples mirrored left-right.

        The share is ``train.mirror_prob`` for the samples of annotated clips and
        ``train.mirror_unlabelled_prob`` for the others. A mirrored sample gets the mirror
        image of its motion (and so of its seed), its label rows with left and right
        exchanged, and the unknown speaker id 0 (a speaker's mirror image is not that
        speaker), so the unknown speaker learns both handednesses alike; with
        ``train.mirror_speaker: keep`` it keeps its speaker id. Audio, words and onsets stay.
        Validation batches are never mirrored.
        """
        rule = self.mirror_rule
        if rule.annotated <= 0.0 and rule.unannotated <= 0.0:
            return batch
        share = torch.where(
            batch.annotated.to(batch.motion.device),
            torch.tensor(rule.annotated, device=batch.motion.device),
            torch.tensor(rule.unannotated, device=batch.motion.device),
        )  # (B,)
        pick = torch.rand(len(batch), device=batch.motion.device) < share  # (B,)
        if not bool(pick.any()):
            return batch
        motion, labels = self.mirror(batch.motion[pick], batch.labels[pick])
        out = {"motion": batch.motion.clone(), "labels": batch.labels.clone()}
        out["motion"][pick], out["labels"][pick] = motion, labels
        if not rule.keep_speaker:
            out["speaker"] = torch.where(pick, torch.zeros_like(batch.speaker), batch.speaker)
        return dataclasses.replace(batch, **out)

    def train_step(self, batch: GestureBatch, state: LoopState) -> dict[str, float]:
        adversarial = self.adversarial_on(state)
        metrics = self.step(self.mirrored(batch), adversarial, state.step)
        if adversarial:  # counted in the loop state: checkpointed, restored on resume
            state.counters[ADVERSARIAL_STEPS] = state.counters.get(ADVERSARIAL_STEPS, 0) + 1
        return metrics

    def selectable(self, state: LoopState) -> bool:
        """Every epoch with ``loss.gan = 0``; else only once adversarial steps were taken."""
        return self.cfg.loss.gan <= 0 or state.counters.get(ADVERSARIAL_STEPS, 0) > 0

    def summary(self, state: LoopState) -> dict:
        """The loop summary plus the adversarial steps in total and up to the restored epoch."""
        return {
            **state.summary(),
            "adversarial_steps": state.counters.get(ADVERSARIAL_STEPS, 0),
            "adversarial_steps_at_best": state.counters_at_best.get(ADVERSARIAL_STEPS, 0),
            **self.lead(),
        }

    def lead(self) -> dict:
        """:func:`measure_lead` of the (restored) generator on the validation windows; ``{}``
        without them."""
        if self.data is None:
            return {}
        loaders = self.data.val_batches(self.config, "val").values()
        return measure_lead(
            self.generator, self.space, loaders, self.cfg.data.seed_frames, self.fabric.device
        )

    def step(
        self, batch: GestureBatch, adversarial: bool, step: int | None = None
    ) -> dict[str, float]:
        """One generator-stage step on a batch on the device (also timed by the benchmark).

        Args:
            batch: the (mirrored) training batch.
            adversarial: whether the critic trains and the adversarial term counts.
            step: the loop's step (which guide the control term reads, with
                ``train.control_rotate_guides``).

        Returns:
            The unweighted terms, ``critic`` and ``adversarial`` when ``adversarial``, the
            total ``loss`` and the skipped-update counts, as floats.
        """
        inputs = GeneratorInputs.from_batch(batch, self.cfg.data.seed_frames)
        out = self.wrapped(inputs)
        terms = generator_losses(out, batch, self.space, self.cfg)
        loss = terms["total"]
        metrics = {k: float(v.detach()) for k, v in terms.items()}
        if self.control is not None:
            control = self.control.terms(self.wrapped, batch, step)
            loss = loss + self.cfg.loss.control * control["control"]
            for key in self.control.forms:  # each weighted by loss.KEY
                loss = loss + getattr(self.cfg.loss, key) * control[key]
            metrics.update({k: float(v.detach()) for k, v in control.items()})
        if adversarial:
            cond = self.generator.critic_conditions(inputs, out)
            for _ in range(max(1, self.cfg.train.critic_steps)):
                metrics.update(self.adversary.update(batch.motion, out.motion, cond))
            adv = self.adversary.generator_loss(out.motion, cond)
            loss = loss + self.cfg.loss.gan * adv
            metrics["adversarial"] = float(adv.detach())
        self.update(loss)
        metrics["loss"] = float(loss.detach())
        metrics["skipped_critic_updates"] = float(self.adversary.skipped)
        metrics["skipped_generator_updates"] = float(self.update.skipped)
        return metrics

    def val_step(self, batch: GestureBatch) -> dict[str, Tensor]:
        m = self.cfg.data.seed_frames
        loss_cfg = self.cfg.loss
        out = self.wrapped(GeneratorInputs.from_batch(batch, m))
        terms = generator_losses(out, batch, self.space, self.cfg)
        regression_generated = joint_huber(
            out.motion[:, m:],
            batch.motion[:, m:],
            UPPER_BODY.parts,
            loss_cfg.hand_weight,
            loss_cfg.huber_delta,
        )
        return {
            "loss": terms["regression"],
            "regression_generated": regression_generated,
            "position": terms["position"],
            "total": terms["total"],
        }
