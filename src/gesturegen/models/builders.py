"""Builders: the only place where the experiment config meets model constructors.

:class:`ModelDims` carries the sizes that come from the data (skeleton, prepared dataset
manifest, vocabularies, label schema), so nothing below types a dimension literal.
"""

from __future__ import annotations

from torch import nn

from gesturegen.config import ExperimentConfig
from gesturegen.dims import ModelDims
from gesturegen.labels import LabelSchema
from gesturegen.models.aligner import TemporalAligner
from gesturegen.models.apn import LabelPredictor, categorical_class_counts
from gesturegen.models.apn_summary import LabelPredictorSummary
from gesturegen.models.arm_head import ARM_GROUPS, HOLD_PHASES, ArmHead
from gesturegen.models.audio_codec import AudioCodec
from gesturegen.models.backbone import GRUTransformer
from gesturegen.models.conditioning import (
    APN,
    AUDIO_CODEC,
    LABELS,
    ONSETS,
    SEED,
    SPEAKER,
    SPEECH,
    TEXT,
    APNCondition,
    AudioCodecCondition,
    Condition,
    ConditionFuser,
    LabelCondition,
    OnsetCondition,
    SeedPoseCondition,
    SpeakerCondition,
    SpeechCondition,
    TextCondition,
)
from gesturegen.models.critic import MotionCritic
from gesturegen.models.finger_head import (
    RAMP_APPROACH,
    RAMP_RETRACTION,
    SIDES,
    TURN_GROUPS,
    FingerHead,
    PhaseRows,
)
from gesturegen.models.generator import GestureGenerator
from gesturegen.models.label_encoder import LabelEncoder
from gesturegen.models.label_recognizer import LabelRecognizer
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.models.motion_embedder import MotionEmbedder
from gesturegen.models.onset_encoder import OnsetEncoder
from gesturegen.models.seed_encoder import SeedPoseEncoder
from gesturegen.models.speaker import SpeakerDecision, SpeakerEncoder
from gesturegen.models.speech_encoder import FrameProjection, SpeechEncoder
from gesturegen.models.text_encoder import TextEncoder
from gesturegen.modules.activations import ActivationFactory, StableMish
from gesturegen.skeleton import UPPER_BODY

CRITIC_ACTIVATION_FACTORIES: dict[str, ActivationFactory] = {
    "stable_mish": StableMish,
    "mish": nn.Mish,
}
"""``critic.activation`` (one of ``config.CRITIC_ACTIVATIONS``) -> the activation factory."""


def finger_joints(n_joints: int) -> tuple[int, ...]:
    """The hand joints of the project skeleton (none for another joint count)."""
    if n_joints != UPPER_BODY.n_joints:
        return ()
    parts = UPPER_BODY.parts
    return tuple(j for name in ("left_hand", "right_hand") for j in range(n_joints)[parts[name]])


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
    if codec.n_joints != dims.n_joints:
        raise ValueError(f"codec has {codec.n_joints} joints, the data {dims.n_joints}")
    conditions = build_conditions(cfg, dims, codec, apn, audio_codec)
    m, p = cfg.generator, cfg.generator.dropout
    backbone = GRUTransformer(
        in_dim=conditions.fused_dim,
        hidden=m.hidden,
        n_heads=m.heads,
        first_transformer_layers=m.first_transformer_layers,
        transformer_layers=m.transformer_layers,
        first_gru_layers=m.first_gru_layers,
        gru_layers=m.gru_layers,
        ff_dim=m.ff_mult * m.hidden,
        dropout=p,
        skip_dim=conditions.skip_dim,
    )
    aligner = TemporalAligner(
        in_dim=m.hidden + (m.label_dim if m.use_labels and m.label_skip else 0),
        speaker_dim=m.speaker_dim,
        hidden=m.hidden,
        top_tokens=codec.top_tokens,
        bottom_tokens=codec.bottom_tokens,
        code_dim=codec.code_dim,
        n_joints=dims.n_joints,
        dropout=p,
        direct_residual=m.direct_residual,
    )
    speaker_decision = SpeakerDecision(dims.n_joints, m.speaker_channels, m.speaker_proj_dim, p)
    finger_head = None
    if m.finger_head:
        width = m.hidden + (m.label_dim if m.use_labels else 0)
        by_name = {g.name: g for g in dims.label_groups}
        shapes = [by_name[f"hand_shape_{side}"] for side in SIDES]  # left, right
        rows = (shapes[0].index, shapes[1].index)
        classes = (shapes[0].n_classes, shapes[1].n_classes)
        turn = ()
        if m.hand_turn:
            turn = tuple(
                (by_name[f"{group}_{side}"].index, by_name[f"{group}_{side}"].n_classes)
                for group in TURN_GROUPS
                for side in SIDES
            )
        phases = None
        if m.finger_ramp:
            phase = [by_name[f"phase_{side}"] for side in SIDES]
            ids = {c.name: c.id for c in phase[0].classes}
            phases = PhaseRows(
                rows=(phase[0].index, phase[1].index),
                approach=tuple(ids[n] for n in RAMP_APPROACH if n in ids),
                retraction=tuple(ids[n] for n in RAMP_RETRACTION if n in ids),
            )
        finger_head = FingerHead(
            width,
            m.hidden,
            rows,
            classes,
            palm=m.finger_head_palm,
            turn_groups=turn,
            phases=phases,
            free_palm=m.free_palm_from_codec,
        )
    arm_head = _arm_head(cfg, dims)
    return GestureGenerator(
        conditions, backbone, aligner, codec, speaker_decision, finger_head, arm_head
    )


def _arm_head(cfg: ExperimentConfig, dims: ModelDims) -> ArmHead | None:
    """The arm head the config asks for (``generator.arm_head``, ``generator.hold_still``)."""
    m = cfg.generator
    if not m.arm_head and m.hold_still <= 0:
        return None
    by_name = {g.name: g for g in dims.label_groups}
    phase = [by_name[f"phase_{side}"] for side in SIDES]
    ids = {c.name: c.id for c in phase[0].classes}
    groups = ()
    if m.arm_head:
        groups = tuple(
            (by_name[f"{group}_{side}"].index, by_name[f"{group}_{side}"].n_classes)
            for group in ARM_GROUPS
            for side in SIDES
        )
    return ArmHead(
        m.hidden + m.label_dim,
        m.hidden,
        (phase[0].index, phase[1].index),
        groups,
        hold_ids=tuple(ids[n] for n in HOLD_PHASES if n in ids),
        hold_still=m.hold_still,
    )


def build_fresh_generator(cfg: ExperimentConfig, dims: ModelDims) -> GestureGenerator:
    """A generator whose frozen parts are freshly initialised too: the motion codec, then the
    audio codec and the aPN where the config switches them on (in that order, from the torch
    RNG). For benchmarks and tests that need the architecture, not a trained run."""
    codec = build_codec(cfg, dims)
    audio_codec = build_audio_codec(cfg, dims) if cfg.generator.use_audio_codec else None
    apn = build_apn(cfg, dims, codec) if cfg.generator.use_apn else None
    return build_generator(cfg, dims, codec, apn, audio_codec)


def build_conditions(
    cfg: ExperimentConfig,
    dims: ModelDims,
    codec: MotionCodec,
    apn: LabelPredictor | None = None,
    audio_codec: AudioCodec | None = None,
) -> ConditionFuser:
    """The generator's named conditions, in the paper's fusion order.

    An ablation drops a key: no ``audio_codec`` unless ``generator.use_audio_codec``, no
    ``speech`` without pretrained speech features in the data, no ``labels`` unless
    ``generator.use_labels``, no ``apn`` unless ``generator.use_apn``. ``apn`` and
    ``audio_codec`` are used iff their switch is on; a module passed for a switched-off path is
    not referenced.

    Raises:
        ValueError: a switched-on path lacks its frozen module, or the seed is not a whole
            number of codec windows for the aPN.
    """
    m, p = cfg.generator, cfg.generator.dropout
    if m.use_apn and apn is None:
        raise ValueError("generator.use_apn is on but no label predictor was given")
    if m.use_audio_codec and audio_codec is None:
        raise ValueError("generator.use_audio_codec is on but no audio codec was given")
    if m.use_apn and dims.seed_frames % codec.window:
        raise ValueError(
            f"seed_frames ({dims.seed_frames}) must be a multiple of the codec window "
            f"({codec.window}) for the label predictor path"
        )
    conditions: dict[str, Condition] = {
        SEED: SeedPoseCondition(
            SeedPoseEncoder(dims.n_joints, m.hidden, m.seed_dim, p),
            hidden_joints=() if m.seed_fingers else finger_joints(dims.n_joints),
        ),
        ONSETS: OnsetCondition(
            OnsetEncoder(
                dims.audio_feature_dim,
                dims.audio_frames_per_frame,
                m.onset_dim,
                m.onset_channels,
                m.onset_kernel,
                p,
            )
        ),
    }
    if m.use_audio_codec:
        projection = FrameProjection(audio_codec.out_dim, m.audio_codec_dim, p)
        conditions[AUDIO_CODEC] = AudioCodecCondition(audio_codec, projection)
    if dims.speech_feature_dim > 0:
        conditions[SPEECH] = SpeechCondition(
            SpeechEncoder(dims.speech_feature_dim, m.speech_dim, p)
        )
    conditions[TEXT] = TextCondition(
        TextEncoder(dims.vocab_size, m.text_dim, p, dims.text_feature_dim)
    )
    conditions[SPEAKER] = SpeakerCondition(
        SpeakerEncoder(dims.n_speakers, m.speaker_dim, p, m.speaker_drop_prob)
    )
    if m.use_labels:
        conditions[LABELS] = LabelCondition(
            LabelEncoder(
                dims.label_groups,
                m.label_group_dim,
                m.label_dim,
                p,
                m.label_drop_prob,
                m.label_group_drop_prob,
                m.label_few_groups_prob,
            )
        )
    if m.use_apn:
        summary = LabelPredictorSummary(apn.prob_dim, m.apn_dim, p)
        conditions[APN] = APNCondition(codec, apn, summary)
    return ConditionFuser(conditions)


def build_critic(cfg: ExperimentConfig, dims: ModelDims) -> MotionCritic:
    """The WGAN-div critic for the generator stage.

    Conditions (see ``GestureGenerator.critic_conditions``): audio = folded audio features
    ``(B, T, audio_frames_per_frame * F)``; text = the generator's per-frame text features
    ``(B, T, generator.text_dim)``, detached; labels = the ``(B, G, T)`` rows the generator saw,
    only when ``generator.use_labels`` (else the critic has no label input). Windows are
    ``dims.window_frames`` long. Every activation is ``critic.activation``.
    """
    return MotionCritic(
        cfg.critic,
        n_joints=dims.n_joints,
        window_frames=dims.window_frames,
        audio_dim=dims.audio_feature_dim * dims.audio_frames_per_frame,
        text_dim=cfg.generator.text_dim,
        label_dim=len(dims.label_groups) if cfg.generator.use_labels else 0,
        activation=CRITIC_ACTIVATION_FACTORIES[cfg.critic.activation],
    )


def build_codec_critic(cfg: ExperimentConfig, dims: ModelDims, window_frames: int) -> MotionCritic:
    """The unconditional WGAN-div critic of the codec stage (``loss.codec_gan > 0``).

    It scores the codec's ``window_frames``-frame training crops (real motion against the
    reconstruction) with the generator critic's layer sizes (``critic.*``) and no audio,
    text or label input.
    """
    return MotionCritic(
        cfg.critic,
        n_joints=dims.n_joints,
        window_frames=window_frames,
        audio_dim=0,
        text_dim=0,
        label_dim=0,
        activation=CRITIC_ACTIVATION_FACTORIES[cfg.critic.activation],
    )


def count_parameters(module: nn.Module) -> dict[str, int]:
    """Parameter counts per sub-network, plus ``total`` and ``trainable``.

    One entry per direct child; a child that is an ``nn.ModuleDict`` (the generator's
    conditions) gets one entry per key instead (``conditions.text``, ...). A parameter shared by
    two children is counted once, under the first, so the entries add up to ``total``.

    Args:
        module: any module (for the generator: one entry per condition, backbone, aligner, ...).

    Returns:
        ``{name: n_params, ..., "total": n, "trainable": n_requires_grad}``.
    """
    parts: list[tuple[str, nn.Module]] = []
    for name, child in module.named_children():
        if isinstance(child, nn.ModuleDict):
            parts += [(f"{name}.{key}", sub) for key, sub in child.items()]
        else:
            parts.append((name, child))
    seen: set[int] = set()
    counts: dict[str, int] = {}
    for name, part in parts:
        fresh = [p for p in part.parameters() if id(p) not in seen]
        seen.update(id(p) for p in fresh)
        counts[name] = sum(p.numel() for p in fresh)
    direct = sum(p.numel() for p in module.parameters(recurse=False))
    if direct:
        counts["(own)"] = direct
    counts["total"] = sum(p.numel() for p in module.parameters())
    counts["trainable"] = sum(p.numel() for p in module.parameters() if p.requires_grad)
    return counts


# -- the evaluation networks of a run (trained by the ``embedder`` stage) -----------------

EMBEDDER = "embedder"  # weight-file names inside the run directory
RECOGNIZER = "recognizer"
GUIDE = "guide"  # the second recogniser, read by the generator's control term (loss.control)


def guide_names(n: int) -> list[str]:
    """The weight-file names of ``n`` guides (``recognizer.guides``): guide, guide_2, ..."""
    return [GUIDE if k == 0 else f"{GUIDE}_{k + 1}" for k in range(n)]


def build_embedder(cfg: ExperimentConfig, n_joints: int) -> MotionEmbedder:
    """A fresh :class:`MotionEmbedder` (FGD feature space) over ``N = cfg.data.gen_frames``
    frames of ``n_joints``."""
    return MotionEmbedder(cfg.embedder, n_joints, cfg.data.seed_frames, cfg.data.gen_frames)


def build_recognizer(cfg: ExperimentConfig, n_joints: int, schema: LabelSchema) -> LabelRecognizer:
    """A fresh :class:`LabelRecognizer` with one head per categorical group of ``schema``."""
    return LabelRecognizer(cfg.recognizer, n_joints, categorical_class_counts(schema))
