"""Typed experiment configuration: frozen dataclasses, strict YAML loading, ``--set`` overrides.

Unknown keys and wrong types are errors that name the dotted path. The resolved config is
saved as ``config.yaml`` next to every prepared dataset and checkpoint.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config file or override that does not match the schema."""


CONTROL_SCOPES = ("all", "changed")  # train.control_scope


@dataclass(frozen=True)
class DataConfig:
    """Windows, audio features and corpus mixing (prepare + loaders)."""

    fps: int = 15  # model frame rate S
    seed_frames: int = 4  # M: seed frames per window
    gen_frames: int = 30  # N: generated frames per window
    stride: int = 8  # frames between training windows
    sample_rate: int = 16000  # audio rate (Hz)
    audio_frames_per_motion_frame: int = 4  # audio feature rate = fps * this (60 Hz)
    n_mels: int = 40  # log-mel bands
    max_vocab: int = 4000  # word vocabulary size cap (train split), ids 0 pad, 1 unknown
    annotated_ratio: float = 0.2  # share of annotated-corpus samples per batch (paper: 1 of 5)
    # optional pretrained encoders (features cached by prepare): speech a local CTranslate2
    # Whisper or HF wav2vec2 folder, or whisper-tiny.en (bundled, extra asr); text a local
    # BERT-family folder, or default (the bundled MiniLM, extra text); "" = none
    speech_encoder_path: str = ""
    text_encoder_path: str = ""
    # length of the Whisper encoder's windows (seconds, <= 30): each window yields a core of
    # (window - 8 s) of features between 4 s of context on either side; a shorter window
    # costs less per streaming chunk (benchmarks/whisper_window.py) but changes the features
    speech_window_s: float = 30.0
    audio_window: int = 512  # samples per analysis frame for log-mel, onset strength, energy
    pitch_fmin: float = 60.0  # lowest pitch searched (Hz); sets the pitch analysis frame length
    pitch_fmax: float = 500.0  # highest pitch searched (Hz)
    onset_delta: float = 0.07  # onset peak height above the local mean (envelope in [0, 1])
    # waveform loudness before features and audio-codec windows (data/features/loudness.py):
    # clip (one gain per clip), window (causal, for streaming) or none
    loudness: str = "clip"
    loudness_target_db: float = -23.0  # gated active-speech level reached (dB re full scale)
    loudness_max_gain_db: float = 30.0  # largest gain (noise-only audio is not blown up)
    loudness_window_s: float = 10.0  # look-back of the window mode (seconds)
    # inference: audio past a chunk's window end that the chunk's inputs may read (seconds);
    # the streaming engine waits for it (data/chunk_inputs.py, docs/streaming.md)
    stream_lookahead_s: float = 0.1

    def __post_init__(self) -> None:
        if self.seed_frames < 1 or self.gen_frames < 1:
            raise ConfigError("data.seed_frames and data.gen_frames must be positive")
        if not 0.0 <= self.annotated_ratio <= 1.0:
            raise ConfigError("data.annotated_ratio must be in [0, 1]")
        if self.loudness not in ("clip", "window", "none"):
            raise ConfigError(f"data.loudness must be clip, window or none, got {self.loudness!r}")
        if not self.loudness_max_gain_db >= 0.0 or not self.loudness_window_s > 0.0:
            raise ConfigError("data.loudness_max_gain_db must be >= 0, data.loudness_window_s > 0")
        if not 8.0 < self.speech_window_s <= 30.0:
            raise ConfigError(
                "data.speech_window_s must be above 8 (two 4 s contexts) and at most 30 seconds, "
                f"got {self.speech_window_s}"
            )
        if not 0.0 <= self.stream_lookahead_s < float("inf"):
            raise ConfigError("data.stream_lookahead_s must be a finite number >= 0")

    @property
    def window_frames(self) -> int:
        """M + N frames per window."""
        return self.seed_frames + self.gen_frames

    @property
    def audio_fps(self) -> int:
        return self.fps * self.audio_frames_per_motion_frame


@dataclass(frozen=True)
class CodecConfig:
    """MotionCodec (VQ_G): hierarchical two-level VQ-VAE over 4-frame windows.

    Defaults follow the reference VQ_G (channels 256, res 128 x 4, 512 codes of dim 4, 20 top +
    80 bottom ids per window, i.e. a 400-d continuous latent per window).
    """

    window: int = 4  # frames per codec window
    channels: int = 256
    res_channels: int = 128
    n_res_blocks: int = 4
    codebook_size: int = 512
    code_dim: int = 4
    top_tokens: int = 20  # top-level code ids per window
    bottom_tokens: int = 80  # bottom-level code ids per window (a multiple of window)
    ema_decay: float = 0.99
    dead_code_threshold: float = 1e-3  # restart codes used less than this share of the time

    def __post_init__(self) -> None:
        if self.window < 1 or self.top_tokens < 1 or self.bottom_tokens < 1:
            raise ConfigError("codec.window, codec.top_tokens and codec.bottom_tokens must be >= 1")
        if self.bottom_tokens % self.window:
            raise ConfigError(
                f"codec.bottom_tokens ({self.bottom_tokens}) must be a multiple of "
                f"codec.window ({self.window}): bottom codes are laid out per frame"
            )


@dataclass(frozen=True)
class AudioCodecConfig:
    """AudioCodec (VQ_A): VQ-VAE over 0.25 s chunks of raw audio.

    The encoder downsamples each chunk by ``prod(strides)`` with non-overlapping strided
    convolutions; each remaining position is one code (16 kHz: 4000 / 500 = 8 codes per chunk).
    """

    chunks_per_second: int = 4  # chunk = sample_rate // chunks_per_second samples (0.25 s)
    channels: int = 64
    res_channels: int = 32
    n_res_blocks: int = 1  # residual blocks per resolution
    strides: tuple[int, ...] = (5, 5, 5, 4)
    codebook_size: int = 512
    code_dim: int = 8
    ema_decay: float = 0.99
    dead_code_threshold: float = 1e-3
    norm_floor: float = 1e-3  # chunk peak below this is not amplified (silence stays quiet)

    def __post_init__(self) -> None:
        if self.chunks_per_second < 1 or not self.strides or min(self.strides) < 1:
            raise ConfigError("audio_codec.chunks_per_second and audio_codec.strides must be >= 1")
        if self.norm_floor <= 0:
            raise ConfigError("audio_codec.norm_floor must be positive")


@dataclass(frozen=True)
class APNConfig:
    """LabelPredictor (aPN): GRU over VQ_G code ids of the seed frames."""

    embed_dim: int = 32  # per-id embedding (separate tables for top and bottom codes)
    hidden: int = 128  # GRU hidden size per direction
    layers: int = 1
    head_hidden: int = 128
    dropout: float = 0.2


CRITIC_ACTIVATIONS = ("stable_mish", "mish")
"""Values of ``critic.activation`` (the builder maps each to its module class)."""


@dataclass(frozen=True)
class CriticConfig:
    """MotionCritic (WGAN-div): per-frame condition fusion + dilated temporal convolutions."""

    channels: int = 256
    res_channels: int = 128
    n_blocks: int = 4  # dilations 1, 2, 4, ...
    kernel_size: int = 3
    label_hidden: int = 64  # per-frame label MLP width
    head_hidden: int = 256
    dropout: float = 0.0
    # every activation of the critic: "stable_mish" = x * tanh(softplus(x)), finite second
    # derivatives for the WGAN-div penalty; "mish" = the fused nn.Mish (its double backward
    # gives NaN above about 88)
    activation: str = "stable_mish"

    def __post_init__(self) -> None:
        if self.activation not in CRITIC_ACTIVATIONS:
            raise ConfigError(
                f"critic.activation must be one of {', '.join(CRITIC_ACTIVATIONS)}, "
                f"got {self.activation!r}"
            )


@dataclass(frozen=True)
class EmbedderConfig:
    """MotionEmbedder (FGD feature space): conv encoder of the N generated frames + GRU decoder.

    The encoder has no normalisation across the batch and no dropout, so a clip's feature (the
    latent mean) does not depend on the batch or the train/eval mode.
    """

    latent: int = 32  # feature dimension (latent mean mu)
    channels: tuple[int, ...] = (64, 128, 128)  # encoder widths; stages after the first halve T
    kernel_size: int = 3  # odd temporal kernel of the encoder convolutions
    norm_groups: int = 8  # GroupNorm groups (must divide every encoder width)
    fc_hidden: int = 256  # encoder MLP width between the flattened convs and (mu, logvar)
    decoder_hidden: int = 128  # decoder GRU width per direction
    decoder_layers: int = 2
    dropout: float = 0.1  # decoder dropout only
    kl_weight: float = 1e-4  # small KL keeps logvar finite; features are mu either way
    huber_delta: float = 0.0  # reconstruction: 0 = L1, > 0 = Huber with this threshold

    def __post_init__(self) -> None:
        if self.latent < 1 or not self.channels or min(self.channels) < 1:
            raise ConfigError("embedder.latent and embedder.channels must be >= 1")
        if self.kernel_size < 1 or self.kernel_size % 2 != 1:
            raise ConfigError(f"embedder.kernel_size must be odd, got {self.kernel_size}")
        if self.norm_groups < 1 or any(c % self.norm_groups for c in self.channels):
            raise ConfigError(
                f"embedder.norm_groups ({self.norm_groups}) must divide every width of "
                f"embedder.channels {list(self.channels)}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError("embedder.dropout must be in [0, 1)")
        if self.kl_weight < 0 or self.huber_delta < 0:
            raise ConfigError("embedder.kl_weight and embedder.huber_delta must be >= 0")


@dataclass(frozen=True)
class RecognizerConfig:
    """LabelRecognizer (control accuracy): dilated residual temporal convs, per-frame heads."""

    channels: int = 128  # per-frame width after the input projection
    res_channels: int = 128  # inner width of each residual block
    n_blocks: int = 4  # dilations 1, 2, 4, ... (receptive field 1 + (k - 1) * (2^n - 1))
    kernel_size: int = 3  # odd temporal kernel
    dropout: float = 0.1
    mirror: bool = True  # training: every batch also seen left-right mirrored (labels swapped)
    # per-hand gesture features beside the directions (fingers in the hand's frame, wrist
    # offset from the body centre, speeds, range of movement); see models/label_recognizer.py
    features: bool = True
    # a corpus folder whose annotated train-split clips the evaluation recogniser (the judge)
    # also trains on, motion and labels only; "" = none. Nothing else reads it
    # (training/judge_data.py; decisions: "A judge with its own corpus")
    corpus: str = ""
    # the same for the guide (the control term's recogniser, loss.control > 0): its own
    # corpus, disjoint from the judge's, so the judge still scores with data the generator's
    # training never touched
    guide_corpus: str = ""
    # how many guides the control term averages (each trained from its own RNG state): a cue
    # the generator learns must then be read by every one of them, not only by one network
    # (decisions: "Two guides")
    guides: int = 1
    # epochs of each guide (0: train.recognizer.epochs, the judge's); the guide's validation
    # loss is lowest about halfway through the judge's schedule (decisions: "Two guides")
    guide_epochs: int = 0

    def __post_init__(self) -> None:
        if self.guides < 1:
            raise ConfigError("recognizer.guides must be >= 1")
        if self.guide_epochs < 0:
            raise ConfigError("recognizer.guide_epochs must be >= 0")
        if self.channels < 1 or self.res_channels < 1 or self.n_blocks < 0:
            raise ConfigError("recognizer.channels/res_channels must be >= 1, n_blocks >= 0")
        if self.kernel_size < 1 or self.kernel_size % 2 != 1:
            raise ConfigError(f"recognizer.kernel_size must be odd, got {self.kernel_size}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError("recognizer.dropout must be in [0, 1)")


@dataclass(frozen=True)
class LossConfig:
    """Every loss weight, by name (values of the reference / paper where they exist)."""

    # generator
    regression: float = 20.0  # joint Huber (body + hand_weight * hands)
    hand_weight: float = 4.0
    huber_delta: float = 0.1
    velocity: float = 20.0  # Huber on signed first differences
    acceleration: float = 20.0  # Huber on second differences
    position: float = 0.004  # Huber on rebuilt joint positions
    bone_length: float = 0.004  # bone lengths vs template lengths
    lr_distance: float = 0.004  # left-right wrist / elbow offsets
    hand_distance: float = 0.004  # left-right hand keypoint offsets
    # Huber on the hand keypoints in each hand's own frame (the shape alone; see
    # losses/reconstruction.hand_shape_loss); 0 in the paper
    hand_shape: float = 0.0
    # cross-entropy of the frozen guide recogniser (a second recogniser, trained beside the
    # one evaluation scores with) on motion generated for copies of the annotated samples
    # under edited label tables (training/control_term.py, training/label_edits.py), against
    # the edited hand groups; 0 in the paper, and the guide is then not trained
    control: float = 0.0
    # with loss.control > 0 (else unused, and the generator stage logs so): on the control
    # term's edited generations, the mean absolute difference
    # between the wrist's path size (extent) and mean distance from the body (wrist distance)
    # of each requested class and that class's mean in the annotated training windows
    # (training/form_term.py); 0: not computed
    form: float = 0.0
    # the same, for how the wrist moves: per requested phase, phrase and practice class its
    # mean absolute velocity along each body axis against that class's training mean
    # (training/form_term.py); 0: not computed
    form_velocity: float = 0.0
    # the same, for where the hand works: per requested gesture-position class the wrist's mean
    # offset from the body centre (x, y, z) against that class's training mean
    # (training/form_term.py); 0: not computed
    form_place: float = 0.0
    gan: float = 2.0  # generator WGAN term
    speaker_kl: float = 0.004
    label_kl: float = 0.0  # KL of the label latents (0: none, as the reference; see decisions)
    speaker_contrastive: float = 0.0002
    contrastive_temperature: float = 0.1
    onset: float = 1.0  # onset encoder target
    # critic (WGAN-div)
    penalty_k: float = 2.0
    penalty_p: float = 6.0
    # motion codec
    codec_recon: float = 1.0
    codec_velocity: float = 1.0
    # Huber on the joint positions rebuilt from the codec's reconstruction (metres): the
    # direction terms weigh the two arm bones that place a wrist as 4 of 53 joints; 0 in the
    # paper (docs/decisions.md, "A codec that places the wrist")
    codec_position: float = 0.0
    codec_commitment: float = 0.25
    codec_gan: float = 0.0  # > 0 adds a WGAN-div critic to codec training (paper)
    # audio codec
    audio_recon: float = 1.0
    audio_spectral: float = 1.0
    audio_commitment: float = 0.25
    # label predictor (aPN)
    label_ce: float = 1.0
    label_occurrence: float = 1.0


@dataclass(frozen=True)
class GeneratorConfig:
    """Generator (GRU-Transformer + encoders + temporal aligner).

    Widths of the per-frame encoder outputs are fused in the order documented in
    ``models/generator.py``. ``dropout`` is the starting value of the dropout schedule.
    """

    hidden: int = 500  # GRU-Transformer width (paper)
    dropout: float = 0.1  # starting dropout (trainer raises it every few epochs)
    use_labels: bool = True  # ablation: form-and-meaning label input
    use_apn: bool = True  # ablation: frozen aPN over the seed frames
    use_audio_codec: bool = True  # frozen VQ_A frame latents as an input
    label_drop_prob: float = 0.25  # training: chance that a sample loses all its labels
    # training: chance that one label group of a sample is left unspecified (-1), drawn per
    # (sample, group) independently of the whole-sample drop; trains partial timelines
    label_group_drop_prob: float = 0.15
    # training: share of samples thinned to a timeline naming only k of the G groups (k uniform
    # in 1..G), as a user's timeline does; see models/label_encoder.keep_few_groups
    label_few_groups_prob: float = 0.0
    # the distal finger bones predicted in each hand's own frame from the features and the
    # label embedding (models/finger_head.py); off: every joint from the codec (paper)
    finger_head: bool = False
    # with finger_head: the head also sets the palm (the hand-wrist link and the first bone of
    # every finger) from its shape library, in the frame of the palm the codec generated; off:
    # the palm is the codec's (decisions: "The palm carries the hand shape")
    finger_head_palm: bool = False
    # with finger_head_palm: a learnt turn of each hand's palm frame from the features and the
    # one-hot practice, phrase and gesture-position requests (models/finger_head.py); off: the
    # hand points the way the codec's palm does
    hand_turn: bool = False
    # with finger_head_palm: where no hand shape is requested the palm keeps the codec's shape
    # (label-free generation keeps its variety) instead of the template's (edits are obeyed
    # better); measured in docs/decisions.md, "The palm carries the hand shape"
    free_palm_from_codec: bool = False
    # with finger_head: a requested hand shape forms over the preparation just before it and
    # dissolves over the retraction just after it, as the data's fingers do; off: it switches
    # at the hand-shape run's own boundaries (models/finger_head.py)
    finger_ramp: bool = False
    # a learnt turn of each arm at the shoulder and the elbow, after the codec, from the
    # features, the one-hot phase, practice, phrase and extent requests and how far into its
    # phase run a frame is (models/arm_head.py): a practice can take its own path; off: the
    # arm is the codec's (decisions: "The arm head")
    arm_head: bool = False
    # over a requested hold (pre- or post-stroke) of one hand, each bone of that arm moves this
    # share of the way to its mean over the hold (models/arm_head.py; 0: off, at most 1)
    hold_still: float = 0.0
    # the label embedding also goes straight into the temporal aligner, beside the backbone's
    # features (as it goes into the finger head), so a label has a short path to the decoded
    # arm; off: labels reach the aligner only through the backbone (paper)
    label_skip: bool = False
    # the aligner's residual head reads the backbone features beside the predicted latents, so
    # a frame can move by less than the codec decoder resolves (a stroke's path: docs/
    # decisions.md, "The codec's resolution"); off: the residual reads the latents alone
    direct_residual: bool = False
    # training: chance that a sample's speaker id is replaced by 0 (unknown speaker), so that
    # the unknown-speaker row, used for every speaker outside the training split, is trained
    speaker_drop_prob: float = 0.1
    heads: int = 5  # attention heads (must divide hidden)
    first_transformer_layers: int = 2  # T1
    transformer_layers: int = 5  # T2
    first_gru_layers: int = 1  # G1
    gru_layers: int = 4  # G2
    ff_mult: int = 2  # transformer feed-forward width = ff_mult * hidden
    seed_dim: int = 64  # seed-pose embedding per frame
    seed_fingers: bool = False  # the seed-pose condition sees the finger joints too
    onset_dim: int = 128  # onset/beat embedding per frame
    onset_channels: int = 64  # audio-rate conv channels of the onset encoder
    onset_kernel: int = 5  # temporal kernel (audio frames) of the onset encoder
    audio_codec_dim: int = 64  # projection of VQ_A frame latents
    speech_dim: int = 32  # projection of optional pretrained speech features
    text_dim: int = 128  # word embedding per frame
    speaker_dim: int = 16  # speaker code z (reparameterised)
    label_group_dim: int = 16  # per-group label embedding e
    label_dim: int = 32  # fused label embedding per frame
    apn_dim: int = 128  # summary of the aPN probabilities over the seed frames
    speaker_proj_dim: int = 128  # speaker-decision embedding for the contrastive loss
    speaker_channels: int = 128  # conv channels of the speaker decision network

    def __post_init__(self) -> None:
        if self.hidden < 1 or self.heads < 1 or self.hidden % self.heads:
            raise ConfigError(
                f"generator.heads ({self.heads}) must divide generator.hidden ({self.hidden})"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError("generator.dropout must be in [0, 1)")
        if not 0.0 <= self.label_drop_prob <= 1.0:
            raise ConfigError("generator.label_drop_prob must be in [0, 1]")
        if not 0.0 <= self.label_group_drop_prob <= 1.0:
            raise ConfigError("generator.label_group_drop_prob must be in [0, 1]")
        if not 0.0 <= self.speaker_drop_prob <= 1.0:
            raise ConfigError("generator.speaker_drop_prob must be in [0, 1]")
        if min(self.first_transformer_layers, self.transformer_layers) < 0:
            raise ConfigError("generator transformer layer counts must be >= 0")
        if min(self.first_gru_layers, self.gru_layers) < 1:
            raise ConfigError("generator GRU layer counts must be >= 1")
        if self.finger_head_palm and not self.finger_head:
            raise ConfigError("generator.finger_head_palm needs generator.finger_head")
        if self.finger_ramp and not self.finger_head:
            raise ConfigError("generator.finger_ramp needs generator.finger_head")
        if self.free_palm_from_codec and not self.finger_head_palm:
            raise ConfigError("generator.free_palm_from_codec needs generator.finger_head_palm")
        if self.hand_turn and not self.finger_head_palm:
            raise ConfigError("generator.hand_turn needs generator.finger_head_palm")
        if not 0.0 <= self.hold_still <= 1.0:
            raise ConfigError("generator.hold_still must be in [0, 1]")
        if (self.arm_head or self.hold_still > 0) and not self.use_labels:
            raise ConfigError(
                "generator.arm_head and generator.hold_still need generator.use_labels"
            )


@dataclass(frozen=True)
class StageConfig:
    """Optimisation of one training stage."""

    epochs: int = 100
    batch_size: int = 190
    lr: float = 2e-5
    weight_decay: float = 1e-4
    betas: tuple[float, ...] = (0.5, 0.999)
    grad_clip: float = 0.5  # max grad norm (0 = off)
    max_steps: int = 0  # stop after this many optimiser steps (0 = no limit)
    steps_per_epoch: int = 0  # cap on batches per epoch (0 = one pass over the sampler)
    checkpoint_every: int = 500  # steps between resumable checkpoints
    patience: int = 20  # early stopping: epochs without validation improvement (0 = off)
    val_batches: int = 0  # validation batches per corpus (0 = all)
    # decay of a moving average of the trainable weights (0 = off): validation, the best epoch
    # and the saved weights are the average's (training/weight_average.py)
    ema_decay: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.ema_decay < 1.0:
            raise ConfigError("train.<stage>.ema_decay must be in [0, 1)")


def _stage(**kw) -> StageConfig:
    return StageConfig(**kw)


@dataclass(frozen=True)
class TrainConfig:
    """Training stages (codec -> apn -> generator), devices and schedules."""

    seed: int = 0
    num_workers: int = 0  # DataLoader workers
    accelerator: str = "auto"  # cpu | cuda | auto (Fabric)
    devices: int = 1  # devices per node (Fabric)
    num_nodes: int = 1
    precision: str = "32-true"  # Fabric precision, e.g. bf16-mixed on GPUs
    strategy: str = "auto"  # Fabric strategy (ddp when devices*nodes > 1)
    codec: StageConfig = field(default_factory=lambda: _stage(epochs=60, batch_size=128, lr=3e-4))
    apn: StageConfig = field(default_factory=lambda: _stage(epochs=40, batch_size=128, lr=3e-4))
    generator: StageConfig = field(default_factory=StageConfig)
    embedder: StageConfig = field(
        default_factory=lambda: _stage(epochs=60, batch_size=128, lr=3e-4)
    )
    recognizer: StageConfig = field(
        default_factory=lambda: _stage(epochs=100, batch_size=128, lr=1e-3, patience=0)
    )
    critic_steps: int = 1  # critic updates per generator update
    gan_every: int = 1  # adversarial generator term on every k-th generator step
    gan_warmup_epochs: int = 10  # epochs of pure regression before the GAN term
    dropout_step: float = 0.05  # dropout increase every `dropout_every` epochs (paper)
    dropout_every: int = 25
    dropout_max: float = 0.3
    # generator stage: share of training samples seen left-right mirrored (labels swapped), as
    # the unknown speaker id 0 (a mirror image is not that speaker): named speakers keep their
    # handedness, the model without a speaker learns both arms alike (docs/decisions.md)
    mirror_prob: float = 0.0
    # the same share for the samples of unannotated clips (no labels: what a model without a
    # timeline learns from); None: train.mirror_prob. Mirroring them more than the annotated
    # ones balances the arms of label-free motion without teaching the labelled samples'
    # word-hand pairs backwards (docs/decisions.md, "Mirroring the unannotated samples")
    mirror_unlabelled_prob: float | None = None
    # whose a mirrored sample is: "unknown" (speaker id 0, as above) or "keep" (its own
    # speaker's id; the unknown speaker then sees only speaker-dropped samples, mirrored at the
    # shares above, so its two arms are trained alike)
    mirror_speaker: str = "unknown"
    # generator stage, with loss.control > 0: share of the annotated samples of a batch that
    # are generated a second time under an edited label table (hands swapped, classes
    # exchanged, or a hand's gestures moved in time), judged by the control term alone (no
    # target motion exists for them)
    control_edit_prob: float = 1.0
    # which groups of an edited table the guide judges: "all" hand groups, or only those the
    # edit "changed" (the others are left free, as a one-group request leaves them)
    control_scope: str = "all"
    # std of the Gaussian noise on the (standardised) motion the guide reads, both while the
    # guide trains and in the control term: a guide that reads noisy motion cannot be pleased
    # by a perturbation smaller than the noise (0: clean)
    control_noise: float = 0.0
    # radius (L-infinity, standardised motion units) of the adversarial perturbation the
    # guide also trains on: each guide batch is seen once more after one signed-gradient step
    # from a random start inside the ball, so a change smaller than the radius cannot move its
    # reading and the generator must change the form itself (0: not trained adversarially)
    control_adversarial: float = 0.0
    # with recognizer.guides > 1: each generator step reads one guide, in turn (step mod n),
    # instead of all of them; the cost of one guide, the mean over n steps (decisions: "Two
    # guides")
    control_rotate_guides: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.control_edit_prob <= 1.0:
            raise ConfigError("train.control_edit_prob must be in [0, 1]")
        if self.control_noise < 0:
            raise ConfigError("train.control_noise must be >= 0")
        if self.control_adversarial < 0:
            raise ConfigError("train.control_adversarial must be >= 0")
        if self.control_scope not in CONTROL_SCOPES:
            raise ConfigError(f"train.control_scope must be one of {', '.join(CONTROL_SCOPES)}")
        if not 0.0 <= self.mirror_prob <= 1.0:
            raise ConfigError("train.mirror_prob must be in [0, 1]")
        if self.mirror_unlabelled_prob is not None and not (
            0.0 <= self.mirror_unlabelled_prob <= 1.0
        ):
            raise ConfigError("train.mirror_unlabelled_prob must be in [0, 1]")
        if self.mirror_speaker not in ("unknown", "keep"):
            raise ConfigError("train.mirror_speaker must be 'unknown' or 'keep'")


@dataclass(frozen=True)
class TrackingConfig:
    """``gesturegen track``: MediaPipe Holistic options, smoothing, scene cuts, quality control.

    Confidences are per joint in [0, 1] (MediaPipe visibility for the body, hand presence for
    the hands). Speeds are in skeleton units per second (template bone lengths: shoulder to
    wrist 0.225).
    """

    min_detection_confidence: float = 0.5  # MediaPipe person / hand detection threshold
    min_tracking_confidence: float = 0.5  # MediaPipe landmark tracking threshold
    max_frame_side: int = 1280  # frames with a longer side are downscaled first (0 = never)
    smooth_window: int = 5  # centred moving average over frames (odd; 1 = off)
    scene_threshold: float = 0.1  # mean |grey difference| (0-1) of downscaled frames at a cut
    scene_grid: int = 32  # frames are averaged to scene_grid x scene_grid grey cells
    min_clip_seconds: float = 3.0  # scenes shorter than this are dropped
    min_visibility: float = 0.5  # a joint counts as tracked at this confidence
    required_joints: tuple[str, ...] = (
        "neck",
        "nose",
        "head_top",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
    )
    low_confidence: float = 0.5  # a frame is low-confidence below this mean joint confidence
    static_speed: float = 0.03  # static below this mean speed of the tracked joints (units/s)
    max_missing_body: float = 0.2  # most share of frames with a required joint untracked
    max_missing_hands: float = 0.5  # most share of frames with a hand missing
    max_low_confidence: float = 0.5  # most share of low-confidence frames
    max_static: float = 0.9  # most share of static frames

    def __post_init__(self) -> None:
        shares = (
            "min_detection_confidence",
            "min_tracking_confidence",
            "min_visibility",
            "low_confidence",
            "max_missing_body",
            "max_missing_hands",
            "max_low_confidence",
            "max_static",
        )
        for name in shares:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"tracking.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.smooth_window < 1 or self.smooth_window % 2 != 1:
            raise ConfigError(
                f"tracking.smooth_window must be odd and >= 1, got {self.smooth_window}"
            )
        if self.max_frame_side < 0 or self.scene_grid < 2:
            raise ConfigError("tracking.max_frame_side must be >= 0 and tracking.scene_grid >= 2")
        if self.scene_threshold <= 0 or self.min_clip_seconds <= 0 or self.static_speed < 0:
            raise ConfigError(
                "tracking.scene_threshold and tracking.min_clip_seconds must be "
                "positive, tracking.static_speed >= 0"
            )


@dataclass(frozen=True)
class ExperimentConfig:
    name: str = "default"
    data: DataConfig = field(default_factory=DataConfig)
    codec: CodecConfig = field(default_factory=CodecConfig)
    audio_codec: AudioCodecConfig = field(default_factory=AudioCodecConfig)
    apn: APNConfig = field(default_factory=APNConfig)
    critic: CriticConfig = field(default_factory=CriticConfig)
    embedder: EmbedderConfig = field(default_factory=EmbedderConfig)
    recognizer: RecognizerConfig = field(default_factory=RecognizerConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)

    def __post_init__(self) -> None:
        for key in ("form", "form_velocity", "form_place"):
            if getattr(self.loss, key) < 0:
                raise ConfigError(f"loss.{key} must be >= 0, got {getattr(self.loss, key)}")


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read YAML (or defaults), apply ``section.key=value`` overrides, validate strictly.

    ``path`` may also be the bare name of a packaged config (``"tiny"``, ``"paper"``) when no
    file of that name exists.
    """
    raw: dict = {}
    if path is not None:
        p = Path(path)
        if not p.exists() and str(path) in PACKAGED_CONFIGS:  # a bare packaged name: "tiny"
            p = packaged_config_path(str(path))
        if not p.is_file():
            raise ConfigError(f"{p}: config file not found")
        try:
            raw = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{p}: not valid YAML ({exc.__class__.__name__})") from None
        if not isinstance(raw, dict):
            raise ConfigError(f"{p}: top level must be a mapping")
    for item in overrides:
        dotted, eq, value = item.partition("=")
        if not eq or not dotted:
            raise ConfigError(f"override {item!r}: expected key=value")
        *parents, leaf = dotted.split(".")
        node = raw
        for key in parents:
            nxt = node.setdefault(key, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {item!r}: {key} is not a section")
            node = nxt
        node[leaf] = yaml.safe_load(value)
    return config_from_dict(raw)


def config_from_dict(raw: dict) -> ExperimentConfig:
    return _build(ExperimentConfig, raw, prefix="")


def config_to_dict(cfg) -> dict:
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            v = config_to_dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def save_config(cfg: ExperimentConfig, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(config_to_dict(cfg), sort_keys=False))


def _build(cls: type, raw: dict, prefix: str):
    if not isinstance(raw, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise ConfigError(f"unknown config key: {', '.join(prefix + k for k in unknown)}")
    kwargs = {k: _coerce(hints[k], v, f"{prefix}{k}") for k, v in raw.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None


def _coerce(hint, value, where: str):
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, prefix=f"{where}.")
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(hint)
        elem = args[0] if args else typing.Any
        return tuple(_coerce(elem, v, f"{where}[{i}]") for i, v in enumerate(value))
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, where)
            except ConfigError:
                continue
        raise ConfigError(f"{where}: {value!r} does not match {hint}")
    if hint is typing.Any:
        return value
    if hint is float and isinstance(value, (int, str)) and not isinstance(value, bool):
        try:
            return float(value)  # PyYAML reads `3e-4` as a string
        except ValueError:
            raise ConfigError(f"{where}: expected float, got {value!r}") from None
    if hint is str and value is None:
        return ""  # `--set data.text_encoder_path=` (YAML reads an empty value as null)
    if hint is bool and not isinstance(value, bool):
        raise ConfigError(f"{where}: expected bool, got {value!r}")
    if hint is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(f"{where}: expected int, got {value!r}")
    if isinstance(hint, type) and not isinstance(value, hint):
        raise ConfigError(f"{where}: expected {hint.__name__}, got {value!r}")
    return value


PACKAGED_CONFIGS = ("tiny", "paper", "tiny_pretrained", "paper_pretrained")
"""Configs shipped as package data (``gesturegen/resources/configs/<name>.yaml``); the
``*_pretrained`` ones add the bundled Whisper tiny.en speech encoder and MiniLM text encoder."""


def packaged_config_path(name: str) -> Path:
    """Path of the packaged config ``name`` (one of :data:`PACKAGED_CONFIGS`).

    Raises:
        ConfigError: ``name`` is not a packaged config.
    """
    if name not in PACKAGED_CONFIGS:
        raise ConfigError(
            f"{name!r}: no packaged config of that name (known: {', '.join(PACKAGED_CONFIGS)})"
        )
    from importlib import resources

    return Path(str(resources.files("gesturegen").joinpath(f"resources/configs/{name}.yaml")))


def packaged_config_text(name: str) -> str:
    """The YAML text of the packaged config ``name``, exactly as shipped."""
    return packaged_config_path(name).read_text("utf-8")
