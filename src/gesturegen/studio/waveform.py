"""Waveform peaks for the page's audio lane: per bin, the lowest and highest sample."""

from __future__ import annotations

import numpy as np

PEAK_BINS_PER_SECOND = 50
"""Bins per second of audio (500 bins for 10 s: enough for a lane a few screens wide)."""


def waveform_peaks(
    audio: np.ndarray, sample_rate: int, bins_per_second: int = PEAK_BINS_PER_SECOND
) -> np.ndarray:
    """Min and max of every bin of ``audio``.

    Args:
        audio: ``(S,)`` mono samples.
        sample_rate: their rate in Hz.
        bins_per_second: bins per second of audio.

    Returns:
        ``(B, 2)`` float32 ``[min, max]`` per bin, ``B = ceil(S / (sample_rate /
        bins_per_second))`` (the last bin may be shorter); ``(0, 2)`` for empty audio.
    """
    audio = np.asarray(audio, np.float32).reshape(-1)
    if sample_rate <= 0 or bins_per_second <= 0:
        raise ValueError("sample_rate and bins_per_second must be positive")
    if audio.size == 0:
        return np.zeros((0, 2), np.float32)
    width = max(1, int(round(sample_rate / bins_per_second)))
    n_bins = -(-audio.size // width)
    padded = np.pad(audio, (0, n_bins * width - audio.size), mode="edge").reshape(n_bins, width)
    return np.stack([padded.min(axis=1), padded.max(axis=1)], axis=1).astype(np.float32)
