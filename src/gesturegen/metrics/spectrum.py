"""Spectral building blocks in numpy: the Hann window, Slaney mel filters, a power spectrogram.

Shared by the onset detector of beat consistency (:mod:`gesturegen.metrics.onsets`) and the
audio features of the data pipeline (``data/features/audio.py``), and computed here rather than
with librosa, whose numba kernels compile on first import (tens of seconds in a fresh
environment). Shapes: S samples, T frames.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.fft

_BLOCK = 512  # frames per FFT block of power_spectrogram (bounds memory on long audio)


def _hz_to_mel(f: np.ndarray) -> np.ndarray:
    """Slaney mel scale (linear below 1 kHz, logarithmic above), as librosa's default."""
    f = np.asarray(f, np.float64)
    lin = f / (200.0 / 3)
    log = 15.0 + np.log(np.maximum(f, 1e-10) / 1000.0) / (np.log(6.4) / 27.0)
    return np.where(f >= 1000.0, log, lin)


def _mel_to_hz(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, np.float64)
    return np.where(m >= 15.0, 1000.0 * np.exp((np.log(6.4) / 27.0) * (m - 15.0)), m * 200.0 / 3)


@lru_cache(maxsize=8)
def mel_filterbank(sr: int, n_fft: int, n_mels: int) -> np.ndarray:
    """Mel filters ``(n_mels, n_fft // 2 + 1)`` float32 over 0 .. sr/2.

    The same matrix as ``librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels)`` (Slaney
    scale and area normalisation).
    """
    freqs = np.linspace(0.0, sr / 2.0, 1 + n_fft // 2)
    mel_f = _mel_to_hz(np.linspace(_hz_to_mel(0.0), _hz_to_mel(sr / 2.0), n_mels + 2))
    fdiff = np.diff(mel_f)
    ramps = mel_f[:, None] - freqs[None, :]
    lower = -ramps[:-2] / fdiff[:-1, None]
    upper = ramps[2:] / fdiff[1:, None]
    weights = np.maximum(0.0, np.minimum(lower, upper))
    weights *= (2.0 / (mel_f[2:] - mel_f[:-2]))[:, None]
    return weights.astype(np.float32)


@lru_cache(maxsize=8)
def hann_window(n: int) -> np.ndarray:
    """Periodic Hann window of ``n`` samples (float32), as ``scipy.signal.get_window("hann", n)``."""
    return (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)).astype(np.float32)


def power_spectrogram(y: np.ndarray, hop: int, n_fft: int) -> np.ndarray:
    """``(T, n_fft // 2 + 1)`` float32 power spectrum of centred Hann frames.

    ``T = 1 + S // hop``; frame ``t`` is centred on sample ``t * hop`` of ``y``, which is
    zero-padded by ``n_fft / 2`` at both ends (librosa's ``stft(center=True,
    pad_mode="constant")``).
    """
    y = np.asarray(y, np.float32).reshape(-1)
    padded = np.pad(y, (n_fft // 2, n_fft // 2))
    n_frames = 1 + (len(padded) - n_fft) // hop
    window = hann_window(n_fft)
    frames = np.lib.stride_tricks.sliding_window_view(padded, n_fft)[::hop][:n_frames]
    out = np.empty((n_frames, n_fft // 2 + 1), np.float32)
    for lo in range(0, n_frames, _BLOCK):
        spec = scipy.fft.rfft(frames[lo : lo + _BLOCK] * window, axis=1)
        out[lo : lo + _BLOCK] = spec.real**2 + spec.imag**2
    return out
