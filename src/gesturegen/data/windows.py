"""Window geometry: training windows, the inference chunk grid, zero-padded gathers.

A window covers ``T = seed_frames + gen_frames`` motion frames at ``fps`` starting at frame
``s``; the matching audio feature frames are ``[s * A, (s + T) * A)`` with ``A =
audio_frames_per_motion_frame``; the matching waveform samples start at ``round(s / fps * sr)``
and last ``round(T / fps * sr)`` samples. :class:`WindowLayout` holds these numbers (one value
that config, prepare and inference hand around); :class:`ChunkPlan` is the inference grid of
one output length: chunks of ``M + N`` frames starting every ``N`` frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gesturegen.config import DataConfig


@dataclass(frozen=True)
class WindowLayout:
    """The chunk / window geometry of a model.

    Attributes:
        seed_frames: M, seed frames at the start of every window.
        gen_frames: N, frames generated after the seed.
        stride: frames between consecutive training windows.
        fps: motion frame rate.
        audio_frames_per_motion_frame: A, audio feature frames per motion frame.
        sample_rate: waveform rate (Hz).
    """

    seed_frames: int
    gen_frames: int
    stride: int
    fps: int
    audio_frames_per_motion_frame: int
    sample_rate: int

    def __post_init__(self) -> None:
        if min(self.seed_frames, self.gen_frames, self.stride, self.fps) < 1:
            raise ValueError(f"window layout sizes must be positive, got {self}")
        if self.audio_frames_per_motion_frame < 1 or self.sample_rate < 1:
            raise ValueError(f"window layout rates must be positive, got {self}")

    @classmethod
    def from_config(cls, cfg: DataConfig) -> WindowLayout:
        """The layout of a config's ``data`` section."""
        return cls(
            seed_frames=cfg.seed_frames,
            gen_frames=cfg.gen_frames,
            stride=cfg.stride,
            fps=cfg.fps,
            audio_frames_per_motion_frame=cfg.audio_frames_per_motion_frame,
            sample_rate=cfg.sample_rate,
        )

    @property
    def window_frames(self) -> int:
        """T = M + N motion frames per window."""
        return self.seed_frames + self.gen_frames

    @property
    def audio_fps(self) -> int:
        """Audio feature frames per second, ``fps * A``."""
        return self.fps * self.audio_frames_per_motion_frame

    @property
    def audio_samples(self) -> int:
        """Waveform samples per window, ``round(T / fps * sample_rate)``."""
        return int(round(self.window_frames / self.fps * self.sample_rate))

    def sample_offsets(self, starts: np.ndarray) -> np.ndarray:
        """First waveform sample ``(W,)`` int64 of each window starting at frame ``starts``."""
        offsets = np.asarray(starts, np.float64) / self.fps * self.sample_rate
        return np.round(offsets).astype(np.int64)

    def window_starts(self, n_frames: int) -> np.ndarray:
        """Start frames ``(W,)`` of the training windows of a clip of ``n_frames`` frames."""
        return window_starts(n_frames, self.window_frames, self.stride)

    def frames_for_duration(self, seconds: float) -> int:
        """Output frames for ``seconds`` of audio: ``max(1, round(seconds * fps))``."""
        return max(1, int(round(seconds * self.fps)))


@dataclass(frozen=True, eq=False)
class ChunkPlan:
    """The inference chunk grid for ``n_out`` output frames.

    Chunk ``k`` covers frames ``[k * N, k * N + M + N)``; there are ``K = max(1, ceil(max(n_out
    - M, 1) / N))`` chunks, so the grid covers ``total = (K - 1) * N + M + N >= n_out`` frames
    and per-frame inputs are extended by ``pad = total - n_out`` frames.

    Attributes:
        starts: ``(K,)`` int64 first frame of every chunk.
        total: frames covered by the grid.
        pad: ``total - n_out``.
        n_out: output frames.
        layout: the geometry the plan was made for.
    """

    starts: np.ndarray
    total: int
    pad: int
    n_out: int
    layout: WindowLayout

    @classmethod
    def for_frames(cls, n_out: int, layout: WindowLayout) -> ChunkPlan:
        """The grid of ``n_out >= 1`` output frames."""
        if n_out < 1:
            raise ValueError(f"n_out must be >= 1, got {n_out}")
        m, n = layout.seed_frames, layout.gen_frames
        n_chunks = max(1, math.ceil(max(n_out - m, 1) / n))
        total = (n_chunks - 1) * n + m + n
        starts = np.arange(n_chunks, dtype=np.int64) * n
        return cls(starts=starts, total=total, pad=total - n_out, n_out=n_out, layout=layout)

    @property
    def n_chunks(self) -> int:
        """K, number of chunks."""
        return len(self.starts)

    def extend(self, table: np.ndarray) -> np.ndarray:
        """``(..., n_out)`` -> ``(..., total)`` by repeating the last entry along the last axis."""
        table = np.asarray(table)
        if table.shape[-1] != self.n_out:
            raise ValueError(f"expected {self.n_out} frames on the last axis, got {table.shape}")
        if self.pad == 0:
            return table
        tail = np.repeat(table[..., -1:], self.pad, axis=-1)
        return np.concatenate([table, tail], axis=-1)


def window_starts(n_frames: int, window: int, stride: int) -> np.ndarray:
    """Start frames ``(W,)`` int64 of the windows of a clip: ``floor((K - T) / S) + 1`` of them.

    Args:
        n_frames: K, clip length in frames.
        window: T, frames per window.
        stride: S, frames between consecutive starts.

    Returns:
        ``[0, S, 2S, ...]``; empty when the clip is shorter than one window.
    """
    if window < 1 or stride < 1:
        raise ValueError("window and stride must be positive")
    if n_frames < window:
        return np.zeros(0, np.int64)
    return np.arange(0, n_frames - window + 1, stride, dtype=np.int64)


def n_windows(n_frames: int, window: int, stride: int) -> int:
    """Number of windows of a clip of ``n_frames`` frames (see :func:`window_starts`)."""
    return 0 if n_frames < window else (n_frames - window) // stride + 1


def _layout(cfg: DataConfig | WindowLayout) -> WindowLayout:
    return cfg if isinstance(cfg, WindowLayout) else WindowLayout.from_config(cfg)


def window_audio_samples(cfg: DataConfig | WindowLayout) -> int:
    """S: waveform samples per window, ``round(T / fps * sample_rate)``."""
    return _layout(cfg).audio_samples


def sample_offsets(starts: np.ndarray, cfg: DataConfig | WindowLayout) -> np.ndarray:
    """First waveform sample ``(W,)`` int64 of each window starting at motion frame ``starts``."""
    return _layout(cfg).sample_offsets(starts)


def gather_windows(array: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """Stack ``array[s : s + length]`` for every ``s`` in ``starts``, zero-padded past the end.

    Args:
        array: ``(K, ...)`` clip-level stream.
        starts: ``(W,)`` first index of each window (non-negative).
        length: window length along the first axis.

    Returns:
        ``(W, length, ...)`` with the dtype of ``array``.
    """
    array = np.asarray(array)
    starts = np.asarray(starts, np.int64)
    need = int(starts.max()) + length if len(starts) else 0
    if need > array.shape[0]:
        pad = [(0, need - array.shape[0])] + [(0, 0)] * (array.ndim - 1)
        array = np.pad(array, pad)
    idx = starts[:, None] + np.arange(length)[None, :]
    return array[idx]
