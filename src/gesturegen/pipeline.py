"""Inference: speech (+ words, + label timeline) -> motion, chunk by chunk.

``GesturePipeline.from_checkpoint(RUN)`` rebuilds the generator from a checkpoint directory.
A :class:`GenerationRequest` names the audio, its words, an optional label timeline, the
speaker and the seed. Long audio is generated on the chunk grid of
:class:`~gesturegen.data.windows.ChunkPlan`: chunks of ``M + N`` frames at 15 fps, chunk ``k``
starting at frame ``k * N`` and seeded with the last ``M`` frames of the motion so far. Joins
are seamless in position and velocity (:func:`continue_chunk`): the overlap keeps the previous
chunk's frames, then the motion hands over smoothly to the new chunk. The output has
``round(duration * fps)`` frames.

Every path computes the generator's inputs chunk by chunk with one rule,
:class:`~gesturegen.data.chunk_inputs.ChunkInputBuilder`: chunk ``k`` reads the audio up to
its window end plus ``data.stream_lookahead_s`` and nothing later, through a bounded rolling
buffer (the ``clip`` loudness rule becomes the causal ``window`` rule). Offline is that builder
fed the whole audio at once; the streaming session (:mod:`gesturegen.streaming`) feeds it
piece by piece, so both give the same motion (``docs/streaming.md``).

There is one offline chunk loop (:meth:`GesturePipeline._chunk_loop`) with a batch axis ``B``:
:meth:`~GesturePipeline.generate` and :meth:`~GesturePipeline.stream` run it with ``B = 1``,
:meth:`~GesturePipeline.generate_variants` with one row per label table (the feature
analysis); the join of a chunk to the motion so far is :func:`join_chunk`, shared with the
session.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import torch

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.data.chunk_inputs import ChunkFeatures, ChunkInputBuilder, StreamResampler
from gesturegen.data.features.audio import compute_audio_features, resample_audio
from gesturegen.data.features.loudness import LoudnessSettings, normalize_loudness
from gesturegen.data.features.pretrained_cache import (
    SPEECH_FIELD,
    TEXT_FIELD,
    PretrainedFeatures,
    features_for_checkpoint,
)
from gesturegen.data.features.text import Vocabulary, words_to_frames
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.normalization import AudioStats, Normalizer
from gesturegen.data.speakers import speaker_index
from gesturegen.data.windows import ChunkPlan, WindowLayout, gather_windows
from gesturegen.errors import UserError
from gesturegen.labels import LabelError, LabelSchema, load_schema, rasterise
from gesturegen.models.generator import GeneratorInputs, GestureGenerator
from gesturegen.models.loaders import load_generator
from gesturegen.records import LabelInterval, Timeline, WordTiming
from gesturegen.runtime import cpu_threads, torch_threads

log = logging.getLogger(__name__)

REQUIRED_WEIGHTS = ("generator",)


def continue_chunk(
    out: torch.Tensor,
    pending: torch.Tensor | None,
    seed_frames: int,
    gen_frames: int,
    momentum: float = 0.7,
) -> torch.Tensor:
    """Join a new chunk to the motion so far (the one join rule of the project).

    The ``M`` overlap frames keep the previous chunk's motion (``pending``). Over the next
    ``K = N // 2`` frames the result hands over, with smoothstep weights, from a continuation
    of the previous motion (its last velocity, decaying by ``momentum`` per frame) to the new
    chunk shifted by the offset between ``pending``'s last frame and the new chunk's last seed
    row (the shift itself fades out linearly over the same ``K`` frames). So position and
    velocity are continuous at the join, whatever the new chunk's reproduction of its seed.

    Args:
        out: ``(..., M + N, J, 3)`` the new chunk's output (model space); its first ``M``
            rows are the model's reproduction of the seed.
        pending: ``(..., M, J, 3)`` the previous chunk's last ``M`` frames (not emitted yet),
            or None for the first chunk.
        seed_frames: M.
        gen_frames: N.
        momentum: per-frame decay of the continued velocity.

    Returns:
        ``(..., M + N, J, 3)``: ``pending`` followed by the joined new frames.
    """
    if pending is None:
        return out
    m, n = seed_frames, gen_frames
    k_max = max(1, n // 2)
    k = torch.arange(1, n + 1, dtype=out.dtype, device=out.device)[:, None, None]  # (N, 1, 1)
    last = pending[..., -1:, :, :]
    velocity = last - pending[..., -2:-1, :, :] if m > 1 else torch.zeros_like(last)
    x = (k / k_max).clamp(max=1.0)
    offset = (last - out[..., m - 1 : m, :, :]) * (1 - x)
    shifted = out[..., m:, :, :] + offset
    decay = torch.cumsum(momentum**k, dim=0)  # sum_{i<=k} momentum^i
    continued = last + velocity * decay
    w = x * x * (3 - 2 * x)  # smoothstep: 0 at the join, 1 after K frames
    return torch.cat([pending, (1 - w) * continued + w * shifted], dim=-3)


def check_temperature(value: object) -> float:
    """``value`` as a sampling temperature: a finite number >= 0.

    Raises:
        UserError: anything else (a bool, a negative, NaN or infinite value).
    """
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok or not 0 <= value < float("inf"):
        raise UserError(f"temperature must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True, eq=False)  # eq=False: arrays have no truth value; identity compares
class GenerationRequest:
    """What to generate motion for.

    Attributes:
        audio: ``(S,)`` mono waveform at ``sample_rate`` (resampled to the model's rate).
        sample_rate: rate of ``audio`` in Hz.
        words: word timings in seconds from the start of ``audio``.
        timeline: the labels to steer with: a parsed timeline, label intervals, a ``(G, T)``
            table for the ``T`` frames generated, or None (all unannotated); rasterised by
            :func:`gesturegen.labels.rasterise`.
        speaker: speaker name or id (None: the unknown speaker, id 0, as ``prepare`` maps
            every speaker outside the training split).
        seed: seed of the noise drawn at ``temperature > 0`` (same seed, same output).
        temperature: scale of the noise drawn for the label and speaker latents; 0 (the
            default) uses their means, so the motion does not depend on ``seed``.
    """

    audio: np.ndarray
    sample_rate: int = 16000
    words: Sequence[WordTiming] = ()
    timeline: Timeline | Sequence[LabelInterval] | np.ndarray | None = None
    speaker: str | int | None = None
    seed: int = 0
    temperature: float = 0.0

    def __post_init__(self) -> None:
        check_temperature(self.temperature)


@dataclass
class MotionChunk:
    """Frames ``[start, start + len(positions))`` of the output, final (already blended).

    Attributes:
        start: first output frame of the chunk.
        positions: ``(n, J, 3)`` joint positions, neck at the origin, y up.
        directions: ``(n, J, 3)`` normalised direction vectors (model space).
    """

    start: int
    positions: np.ndarray
    directions: np.ndarray


@dataclass
class GenerationResult:
    """The whole motion of one request.

    Attributes:
        positions: ``(T, J, 3)`` joint positions, neck at the origin, y up.
        directions: ``(T, J, 3)`` normalised direction vectors (model space).
        labels: ``(G, T)`` the label table the model received.
        words: the request's word timings.
        fps: frame rate of the motion.
        speaker: the resolved speaker name.
        chunk_starts: first output frame of every chunk.
        raw_chunks: ``(K, M + N, J, 3)`` the generator's output of every chunk before the
            join (:func:`continue_chunk`), model space; only from ``generate(...,
            keep_raw_chunks=True)``, else None. Chunk ``k`` covers output frames
            ``chunk_starts[k] ..`` (its first ``M`` rows reproduce its seed).
    """

    positions: np.ndarray
    directions: np.ndarray
    labels: np.ndarray
    words: list[WordTiming]
    fps: int
    speaker: str
    chunk_starts: list[int]
    raw_chunks: np.ndarray | None = None


@dataclass(eq=False)
class PreparedRequest:
    """A request's per-chunk inputs (:class:`~gesturegen.data.chunk_inputs.ChunkFeatures`).

    ``chunks`` is what the generator receives (the one input rule of
    :mod:`gesturegen.data.chunk_inputs`, shared with the streaming session). The whole-clip
    arrays below are the *reference*: the features as ``prepare`` computes them for training
    (whole-clip loudness gain, every frame with its full context), computed on first access;
    generation does not use them (``benchmarks/stream.py`` measures how far the per-chunk
    inputs are from them).

    Attributes:
        request: the request.
        plan: the chunk grid of its ``n_out`` frames.
        chunks: the inputs of every chunk, in order (labels included).
        labels: ``(G, n_out)`` the label rows the generator received for each output frame.
        speaker_id: resolved speaker id.
        speaker: resolved speaker name.
    """

    request: GenerationRequest
    plan: ChunkPlan
    chunks: list[ChunkFeatures]
    labels: np.ndarray
    speaker_id: int
    speaker: str
    reference: Callable[[], dict] = field(repr=False, default=dict)

    @property
    def n_frames(self) -> int:
        """Output frames ``T``."""
        return self.plan.n_out

    @cached_property
    def _whole(self) -> dict:
        return self.reference()

    @property
    def audio_features(self) -> np.ndarray:
        """Reference ``(total * A, F)`` whole-clip audio features of the loudness-normalised
        audio (the run's own rule, ``clip`` included), standardised."""
        return self._whole["audio_features"]

    @property
    def word_ids(self) -> np.ndarray:
        """Reference ``(total,)`` int64 word id per frame."""
        return self._whole["word_ids"]

    @property
    def chunk_audio(self) -> np.ndarray:
        """Reference ``(K, S_w)`` float32 waveform of every chunk (whole-clip loudness)."""
        return self._whole["chunk_audio"]

    @property
    def pretrained(self) -> dict[str, np.ndarray]:
        """Reference ``{field: (total, D)}`` whole-clip pretrained features."""
        return self._whole["pretrained"]


def join_chunk(
    motion: torch.Tensor,
    pending: torch.Tensor | None,
    seed_frames: int,
    gen_frames: int,
    last: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One step of the chunk loop after the generator: the frames now final and the next seed.

    Args:
        motion: ``(B, M + N, J, 3)`` the generator's output for the chunk.
        pending: ``(B, M, J, 3)`` the previous chunk's unemitted tail, or None (first chunk).
        seed_frames: M.
        gen_frames: N.
        last: the chunk is the last of its grid (its tail is final too).

    Returns:
        ``(emit, pending)``: ``emit (B, N or M + N, J, 3)`` final frames from the chunk's
        start on, and ``(B, M, J, 3)`` the tail that seeds the next chunk (not emitted yet
        unless ``last``).
    """
    m, n = seed_frames, gen_frames
    out = continue_chunk(motion, pending, m, n)  # (B, M + N, J, 3)
    return (out if last else out[:, :n]), out[:, n : n + m]


class GesturePipeline:
    """A trained generator plus the data transforms it was trained with.

    Args:
        cfg: the checkpoint's experiment config.
        generator: the trained generator.
        motion_space: positions <-> model space (the dataset's normaliser); a bare
            :class:`~gesturegen.data.normalization.Normalizer` is wrapped.
        vocab: the word vocabulary.
        speakers: speaker names by id.
        device: torch device string.
        pretrained: extractors of the pretrained features the generator takes (None: none).
        schema: the label schema of the run (default: the package's).
        audio_stats: the run's loudness rule and audio-feature statistics (``audio_stats.npz``);
            None: audio and features go in unchanged (a run prepared before them).
    """

    def __init__(
        self,
        cfg: ExperimentConfig,
        generator: GestureGenerator,
        motion_space: MotionSpace | Normalizer,
        vocab: Vocabulary,
        speakers: Sequence[str],
        device: str = "cpu",
        pretrained: PretrainedFeatures | None = None,
        schema: LabelSchema | None = None,
        audio_stats: AudioStats | None = None,
    ):
        self.cfg = cfg
        self.generator = generator.to(device).eval()
        if isinstance(motion_space, Normalizer):
            motion_space = MotionSpace(motion_space)
        self.motion_space = motion_space
        self.vocab = vocab
        self.speakers = list(speakers)
        self.device = device
        self.schema = schema if schema is not None else load_schema()
        self.layout = WindowLayout.from_config(cfg.data)
        self.pretrained = pretrained
        self.audio_stats = audio_stats
        # torch threads of every generator call (None: leave torch's count as it is); on a
        # CPU, runtime.cpu_threads: 1 on machines with 2 or fewer cores, where a chunk runs
        # 1.5-3x faster than with 2 threads (docs/performance.md)
        self.generator_threads: int | None = cpu_threads() if device == "cpu" else None
        if self.required_features():
            log.debug("generator uses pretrained features %s", self.required_features())

    # -- geometry -------------------------------------------------------------------------
    @property
    def fps(self) -> int:
        """Motion frame rate."""
        return self.layout.fps

    @property
    def sample_rate(self) -> int:
        """The model's audio rate (requests are resampled to it)."""
        return self.layout.sample_rate

    @property
    def seed_frames(self) -> int:
        """M, seed frames of every chunk."""
        return self.layout.seed_frames

    @property
    def gen_frames(self) -> int:
        """N, frames generated per chunk."""
        return self.layout.gen_frames

    @property
    def normalizer(self) -> Normalizer:
        """The dataset's direction-vector normaliser (of :attr:`motion_space`)."""
        return self.motion_space.normalizer

    @property
    def loudness(self) -> LoudnessSettings:
        """The loudness rule requests go through: the run's (``none`` for a run without it)."""
        if self.audio_stats is None:
            return LoudnessSettings(mode="none")
        return self.audio_stats.loudness

    def n_frames_for(self, duration_s: float) -> int:
        """Output frames for ``duration_s`` seconds of audio: ``max(1, round(d * fps))``."""
        return self.layout.frames_for_duration(duration_s)

    def frames_for_samples(self, n_samples: int, sample_rate: int) -> int:
        """Frames generated for ``n_samples`` of audio at ``sample_rate`` (after resampling)."""
        if int(sample_rate) == self.sample_rate:  # no resampling: no array to allocate
            return self.n_frames_for(int(n_samples) / self.sample_rate)
        n = len(resample_audio(np.zeros(n_samples, np.float32), sample_rate, self.sample_rate))
        return self.n_frames_for(n / self.sample_rate)

    def required_features(self) -> dict[str, int]:
        """Pretrained fields the generator takes: field name -> width (empty: none)."""
        return dict(self.generator.pretrained_feature_dims())

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_checkpoint(cls, run_dir: str | Path, device: str = "cpu") -> GesturePipeline:
        """Load a trained run (raises UserError naming a missing or mismatched file)."""
        run = RunDir(run_dir)
        if not run.root.is_dir():
            raise UserError(f"{run.root}: checkpoint directory not found")
        run.check_files(REQUIRED_WEIGHTS)
        cfg = run.config()
        schema = run.schema()  # refuses a run trained under another label schema
        dims = run.dims(schema)
        generator = load_generator(run, cfg, dims)
        pretrained = None
        feature_dims = {TEXT_FIELD: dims.text_feature_dim, SPEECH_FIELD: dims.speech_feature_dim}
        if any(d > 0 for d in feature_dims.values()):
            pretrained = features_for_checkpoint(cfg.data, run.manifest(), feature_dims, device)
        return cls(
            cfg,
            generator,
            MotionSpace(run.normalizer()),
            run.vocab(),
            run.speakers(),
            device,
            pretrained,
            schema,
            run.audio_stats(),
        )

    # -- inputs ---------------------------------------------------------------------------
    def speaker_id(self, speaker: str | int | None) -> tuple[int, str]:
        """Resolve a speaker name or id; None: the unknown speaker (id 0, ``data/speakers.py``).

        Raises:
            UserError: an id out of range, or a name the run does not know (a typo is refused
                rather than silently generated as the unknown speaker; pass None for that).
        """
        if speaker is None or speaker == "":
            idx = speaker_index(self.speakers, None)
            return idx, self.speakers[idx]
        if isinstance(speaker, int) or str(speaker).isdigit():
            idx = int(speaker)
            if not 0 <= idx < len(self.speakers):
                raise UserError(f"speaker id {idx} outside 0..{len(self.speakers) - 1}")
            return idx, self.speakers[idx]
        if speaker not in self.speakers:
            known = ", ".join(self.speakers[1:11])
            raise UserError(f"unknown speaker {speaker!r} (known: {known}, ...)")
        return self.speakers.index(speaker), str(speaker)

    def knows_speaker(self, name: str) -> bool:
        """Whether ``name`` is one of the training speakers."""
        return name in self.speakers

    def label_table(self, request: GenerationRequest, n_frames: int) -> np.ndarray:
        """The request's ``(G, n_frames)`` label table (:func:`gesturegen.labels.rasterise`)."""
        try:
            return rasterise(request.timeline, request.words, n_frames, self.fps, self.schema)
        except LabelError as exc:
            raise UserError(str(exc)) from None

    def chunk_builder(
        self,
        words: Sequence[WordTiming] = (),
        timeline: Timeline | Sequence[LabelInterval] | np.ndarray | None = None,
        lookahead_s: float | None = None,
    ) -> ChunkInputBuilder:
        """A fresh per-chunk input builder for this run (:mod:`gesturegen.data.chunk_inputs`).

        Args:
            words: the words known at the start.
            timeline: the labels (a ``(G, n_out)`` table only for offline use).
            lookahead_s: audio past a chunk's window it may read (default: the run's
                ``data.stream_lookahead_s``).

        Raises:
            UserError: a timeline that does not rasterise, a missing pretrained extractor.
        """
        return ChunkInputBuilder(
            self.cfg.data,
            self.layout,
            self.vocab,
            self.schema,
            audio_stats=self.audio_stats,
            pretrained=self.pretrained,
            needed=tuple(self.required_features()),
            words=words,
            timeline=timeline,
            lookahead_s=lookahead_s,
        )

    def _checked_audio(self, request: GenerationRequest) -> np.ndarray:
        audio = np.asarray(request.audio, np.float32).reshape(-1)
        if audio.size == 0:
            raise UserError("audio is empty")
        if not np.isfinite(audio).all():
            raise UserError("audio contains NaN or inf samples")
        return audio

    def _request_builder(self, request: GenerationRequest) -> ChunkInputBuilder:
        """The builder of ``request``, fed its whole audio and ended (the offline session)."""
        audio = self._checked_audio(request)
        builder = self.chunk_builder(request.words, request.timeline)
        resampler = StreamResampler(int(request.sample_rate), self.sample_rate)
        builder.feed(resampler(audio))
        builder.feed(resampler.flush())
        builder.end(self.frames_for_samples(len(audio), int(request.sample_rate)))
        return builder

    @staticmethod
    def _chunks(builder: ChunkInputBuilder, with_labels: bool = True) -> Iterator[ChunkFeatures]:
        """Every chunk of an ended builder, computed one at a time (the buffer trimmed after
        each)."""
        for k in range(builder.plan.n_chunks):
            feats = builder.compute(k, with_labels)
            builder.release(k)
            yield feats

    def prepare(self, request: GenerationRequest) -> PreparedRequest:
        """Check the request and compute the inputs of every chunk (see
        :class:`PreparedRequest`; reused by :meth:`generate_variants` over many tables).

        Raises:
            UserError: empty or non-finite audio, a bad label table or timeline, an unknown
                speaker, a missing pretrained-feature extractor.
        """
        spk_id, spk_name = self.speaker_id(request.speaker)
        builder = self._request_builder(request)
        plan = builder.plan
        chunks = list(self._chunks(builder))
        labels = np.zeros((self.schema.n_groups, plan.n_out), np.float32)
        for c in chunks:
            _fill_labels(labels, c)
        return PreparedRequest(
            request=request,
            plan=plan,
            chunks=chunks,
            labels=labels,
            speaker_id=spk_id,
            speaker=spk_name,
            reference=lambda: self.whole_clip_features(request),
        )

    def whole_clip_features(self, request: GenerationRequest) -> dict:
        """The reference inputs of ``request`` computed over the whole clip at once, as
        ``prepare`` computes training windows (the run's loudness rule, ``clip`` included;
        pretrained speech features core by core with full context).

        Returns:
            ``{"audio_features": (total * A, F), "word_ids": (total,), "chunk_audio": (K,
            S_w), "pretrained": {field: (total, D)}}`` on the request's chunk grid.
        """
        audio = self._checked_audio(request)
        lay = self.layout
        n_out = self.frames_for_samples(len(audio), int(request.sample_rate))
        audio = resample_audio(audio, int(request.sample_rate), lay.sample_rate)
        plan = ChunkPlan.for_frames(n_out, lay)
        r = lay.audio_frames_per_motion_frame
        level = normalize_loudness(audio, lay.sample_rate, self.loudness)  # as prepare did
        feats = compute_audio_features(
            level, lay.sample_rate, self.cfg.data, n_frames=plan.total * r
        )
        if self.audio_stats is not None:
            feats = self.audio_stats.standardize(feats)
        words = list(request.words)
        return {
            "audio_features": feats,
            "word_ids": words_to_frames(words, plan.total, lay.fps, self.vocab),
            "chunk_audio": gather_windows(
                level, lay.sample_offsets(plan.starts), lay.audio_samples
            ).astype(np.float32),
            "pretrained": self._pretrained_features(audio, words, plan.total),
        }

    def _pretrained_features(
        self, audio: np.ndarray, words: Sequence[WordTiming], total: int
    ) -> dict[str, np.ndarray]:
        """``{field: (total, D) float32}`` whole-clip reference features (``audio`` at the
        model rate): text per clip, speech in pieces of whole cores of the encoder's grid
        (:meth:`PretrainedFeatures.speech_pieces`), equal to what ``prepare`` stores."""
        needed = self.required_features()
        if not needed or self.pretrained is None:
            return {}
        pieces = self.pretrained.speech_pieces(range(0, total, self.gen_frames), total, self.fps)
        out = self.pretrained.clip_features(
            list(words), audio, self.sample_rate, total, self.fps, speech_pieces=pieces
        )
        return {f: np.asarray(out[f], np.float32) for f in needed}

    def generator_inputs(
        self,
        chunks: Sequence[ChunkFeatures],
        seed: torch.Tensor,
        speaker: torch.Tensor,
        labels: torch.Tensor | None = None,
        temperature: float = 0.0,
        noise: torch.Generator | None = None,
    ) -> GeneratorInputs:
        """One generator call's inputs from per-chunk features (one row per chunk, or one
        chunk shared by every row).

        Args:
            chunks: ``B`` chunks (or one, repeated over the ``B`` rows of ``seed``).
            seed: ``(B, M, J, 3)`` model-space seed frames.
            speaker: ``(B,)`` int64 speaker ids.
            labels: ``(B, G, T)`` label rows; None: the chunks' own.
            temperature: latent noise scale (0: the means).
            noise: the RNG the noise is drawn from.
        """
        b, dev = seed.shape[0], self.device

        def stack(arrays: list[np.ndarray], dtype: torch.dtype | None = None) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(np.stack(arrays))).to(dev, dtype)
            return t.expand(b, *t.shape[1:]).contiguous() if t.shape[0] != b else t

        if labels is None:
            labels = stack([c.labels for c in chunks], torch.float32)
        pre = {f: stack([c.pretrained[f] for c in chunks]) for f in chunks[0].pretrained}
        return GeneratorInputs(
            seed=seed,
            audio_features=stack([c.audio_features for c in chunks]),
            words=stack([c.word_ids for c in chunks], torch.long),
            labels=labels.to(dev, torch.float32),
            speaker=speaker,
            audio=stack([c.audio for c in chunks]),
            text_features=pre.get(TEXT_FIELD),
            speech_features=pre.get(SPEECH_FIELD),
            temperature=temperature,
            noise=noise,
        )

    # -- generation -----------------------------------------------------------------------
    def stream(self, request: GenerationRequest) -> Iterator[MotionChunk]:
        """Yield the motion chunk by chunk as soon as each is final (inputs computed chunk
        by chunk, the audio buffer trimmed as it goes)."""
        spk_id, _ = self.speaker_id(request.speaker)
        builder = self._request_builder(request)
        loop = self._chunk_loop(
            self._chunks(builder), builder.plan, spk_id, request.temperature, request.seed
        )
        for start, dirs in loop:
            yield self.motion_chunk(start, dirs[0])

    def stream_prepared(
        self, prepared: PreparedRequest, raw: list[torch.Tensor] | None = None
    ) -> Iterator[MotionChunk]:
        """:meth:`stream` on inputs already computed by :meth:`prepare` (``raw``: see
        :meth:`_chunk_loop`)."""
        req = prepared.request
        loop = self._chunk_loop(
            prepared.chunks,
            prepared.plan,
            prepared.speaker_id,
            req.temperature,
            req.seed,
            None,
            raw,
        )
        for start, dirs in loop:
            yield self.motion_chunk(start, dirs[0])

    def generate(
        self, request: GenerationRequest, keep_raw_chunks: bool = False
    ) -> GenerationResult:
        """Generate the whole motion of ``request`` (a batch of one).

        With ``keep_raw_chunks`` the result also holds every chunk's unblended generator
        output (:attr:`GenerationResult.raw_chunks`); the motion itself is the same.
        """
        spk_id, spk_name = self.speaker_id(request.speaker)
        builder = self._request_builder(request)
        plan = builder.plan
        labels = np.zeros((self.schema.n_groups, plan.n_out), np.float32)

        def chunks() -> Iterator[ChunkFeatures]:
            for c in self._chunks(builder):
                _fill_labels(labels, c)
                yield c

        raw: list[torch.Tensor] | None = [] if keep_raw_chunks else None
        loop = self._chunk_loop(
            chunks(), plan, spk_id, request.temperature, request.seed, None, raw
        )
        parts = [self.motion_chunk(start, dirs[0]) for start, dirs in loop]
        return GenerationResult(
            positions=np.concatenate([c.positions for c in parts]),
            directions=np.concatenate([c.directions for c in parts]),
            labels=labels,
            words=list(request.words),
            fps=self.fps,
            speaker=spk_name,
            chunk_starts=plan.starts.tolist(),
            raw_chunks=None if raw is None else torch.cat(raw).cpu().numpy(),
        )

    def generate_variants(
        self, request: GenerationRequest | PreparedRequest, tables: np.ndarray
    ) -> np.ndarray:
        """Positions ``(B, T, J, 3)`` of one request under ``B`` label tables ``(B, G, T)``.

        The feature-analysis case: row ``b`` equals ``generate`` of the request with
        ``timeline=tables[b]`` up to float rounding. ``T`` is :meth:`frames_for_samples` of the
        request's audio; the tables replace the request's own ``timeline``, which must be None.

        Args:
            request: the request, or its :meth:`prepare` result (to reuse the audio, word and
                pretrained features over several batches of tables).
            tables: ``(B, G, T)`` label tables.

        Returns:
            ``(B, T, J, 3)`` float32 joint positions (neck at the origin).

        Raises:
            UserError: tables of the wrong shape, a request with a timeline, bad audio.
        """
        prepared = request if isinstance(request, PreparedRequest) else None
        if (request if prepared is None else prepared.request).timeline is not None:
            raise UserError("generate_variants takes label tables instead of a request timeline")
        if prepared is None:
            prepared = self.prepare(request)
        tables = np.asarray(tables, np.float32)
        shape = (self.schema.n_groups, prepared.n_frames)
        if tables.ndim != 3 or tables.shape[1:] != shape:
            raise UserError(f"label tables must be (B, {shape[0]}, {shape[1]}), got {tables.shape}")
        b = tables.shape[0]
        out = np.zeros((b, prepared.n_frames, self.motion_space.n_joints, 3), np.float32)
        req = prepared.request
        loop = self._chunk_loop(
            prepared.chunks, prepared.plan, prepared.speaker_id, req.temperature, req.seed, tables
        )
        for start, dirs in loop:
            out[:, start : start + dirs.shape[1]] = dirs.cpu().numpy()
        return self.motion_space.decode(out, rebone=True)

    @torch.no_grad()
    def _chunk_loop(
        self,
        chunks: Iterable[ChunkFeatures],
        plan: ChunkPlan,
        speaker_id: int,
        temperature: float,
        seed: int,
        tables: np.ndarray | None = None,
        raw: list[torch.Tensor] | None = None,
    ) -> Iterator[tuple[int, torch.Tensor]]:
        """The one offline chunk loop: ``(start, directions (B, n, J, 3))`` per final piece.

        Args:
            chunks: the inputs of every chunk in order (shared by every row).
            plan: their chunk grid.
            speaker_id: the speaker of every row.
            temperature: latent noise scale; ``seed`` seeds its RNG.
            seed: the noise seed.
            tables: ``(B, G, n_out)`` label table of every row; None: one row, the chunks'
                own label rows.
            raw: when given, the generator's output ``(B, M + N, J, 3)`` of every chunk,
                before the join, is appended to it (the evaluation of the joins).

        Yields:
            The first output frame of the piece and its model-space frames; the pieces
            tile ``[0, n_out)`` in order.
        """
        lay = self.layout
        m, n, window = lay.seed_frames, lay.gen_frames, lay.window_frames
        dev = self.device
        b = 1 if tables is None else tables.shape[0]
        ext = None
        if tables is not None:
            ext = torch.from_numpy(np.ascontiguousarray(plan.extend(tables), np.float32)).to(dev)
        speaker = torch.full((b,), speaker_id, dtype=torch.long, device=dev)
        noise = torch.Generator(device=dev).manual_seed(int(seed))
        state = torch.zeros(b, m, self.motion_space.n_joints, 3, device=dev)  # the mean pose
        pending = None  # (B, M, J, 3) frames of the previous chunk not emitted yet (its tail)
        for feats in chunks:
            s = feats.start
            labels = None if ext is None else ext[:, :, s : s + window]
            inputs = self.generator_inputs([feats], state, speaker, labels, temperature, noise)
            motion = self.run_generator(inputs)  # (B, M + N, J, 3) unblended
            if raw is not None:
                raw.append(motion)
            last = feats.index == plan.n_chunks - 1
            emit, pending = join_chunk(motion, pending, m, n, last)
            state = pending
            stop = min(plan.n_out, s + emit.shape[1])
            if stop <= s:
                break
            yield s, emit[:, : stop - s]
            if stop >= plan.n_out:
                break

    def run_generator(self, inputs: GeneratorInputs) -> torch.Tensor:
        """The generator's motion ``(B, M + N, J, 3)`` for one chunk's inputs (unblended).

        In eval mode (as :meth:`from_checkpoint` loads it) the fast path
        :meth:`GestureGenerator.infer` runs, equal to ``forward(inputs).motion`` up to float
        rounding (``docs/performance.md``); a generator in training mode runs ``forward``.
        """
        with torch_threads(self.generator_threads):
            if self.generator.training:
                with torch.no_grad():
                    return self.generator(inputs).motion
            return self.generator.infer(inputs)

    def motion_chunk(self, start: int, directions: torch.Tensor) -> MotionChunk:
        """Model-space frames ``(n, J, 3)`` -> a :class:`MotionChunk` (reboned positions)."""
        dirs = directions.cpu().numpy().astype(np.float32)
        return MotionChunk(start=start, positions=self.motion_space.decode(dirs), directions=dirs)


def _fill_labels(table: np.ndarray, chunk: ChunkFeatures) -> None:
    """Write a chunk's label rows into the ``(G, n_out)`` table of what the generator received
    (a later chunk overwrites the overlap it emits)."""
    stop = min(table.shape[1], chunk.start + chunk.labels.shape[1])
    table[:, chunk.start : stop] = chunk.labels[:, : stop - chunk.start]
