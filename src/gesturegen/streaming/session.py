"""The streaming session: one incremental generation, and batched steps over many.

A :class:`StreamSession` is fed mono audio pieces (and words as they become known, and label
edits) and hands out every motion chunk as soon as it is final. Its inputs come from the one
per-chunk rule of :mod:`gesturegen.data.chunk_inputs` (the same builder that
:meth:`~gesturegen.pipeline.GesturePipeline.generate` runs over the whole audio), and its joins
from :func:`~gesturegen.pipeline.join_chunk`, so the motion of any split of the audio equals
``generate`` of the whole audio with the same words, timeline, speaker and seed.

Chunk ``k`` is ready once the audio up to its visible end (its window end plus
``data.stream_lookahead_s``, and at least one frame past the window, so that the next chunk is
known to exist) has been fed, or after :meth:`StreamSession.end`. A chunk hands out its first
``N`` frames (its last ``M`` seed the next chunk); the last chunk, computed after the end,
hands out all of its frames up to the output length.

Two ways to run the generator: :meth:`StreamSession.poll` (every ready step, batch of one), or
:func:`step_batch` (one forward for all ready sessions at temperature 0, the server's loop).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from gesturegen.data.chunk_inputs import StreamResampler
from gesturegen.data.features.audio import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE
from gesturegen.errors import UserError
from gesturegen.models.generator import GeneratorInputs
from gesturegen.pipeline import GesturePipeline, MotionChunk, check_temperature, join_chunk
from gesturegen.records import Timeline, WordTiming


def _checked_words(words: Sequence[WordTiming]) -> list[WordTiming]:
    """Words as :class:`WordTiming` (``(start, end, word)`` triples accepted).

    Raises:
        UserError: an entry that is not a word timing with finite times and ``end >= start``.
    """
    out = []
    for i, w in enumerate(words):
        if not isinstance(w, WordTiming):
            try:
                start, end, word = w
                w = WordTiming(float(start), float(end), str(word))
            except (TypeError, ValueError):
                raise UserError(f"words[{i}]: expected (start, end, word), got {w!r}") from None
        if not (np.isfinite(w.start) and np.isfinite(w.end) and w.end >= w.start):
            raise UserError(f"words[{i}]: times must be finite with end >= start, got {w}")
        out.append(w)
    return out


def _checked_timeline(timeline: object) -> Timeline | None:
    if timeline is None or isinstance(timeline, Timeline):
        return timeline
    raise UserError(
        f"a stream's labels must be a parsed timeline or None, got {type(timeline).__name__}"
    )


class StreamSession:
    """One incremental generation: audio pieces in, final motion chunks out (batch of one).

    Args:
        pipeline: the loaded run.
        sample_rate: rate of the audio pieces (resampled to the model's rate as they come).
        words: word timings known at the start (seconds from the stream start).
        timeline: the labels to steer with, or None (unannotated).
        speaker: speaker name or id (None: the unknown speaker).
        seed: seed of the latent noise at ``temperature > 0``.
        temperature: latent noise scale (0: the means).

    Raises:
        UserError: a bad sample rate, speaker, timeline or temperature (checked at once).
    """

    def __init__(
        self,
        pipeline: GesturePipeline,
        *,
        sample_rate: int,
        words: Sequence[WordTiming] = (),
        timeline: Timeline | None = None,
        speaker: str | int | None = None,
        seed: int = 0,
        temperature: float = 0.0,
    ) -> None:
        ok = isinstance(sample_rate, (int, np.integer)) and not isinstance(sample_rate, bool)
        if not ok or not MIN_SAMPLE_RATE <= int(sample_rate) <= MAX_SAMPLE_RATE:
            raise UserError(
                f"sample rate must be a whole number of Hz in {MIN_SAMPLE_RATE}-"
                f"{MAX_SAMPLE_RATE}, got {sample_rate!r}"
            )
        self.pipeline = pipeline
        self.sample_rate = int(sample_rate)
        self.temperature = check_temperature(temperature)
        self.speaker_id, self.speaker = pipeline.speaker_id(speaker)
        self.seed = int(seed)
        self._builder = pipeline.chunk_builder(_checked_words(words), _checked_timeline(timeline))
        self._resampler = StreamResampler(self.sample_rate, pipeline.sample_rate)
        dev = pipeline.device
        self._noise = torch.Generator(device=dev).manual_seed(self.seed)
        self._speaker_t = torch.full((1,), self.speaker_id, dtype=torch.long, device=dev)
        m, j = pipeline.seed_frames, pipeline.motion_space.n_joints
        self._state = torch.zeros(1, m, j, 3, device=dev)  # the seed of the next chunk
        self._pending: torch.Tensor | None = None  # (1, M, J, 3) the last chunk's tail
        self._k = 0  # next chunk
        self._awaiting: int | None = None  # chunk whose inputs are out, motion not back yet
        self._n_in = 0  # input samples fed (at sample_rate)
        self._emitted = 0

    # -- input ------------------------------------------------------------------------------
    def feed(self, samples: np.ndarray) -> None:
        """Add mono audio at ``sample_rate``: float in [-1, 1] or int16 (scaled by 1/32768).

        Raises:
            UserError: after :meth:`end`, not one-dimensional, another dtype, NaN or inf.
        """
        if self._builder.ended:
            raise UserError("audio fed after the end of the stream")
        x = np.asarray(samples)
        if x.ndim != 1:
            raise UserError(f"audio pieces must be mono (S,), got shape {x.shape}")
        if x.dtype == np.int16:
            x = x.astype(np.float32) / 32768.0
        elif np.issubdtype(x.dtype, np.floating):
            x = x.astype(np.float32)
            if not np.isfinite(x).all():
                raise UserError("audio contains NaN or inf samples")
        else:
            raise UserError(f"audio pieces must be float or int16, got {x.dtype}")
        self._n_in += len(x)
        self._builder.feed(self._resampler(x))

    def add_words(self, words: Sequence[WordTiming]) -> None:
        """Words as they become known; they reach the chunks not computed yet."""
        self._builder.add_words(_checked_words(words))

    def set_timeline(self, timeline: Timeline | None) -> None:
        """Replace the labels for the chunks not computed yet (checked at once)."""
        self._builder.set_timeline(_checked_timeline(timeline))

    def end(self) -> None:
        """No more audio: the output length becomes known.

        Raises:
            UserError: called twice, or no audio was fed.
        """
        if self._builder.ended:
            raise UserError("the stream has already ended")
        if self._n_in == 0:
            raise UserError("the stream ended without audio")
        self._builder.feed(self._resampler.flush())
        self._builder.end(self.pipeline.frames_for_samples(self._n_in, self.sample_rate))

    # -- state ------------------------------------------------------------------------------
    @property
    def frames_emitted(self) -> int:
        """Output frames handed out so far."""
        return self._emitted

    @property
    def n_frames(self) -> int | None:
        """Total output frames, known after :meth:`end`: ``round(duration * fps)``."""
        return self._builder.n_out

    @property
    def done(self) -> bool:
        """Ended and every frame emitted."""
        return self._builder.ended and self._emitted >= self._builder.n_out

    @property
    def buffered_samples(self) -> int:
        """Audio samples (model rate) the rolling buffer holds now."""
        return self._builder.audio.held

    def ready(self) -> bool:
        """True when :meth:`next_inputs` can be called now."""
        return self._awaiting is None and self._builder.can_compute(self._k)

    # -- one step ---------------------------------------------------------------------------
    def next_inputs(self) -> GeneratorInputs:
        """The ``B = 1`` generator inputs of the next chunk (only when :meth:`ready`).

        Raises:
            RuntimeError: not ready (audio missing, or the last inputs not accepted yet).
        """
        if not self.ready():
            raise RuntimeError("next_inputs() called on a session that is not ready")
        feats = self._builder.compute(self._k)
        self._builder.release(self._k)
        self._awaiting = self._k
        return self.pipeline.generator_inputs(
            [feats], self._state, self._speaker_t, None, self.temperature, self._noise
        )

    def accept(self, motion: torch.Tensor) -> list[MotionChunk]:
        """The generator's output ``(1, M + N, J, 3)`` for the last :meth:`next_inputs` ->
        the chunks now final (may be ``[]``).

        Raises:
            RuntimeError: no inputs are waiting for their motion; ValueError: wrong shape.
        """
        if self._awaiting is None:
            raise RuntimeError("accept() without next_inputs()")
        p = self.pipeline
        m, n = p.seed_frames, p.gen_frames
        want = (1, m + n, p.motion_space.n_joints, 3)
        if tuple(motion.shape) != want:
            raise ValueError(f"expected motion {want}, got {tuple(motion.shape)}")
        k, self._awaiting = self._awaiting, None
        b = self._builder
        last = b.ended and k == b.plan.n_chunks - 1  # only an ended builder computes the last
        emit, self._pending = join_chunk(motion, self._pending, m, n, last)
        self._state = self._pending
        self._k = k + 1
        start = k * n
        stop = start + emit.shape[1] if b.n_out is None else min(b.n_out, start + emit.shape[1])
        if stop <= start:
            return []
        self._emitted = stop
        return [p.motion_chunk(start, emit[0, : stop - start])]

    def poll(self) -> list[MotionChunk]:
        """Run every ready step alone (batch of one) and return the chunks now final."""
        out: list[MotionChunk] = []
        while self.ready():
            inputs = self.next_inputs()
            out += self.accept(self.pipeline.run_generator(inputs))
        return out


def _concat_inputs(parts: Sequence[GeneratorInputs]) -> GeneratorInputs:
    """``B = 1`` inputs of several sessions (temperature 0) -> one batch."""

    def cat(name: str) -> torch.Tensor | None:
        values = [getattr(p, name) for p in parts]
        return None if values[0] is None else torch.cat(values)

    return GeneratorInputs(
        seed=cat("seed"),
        audio_features=cat("audio_features"),
        words=cat("words"),
        labels=cat("labels"),
        speaker=cat("speaker"),
        audio=cat("audio"),
        text_features=cat("text_features"),
        speech_features=cat("speech_features"),
    )


def step_batch(
    pipeline: GesturePipeline, sessions: Sequence[StreamSession]
) -> list[list[MotionChunk]]:
    """One batched generator forward over every ready session (its chunks per session, in
    order; [] for sessions that were not ready). Sessions with temperature 0 share one forward;
    a session with temperature > 0 runs alone (its noise generator is its own), so a session's
    output never depends on who it was batched with.

    Raises:
        ValueError: a session of another pipeline.
    """
    if any(s.pipeline is not pipeline for s in sessions):
        raise ValueError("every session must belong to the pipeline that steps it")
    out: list[list[MotionChunk]] = [[] for _ in sessions]
    ready = [i for i, s in enumerate(sessions) if s.ready()]
    shared = [i for i in ready if sessions[i].temperature == 0]
    alone = [i for i in ready if sessions[i].temperature > 0]
    if shared:
        inputs = _concat_inputs([sessions[i].next_inputs() for i in shared])
        motion = pipeline.run_generator(inputs)  # (B, M + N, J, 3)
        for row, i in enumerate(shared):
            out[i] += sessions[i].accept(motion[row : row + 1])
    for i in alone:
        out[i] += sessions[i].accept(pipeline.run_generator(sessions[i].next_inputs()))
    return out
