"""The AQ-GT-A gesture generator: per-frame encoders -> GRU-Transformer -> temporal aligner.

Shapes: B batch, T frames (any length >= M; 34 = M + N in training), M seed
frames, J joints, r audio frames per motion frame, Ta = T * r, F audio feature channels,
G label groups.

Per-frame features are concatenated in this order (absent ones are skipped):

1. seed pose (``SeedPoseEncoder``): seed frames + constraint bit, zeros after the seed;
2. onset/beat embedding (``OnsetEncoder``);
3. VQ_A frame latents (frozen ``AudioCodec.frame_latents`` + ``FrameProjection``), if used;
4. pretrained speech features (``SpeechEncoder``), if the data carries them;
5. text (``TextEncoder``);
6. speaker code ``z`` (``SpeakerEncoder``), repeated over frames;
7. labels (``LabelEncoder``), if ``generator.use_labels``;
8. aPN summary (frozen codec ids of the seed -> frozen ``LabelPredictor`` probabilities ->
   ``LabelPredictorSummary``), repeated over frames, if ``generator.use_apn``.

The concatenation goes through LayerNorm into :class:`GRUTransformer`; items 2-5 are also
joined at the backbone output (``skip``). The :class:`TemporalAligner` decodes per-frame
codec latents through the frozen codec decoder. :class:`SpeakerDecision` embeds the generated
motion for the contrastive speaker loss.

The frozen modules (codec, label predictor, audio codec) are injected, frozen by the
constructor (``freeze()``: eval mode for good, no gradients, no EMA) and registered as
submodules (so ``.to(device)`` moves them; their weights appear in ``state_dict`` under
``codec.``, ``apn.``, ``audio_codec.``). Optimise :meth:`trainable_parameters`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from gesturegen.models.aligner import TemporalAligner
from gesturegen.models.backbone import GRUTransformer
from gesturegen.models.label_encoder import LabelEncoder
from gesturegen.models.onset_encoder import OnsetEncoder, fold_audio_features
from gesturegen.models.speaker import SpeakerDecision, SpeakerEncoder
from gesturegen.models.speech_encoder import FrameProjection, SpeechEncoder
from gesturegen.models.text_encoder import TextEncoder

if TYPE_CHECKING:
    from gesturegen.data.batch import GestureBatch
    from gesturegen.models.apn import LabelPredictor
    from gesturegen.models.audio_codec import AudioCodec
    from gesturegen.models.motion_codec import MotionCodec

FROZEN_MODULES = ("codec", "apn", "audio_codec")


@dataclass
class GeneratorInputs:
    """Conditioning of one generator call (T = ``words.shape[1]``).

    Attributes:
        seed: ``(B, M, J, 3)`` normalised direction vectors of the seed frames.
        audio_features: ``(B, Ta, F)`` frame-aligned audio features, ``Ta = T * r``.
        words: ``(B, T)`` int64 word id per frame (0 pad/silence, 1 unknown).
        labels: ``(B, G, T)`` float labels (-1 unannotated, 0 none, 1..C; occurrence in [0, 1]).
        speaker: ``(B,)`` int64 speaker ids (0 = unknown/default).
        audio: ``(B, S)`` 16 kHz waveform, or None when no audio codec is used.
        text_features: ``(B, T, Dt)`` pretrained word vectors or None.
        speech_features: ``(B, T, Ds)`` pretrained speech features or None.
    """

    seed: Tensor
    audio_features: Tensor
    words: Tensor
    labels: Tensor
    speaker: Tensor
    audio: Tensor | None = None
    text_features: Tensor | None = None
    speech_features: Tensor | None = None

    @classmethod
    def from_batch(cls, batch: GestureBatch, seed_frames: int) -> GeneratorInputs:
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


@dataclass
class GeneratorOutput:
    """Result of :meth:`GestureGenerator.forward`.

    Attributes:
        motion: ``(B, T, J, 3)`` generated motion, all T frames including the seed rows.
        label_kl: scalar KL of the label embeddings over annotated entries (0 without labels).
        speaker_kl: scalar KL of the speaker code.
        onset_logits: ``(B, Ta)`` onset logits (train against ``GestureBatch.onsets`` with BCE).
        speaker_embedding: ``(B, Dproj)`` speaker-decision embedding of ``motion``.
        latents: ``(B, T, L)`` predicted continuous codec latents per frame.
        windows: ``(B, T, w, J, 3)`` decoded codec window per frame.
        features: ``(B, T, H)`` backbone output.
        text_features: ``(B, T, Dt)`` per-frame text encoding (the critic's text condition).
        labels: ``(B, G, T)`` labels the label encoder actually saw (after the training-time
            drop), or None without a label encoder.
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
        audio: ``(B, T, r * F)`` folded audio features (``fold_audio_features``).
        text: ``(B, T, Dt)`` the generator's per-frame text features, detached.
        labels: ``(B, G, T)`` labels, or None when the generator has no label input.
    """

    audio: Tensor
    text: Tensor
    labels: Tensor | None


class SeedPoseEncoder(nn.Module):
    """Seed frames ``(B, M, J, 3)`` -> ``(B, T, D)``: seed + constraint bit in rows ``< M``.

    Args:
        n_joints: joints J.
        hidden: MLP width.
        out_dim: output width D.
        dropout: dropout before each layer.
    """

    def __init__(self, n_joints: int, hidden: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.n_joints = n_joints
        self.out_dim = out_dim
        self.net = nn.Sequential(
            nn.Dropout(dropout),
            nn.Linear(n_joints * 3 + 1, hidden),
            nn.Mish(),
            nn.Dropout(dropout),
            nn.Linear(hidden, out_dim),
            nn.Mish(),
        )

    def forward(self, seed: Tensor, n_frames: int) -> Tensor:
        """Embed the seed, padded with zero rows (bit 0) to ``n_frames``.

        Args:
            seed: ``(B, M, J, 3)`` with ``M <= n_frames``.
            n_frames: T.

        Returns:
            ``(B, T, D)``.
        """
        b, m = seed.shape[:2]
        rows = torch.zeros(b, n_frames, self.n_joints * 3 + 1, device=seed.device, dtype=seed.dtype)
        rows[:, :m, :-1] = seed.reshape(b, m, -1)
        rows[:, :m, -1] = 1.0
        return self.net(rows)


class LabelPredictorSummary(nn.Module):
    """aPN probabilities over the seed ``(B, M, P)`` -> ``(B, D)`` summary vector.

    A bidirectional GRU over the M seed frames; its two final states go through
    Linear + Mish + LayerNorm.

    Args:
        prob_dim: probability width P of the label predictor.
        out_dim: output width D.
        dropout: input dropout.
    """

    def __init__(self, prob_dim: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.prob_dim = prob_dim
        self.out_dim = out_dim
        self.dropout = nn.Dropout(dropout)
        self.gru = nn.GRU(prob_dim, out_dim, batch_first=True, bidirectional=True)
        self.head = nn.Sequential(nn.Linear(2 * out_dim, out_dim), nn.Mish(), nn.LayerNorm(out_dim))

    def forward(self, probabilities: Tensor) -> Tensor:
        """Summarise probabilities ``(B, M, P)`` into ``(B, D)``."""
        _, h = self.gru(self.dropout(probabilities))  # h: (2, B, D)
        return self.head(torch.cat([h[0], h[1]], dim=-1))


def fusion_dims(
    seed_encoder: SeedPoseEncoder,
    onset_encoder: OnsetEncoder,
    text_encoder: TextEncoder,
    speaker_encoder: SpeakerEncoder,
    label_encoder: LabelEncoder | None = None,
    label_summary: LabelPredictorSummary | None = None,
    audio_projection: FrameProjection | None = None,
    speech_encoder: SpeechEncoder | None = None,
) -> tuple[int, int]:
    """Widths ``(fused_dim, skip_dim)`` of the backbone input and of its skip features."""
    skip = [onset_encoder, audio_projection, speech_encoder, text_encoder]
    skip_dim = sum(e.out_dim for e in skip if e is not None)
    extra = [seed_encoder, speaker_encoder, label_encoder, label_summary]
    return skip_dim + sum(e.out_dim for e in extra if e is not None), skip_dim


class GestureGenerator(nn.Module):
    """The AQ-GT-A generator (see the module docstring for the fusion order).

    Args:
        seed_encoder: seed pose encoder.
        onset_encoder: onset/beat encoder over audio features.
        text_encoder: per-frame word encoder.
        speaker_encoder: speaker embedding with reparameterisation.
        backbone: GRU-Transformer; ``in_dim`` must equal the sum of the fused widths and
            ``skip_dim`` the sum of the widths of items 2-5.
        aligner: temporal aligner (its latent layout must match the codec's).
        speaker_decision: embedding of generated motion for the contrastive loss.
        codec: frozen motion codec (VQ_G); its decoder is used by the aligner.
        label_encoder: label encoder, or None to remove the label input.
        apn: frozen aPN, or None to remove the aPN path.
        label_summary: summary of the aPN probabilities (required iff ``apn``).
        audio_codec: frozen VQ_A, or None.
        audio_projection: projection of the VQ_A frame latents (required iff ``audio_codec``).
        speech_encoder: projection of pretrained speech features, or None.
    """

    def __init__(
        self,
        *,
        seed_encoder: SeedPoseEncoder,
        onset_encoder: OnsetEncoder,
        text_encoder: TextEncoder,
        speaker_encoder: SpeakerEncoder,
        backbone: GRUTransformer,
        aligner: TemporalAligner,
        speaker_decision: SpeakerDecision,
        codec: MotionCodec,
        label_encoder: LabelEncoder | None = None,
        apn: LabelPredictor | None = None,
        label_summary: LabelPredictorSummary | None = None,
        audio_codec: AudioCodec | None = None,
        audio_projection: FrameProjection | None = None,
        speech_encoder: SpeechEncoder | None = None,
    ) -> None:
        super().__init__()
        if (apn is None) != (label_summary is None):
            raise ValueError("apn and label_summary go together")
        if (audio_codec is None) != (audio_projection is None):
            raise ValueError("audio_codec and audio_projection go together")
        self.seed_encoder = seed_encoder
        self.onset_encoder = onset_encoder
        self.audio_projection = audio_projection
        self.speech_encoder = speech_encoder
        self.text_encoder = text_encoder
        self.speaker_encoder = speaker_encoder
        self.label_encoder = label_encoder
        self.label_summary = label_summary
        fused_dim, skip_dim = fusion_dims(
            seed_encoder,
            onset_encoder,
            text_encoder,
            speaker_encoder,
            label_encoder,
            label_summary,
            audio_projection,
            speech_encoder,
        )
        if backbone.in_dim != fused_dim or backbone.skip_dim != skip_dim:
            raise ValueError(
                f"backbone expects in_dim={backbone.in_dim}, skip_dim={backbone.skip_dim}; "
                f"the encoders give {fused_dim} and {skip_dim}"
            )
        if aligner.latent_dim != codec.latent_dim:
            raise ValueError(f"aligner latent {aligner.latent_dim} != codec {codec.latent_dim}")
        if label_summary is not None and label_summary.prob_dim != apn.prob_dim:
            raise ValueError("label_summary.prob_dim does not match the label predictor")
        self.fused_dim = fused_dim
        self.fusion_norm = nn.LayerNorm(fused_dim)
        self.backbone = backbone
        self.aligner = aligner
        self.speaker_decision = speaker_decision
        for frozen in (codec, apn, audio_codec):
            if frozen is not None:
                frozen.freeze()
        self.codec = codec
        self.apn = apn
        self.audio_codec = audio_codec
        self.frames_per_frame = onset_encoder.frames_per_frame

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
        for name, module in self.named_modules():
            if name.split(".")[0] in FROZEN_MODULES:
                continue
            if isinstance(module, nn.Dropout):
                module.p = p
            elif isinstance(module, nn.GRU) and module.num_layers > 1:
                module.dropout = p
            elif isinstance(module, nn.MultiheadAttention):
                module.dropout = p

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
            :class:`CriticConditions` (``labels`` None without a label encoder).
        """
        audio = fold_audio_features(inputs.audio_features, self.frames_per_frame)
        if output is not None:
            text = output.text_features.detach()
        else:
            with torch.no_grad():
                text = self.text_encoder(inputs.words, inputs.text_features)
        labels = None
        if self.label_encoder is not None:
            seen = output.labels if output is not None else None
            labels = inputs.labels if seen is None else seen
        return CriticConditions(audio=audio, text=text, labels=labels)

    def forward(
        self, inputs: GeneratorInputs, label_generator: torch.Generator | None = None
    ) -> GeneratorOutput:
        """Generate motion for a window or inference chunk.

        Args:
            inputs: :class:`GeneratorInputs` (any T >= M; with the aPN the seed length M
                must be a multiple of the codec window).
            label_generator: optional torch RNG for the training-time label drop.

        Returns:
            :class:`GeneratorOutput`.

        Raises:
            ValueError: inconsistent input shapes or a missing required input.
        """
        b, t = self._check(inputs)
        parts: list[Tensor] = [self.seed_encoder(inputs.seed, t)]
        onset = self.onset_encoder(inputs.audio_features)
        skip: list[Tensor] = [onset.embedding]
        if self.audio_codec is not None:
            if inputs.audio is None:
                raise ValueError("the generator uses the audio codec: inputs.audio is required")
            with torch.no_grad():
                audio_latents = self.audio_codec.frame_latents(inputs.audio, t)
            skip.append(self.audio_projection(audio_latents))
        if self.speech_encoder is not None:
            if inputs.speech_features is None:
                raise ValueError("the generator was built with speech features: none given")
            skip.append(self.speech_encoder(inputs.speech_features))
        text = self.text_encoder(inputs.words, inputs.text_features)
        skip.append(text)
        parts.extend(skip)
        speaker = self.speaker_encoder(inputs.speaker)
        parts.append(speaker.z[:, None].expand(b, t, -1))
        label_kl = speaker.kl.new_zeros(())
        used_labels = None
        if self.label_encoder is not None:
            labels = self.label_encoder(inputs.labels, generator=label_generator)
            parts.append(labels.embedding)
            label_kl, used_labels = labels.kl, labels.labels
        if self.apn is not None:
            with torch.no_grad():
                top_ids, bottom_ids = self.codec.encode(inputs.seed)
                probabilities = self.apn.probabilities(top_ids, bottom_ids)
            parts.append(self.label_summary(probabilities)[:, None].expand(b, t, -1))
        fused = self.fusion_norm(torch.cat(parts, dim=-1))
        features = self.backbone(fused, torch.cat(skip, dim=-1))
        aligned = self.aligner(features, self.codec.decode_latents, speaker.z)
        return GeneratorOutput(
            motion=aligned.motion,
            label_kl=label_kl,
            speaker_kl=speaker.kl,
            onset_logits=onset.logits,
            speaker_embedding=self.speaker_decision(aligned.motion),
            latents=aligned.latents,
            windows=aligned.windows,
            features=features,
            text_features=text,
            labels=used_labels,
        )

    def _check(self, inputs: GeneratorInputs) -> tuple[int, int]:
        words = inputs.words
        if words.dim() != 2:
            raise ValueError(f"words must be (B, T), got {tuple(words.shape)}")
        b, t = words.shape
        window = self.codec.window
        seed = inputs.seed
        n_joints = self.seed_encoder.n_joints
        if seed.dim() != 4 or seed.shape[0] != b or seed.shape[2:] != (n_joints, 3):
            raise ValueError(f"seed must be (B={b}, M, {n_joints}, 3), got {tuple(seed.shape)}")
        if not 0 < seed.shape[1] <= t:
            raise ValueError(f"seed has {seed.shape[1]} frames; expected 1..{t}")
        if self.apn is not None and seed.shape[1] % window:
            raise ValueError(f"seed frames M={seed.shape[1]} must be a multiple of {window}")
        expected = (b, t * self.frames_per_frame)
        if inputs.audio_features.dim() != 3 or inputs.audio_features.shape[:2] != expected:
            raise ValueError(
                f"audio_features must be {expected + ('F',)}, got {tuple(inputs.audio_features.shape)}"
            )
        if inputs.labels.dim() != 3 or inputs.labels.shape[0] != b or inputs.labels.shape[2] != t:
            raise ValueError(f"labels must be (B={b}, G, T={t}), got {tuple(inputs.labels.shape)}")
        if inputs.speaker.shape != (b,):
            raise ValueError(f"speaker must be (B={b},), got {tuple(inputs.speaker.shape)}")
        return b, t
