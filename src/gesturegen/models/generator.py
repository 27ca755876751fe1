"""The AQ-GT-A gesture generator: named conditions -> GRU-Transformer -> temporal aligner.

Shapes: B batch, T frames (any length >= M; 34 = M + N in training), M seed frames, J joints,
F audio feature channels, G label groups.

The block diagram, as :meth:`GestureGenerator.forward` runs it:

1. the :class:`~gesturegen.models.conditioning.ConditionFuser` runs every named condition
   (seed pose, onsets, VQ_A latents, speech features, text, speaker, labels, aPN summary; see
   :mod:`gesturegen.models.conditioning` for the order) and concatenates their per-frame
   features; the ``skip`` conditions also form the skip features;
2. the fused features go through LayerNorm into :class:`GRUTransformer`, the skip features
   join at its output;
3. the :class:`TemporalAligner` predicts per-frame codec latents and decodes them through the
   frozen codec decoder (conditioned on the speaker code); with ``generator.finger_head`` the
   :class:`~gesturegen.models.finger_head.FingerHead` then sets the distal finger bones in
   each hand's own frame (from its shape library for a requested hand shape), after the
   :class:`~gesturegen.models.arm_head.ArmHead` (``generator.arm_head``,
   ``generator.hold_still``) turned each arm for the requested stroke and held it still over
   a requested hold;
4. :class:`SpeakerDecision` embeds the generated motion for the contrastive speaker loss.

The frozen modules (the motion codec here; the audio codec and the aPN inside their
conditions) are frozen by their owners' constructors (``freeze()``: eval mode for good, no
gradients, no EMA) and registered as submodules, so ``.to(device)`` moves them and their weights
are part of ``state_dict``. Optimise :meth:`GestureGenerator.trainable_parameters`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from gesturegen.models.aligner import TemporalAligner
from gesturegen.models.arm_head import ArmHead
from gesturegen.models.backbone import GRUTransformer
from gesturegen.models.conditioning import (
    LABELS,
    ONSETS,
    SEED,
    SPEAKER,
    TEXT,
    ConditionFuser,
    GeneratorInputs,
)
from gesturegen.models.finger_head import FingerHead
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.models.onset_encoder import fold_audio_features
from gesturegen.models.speaker import SpeakerDecision
from gesturegen.modules import lanes

__all__ = ["CriticConditions", "GeneratorInputs", "GeneratorOutput", "GestureGenerator"]

REQUIRED_CONDITIONS = (SEED, ONSETS, TEXT, SPEAKER)
"""Conditions every generator has (the outputs, the aligner and the critic read them)."""


@dataclass
class GeneratorOutput:
    """Result of :meth:`GestureGenerator.forward`.

    Attributes:
        motion: ``(B, T, J, 3)`` generated motion, all T frames including the seed rows.
        label_kl: scalar KL of the label embeddings over annotated entries (0 without labels).
        speaker_kl: scalar KL of the speaker code.
        onset_logits: ``(B, T * audio_frames_per_frame)`` onset logits (train against
            ``GestureBatch.onsets`` with BCE).
        speaker_embedding: ``(B, Dproj)`` speaker-decision embedding of ``motion``.
        latents: ``(B, T, L)`` predicted continuous codec latents per frame.
        windows: ``(B, T, w, J, 3)`` decoded codec window per frame.
        features: ``(B, T, H)`` backbone output.
        text_features: ``(B, T, Dt)`` per-frame text encoding (the critic's text condition).
        labels: ``(B, G, T)`` labels the label condition actually saw (after the training-time
            drop), or None without a label condition.
    """

    motion: Tensor
    label_kl: Tensor
    speaker_kl: Tensor
    onset_logits: Tensor
    speaker_embedding: Tensor
    latents: Tensor
    windows: Tensor
    features: Tensor
    text_features: Tensor
    labels: Tensor | None = None


@dataclass
class CriticConditions:
    """Frame-aligned conditions for ``MotionCritic`` (what the trainer passes to it).

    Attributes:
        audio: ``(B, T, audio_frames_per_frame * F)`` folded audio features
            (``fold_audio_features``).
        text: ``(B, T, Dt)`` the generator's per-frame text features, detached.
        labels: ``(B, G, T)`` labels, or None when the generator has no label condition.
    """

    audio: Tensor
    text: Tensor
    labels: Tensor | None


class GestureGenerator(nn.Module):
    """The AQ-GT-A generator (see the module docstring for the block diagram).

    Args:
        conditions: the named conditions, in fusion order; must hold ``seed``, ``onsets``,
            ``text`` and ``speaker``.
        backbone: GRU-Transformer; ``in_dim`` must equal ``conditions.fused_dim`` and
            ``skip_dim`` ``conditions.skip_dim``.
        aligner: temporal aligner (its latent layout must match the codec's).
        codec: frozen motion codec (VQ_G); its decoder is used by the aligner.
        speaker_decision: embedding of generated motion for the contrastive loss.
        finger_head: the distal finger bones in the hands' own frames (None: the codec's).
        arm_head: each arm turned and held as requested, before the finger head (None: the
            codec's arms).

    Attributes:
        audio_frames_per_frame: audio feature frames per motion frame (of the onset condition).
    """

    def __init__(
        self,
        conditions: ConditionFuser,
        backbone: GRUTransformer,
        aligner: TemporalAligner,
        codec: MotionCodec,
        speaker_decision: SpeakerDecision,
        finger_head: FingerHead | None = None,
        arm_head: ArmHead | None = None,
    ) -> None:
        super().__init__()
        missing = [k for k in REQUIRED_CONDITIONS if k not in conditions]
        if missing:
            raise ValueError(f"the generator needs the conditions {missing}")
        if backbone.in_dim != conditions.fused_dim or backbone.skip_dim != conditions.skip_dim:
            raise ValueError(
                f"backbone expects in_dim={backbone.in_dim}, skip_dim={backbone.skip_dim}; "
                f"the conditions give {conditions.fused_dim} and {conditions.skip_dim}"
            )
        if aligner.latent_dim != codec.latent_dim:
            raise ValueError(f"aligner latent {aligner.latent_dim} != codec {codec.latent_dim}")
        # the codec first, so that its parameters are named "codec." (the aPN condition shares it)
        self.codec = codec.freeze()
        self.conditions = conditions
        self.fusion_norm = nn.LayerNorm(conditions.fused_dim)
        self.backbone = backbone
        self.aligner = aligner
        self.speaker_decision = speaker_decision
        self.finger_head = finger_head
        self.arm_head = arm_head
        # the aligner reads the label embedding beside the features when its input is wider
        self.label_skip = LABELS in conditions and aligner.in_dim > backbone.out_dim
        self.audio_frames_per_frame: int = conditions[ONSETS].audio_frames_per_frame

    def forward(self, inputs: GeneratorInputs) -> GeneratorOutput:
        """Generate motion for a window or inference chunk.

        Args:
            inputs: :class:`GeneratorInputs` (any T >= M; with the aPN condition the seed
                length M must be a multiple of the codec window).

        Returns:
            :class:`GeneratorOutput`.

        Raises:
            ValueError: inconsistent input shapes or a missing required input.
        """
        self._check(inputs)
        c = self.conditions(inputs)
        features = self.backbone(self.fusion_norm(c.fused), c.skip)
        speaker = c.outputs[SPEAKER]
        labels = c.outputs.get(LABELS)
        label_features = None if labels is None else labels.embedding
        aligner_in, with_labels = self._aligner_and_head_inputs(features, label_features)
        aligned = self.aligner(aligner_in, self.codec.decode_latents, speaker.code)
        seen = None if labels is None else labels.labels
        motion = self._heads(aligned.motion, with_labels, seen)
        return GeneratorOutput(
            motion=motion,
            label_kl=c.kl[LABELS] if LABELS in c.kl else speaker.kl.new_zeros(()),
            speaker_kl=c.kl[SPEAKER],
            onset_logits=c.outputs[ONSETS].logits,
            speaker_embedding=self.speaker_decision(motion),
            latents=aligned.latents,
            windows=aligned.windows,
            features=features,
            text_features=c.outputs[TEXT],
            labels=None if labels is None else labels.labels,
        )

    def infer(self, inputs: GeneratorInputs) -> Tensor:
        """The eval-mode fast path: ``forward(inputs).motion``, up to float rounding (<= 1e-4).

        Runs under ``torch.inference_mode`` and skips what only training reads (KL terms,
        onset logits, the speaker-decision embedding); the label encoder looks its groups up
        in tables built once per set of weights, the GRUs advance both directions in one
        step, and the transformer, backbone and aligner linears run through oneDNN with
        weights reordered once (``docs/performance.md`` has the figures). Everything is
        rebuilt when a weight changes; nothing enters the ``state_dict``. The latent noise at ``temperature > 0`` is
        drawn from ``inputs.noise`` exactly as :meth:`forward` draws it. Training is
        unaffected: it calls :meth:`forward`.

        Args:
            inputs: :class:`GeneratorInputs`, as for :meth:`forward`.

        Returns:
            ``(B, T, J, 3)`` generated motion, all T frames including the seed rows (no
            autograd history).

        Raises:
            RuntimeError: the generator is in training mode.
            ValueError: inconsistent input shapes or a missing required input.
        """
        if self.training:
            raise RuntimeError("GestureGenerator.infer is the eval-mode path; call .eval()")
        with torch.inference_mode(), lanes.allowed(self.backbone.out_dim >= lanes.MIN_WIDTH):
            self._check(inputs)
            c = self.conditions.infer(inputs)
            features = self.backbone.infer(self.fusion_norm(c.fused), c.skip)
            speaker = c.outputs[SPEAKER].code
            label_features = c.outputs.get(LABELS)
            aligner_in, with_labels = self._aligner_and_head_inputs(features, label_features)
            motion = self.aligner.infer(aligner_in, self.codec.decode_latents, speaker)
            seen = None if label_features is None else inputs.labels
            motion = self._heads(motion, with_labels, seen)
        return motion.clone()  # a normal tensor: callers may edit it in place

    def _heads(self, motion: Tensor, features: Tensor, labels: Tensor | None) -> Tensor:
        """The decoded ``motion (B, T, J, 3)`` through the arm head, then the finger head
        (each where the generator has it), both reading ``features (B, T, H [+ Dl])`` and the
        ``labels (B, G, T)`` the label encoder saw (None without labels)."""
        if self.arm_head is not None:
            motion = self.arm_head(motion, features, labels)
        if self.finger_head is not None:
            motion = self.finger_head(motion, features, labels)
        return motion

    def _aligner_and_head_inputs(
        self, features: Tensor, label_features: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """The aligner's and the finger head's inputs: ``(B, T, H [+ Dl])`` each, the backbone
        features with the label embedding beside them where ``label_skip`` / the head read it
        (the concatenation is built once, and only when one of them reads it)."""
        needed = self.label_skip or self.finger_head is not None or self.arm_head is not None
        with_labels = _head_features(features, label_features) if needed else features
        return (with_labels if self.label_skip else features), with_labels

    def critic_conditions(
        self, inputs: GeneratorInputs, output: GeneratorOutput | None = None
    ) -> CriticConditions:
        """Conditions for the critic (no gradients flow into the generator through them).

        Args:
            inputs: the generator inputs of the window.
            output: the generator's output for ``inputs``; when given, its text encoding and
                the labels it saw (after the training-time drop) are reused, so real and
                generated motion are judged under the conditions the generator had.

        Returns:
            :class:`CriticConditions` (``labels`` None without a label condition).
        """
        audio = fold_audio_features(inputs.audio_features, self.audio_frames_per_frame)
        if output is not None:
            text = output.text_features.detach()
        else:
            with torch.no_grad():
                text = self.conditions[TEXT](inputs)
        labels = None
        if LABELS in self.conditions:
            seen = output.labels if output is not None else None
            labels = inputs.labels if seen is None else seen
        return CriticConditions(audio=audio, text=text, labels=labels)

    def pretrained_feature_dims(self) -> dict[str, int]:
        """Pretrained :class:`GeneratorInputs` fields the generator reads -> their widths.

        Keys are ``"text_features"`` and ``"speech_features"`` (each only when used).
        """
        return self.conditions.pretrained_feature_dims()

    def frozen_modules(self) -> dict[str, nn.Module]:
        """The frozen injected modules by qualified name (a shared one under its first name)."""
        out: dict[str, nn.Module] = {}
        for name, module in self.named_modules():
            inside = any(name.startswith(f"{f}.") for f in out)
            if not inside and getattr(module, "frozen", False):
                out[name] = module
        return out

    def trainable_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters that require gradients (excludes the frozen injected modules)."""
        return (p for p in self.parameters() if p.requires_grad)

    def set_dropout(self, p: float) -> None:
        """Set the dropout probability of every dropout in the generator's own sub-networks.

        Updates ``nn.Dropout`` modules, multi-layer GRU inter-layer dropout and attention
        dropout; the frozen injected modules are left alone (they stay in eval mode anyway).
        """
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {p}")
        frozen = {id(m) for f in self.frozen_modules().values() for m in f.modules()}
        for module in self.modules():
            if id(module) in frozen:
                continue
            if isinstance(module, nn.Dropout):
                module.p = p
            elif isinstance(module, nn.GRU) and module.num_layers > 1:
                module.dropout = p
            elif isinstance(module, nn.MultiheadAttention):
                module.dropout = p

    def _check(self, inputs: GeneratorInputs) -> None:
        words = inputs.words
        if words.dim() != 2:
            raise ValueError(f"words must be (B, T), got {tuple(words.shape)}")
        b, t = words.shape
        seed = inputs.seed
        n_joints = self.conditions[SEED].n_joints
        if seed.dim() != 4 or seed.shape[0] != b or seed.shape[2:] != (n_joints, 3):
            raise ValueError(f"seed must be (B={b}, M, {n_joints}, 3), got {tuple(seed.shape)}")
        if not 0 < seed.shape[1] <= t:
            raise ValueError(f"seed has {seed.shape[1]} frames; expected 1..{t}")
        expected = (b, t * self.audio_frames_per_frame)
        audio = inputs.audio_features
        if audio.dim() != 3 or audio.shape[:2] != expected:
            raise ValueError(
                f"audio_features must be {expected + ('F',)}, got {tuple(audio.shape)}"
            )
        if inputs.labels.dim() != 3 or inputs.labels.shape[0] != b or inputs.labels.shape[2] != t:
            raise ValueError(f"labels must be (B={b}, G, T={t}), got {tuple(inputs.labels.shape)}")
        if inputs.speaker.shape != (b,):
            raise ValueError(f"speaker must be (B={b},), got {tuple(inputs.speaker.shape)}")


def _head_features(features: Tensor, labels: Tensor | None) -> Tensor:
    """The finger head's (and, with ``label_skip``, the aligner's) input: ``(B, T, H [+ Dl])``
    backbone features and label embedding."""
    return features if labels is None else torch.cat([features, labels], dim=-1)
