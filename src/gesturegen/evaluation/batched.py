"""Batched generation of one audio segment under several label tables (feature analysis).

:func:`generate_label_variants` is :meth:`GesturePipeline.generate` for ``B`` label tables at
once: the same chunk grid (chunks of ``M + N`` frames starting every ``N`` frames, each seeded
with the last ``M`` frames of the previous chunk, the first with the mean pose), the same
join rule (``pipeline.continue_chunk``) and the same audio, word and speaker inputs, with a
batch axis over the label tables. The generator is in eval mode (no sampling), so each row
equals a separate ``generate`` call up to float rounding (tested).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from gesturegen.data.features.audio import compute_audio_features, resample_audio
from gesturegen.data.features.text import words_to_frames
from gesturegen.data.windows import gather_windows, sample_offsets, window_audio_samples
from gesturegen.errors import UserError
from gesturegen.models.generator import GeneratorInputs
from gesturegen.pipeline import continue_chunk
from gesturegen.records import WordTiming
from gesturegen.skeleton import UPPER_BODY, directions_to_positions


def segment_frames(pipe, n_samples: int, sr: int) -> int:
    """Frames the pipeline generates for ``n_samples`` of audio at ``sr``."""
    d = pipe.cfg.data
    n = len(resample_audio(np.zeros(n_samples, np.float32), sr, d.sample_rate))
    return pipe.n_frames_for(n / d.sample_rate)


@torch.no_grad()
def generate_label_variants(
    pipe,
    audio: np.ndarray,
    sr: int,
    words: Sequence[WordTiming],
    tables: np.ndarray,
    speaker: str | int | None = None,
    seed: int = 0,
) -> np.ndarray:
    """Positions ``(B, T, J, 3)`` for ``B`` label tables ``(B, G, T)`` of the same segment.

    Args:
        pipe: a :class:`~gesturegen.pipeline.GesturePipeline`.
        audio: ``(S,)`` mono waveform at ``sr``.
        sr: its sample rate.
        words: word timings in seconds from the segment start.
        tables: ``(B, G, T)`` label tables, ``T`` = :func:`segment_frames`.
        speaker: speaker name or id (pipeline default when None).
        seed: torch seed set before generation (as ``generate``).

    Returns:
        ``(B, T, J, 3)`` float32 joint positions (neck at the origin).
    """
    d = pipe.cfg.data
    audio = np.asarray(audio, np.float32).reshape(-1)
    if audio.size == 0:
        raise UserError("audio is empty")
    audio = resample_audio(audio, int(sr), d.sample_rate)
    n_out = pipe.n_frames_for(len(audio) / d.sample_rate)
    tables = np.asarray(tables, np.float32)
    g = pipe.schema.n_groups
    if tables.ndim != 3 or tables.shape[1:] != (g, n_out):
        raise UserError(f"label tables must be (B, {g}, {n_out}), got {tables.shape}")
    b = tables.shape[0]
    m, n = pipe.seed_frames, pipe.gen_frames
    window = m + n
    n_chunks = max(1, math.ceil(max(n_out - m, 1) / n))
    total = (n_chunks - 1) * n + window
    r = d.audio_frames_per_motion_frame
    feats = compute_audio_features(audio, d.sample_rate, d, n_frames=total * r)
    word_ids = words_to_frames(list(words), total, pipe.fps, pipe.vocab)
    if total > n_out:
        tables = np.concatenate([tables, np.repeat(tables[:, :, -1:], total - n_out, 2)], 2)
    starts = np.arange(n_chunks) * n
    chunk_audio = gather_windows(audio, sample_offsets(starts, d), window_audio_samples(d))
    spk_id, _ = pipe.speaker_id(speaker)
    dev = pipe.device
    j = UPPER_BODY.n_joints
    torch.manual_seed(seed)
    seed_frames = torch.zeros(b, m, j, 3, device=dev)
    pending = None
    out_dirs = torch.zeros(b, n_out, j, 3, device=dev)
    labels_t = torch.from_numpy(tables).to(dev)

    def rep(x: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(np.ascontiguousarray(x))[None].to(dev)
        return t.repeat(b, *([1] * (t.ndim - 1)))

    for k, s in enumerate(starts):
        inputs = GeneratorInputs(
            seed=seed_frames,
            audio_features=rep(feats[s * r : (s + window) * r]),
            words=rep(word_ids[s : s + window]).long(),
            labels=labels_t[:, :, s : s + window],
            speaker=torch.full((b,), spk_id, dtype=torch.long, device=dev),
            audio=rep(chunk_audio[k].astype(np.float32)),
        )
        out = pipe.generator(inputs).motion  # (B, window, J, 3)
        out = continue_chunk(out, pending, m, n)
        body = out[:, :n]
        emit = torch.cat([body, out[:, n:]], 1) if k == len(starts) - 1 else body
        seed_frames = out[:, n : n + m]
        pending = out[:, n : n + m]
        begin = int(s)
        stop = min(n_out, begin + emit.shape[1])
        if stop <= begin:
            break
        out_dirs[:, begin:stop] = emit[:, : stop - begin]
        if stop >= n_out:
            break
    raw = pipe.normalizer.denormalize(out_dirs.cpu().numpy().astype(np.float32))
    return directions_to_positions(raw, UPPER_BODY, rebone=True).astype(np.float32)
