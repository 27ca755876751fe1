"""Training windows: start frames, window lengths in every stream, zero-padded gathers.

A window covers ``T = seed_frames + gen_frames`` motion frames at ``fps`` starting at frame
``s``; the matching audio feature frames are ``[s * A, (s + T) * A)`` with ``A =
audio_frames_per_motion_frame``; the matching waveform samples start at ``round(s / fps * sr)``
and last ``round(T / fps * sr)`` samples.
"""

from __future__ import annotations

import numpy as np

from gesturegen.config import DataConfig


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


def window_audio_samples(cfg: DataConfig) -> int:
    """S: waveform samples per window, ``round(T / fps * sample_rate)``."""
    return int(round(cfg.window_frames / cfg.fps * cfg.sample_rate))


def sample_offsets(starts: np.ndarray, cfg: DataConfig) -> np.ndarray:
    """First waveform sample ``(W,)`` int64 of each window starting at motion frame ``starts``."""
    return np.round(np.asarray(starts, np.float64) / cfg.fps * cfg.sample_rate).astype(np.int64)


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
