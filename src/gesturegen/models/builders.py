"""Builders: the only place where the experiment config meets model constructors.

:class:`ModelDims` carries the sizes that come from the data (skeleton, prepared dataset
manifest, vocabularies, label schema), so nothing below types a dimension literal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torch import nn

from gesturegen.config import ExperimentConfig
from gesturegen.labels import LabelGroup, load_schema
from gesturegen.models.aligner import TemporalAligner
from gesturegen.models.apn import LabelPredictor
from gesturegen.models.audio_codec import AudioCodec
from gesturegen.models.backbone import GRUTransformer
from gesturegen.models.critic import MotionCritic
from gesturegen.models.generator import (
    GestureGenerator,
    LabelPredictorSummary,
    SeedPoseEncoder,
    fusion_dims,
)
from gesturegen.models.label_encoder import LabelEncoder
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.models.onset_encoder import OnsetEncoder
from gesturegen.models.speaker import SpeakerDecision, SpeakerEncoder
from gesturegen.models.speech_encoder import FrameProjection, SpeechEncoder
from gesturegen.models.text_encoder import TextEncoder
from gesturegen.skeleton import UPPER_BODY


def _schema_groups() -> tuple[LabelGroup, ...]:
    return load_schema().groups


@dataclass(frozen=True)
class ModelDims:
    """Data-derived sizes every builder needs.

    Attributes:
        n_joints: joints J of the skeleton.
        window_frames: T = M + N frames of a training window.
        seed_frames: M seed frames.
        audio_feature_dim: F channels of the frame-aligned audio features.
        audio_frames_per_frame: r audio feature frames per motion frame.
        sample_rate: audio sample rate (Hz).
        fps: motion frame rate.
        vocab_size: word ids (0 pad, 1 unknown, then words).
        n_speakers: speaker ids (0 unknown/default).
        label_groups: label groups in row order of the label array (the schema's).
        text_feature_dim: width of cached pretrained word vectors (0 = none).
        speech_feature_dim: width of cached pretrained speech features (0 = none).
    """

    n_joints: int
    window_frames: int
    seed_frames: int
    audio_feature_dim: int
    audio_frames_per_frame: int
    sample_rate: int
    fps: int
    vocab_size: int
    n_speakers: int
    label_groups: tuple[LabelGroup, ...] = field(default_factory=_schema_groups)
    text_feature_dim: int = 0
    speech_feature_dim: int = 0

    @classmethod
    def from_config(
        cls,
        cfg: ExperimentConfig,
        *,
        audio_feature_dim: int,
        vocab_size: int,
        n_speakers: int,
        text_feature_dim: int = 0,
        speech_feature_dim: int = 0,
        n_joints: int = UPPER_BODY.n_joints,
        label_groups: tuple[LabelGroup, ...] | None = None,
    ) -> ModelDims:
        """Dims from the data section of ``cfg`` plus the sizes a prepared dataset records."""
        return cls(
            n_joints=n_joints,
            window_frames=cfg.data.window_frames,
            seed_frames=cfg.data.seed_frames,
            audio_feature_dim=audio_feature_dim,
            audio_frames_per_frame=cfg.data.audio_frames_per_motion_frame,
            sample_rate=cfg.data.sample_rate,
            fps=cfg.data.fps,
            vocab_size=vocab_size,
            n_speakers=n_speakers,
            label_groups=_schema_groups() if label_groups is None else tuple(label_groups),
            text_feature_dim=text_feature_dim,
            speech_feature_dim=speech_feature_dim,
        )

    @property
    def label_class_counts(self) -> tuple[int, ...]:
        """``C_g + 1`` for every categorical group, in row order."""
        return tuple(g.n_classes + 1 for g in self.label_groups if g.categorical)


def build_codec(cfg: ExperimentConfig, dims: ModelDims) -> MotionCodec:
    """The motion codec VQ_G."""
    return MotionCodec(cfg.codec, dims.n_joints)


def build_audio_codec(cfg: ExperimentConfig, dims: ModelDims) -> AudioCodec:
    """The audio codec VQ_A."""
    return AudioCodec(cfg.audio_codec, dims.sample_rate, dims.fps)


def build_apn(cfg: ExperimentConfig, dims: ModelDims, codec: MotionCodec) -> LabelPredictor:
    """The aPN over the codec ids of the seed frames.

    Raises:
        ValueError: the seed length is not a whole number of codec windows.
    """
    if dims.seed_frames % codec.window:
        raise ValueError(
            f"seed_frames ({dims.seed_frames}) must be a multiple of the codec window "
            f"({codec.window}) for the label predictor"
        )
    return LabelPredictor(
        cfg.apn,
        codec_vocab=codec.codebook_size,
        tokens_per_window=codec.tokens_per_window,
        seed_windows=dims.seed_frames // codec.window,
        seed_frames=dims.seed_frames,
        class_counts=dims.label_class_counts,
    )


def build_generator(
    cfg: ExperimentConfig,
    dims: ModelDims,
    codec: MotionCodec,
    apn: LabelPredictor | None = None,
    audio_codec: AudioCodec | None = None,
) -> GestureGenerator:
    """The AQ-GT-A generator, with the frozen modules injected (and frozen).

    ``apn`` is used iff ``generator.use_apn`` and ``audio_codec`` iff
    ``generator.use_audio_codec``; a module passed for a switched-off path is not referenced.

    Raises:
        ValueError: a switched-on path lacks its frozen module, or inconsistent sizes.
    """
    m = cfg.generator
    p = m.dropout
    if m.use_apn and apn is None:
        raise ValueError("generator.use_apn is on but no label predictor was given")
    if m.use_audio_codec and audio_codec is None:
        raise ValueError("generator.use_audio_codec is on but no audio codec was given")
    if m.use_apn and dims.seed_frames % codec.window:
        raise ValueError(
            f"seed_frames ({dims.seed_frames}) must be a multiple of the codec window "
            f"({codec.window}) for the label predictor path"
        )
    if codec.n_joints != dims.n_joints:
        raise ValueError(f"codec has {codec.n_joints} joints, the data {dims.n_joints}")
    seed_encoder = SeedPoseEncoder(dims.n_joints, m.hidden, m.seed_dim, p)
    onset_encoder = OnsetEncoder(
        dims.audio_feature_dim,
        dims.audio_frames_per_frame,
        m.onset_dim,
        m.onset_channels,
        m.onset_kernel,
        p,
    )
    audio_projection = None
    if m.use_audio_codec:
        audio_projection = FrameProjection(audio_codec.out_dim, m.audio_codec_dim, p)
    speech_encoder = None
    if dims.speech_feature_dim > 0:
        speech_encoder = SpeechEncoder(dims.speech_feature_dim, m.speech_dim, p)
    text_encoder = TextEncoder(dims.vocab_size, m.text_dim, p, dims.text_feature_dim)
    speaker_encoder = SpeakerEncoder(dims.n_speakers, m.speaker_dim, p)
    label_encoder = None
    if m.use_labels:
        label_encoder = LabelEncoder(
            dims.label_groups, m.label_group_dim, m.label_dim, p, m.label_drop_prob
        )
    label_summary = None
    if m.use_apn:
        label_summary = LabelPredictorSummary(apn.prob_dim, m.apn_dim, p)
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
    backbone = GRUTransformer(
        in_dim=fused_dim,
        hidden=m.hidden,
        n_heads=m.heads,
        first_transformer_layers=m.first_transformer_layers,
        transformer_layers=m.transformer_layers,
        first_gru_layers=m.first_gru_layers,
        gru_layers=m.gru_layers,
        ff_dim=m.ff_mult * m.hidden,
        dropout=p,
        skip_dim=skip_dim,
    )
    aligner = TemporalAligner(
        in_dim=m.hidden,
        speaker_dim=m.speaker_dim,
        hidden=m.hidden,
        top_tokens=codec.top_tokens,
        bottom_tokens=codec.bottom_tokens,
        code_dim=codec.code_dim,
        n_joints=dims.n_joints,
        dropout=p,
    )
    speaker_decision = SpeakerDecision(dims.n_joints, m.speaker_channels, m.speaker_proj_dim, p)
    return GestureGenerator(
        seed_encoder=seed_encoder,
        onset_encoder=onset_encoder,
        text_encoder=text_encoder,
        speaker_encoder=speaker_encoder,
        backbone=backbone,
        aligner=aligner,
        speaker_decision=speaker_decision,
        codec=codec,
        label_encoder=label_encoder,
        apn=apn if m.use_apn else None,
        label_summary=label_summary,
        audio_codec=audio_codec if m.use_audio_codec else None,
        audio_projection=audio_projection,
        speech_encoder=speech_encoder,
    )


def build_critic(cfg: ExperimentConfig, dims: ModelDims) -> MotionCritic:
    """The WGAN-div critic for the generator stage.

    Conditions (see ``GestureGenerator.critic_conditions``): audio = folded audio features
    ``(B, T, r * F)``; text = the generator's per-frame text features ``(B, T,
    generator.text_dim)``, detached; labels = the ``(B, G, T)`` rows the generator saw, only when
    ``generator.use_labels`` (else the critic has no label input). Windows are
    ``dims.window_frames`` long.
    """
    return MotionCritic(
        cfg.critic,
        n_joints=dims.n_joints,
        window_frames=dims.window_frames,
        audio_dim=dims.audio_feature_dim * dims.audio_frames_per_frame,
        text_dim=cfg.generator.text_dim,
        label_dim=len(dims.label_groups) if cfg.generator.use_labels else 0,
    )


def count_parameters(module: nn.Module) -> dict[str, int]:
    """Parameter counts per direct sub-network, plus ``total`` and ``trainable``.

    Args:
        module: any module (for the generator: one entry per encoder, backbone, aligner, ...).

    Returns:
        ``{child_name: n_params, ..., "total": n, "trainable": n_requires_grad}``.
    """
    counts = {
        name: sum(p.numel() for p in child.parameters()) for name, child in module.named_children()
    }
    direct = sum(p.numel() for p in module.parameters(recurse=False))
    if direct:
        counts["(own)"] = direct
    counts["total"] = sum(p.numel() for p in module.parameters())
    counts["trainable"] = sum(p.numel() for p in module.parameters() if p.requires_grad)
    return counts
