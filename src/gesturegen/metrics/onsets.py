"""Audio onsets for beat consistency: librosa's default onset detector, in numpy.

Beat consistency (``metrics/beat.py``) counts audio onsets the way the field does, with
``librosa.onset.onset_detect(y, sr, hop_length, units="time")`` (EMAGE, HA2G) or, for BEAT
2022's variant, those onsets moved back to the preceding RMS-energy minimum. librosa compiles
its numba kernels on first import (about 20-40 s in a fresh environment, once per
environment), which the evaluation of a fresh clone paid every time; this module computes the
same onsets with numpy and scipy (``tests/test_onsets.py`` checks them against librosa on real
speech and on synthetic audio).

The detector, with librosa's defaults:

1. power mel spectrogram: 2048-sample periodic Hann frames every ``hop`` samples, the signal
   zero-padded by 1024 samples at both ends (frame ``t`` centred on sample ``t * hop``),
   128 Slaney mel bands over 0 .. sr / 2;
2. to dB (``10 log10(max(S, 1e-10))``, floored at the loudest value minus 80 dB);
3. spectral flux: per frame the mean over bands of the rise from the frame before, clipped at
   0, delayed by 1 + 2048 / (2 hop) frames (zeros in front) and cut to the frame count;
4. the envelope scaled to [0, 1]; a peak at frame ``n`` is the maximum of frames
   ``n - pre_max .. n + post_max - 1``, at least ``delta`` (0.07) above the mean of frames
   ``n - pre_avg .. n + post_avg - 1`` and more than ``wait`` frames after the previous peak
   (``pre_max = ceil(0.03 sr // hop)``, ``post_max = 1``, ``pre_avg = ceil(0.1 sr // hop)``,
   ``post_avg = pre_avg + 1``, ``wait = pre_max``).

Shapes: S samples, T frames.
"""

from __future__ import annotations

import math

import numpy as np

from gesturegen.metrics.spectrum import mel_filterbank, power_spectrogram

N_FFT = 2048
N_MELS = 128
TOP_DB = 80.0
AMIN = 1e-10
DELTA = 0.07


def onset_strength(power: np.ndarray, sr: int, hop: int) -> np.ndarray:
    """``(T,)`` float32 spectral-flux onset envelope (steps 1-3 of the module doc) of the power
    spectrogram ``power (T, N_FFT // 2 + 1)`` (:func:`power_spectrogram` with ``N_FFT``)."""
    mel = power @ mel_filterbank(int(sr), N_FFT, N_MELS).T  # (T, 128)
    db = 10.0 * np.log10(np.maximum(mel, AMIN))
    db = np.maximum(db, db.max() - TOP_DB).astype(np.float32)
    flux = np.maximum(db[1:] - db[:-1], 0.0).mean(axis=1)
    delay = 1 + N_FFT // (2 * hop)
    env = np.concatenate([np.zeros(delay, np.float32), flux.astype(np.float32)])
    return env[: len(db)]


def peak_frames(
    envelope: np.ndarray, sr: int, hop: int, delta: float = DELTA, normalize: bool = True
) -> np.ndarray:
    """``(A,)`` int frames of the envelope's peaks (step 4 of the module doc; ``normalize``:
    scale it to [0, 1] first)."""
    x = np.asarray(envelope, np.float32).reshape(-1)
    if normalize and x.size:
        x = x - x.min()
        x = x / (x.max() + np.finfo(np.float32).tiny)
    if x.size == 0 or not x.any() or not np.isfinite(x).all():
        return np.zeros(0, np.int64)
    pre_max = int(math.ceil(0.03 * sr // hop))
    post_max = int(math.ceil(0.0 * sr // hop + 1))
    pre_avg = int(math.ceil(0.10 * sr // hop))
    post_avg = int(math.ceil(0.10 * sr // hop + 1))
    wait = int(math.ceil(0.03 * sr // hop))
    n = len(x)
    idx = np.arange(n)
    padded = np.pad(x, (pre_max, post_max), constant_values=-np.inf)
    windows = np.lib.stride_tricks.sliding_window_view(padded, pre_max + post_max)
    local_max = windows[:n].max(axis=1)  # frames n - pre_max .. n + post_max - 1
    csum = np.concatenate([[0.0], np.cumsum(x, dtype=np.float64)])
    lo_avg, hi_avg = np.maximum(idx - pre_avg, 0), np.minimum(idx + post_avg, n)
    local_mean = (csum[hi_avg] - csum[lo_avg]) / (hi_avg - lo_avg)
    candidates = np.flatnonzero((x == local_max) & (x >= local_mean + np.float32(delta)))
    keep: list[int] = []
    for k in candidates:
        if not keep or k > keep[-1] + wait:
            keep.append(int(k))
    return np.asarray(keep, np.int64)


def rms_energy(power: np.ndarray) -> np.ndarray:
    """``(T,)`` RMS of each frame from its power spectrum ``power (T, n_fft // 2 + 1)`` of an
    even ``n_fft`` (Parseval, the DC and Nyquist bins counted once)."""
    n_fft = 2 * (power.shape[1] - 1)
    p = power.astype(np.float64)
    p[:, 0] *= 0.5
    p[:, -1] *= 0.5
    return np.sqrt(2.0 * p.sum(axis=1) / n_fft**2)


def backtrack(frames: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """Each onset frame moved back to the nearest energy minimum at or before it (frame 0
    when there is none): a minimum is a frame no higher than the one before and lower than
    the one after."""
    e = np.asarray(energy)
    minima = 1 + np.flatnonzero((e[1:-1] <= e[:-2]) & (e[1:-1] < e[2:]))
    minima = np.unique(np.concatenate([[0], minima]))
    at = np.searchsorted(minima, np.asarray(frames), side="right") - 1
    return minima[np.maximum(at, 0)]


def detect_onset_times(
    audio: np.ndarray, sr: int, hop: int = 512, backtrack_rms: bool = False
) -> np.ndarray:
    """``(A,)`` onset times in seconds, ascending (empty for silence or too short audio).

    Args:
        audio: ``(S,)`` mono waveform (any float scale).
        sr: sample rate in Hz.
        hop: hop of the onset envelope in samples.
        backtrack_rms: move each onset back to the preceding RMS-energy minimum.
    """
    y = np.asarray(audio, np.float32).reshape(-1)
    if y.size < hop * 2 or not np.any(y):
        return np.zeros(0)
    power = power_spectrogram(y, hop, N_FFT)  # one spectrogram for the onsets and the energy
    frames = peak_frames(onset_strength(power, sr, hop), sr, hop)
    if backtrack_rms and len(frames):
        frames = backtrack(frames, rms_energy(power))
    return frames.astype(np.float64) * hop / sr
