"""The generator's conditions: one module per input stream, fused by :class:`ConditionFuser`.

Every condition reads what it needs from :class:`GeneratorInputs` and returns per-frame
features ``(B, T, out_dim)``, either as a tensor or, when it carries more (a KL term, logits,
the speaker code), as a :class:`ConditionOutput`. Its ``skip`` role says whether its features
also join the backbone's output (the backbone's ``skip`` input). The builder fills a
:class:`ConditionFuser` in the paper's order, and the fuser concatenates in that order:

1. ``seed``: :class:`SeedPoseCondition`, the seed frames with a constraint bit;
2. ``onsets``: :class:`OnsetCondition`, ``audio_features`` (also gives the onset logits);
3. ``audio_codec``: :class:`AudioCodecCondition`, ``audio`` through the frozen VQ_A;
4. ``speech``: :class:`SpeechCondition`, pretrained ``speech_features``;
5. ``text``: :class:`TextCondition`, ``words`` (+ pretrained ``text_features``);
6. ``speaker``: :class:`SpeakerCondition`, the speaker code ``z`` repeated (and its KL);
7. ``labels``: :class:`LabelCondition`, ``labels`` (KL, training-time label drop);
8. ``apn``: :class:`APNCondition`, the seed through the frozen VQ_G and aPN, summarised.

Conditions 2-5 are the ``skip`` conditions, as in the reference (audio and text re-injected at
the backbone output). An ablation leaves a key out (``generator.use_labels=false``: no ``labels``;
``generator.use_apn=false``: no ``apn``; ``generator.use_audio_codec=false``: no
``audio_codec``; no pretrained speech features in the data: no ``speech``). The frozen modules a
condition reads through (VQ_A; VQ_G and the aPN) are that condition's own submodules, frozen by
its constructor.

Shapes: B batch, T frames, M seed frames, J joints, F audio feature channels, G label groups.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import Tensor, nn

from gesturegen.models.apn import LabelPredictor
from gesturegen.models.apn_summary import LabelPredictorSummary
from gesturegen.models.audio_codec import AudioCodec
from gesturegen.models.label_encoder import LabelEncoder
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.models.onset_encoder import OnsetEncoder
from gesturegen.models.seed_encoder import SeedPoseEncoder
from gesturegen.models.speaker import SpeakerEncoder
from gesturegen.models.speech_encoder import FrameProjection, SpeechEncoder
from gesturegen.models.text_encoder import TextEncoder
from gesturegen.modules.lanes import run_pair
from gesturegen.modules.weight_cache import WeightCache


class BatchFields(Protocol):
    """What :meth:`GeneratorInputs.from_batch` reads of a training batch: the fields of
    ``data.batch.GestureBatch`` (models never import the data pipeline, so it is named here
    by shape only)."""

    motion: Tensor  # (B, T, J, 3)
    audio_features: Tensor  # (B, A*T, F)
    words: Tensor  # (B, T)
    labels: Tensor  # (B, G, T)
    speaker: Tensor  # (B,)
    audio: Tensor  # (B, S)
    text_features: Tensor | None  # (B, T, Dt)
    speech_features: Tensor | None  # (B, T, Ds)


SEED = "seed"
ONSETS = "onsets"
AUDIO_CODEC = "audio_codec"
SPEECH = "speech"
TEXT = "text"
SPEAKER = "speaker"
LABELS = "labels"
APN = "apn"


@dataclass
class GeneratorInputs:
    """Conditioning of one generator call (T = ``words.shape[1]``).

    Attributes:
        seed: ``(B, M, J, 3)`` normalised direction vectors of the seed frames.
        audio_features: ``(B, T * audio_frames_per_frame, F)`` frame-aligned audio features.
        words: ``(B, T)`` int64 word id per frame (0 pad/silence, 1 unknown).
        labels: ``(B, G, T)`` float labels (-1 unannotated, 0 none, 1..C; occurrence in [0, 1]).
        speaker: ``(B,)`` int64 speaker ids (0 = unknown/default).
        audio: ``(B, S)`` 16 kHz waveform, or None when no audio codec is used.
        text_features: ``(B, T, Dt)`` pretrained word vectors or None.
        speech_features: ``(B, T, Ds)`` pretrained speech features or None.
        temperature: eval mode only: scale of the noise drawn for the label and speaker
            latents (0: their means, so the output is a deterministic function of the inputs).
        noise: the torch RNG that noise is drawn from (seeded by the caller), or None.
    """

    seed: Tensor
    audio_features: Tensor
    words: Tensor
    labels: Tensor
    speaker: Tensor
    audio: Tensor | None = None
    text_features: Tensor | None = None
    speech_features: Tensor | None = None
    temperature: float = 0.0
    noise: torch.Generator | None = None

    @property
    def n_frames(self) -> int:
        """T, the frames of the call (seed rows included)."""
        return self.words.shape[1]

    @classmethod
    def from_batch(cls, batch: BatchFields, seed_frames: int) -> GeneratorInputs:
        """Inputs of a training batch: the first ``seed_frames`` motion frames are the seed."""
        return cls(
            seed=batch.motion[:, :seed_frames],
            audio_features=batch.audio_features,
            words=batch.words,
            labels=batch.labels,
            speaker=batch.speaker,
            audio=batch.audio,
            text_features=batch.text_features,
            speech_features=batch.speech_features,
        )


@dataclass(kw_only=True)
class ConditionOutput:
    """A condition's per-frame features with what else it hands on.

    Attributes:
        embedding: ``(B, T, out_dim)`` features that enter the fusion.
        kl: scalar KL term of a Gaussian code, or None.
    """

    embedding: Tensor
    kl: Tensor | None = None


@dataclass(kw_only=True)
class OnsetConditionOutput(ConditionOutput):
    """Onset features and ``logits (B, T * audio_frames_per_frame)`` (the onset BCE target)."""

    logits: Tensor


@dataclass(kw_only=True)
class SpeakerConditionOutput(ConditionOutput):
    """Speaker features (the code repeated over frames) and ``code (B, Dz)`` for the aligner."""

    code: Tensor


@dataclass(kw_only=True)
class LabelConditionOutput(ConditionOutput):
    """Label features and ``labels (B, G, T)``, the labels actually seen (after the drop)."""

    labels: Tensor


class Condition(nn.Module):
    """One input stream of the generator: ``forward(inputs) -> (B, T, out_dim)`` features.

    Args:
        out_dim: feature width.
        skip: whether the features also join the backbone output.

    Attributes:
        second_lane: class attribute; the eval-mode :meth:`infer` of a condition that sets it
            runs beside the others' when :mod:`~gesturegen.modules.lanes` gives a second lane
            (the audio codec: about 40% of the conditions' time in the paper config).
    """

    second_lane = False

    def __init__(self, out_dim: int, skip: bool) -> None:
        super().__init__()
        self.out_dim = out_dim
        self.skip = skip

    def forward(self, inputs: GeneratorInputs) -> Tensor | ConditionOutput:
        """``(B, T, out_dim)`` features of ``inputs`` (or a :class:`ConditionOutput`)."""
        raise NotImplementedError

    def infer(self, inputs: GeneratorInputs) -> Tensor | ConditionOutput:
        """Eval-mode fast path of :meth:`forward` (same features up to float rounding; a
        :class:`ConditionOutput` may leave out what only training reads). Default: forward."""
        return self(inputs)

    def pretrained_feature_dims(self) -> dict[str, int]:
        """Pretrained :class:`GeneratorInputs` fields this condition reads -> their widths."""
        return {}


class SeedPoseCondition(Condition):
    """The seed pose over the window (:class:`SeedPoseEncoder`).

    Args:
        encoder: the seed-pose encoder.
        hidden_joints: joints whose seed vectors are set to 0 (the dataset mean in model space)
            before encoding, in training and inference alike (``generator.seed_fingers =
            false`` hides the 42 finger joints, so the fingers of a new chunk come from its
            labels and speech rather than from a copy of the previous chunk's).
        skip: whether the features also join the backbone output.
    """

    def __init__(
        self,
        encoder: SeedPoseEncoder,
        hidden_joints: Sequence[int] = (),
        skip: bool = False,
    ) -> None:
        super().__init__(encoder.out_dim, skip)
        self.encoder = encoder
        keep = torch.ones(encoder.n_joints, 1)
        keep[list(hidden_joints)] = 0.0
        self.register_buffer("keep", keep, persistent=False)

    @property
    def n_joints(self) -> int:
        """J of the seed pose."""
        return self.encoder.n_joints

    def forward(self, inputs: GeneratorInputs) -> Tensor:
        """``(B, T, out_dim)``: seed rows with the constraint bit, zeros after the seed."""
        return self.encoder(inputs.seed * self.keep, inputs.n_frames)


class OnsetCondition(Condition):
    """Beat features of the audio features, with onset logits (:class:`OnsetEncoder`)."""

    def __init__(self, encoder: OnsetEncoder, skip: bool = True) -> None:
        super().__init__(encoder.out_dim, skip)
        self.encoder = encoder

    @property
    def audio_frames_per_frame(self) -> int:
        """Audio feature frames per motion frame the encoder folds."""
        return self.encoder.audio_frames_per_frame

    def forward(self, inputs: GeneratorInputs) -> OnsetConditionOutput:
        """Onset features ``(B, T, out_dim)`` and logits ``(B, T * audio_frames_per_frame)``."""
        out = self.encoder(inputs.audio_features)
        return OnsetConditionOutput(embedding=out.embedding, logits=out.logits)


class AudioCodecCondition(Condition):
    """VQ_A frame latents of the waveform (frozen :class:`AudioCodec`), projected.

    Args:
        codec: the trained audio codec; frozen here.
        projection: per-frame projection of its ``(B, T, codec.out_dim)`` latents.
        skip: whether the features also join the backbone output.
    """

    second_lane = True
    cache_rows = 1 << 16  # most waveforms whose latents are kept (training windows)

    def __init__(self, codec: AudioCodec, projection: FrameProjection, skip: bool = True) -> None:
        if projection.feature_dim != codec.out_dim:
            raise ValueError(
                f"projection reads {projection.feature_dim} channels, the codec gives "
                f"{codec.out_dim}"
            )
        super().__init__(projection.out_dim, skip)
        self.codec = codec.freeze()
        self.projection = projection
        self._latents: WeightCache[dict[bytes, Tensor]] = WeightCache()

    def forward(self, inputs: GeneratorInputs) -> Tensor:
        """``(B, T, out_dim)`` projected codec latents of ``inputs.audio``.

        Outside inference mode (training, validation) the frozen codec's latents of each row
        come from a cache keyed by the row's samples and ``T`` (:meth:`frame_latents`): the
        training windows are the same every epoch, and the control term reads a batch's
        windows a second time, so the codec runs once per window (it was 40% of a tiny
        generator forward). The cache is dropped when a codec weight changes. The values are
        the codec's up to float rounding: computed in a batch of another size, a near-tie may
        round to another code.
        """
        if inputs.audio is None:
            raise ValueError("the generator uses the audio codec: inputs.audio is required")
        with torch.no_grad():
            if torch.is_inference_mode_enabled():  # inference: the codec's fast path
                latents = self.codec.frame_latents(inputs.audio, inputs.n_frames)
            else:
                latents = self.frame_latents(inputs.audio, inputs.n_frames)
        return self.projection(latents)

    def frame_latents(self, audio: Tensor, n_frames: int) -> Tensor:
        """``(B, n_frames, codec.out_dim)``: :meth:`AudioCodec.frame_latents` of ``audio (B,
        S)``, computed only for the rows not cached yet (at most :attr:`cache_rows` kept)."""
        cache = self._latents.get(self.codec, dict)
        tail = int(n_frames).to_bytes(4, "little")
        rows = audio.detach().to("cpu", torch.float32).contiguous().numpy()
        keys = [hashlib.blake2b(r.tobytes(), digest_size=16).digest() + tail for r in rows]
        found: dict[int, Tensor] = {i: cache[k] for i, k in enumerate(keys) if k in cache}
        missing = [i for i in range(len(keys)) if i not in found]
        if missing:
            pick = torch.tensor(missing, device=audio.device)
            fresh = self.codec.frame_latents(audio.index_select(0, pick), n_frames)
            for i, latents in zip(missing, fresh):
                found[i] = latents
                if len(cache) < self.cache_rows:
                    cache[keys[i]] = latents
        return torch.stack([found[i] for i in range(len(keys))])


class SpeechCondition(Condition):
    """Cached pretrained speech features, projected (:class:`SpeechEncoder`)."""

    def __init__(self, encoder: SpeechEncoder, skip: bool = True) -> None:
        super().__init__(encoder.out_dim, skip)
        self.encoder = encoder

    def pretrained_feature_dims(self) -> dict[str, int]:
        return {"speech_features": self.encoder.feature_dim}

    def forward(self, inputs: GeneratorInputs) -> Tensor:
        """``(B, T, out_dim)`` projected ``inputs.speech_features``."""
        if inputs.speech_features is None:
            raise ValueError("the generator was built with speech features: none given")
        return self.encoder(inputs.speech_features)


class TextCondition(Condition):
    """Per-frame words, plus cached pretrained word vectors if built with them."""

    def __init__(self, encoder: TextEncoder, skip: bool = True) -> None:
        super().__init__(encoder.out_dim, skip)
        self.encoder = encoder

    def pretrained_feature_dims(self) -> dict[str, int]:
        dim = self.encoder.feature_dim
        return {"text_features": dim} if dim > 0 else {}

    def forward(self, inputs: GeneratorInputs) -> Tensor:
        """``(B, T, out_dim)`` text features of ``inputs.words`` (and ``text_features``)."""
        return self.encoder(inputs.words, inputs.text_features)


class SpeakerCondition(Condition):
    """The speaker code ``z`` repeated over frames, with its KL (:class:`SpeakerEncoder`)."""

    def __init__(self, encoder: SpeakerEncoder, skip: bool = False) -> None:
        super().__init__(encoder.out_dim, skip)
        self.encoder = encoder

    def forward(self, inputs: GeneratorInputs) -> SpeakerConditionOutput:
        """Features ``(B, T, Dz)``, the code ``(B, Dz)`` and its KL term."""
        code = self.encoder(inputs.speaker, inputs.temperature, inputs.noise)
        frames = code.z[:, None].expand(-1, inputs.n_frames, -1)
        return SpeakerConditionOutput(embedding=frames, kl=code.kl, code=code.z)


class LabelCondition(Condition):
    """Form-and-meaning labels per frame, with their KL (:class:`LabelEncoder`)."""

    def __init__(self, encoder: LabelEncoder, skip: bool = False) -> None:
        super().__init__(encoder.out_dim, skip)
        self.encoder = encoder

    def forward(self, inputs: GeneratorInputs) -> LabelConditionOutput:
        """Features ``(B, T, out_dim)``, KL over annotated entries and the labels seen."""
        out = self.encoder(inputs.labels, inputs.noise, inputs.temperature)
        return LabelConditionOutput(embedding=out.embedding, kl=out.kl, labels=out.labels)

    def infer(self, inputs: GeneratorInputs) -> Tensor:
        """``(B, T, out_dim)`` features (:meth:`LabelEncoder.infer`: table lookups)."""
        return self.encoder.infer(inputs.labels, inputs.noise, inputs.temperature)


class APNCondition(Condition):
    """The aPN's label probabilities of the seed, summarised and repeated over frames.

    The seed goes through the frozen motion codec (code ids) and the frozen aPN
    (probabilities); :class:`LabelPredictorSummary` is the trained part.

    Args:
        codec: the trained motion codec VQ_G; frozen here.
        predictor: the trained aPN over the codec ids of the seed; frozen here.
        summary: summary of the aPN probabilities.
        skip: whether the features also join the backbone output.
    """

    def __init__(
        self,
        codec: MotionCodec,
        predictor: LabelPredictor,
        summary: LabelPredictorSummary,
        skip: bool = False,
    ) -> None:
        if summary.prob_dim != predictor.prob_dim:
            raise ValueError("summary.prob_dim does not match the label predictor")
        super().__init__(summary.out_dim, skip)
        self.codec = codec.freeze()
        self.predictor = predictor.freeze()
        self.summary = summary

    def forward(self, inputs: GeneratorInputs) -> Tensor:
        """``(B, T, out_dim)`` summary of the aPN probabilities of the seed.

        Raises:
            ValueError: the seed length is not a multiple of the codec window.
        """
        m, window = inputs.seed.shape[1], self.codec.window
        if m % window:
            raise ValueError(f"seed frames M={m} must be a multiple of {window}")
        with torch.no_grad():
            top_ids, bottom_ids = self.codec.encode(inputs.seed)
            probabilities = self.predictor.probabilities(top_ids, bottom_ids)
        return self.summary(probabilities)[:, None].expand(-1, inputs.n_frames, -1)


@dataclass
class FusedConditions:
    """Result of :class:`ConditionFuser`.

    Attributes:
        fused: ``(B, T, fused_dim)`` every condition's features, concatenated in key order.
        skip: ``(B, T, skip_dim)`` the skip conditions' features in key order (None if none).
        outputs: each condition's own output by key (a tensor or a :class:`ConditionOutput`).
        kl: the KL terms by condition key.
    """

    fused: Tensor
    skip: Tensor | None
    outputs: dict[str, Tensor | ConditionOutput]
    kl: dict[str, Tensor]


class ConditionFuser(nn.ModuleDict):
    """Named conditions, run and concatenated in key order.

    Args:
        conditions: key -> :class:`Condition`, in fusion order.
    """

    def __init__(self, conditions: Mapping[str, Condition]) -> None:
        if not conditions:
            raise ValueError("the generator needs at least one condition")
        super().__init__(conditions)

    @property
    def fused_dim(self) -> int:
        """Width of :attr:`FusedConditions.fused`: the sum of every condition's ``out_dim``."""
        return sum(c.out_dim for c in self.values())

    @property
    def skip_dim(self) -> int:
        """Width of :attr:`FusedConditions.skip`: the sum over the ``skip`` conditions."""
        return sum(c.out_dim for c in self.values() if c.skip)

    def pretrained_feature_dims(self) -> dict[str, int]:
        """Pretrained input fields the conditions read -> their widths (empty: none)."""
        return {k: v for c in self.values() for k, v in c.pretrained_feature_dims().items()}

    def forward(self, inputs: GeneratorInputs) -> FusedConditions:
        """Run every condition and concatenate.

        Raises:
            ValueError: a condition gave features of the wrong shape, or its inputs are missing.
        """
        return self._fuse(inputs, fast=False)

    def infer(self, inputs: GeneratorInputs) -> FusedConditions:
        """Eval-mode :meth:`forward`: every condition's :meth:`Condition.infer` (``outputs``
        and ``kl`` hold only what those return).

        Raises:
            ValueError: as :meth:`forward`.
        """
        return self._fuse(inputs, fast=True)

    def _infer_all(self, inputs: GeneratorInputs) -> dict[str, Tensor | ConditionOutput]:
        """Every condition's :meth:`Condition.infer`; the ``second_lane`` ones beside the
        others when :mod:`~gesturegen.modules.lanes` gives a second lane."""
        first = [k for k, c in self.items() if not c.second_lane]
        second = [k for k, c in self.items() if c.second_lane]
        a, b = run_pair(
            lambda: {k: self[k].infer(inputs) for k in first},
            lambda: {k: self[k].infer(inputs) for k in second},
        )
        return a | b

    def _fuse(self, inputs: GeneratorInputs, fast: bool) -> FusedConditions:
        b, t = inputs.words.shape
        outputs: dict[str, Tensor | ConditionOutput] = {}
        fused: list[Tensor] = []
        skip: list[Tensor] = []
        kl: dict[str, Tensor] = {}
        results = self._infer_all(inputs) if fast else {k: c(inputs) for k, c in self.items()}
        for name, condition in self.items():
            out = results[name]
            embedding = out if isinstance(out, Tensor) else out.embedding
            if embedding.shape != (b, t, condition.out_dim):
                raise ValueError(
                    f"condition {name!r} gave {tuple(embedding.shape)}, "
                    f"expected {(b, t, condition.out_dim)}"
                )
            outputs[name] = out
            fused.append(embedding)
            if condition.skip:
                skip.append(embedding)
            if isinstance(out, ConditionOutput) and out.kl is not None:
                kl[name] = out.kl
        return FusedConditions(
            fused=torch.cat(fused, dim=-1),
            skip=torch.cat(skip, dim=-1) if skip else None,
            outputs=outputs,
            kl=kl,
        )
