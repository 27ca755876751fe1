"""Per-chunk generator inputs from a bounded rolling audio buffer (the one input rule of inference).

Chunk ``k`` of the inference grid (:class:`~gesturegen.data.windows.ChunkPlan`: frames ``[s, s +
T)`` with ``s = k N`` and ``T = M + N``) is computed from the audio up to its *visible end*

    ``E_k = sample_offset(s) + audio_samples + round(lookahead_s * sr)``

(clipped to the end of the audio) and from nothing after it: the audio past ``E_k`` counts as
absent (zeros), even when it has arrived. ``lookahead_s`` is ``data.stream_lookahead_s``. The
offline pipeline (``generate``, ``stream``, ``generate_variants``) and the streaming session
both go through :class:`ChunkInputBuilder`, so a session fed the audio in any pieces gives the
same inputs as ``generate`` of the whole audio, by construction.

What chunk ``k`` needs, all read from the visible audio ``V_k`` (after the loudness rule):

* hand-crafted audio features of feature frames ``[s A, (s + T) A)``
  (:func:`~gesturegen.data.features.audio.compute_audio_features` on a slice that starts on
  a frame centre at least one analysis window before the first frame), standardised with the
  run's :class:`~gesturegen.data.normalization.AudioStats`;
* the chunk's waveform window ``[sample_offset(s), + audio_samples)``;
* pretrained speech features of frames ``[s, s + T)`` (the extractor's ``range_features``
  with its default past context, 4 s, on the encoder's window grid; the future ends at
  ``E_k``);
* word ids and pretrained text features from the words known when the chunk is computed
  (text vectors are contextual over all those words), on the frames ``[0, s + T + 2)``, from
  the words that reach past frame ``s - 2``;
* the label rows of ``[s, s + T)`` (the timeline rasterised on ``[0, s + T + 2)``; frames at or
  past the output length ``n_out`` repeat frame ``n_out - 1``, as :meth:`ChunkPlan.extend`).

**Loudness.** The ``clip`` rule needs the whole clip; here it becomes the causal ``window``
rule of :mod:`~gesturegen.data.features.loudness` with the run's target, cap and look-back
(``none`` stays ``none``, ``window`` stays ``window``). The gain of a sample depends on the
audio up to the end of its 0.1 s hop and on the ``window_s + 0.3`` s before; the buffer keeps
only the per-hop powers of that look-back, not the samples.

**Memory.** :class:`RollingAudio` keeps the samples from the next chunk's earliest need (its
speech context, 4 s before its start) on, plus what has been fed but not yet used; the
loudness look-back is kept as per-hop powers. Nothing grows with the duration but the words
and the timeline the caller gives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gesturegen.config import DataConfig
from gesturegen.data.features.audio import compute_audio_features, pitch_window
from gesturegen.data.features.loudness import (
    BLOCK_HOPS,
    HOP_S,
    LoudnessSettings,
    hop_powers,
    hop_samples,
    look_back_gains,
)
from gesturegen.data.features.pretrained_cache import (
    SPEECH_FIELD,
    TEXT_FIELD,
    PretrainedFeatures,
)
from gesturegen.data.features.text import Vocabulary, words_to_frame_index
from gesturegen.data.normalization import AudioStats
from gesturegen.data.windows import ChunkPlan, WindowLayout
from gesturegen.errors import UserError
from gesturegen.labels import LabelError, LabelSchema, rasterise
from gesturegen.records import LabelInterval, Timeline, WordTiming

LABEL_SLACK = 2  # frames past a chunk's end that words and labels are rasterised over
SPEECH_RATE = 16000  # the pretrained speech encoders' rate


@dataclass
class ChunkFeatures:
    """The inputs of one chunk, without a batch axis (``T = M + N``).

    Attributes:
        index: chunk number ``k``.
        start: first frame ``s = k N``.
        audio_features: ``(T * A, F)`` float32 standardised audio features.
        word_ids: ``(T,)`` int64 word id per frame.
        audio: ``(S_w,)`` float32 loudness-normalised waveform window (zeros past the end).
        pretrained: ``{field: (T, D)}`` float32 pretrained features the generator takes.
        labels: ``(G, T)`` float32 label rows, or None when the caller supplies tables.
    """

    index: int
    start: int
    audio_features: np.ndarray
    word_ids: np.ndarray
    audio: np.ndarray
    pretrained: dict[str, np.ndarray]
    labels: np.ndarray | None


def streaming_loudness(settings: LoudnessSettings) -> LoudnessSettings:
    """The causal rule used for a run's loudness ``settings``: ``clip`` -> ``window`` (same
    target, cap and look-back); ``window`` and ``none`` unchanged."""
    if settings.mode != "clip":
        return settings
    return LoudnessSettings("window", settings.target_db, settings.max_gain_db, settings.window_s)


class StreamResampler:
    """Mono audio at ``rate`` -> ``target`` Hz piece by piece (soxr's streaming resampler).

    The identity when the rates agree. The output of any split of the input is the same
    (soxr keeps its filter state between pieces); :meth:`flush` returns the tail at the end.
    """

    def __init__(self, rate: int, target: int):
        self.rate, self.target = int(rate), int(target)
        self._stream = None
        if self.rate != self.target:
            import soxr

            self._stream = soxr.ResampleStream(self.rate, self.target, 1, "float32", "HQ")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``(S,)`` float32 at ``rate`` -> the resampled samples now available."""
        x = np.asarray(x, np.float32)
        if self._stream is None:
            return x
        return np.asarray(self._stream.resample_chunk(x, last=False), np.float32).reshape(-1)

    def flush(self) -> np.ndarray:
        """The samples still held by the filter (call once, at the end)."""
        if self._stream is None:
            return np.zeros(0, np.float32)
        tail = self._stream.resample_chunk(np.zeros(0, np.float32), last=True)
        return np.asarray(tail, np.float32).reshape(-1)


class RollingAudio:
    """Raw audio at the model rate, kept from an absolute sample index on (bounded).

    Attributes:
        start: absolute index of the first sample held.
        fed: samples appended so far (absolute end).
    """

    def __init__(self) -> None:
        self._buf = np.zeros(0, np.float32)
        self._pieces: list[np.ndarray] = []
        self.start = 0
        self.fed = 0

    def append(self, x: np.ndarray) -> None:
        """Add ``(S,)`` float32 samples at the end."""
        if len(x):
            self._pieces.append(np.asarray(x, np.float32))
            self.fed += len(x)

    @property
    def held(self) -> int:
        """Samples held in memory (the bounded-buffer measure)."""
        return self.fed - self.start

    def _consolidate(self) -> None:
        if self._pieces:
            self._buf = np.concatenate([self._buf, *self._pieces])
            self._pieces = []

    def read(self, lo: int, hi: int) -> np.ndarray:
        """Samples ``[lo, hi)`` (absolute; zeros past :attr:`fed`), float32 ``(hi - lo,)``.

        Raises:
            RuntimeError: ``lo`` lies before :attr:`start` (already dropped).
        """
        if lo < self.start:
            raise RuntimeError(f"audio before sample {self.start} was dropped (asked {lo})")
        self._consolidate()
        out = np.zeros(max(0, hi - lo), np.float32)
        got = self._buf[lo - self.start : max(lo, min(hi, self.fed)) - self.start]
        out[: len(got)] = got
        return out

    def drop_before(self, index: int) -> None:
        """Forget the samples before absolute ``index`` (no-op when already dropped)."""
        index = min(int(index), self.fed)
        if index <= self.start:
            return
        self._consolidate()
        self._buf = self._buf[index - self.start :]  # a view: the next append copies the rest
        self.start = index


class CausalLoudness:
    """The ``window`` loudness rule evaluated on a rolling buffer (per-hop powers cached).

    :meth:`gain` gives the per-sample gain that
    :func:`~gesturegen.data.features.loudness.normalize_loudness` in ``window`` mode gives the
    audio ``raw[:end]``, for samples ``[lo, end)``, from the samples held by the buffer and
    the cached powers of earlier hops. ``none`` gives ones.

    Args:
        settings: the rule (``window`` or ``none``; see :func:`streaming_loudness`).
        sample_rate: rate of the audio.
    """

    def __init__(self, settings: LoudnessSettings, sample_rate: int):
        if settings.mode == "clip":
            raise ValueError("the clip rule needs the whole clip; use streaming_loudness()")
        self.settings = settings
        self.sr = int(sample_rate)
        self.hop = hop_samples(self.sr)
        self.look = max(1, int(round(settings.window_s / HOP_S)))  # W blocks of look-back
        self._powers = np.zeros(0)  # powers of complete hops [_p0, _p0 + len)
        self._p0 = 0

    @property
    def history_hops(self) -> int:
        """Hops of power before a hop that its gain and the previous hop's depend on."""
        return self.look + BLOCK_HOPS

    def _extend(self, audio: RollingAudio, upto_hop: int) -> None:
        """Cache the powers of the complete hops before ``upto_hop``."""
        have = self._p0 + len(self._powers)
        if upto_hop <= have:
            return
        seg = audio.read(have * self.hop, upto_hop * self.hop)
        self._powers = np.concatenate([self._powers, hop_powers(seg, self.sr)])

    def forget_before(self, audio: RollingAudio, hop: int) -> None:
        """Cache powers up to ``hop`` (their samples may be dropped next) and forget those
        older than ``history_hops`` before it."""
        hop = min(int(hop), audio.fed // self.hop)
        self._extend(audio, hop)
        keep = max(self._p0, hop - self.history_hops)
        self._powers = self._powers[keep - self._p0 :].copy()
        self._p0 = keep

    def _power_range(self, audio: RollingAudio, a: int, b: int, end: int) -> np.ndarray:
        """Powers ``(b - a,)`` of hops ``[a, b)`` of ``raw[:end]`` (the last one may be partial)."""
        full = end // self.hop  # hops complete within raw[:end]
        self._extend(audio, min(b, full))
        out = np.zeros(b - a)
        lo = max(a, self._p0)
        hi = min(b, full)
        if a < self._p0:
            raise RuntimeError(f"hop powers before hop {self._p0} were dropped (asked {a})")
        if hi > lo:
            out[lo - a : hi - a] = self._powers[lo - self._p0 : hi - self._p0]
        if b > full and full * self.hop < end:  # the partial hop at the end
            out[full - a] = hop_powers(audio.read(full * self.hop, end), self.sr)[0]
        return out

    def _hop_gains(self, audio: RollingAudio, a: int, b: int, end: int) -> np.ndarray:
        """Linear gains ``(b - a,)`` of hops ``[a, b)`` of ``raw[:end]`` (``window_hop_gains``)."""
        w = self.look
        first = max(0, a - w + 1 - (BLOCK_HOPS - 1))  # earliest hop any needed block reads
        powers = self._power_range(audio, first, b, end)
        # blocks j in [a - w + 1, b): mean of hops j - 3 .. j (fewer at the clip start)
        j = np.arange(a - w + 1, b)
        padded = np.concatenate([np.zeros(BLOCK_HOPS - 1), powers])  # index 0 <-> hop first - 3
        base = j - first  # index of hop j - 3 in padded
        total = np.zeros(len(j))
        valid = j >= 0
        for k in range(BLOCK_HOPS):
            idx = base + k
            total[valid] += padded[idx[valid]]
        blocks = np.where(valid, total / np.clip(j + 1, 1, BLOCK_HOPS), np.nan)
        look = np.lib.stride_tricks.sliding_window_view(blocks, w)  # (b - a, w)
        return look_back_gains(look, self.settings)

    def gain(self, audio: RollingAudio, lo: int, end: int) -> np.ndarray:
        """Per-sample gain ``(end - lo,)`` float64 of ``raw[:end]`` at samples ``[lo, end)``.

        A falling gain applies at once to its hop, a rising one ramps over the hop (the
        ``window`` mode's rule).
        """
        if self.settings.mode == "none" or end <= lo:
            return np.ones(max(0, end - lo))
        h0, h1 = lo // self.hop, (end - 1) // self.hop + 1  # hops [h0, h1) hold the samples
        if h0 == 0:  # the first hop takes its own gain at once
            g = self._hop_gains(audio, 0, h1, end)
            prev = np.concatenate([g[:1], g[:-1]])
        else:  # hops [h0 - 1, h1): the one before gives the first hop's starting gain
            g_all = self._hop_gains(audio, h0 - 1, h1, end)
            prev, g = g_all[:-1], g_all[1:]
        prev = np.minimum(prev, g)  # falls at once
        frac = (np.arange(self.hop) + 1) / self.hop
        per_sample = (prev[:, None] + (g - prev)[:, None] * frac[None, :]).reshape(-1)
        return per_sample[lo - h0 * self.hop : end - h0 * self.hop]


class ChunkInputBuilder:
    """Audio in (pieces at the model rate), per-chunk inputs out (module doc).

    Args:
        data: the run's data config (feature settings and ``stream_lookahead_s``).
        layout: the chunk geometry.
        vocab: the word vocabulary.
        schema: the label schema.
        audio_stats: loudness rule and feature statistics (None: none of either).
        pretrained: the pretrained extractors (None: none).
        needed: pretrained fields the generator takes.
        words: the words known at the start.
        timeline: labels to steer with (a timeline, label intervals, a ``(G, n_out)`` table for
            offline use, or None).
        lookahead_s: visible audio past a chunk's window (default ``data.stream_lookahead_s``).

    Raises:
        UserError: a timeline that does not rasterise, a missing pretrained extractor.
    """

    def __init__(
        self,
        data: DataConfig,
        layout: WindowLayout,
        vocab: Vocabulary,
        schema: LabelSchema,
        audio_stats: AudioStats | None = None,
        pretrained: PretrainedFeatures | None = None,
        needed: Sequence[str] = (),
        words: Sequence[WordTiming] = (),
        timeline: Timeline | Sequence[LabelInterval] | np.ndarray | None = None,
        lookahead_s: float | None = None,
    ):
        self.data, self.layout, self.vocab, self.schema = data, layout, vocab, schema
        self.audio_stats = audio_stats
        self.needed = tuple(needed)
        have = {} if pretrained is None else pretrained.dims
        lacking = [f for f in self.needed if f not in have]
        if lacking:
            raise UserError(
                f"the generator takes pretrained {', '.join(lacking)} but the "
                "pipeline has no extractor for them (load it with "
                "GesturePipeline.from_checkpoint)"
            )
        self.pretrained = pretrained
        look = data.stream_lookahead_s if lookahead_s is None else float(lookahead_s)
        self.lookahead = int(round(look * layout.sample_rate))
        settings = LoudnessSettings("none") if audio_stats is None else audio_stats.loudness
        self.loudness = CausalLoudness(streaming_loudness(settings), layout.sample_rate)
        self.audio = RollingAudio()
        self.ended = False
        self.n_out: int | None = None
        self._words: list[WordTiming] = []
        self._times = np.zeros((0, 2))  # (W, 2) start, end of every known word
        self._ids = np.zeros(0, np.int64)  # (W,) vocabulary id of every known word
        self._vectors: np.ndarray | None = None
        self.timeline = None
        self.add_words(words)
        if TEXT_FIELD in self.needed:
            self._text_vectors()  # at the start, not in the first chunk's latency
        self.set_timeline(timeline)
        sr, afps = layout.sample_rate, layout.audio_fps
        self._period = afps // math.gcd(sr, afps)  # frames whose centre is a whole sample
        half = max(data.audio_window, pitch_window(data)) // 2 + 1
        self._feature_context = int(math.ceil(half * afps / sr)) + 2  # frames before a chunk
        self._speech_past = 0.0
        if SPEECH_FIELD in self.needed:
            self._speech_past = float(pretrained.sources[SPEECH_FIELD].extractor.context_s)

    # -- inputs that arrive -------------------------------------------------------------
    @property
    def words(self) -> list[WordTiming]:
        """The words known so far."""
        return list(self._words)

    def add_words(self, words: Sequence[WordTiming]) -> None:
        """Add words: they reach every chunk computed afterwards (the text vectors, contextual
        over all known words, are recomputed before the next chunk)."""
        words = list(words)
        if not words:
            return
        self._words.extend(words)
        times = np.array([(w.start, w.end) for w in words], np.float64).reshape(-1, 2)
        self._times = np.concatenate([self._times, times])
        ids = np.array([self.vocab.encode(w.word) for w in words], np.int64)
        self._ids = np.concatenate([self._ids, ids])
        self._vectors = None

    def _text_vectors(self) -> np.ndarray:
        """``(W, Dt)`` contextual vectors of the known words, in order (computed when words
        changed), through :meth:`PretrainedFeatures.clip_features`, the one entry point of the
        extractors: each word gets its own frame of a 1 fps grid, and no audio."""
        if self._vectors is None:
            n = len(self._words)
            grid = [WordTiming(float(i), i + 0.5, w.word) for i, w in enumerate(self._words)]
            out = self.pretrained.clip_features(
                grid, np.zeros(0, np.float32), SPEECH_RATE, n, 1.0, speech_pieces=[(0, n)]
            )
            self._vectors = np.asarray(out[TEXT_FIELD], np.float32)
        return self._vectors

    def set_timeline(self, timeline) -> None:
        """Replace the labels for the chunks not computed yet (checked at once)."""
        if isinstance(timeline, np.ndarray):
            table = np.asarray(timeline, np.float32)
            if table.ndim != 2 or table.shape[0] != self.schema.n_groups:
                raise UserError(
                    f"label table must be ({self.schema.n_groups}, T), got {table.shape}"
                )
        elif timeline is not None:
            self._rasterise(timeline, 1)  # raises on unknown groups, values or words
        self.timeline = timeline

    def feed(self, samples: np.ndarray) -> None:
        """Audio at the model rate, ``(S,)`` float32."""
        self.audio.append(samples)

    def end(self, n_out: int) -> None:
        """No more audio; the output has ``n_out`` frames.

        Raises:
            UserError: a ``(G, T)`` table whose ``T`` is not ``n_out``.
        """
        self.ended, self.n_out = True, int(n_out)
        if isinstance(self.timeline, np.ndarray) and self.timeline.shape[1] != self.n_out:
            raise UserError(
                f"label table must be ({self.schema.n_groups}, {self.n_out}), "
                f"got {self.timeline.shape}"
            )

    # -- the chunk grid -----------------------------------------------------------------
    @property
    def plan(self) -> ChunkPlan | None:
        """The chunk grid (known after :meth:`end`)."""
        return None if self.n_out is None else ChunkPlan.for_frames(self.n_out, self.layout)

    def chunk_start(self, k: int) -> int:
        """First frame of chunk ``k``."""
        return k * self.layout.gen_frames

    def visible_end(self, k: int) -> int:
        """``E_k``: samples chunk ``k`` may read (before clipping to the audio end)."""
        lay = self.layout
        off = int(lay.sample_offsets(np.array([self.chunk_start(k)]))[0])
        return off + lay.audio_samples + self.lookahead

    def ready_at(self, k: int) -> int:
        """Samples that must have arrived before chunk ``k`` is computed without the end:
        its visible end, and at least one frame past its window plus two samples, so that
        the next chunk is known to exist (a chunk computed before :meth:`end` is never the
        last one; the last is computed once the output length is known)."""
        lay = self.layout
        after = int(
            math.ceil((self.chunk_start(k) + lay.window_frames + 1) * lay.sample_rate / lay.fps)
        )
        return max(self.visible_end(k), after + 2)

    def can_compute(self, k: int) -> bool:
        """Whether chunk ``k`` exists and its audio is all here."""
        if self.ended:
            return k < self.plan.n_chunks
        return self.audio.fed >= self.ready_at(k)

    def first_need(self, k: int) -> int:
        """The earliest sample chunk ``k`` reads (what the buffer must still hold)."""
        lay = self.layout
        s = self.chunk_start(k)
        f0 = s * lay.audio_frames_per_motion_frame
        j0 = self._feature_start(f0)
        feat = int(round(j0 * lay.sample_rate / lay.audio_fps))
        off = int(lay.sample_offsets(np.array([s]))[0])
        speech = off
        if self._speech_past > 0:
            speech = int(math.floor((s / lay.fps - self._speech_past) * lay.sample_rate)) - 1
        return max(0, min(feat, off, speech))

    def _feature_start(self, f0: int) -> int:
        """First feature frame computed for a chunk whose frames start at ``f0``: a frame with
        a whole-sample centre, far enough back that ``f0``'s window (and the onset difference)
        sees only real audio; 0 near the clip start."""
        j0 = f0 - self._feature_context
        j0 -= j0 % self._period
        return max(0, j0)

    def release(self, k: int) -> None:
        """Chunk ``k`` is computed: drop what only it and earlier chunks needed."""
        keep = self.first_need(k + 1)
        hop = keep // self.loudness.hop
        self.loudness.forget_before(self.audio, hop)
        self.audio.drop_before(hop * self.loudness.hop)

    # -- one chunk ----------------------------------------------------------------------
    def compute(self, k: int, with_labels: bool = True) -> ChunkFeatures:
        """The inputs of chunk ``k`` (only when :meth:`can_compute`)."""
        lay = self.layout
        m_n, a_per = lay.window_frames, lay.audio_frames_per_motion_frame
        s = self.chunk_start(k)
        end = self.visible_end(k)
        if self.ended:
            end = min(end, self.audio.fed)
        lo = self.first_need(k)
        raw = self.audio.read(lo, end)
        level = (raw * self.loudness.gain(self.audio, lo, end)).astype(np.float32)

        f0 = s * a_per
        j0 = self._feature_start(f0)
        c0 = int(round(j0 * lay.sample_rate / lay.audio_fps)) - lo
        feats = compute_audio_features(
            level[c0:], lay.sample_rate, self.data, n_frames=(s + m_n) * a_per - j0
        )[f0 - j0 :]
        if self.audio_stats is not None:
            feats = self.audio_stats.standardize(feats)

        off = int(lay.sample_offsets(np.array([s]))[0]) - lo
        window = np.zeros(lay.audio_samples, np.float32)
        got = level[off : off + lay.audio_samples]
        window[: len(got)] = got

        n_ref = s + m_n + LABEL_SLACK
        index = self._word_index(s, n_ref)  # (T,) index into the known words, -1: none
        hit = index >= 0
        pretrained: dict[str, np.ndarray] = {}
        if SPEECH_FIELD in self.needed:
            pretrained[SPEECH_FIELD] = self._speech(level, lo, end, s)
        if TEXT_FIELD in self.needed:
            vectors = self._text_vectors()
            rows = np.zeros((m_n, vectors.shape[1]), np.float32)
            rows[hit] = vectors[index[hit]]
            pretrained[TEXT_FIELD] = rows
        word_ids = np.zeros(m_n, np.int64)  # 0: padding / silence
        word_ids[hit] = self._ids[index[hit]]
        return ChunkFeatures(
            index=k,
            start=s,
            audio_features=np.ascontiguousarray(feats, np.float32),
            word_ids=word_ids,
            audio=window,
            pretrained=pretrained,
            labels=self._labels(s, n_ref) if with_labels else None,
        )

    def _word_index(self, s: int, n_ref: int) -> np.ndarray:
        """Per frame of ``[s, s + T)`` the index of the known word sounding there, else -1.

        :func:`~gesturegen.data.features.text.words_to_frame_index` on the frames ``[0,
        n_ref)``, over the words that reach past frame ``s - 2`` and start by frame ``n_ref``
        (in their order), so the cost does not grow with the words before the chunk.
        """
        fps = self.layout.fps
        t = self._times
        sel = np.flatnonzero((t[:, 1] >= (s - LABEL_SLACK) / fps) & (t[:, 0] <= n_ref / fps))
        local = words_to_frame_index([self._words[i] for i in sel], n_ref, fps)
        local = local[s : s + self.layout.window_frames]
        return np.where(local >= 0, sel[np.maximum(local, 0)] if len(sel) else -1, -1)

    def _speech(self, level: np.ndarray, lo: int, end: int, s: int) -> np.ndarray:
        """Speech features ``(T, Ds)`` of frames ``[s, s + T)`` from ``level`` (samples
        ``[lo, end)``), placed on the encoder's window grid of the whole clip."""
        lay = self.layout
        ex = self.pretrained.sources[SPEECH_FIELD].extractor
        fps = lay.fps
        if lay.sample_rate != SPEECH_RATE:  # pragma: no cover - the project runs at 16 kHz
            raise UserError(f"pretrained speech features need {SPEECH_RATE} Hz audio")
        core = ex.core_frames(fps)
        # shift by whole cores, so the grid windows stay where the whole clip has them; one
        # core earlier than the chunk's, so no window that reads the chunk starts before 0
        q = max(0, s // core - 1)
        # and not after the first sample held (short cores: data.speech_window_s < 30)
        q = min(q, lo * fps // (core * SPEECH_RATE))
        while q > 0 and (q * core * SPEECH_RATE) % fps:
            q -= 1
        shift_f = q * core
        shift = shift_f * SPEECH_RATE // fps
        clip = np.zeros(end - shift, np.float32)
        clip[lo - shift :] = level
        a, t = s - shift_f, lay.window_frames
        out = self.pretrained.clip_features(
            [], clip, SPEECH_RATE, t, fps, speech_pieces=[(a, a + t)]
        )
        return np.asarray(out[SPEECH_FIELD], np.float32)

    def _rasterise(self, timeline, n_frames: int) -> np.ndarray:
        try:
            return rasterise(timeline, self._words, n_frames, self.layout.fps, self.schema)
        except LabelError as exc:
            raise UserError(str(exc)) from None

    def _labels(self, s: int, n_ref: int) -> np.ndarray:
        """Label rows ``(G, T)`` of frames ``[s, s + T)``."""
        m_n = self.layout.window_frames
        if isinstance(self.timeline, np.ndarray):
            return np.ascontiguousarray(self.plan.extend(self.timeline)[:, s : s + m_n])
        if self.timeline is None:  # unannotated: what rasterise gives, without the O(s) table
            return self._rasterise(None, m_n)
        rows = self._rasterise(self.timeline, n_ref)[:, s : s + m_n].copy()
        if self.n_out is not None and self.n_out < s + m_n:
            rows[:, self.n_out - s :] = rows[:, self.n_out - s - 1 : self.n_out - s]
        return rows
