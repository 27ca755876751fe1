"""Frame-aligned audio features, onset targets and audio loading (pure functions).

The onset target (:func:`detect_onsets`) is computed from the waveform by its own detector, not
from the ``onset_strength`` channel below.

Features run at ``cfg.audio_fps = fps * audio_frames_per_motion_frame`` (60 Hz by default), so
motion frame ``i`` owns feature frames ``[i * A, (i + 1) * A)``. Feature frame ``k`` is centred
on sample ``round(k * sr / audio_fps)`` (16000 / 60 is not an integer, so frames are placed
one by one rather than with a fixed hop). Channels, in order (``F = n_mels + 4``):

==========================  =====================================================================
channels                    meaning
==========================  =====================================================================
``0 .. n_mels-1``           log-mel power ``ln(mel + 1e-6)`` of a Hann frame of ``audio_window``
``n_mels``                  onset strength: mean positive log-mel difference to the previous frame
``n_mels + 1``              log RMS energy ``ln(max(rms, 1e-5))`` of the same frame
``n_mels + 2``              pitch ``ln(f0 / Hz)`` when voiced, else 0 (normalised autocorrelation)
``n_mels + 3``              voiced flag (1 voiced, 0 unvoiced or silent)
==========================  =====================================================================

The inference pipeline calls these on new audio; nothing here depends on a dataset.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.fft
import scipy.signal
import soundfile as sf

from gesturegen.config import DataConfig
from gesturegen.errors import UserError, one_line
from gesturegen.metrics.spectrum import hann_window, mel_filterbank

MEL_FLOOR = 1e-6  # added to mel power before the log
RMS_FLOOR = 1e-5  # log RMS floor (about -100 dBFS)
SILENCE_RMS = 1e-3  # frames quieter than this (about -60 dBFS) are never voiced
VOICING_THRESHOLD = 0.45  # normalised autocorrelation peak needed for a voiced frame
OCTAVE_TOLERANCE = 0.9  # the shortest lag whose peak reaches this share of the best wins
_CHUNK_FRAMES = 2048  # feature frames processed at once (bounds memory for long audio)
# onset target (detect_onsets): an energy envelope finer than the feature frames
ONSET_WINDOW = 256  # samples (16 ms at 16 kHz) per energy frame
ONSET_HOP = 80  # samples (5 ms): the envelope runs at 200 Hz
ONSET_LAG = 2  # hops (10 ms) over which the energy rise is measured
ONSET_MIN_RISE = 0.23  # least ln-RMS rise over the lag of an onset (2 dB in 10 ms)
ONSET_FLOOR_DB = 60.0  # energy more than this below the clip's loudest frame is silence


# -- layout ----------------------------------------------------------------------------------
def feature_names(cfg: DataConfig) -> list[str]:
    """Channel names, length :func:`feature_dim`."""
    return [f"log_mel_{i}" for i in range(cfg.n_mels)] + [
        "onset_strength",
        "log_rms",
        "log_f0",
        "voiced",
    ]


def feature_dim(cfg: DataConfig) -> int:
    """F: feature channels per audio frame (``n_mels + 4``)."""
    return cfg.n_mels + 4


def channel(cfg: DataConfig, name: str) -> int:
    """Index of the channel called ``name`` (see :func:`feature_names`)."""
    return feature_names(cfg).index(name)


def n_audio_frames(n_motion_frames: int, cfg: DataConfig | None = None) -> int:
    """Ta: feature frames that cover ``n_motion_frames`` motion frames."""
    cfg = cfg or DataConfig()
    return int(n_motion_frames) * cfg.audio_frames_per_motion_frame


def frame_centers(n_frames: int, sr: int, audio_fps: float) -> np.ndarray:
    """Sample index ``(Ta,)`` int64 of the centre of each feature frame."""
    return np.round(np.arange(n_frames, dtype=np.float64) * sr / audio_fps).astype(np.int64)


# -- loading ---------------------------------------------------------------------------------
def resample_audio(audio: np.ndarray, sr: int, target_sr: int) -> np.ndarray:
    """Resample a mono waveform ``(S,)`` from ``sr`` to ``target_sr`` (float32).

    Uses soxr (high quality; installed with librosa), else scipy's polyphase filter.
    """
    audio = np.asarray(audio, np.float32)
    if int(sr) == int(target_sr):
        return audio
    if sr <= 0 or target_sr <= 0:
        raise ValueError(f"sample rates must be positive, got {sr} -> {target_sr}")
    try:
        import soxr
    except ImportError:  # pragma: no cover - soxr ships with librosa
        from scipy.signal import resample_poly

        g = math.gcd(int(sr), int(target_sr))
        return resample_poly(audio, int(target_sr) // g, int(sr) // g).astype(np.float32)
    return np.asarray(soxr.resample(audio, int(sr), int(target_sr), quality="HQ"), np.float32)


def load_audio(path: str | Path, cfg: DataConfig) -> np.ndarray:
    """Read an audio file as mono float32 ``(S,)`` at ``cfg.sample_rate``.

    Raises:
        UserError: the file is missing, unreadable, empty or holds non-finite samples.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: audio file not found")
    audio, sr = read_audio_file(path)
    return checked_resample(path, audio, sr, cfg.sample_rate)


MIN_SAMPLE_RATE = 1000
MAX_SAMPLE_RATE = 768000
"""Sample rates outside ``[MIN_SAMPLE_RATE, MAX_SAMPLE_RATE]`` Hz are corrupt headers."""


def read_audio_file(path: str | Path) -> tuple[np.ndarray, int]:
    """``(mono float32 (S,), sample rate)`` of an audio file soundfile reads (wav, flac, ...).

    Raises:
        UserError: unreadable (truncated, corrupt, not audio), empty, a sample rate outside
            ``[MIN_SAMPLE_RATE, MAX_SAMPLE_RATE]`` or NaN / inf samples; one line naming the file.
    """
    try:
        audio, sr = sf.read(path, dtype="float32", always_2d=True)
    except Exception as exc:  # soundfile raises its own LibsndfileError / RuntimeError
        raise UserError(f"{path}: unreadable audio ({one_line(exc, 160)})") from None
    if not MIN_SAMPLE_RATE <= sr <= MAX_SAMPLE_RATE:
        raise UserError(
            f"{path}: sample rate {sr} Hz is outside {MIN_SAMPLE_RATE}-{MAX_SAMPLE_RATE} Hz "
            "(a corrupt header?)"
        )
    if audio.shape[0] == 0:
        raise UserError(f"{path}: empty audio (no samples)")
    audio = audio.mean(axis=1)
    if not np.isfinite(audio).all():
        raise UserError(f"{path}: audio contains NaN or inf samples")
    return audio, int(sr)


def checked_resample(path: str | Path, audio: np.ndarray, sr: int, target_sr: int) -> np.ndarray:
    """:func:`resample_audio` that says which file could not be resampled, or ended empty."""
    try:
        out = resample_audio(audio, int(sr), target_sr)
    except (ValueError, RuntimeError) as exc:
        raise UserError(f"{path}: cannot resample from {sr} Hz ({one_line(exc, 120)})") from None
    if out.size == 0:
        raise UserError(f"{path}: too short to resample ({len(audio)} samples at {sr} Hz)")
    if not np.isfinite(out).all():
        raise UserError(f"{path}: audio too loud to resample (samples overflow)")
    return out


# -- features --------------------------------------------------------------------------------
def pitch_window(cfg: DataConfig) -> int:
    """Samples per pitch analysis frame: a power of two holding 3 periods of ``pitch_fmin``."""
    return 1 << int(math.ceil(math.log2(3 * cfg.sample_rate / cfg.pitch_fmin)))


@lru_cache(maxsize=8)
def _window_autocorr(n: int, n_lags: int) -> np.ndarray:
    w = hann_window(n).astype(np.float64)
    r = np.fft.irfft(np.abs(np.fft.rfft(w, 2 * n)) ** 2, 2 * n)[:n_lags]
    return (r / r[0]).astype(np.float32)


def _pitch(frames: np.ndarray, sr: int, fmin: float, fmax: float) -> tuple[np.ndarray, np.ndarray]:
    """f0 ``(n,)`` Hz and voiced ``(n,)`` bool of frames ``(n, W)`` (Boersma autocorrelation)."""
    n, win = frames.shape
    lag_min = max(2, int(math.floor(sr / fmax)))
    lag_max = min(win // 2, int(math.ceil(sr / fmin)))
    x = frames - frames.mean(axis=1, keepdims=True)
    rms = np.sqrt(np.mean(x * x, axis=1))
    spec = scipy.fft.rfft(x * hann_window(win), 2 * win, axis=1)
    r = scipy.fft.irfft((spec * spec.conj()).real, 2 * win, axis=1)[:, : lag_max + 2]
    r = r / np.maximum(r[:, :1], 1e-12) / _window_autocorr(win, lag_max + 2)
    seg = r[:, lag_min - 1 : lag_max + 2]  # lags lag_min-1 .. lag_max+1
    mid = seg[:, 1:-1]  # lags lag_min .. lag_max
    is_peak = (mid > seg[:, :-2]) & (mid >= seg[:, 2:])
    vals = np.where(is_peak, mid, -np.inf)
    best = vals.max(axis=1)
    cand = is_peak & (mid >= OCTAVE_TOLERANCE * best[:, None])
    first = np.argmax(cand, axis=1)
    lag = lag_min + first
    rows = np.arange(n)
    a, b, c = r[rows, lag - 1], r[rows, lag], r[rows, lag + 1]
    denom = a - 2 * b + c
    shift = np.where(np.abs(denom) > 1e-9, 0.5 * (a - c) / np.where(denom == 0, 1, denom), 0.0)
    shift = np.clip(shift, -0.5, 0.5)
    f0 = sr / (lag + shift)
    voiced = np.isfinite(best) & (best >= VOICING_THRESHOLD) & (rms > SILENCE_RMS)
    return f0.astype(np.float32), voiced


def _frames(padded: np.ndarray, centers: np.ndarray, offset: int, win: int) -> np.ndarray:
    idx = (centers + offset - win // 2)[:, None] + np.arange(win)[None, :]
    return padded[idx]


def compute_audio_features(
    audio: np.ndarray, sr: int, cfg: DataConfig, n_frames: int | None = None
) -> np.ndarray:
    """Frame-aligned features ``(Ta, F)`` float32 at ``cfg.audio_fps`` (channels: module doc).

    Args:
        audio: ``(S,)`` mono waveform (any rate; resampled to ``cfg.sample_rate`` first).
        sr: its sample rate.
        cfg: data config (rates, ``n_mels``, window sizes, pitch range).
        n_frames: Ta; default ``ceil(duration * audio_fps)`` (every frame centred inside the
            audio). Audio is zero-padded where frames reach past its end.

    Returns:
        ``(Ta, feature_dim(cfg))`` float32; frame ``k`` is centred at ``k / audio_fps`` s.
    """
    audio = resample_audio(np.asarray(audio, np.float32).reshape(-1), sr, cfg.sample_rate)
    sr = cfg.sample_rate
    afps = cfg.audio_fps
    if n_frames is None:
        n_frames = int(math.ceil(len(audio) * afps / sr - 1e-9))
    out = np.zeros((n_frames, feature_dim(cfg)), np.float32)
    if n_frames == 0:
        return out
    win, pwin = cfg.audio_window, pitch_window(cfg)
    half = max(win, pwin) // 2 + 1
    centers = frame_centers(n_frames, sr, afps)
    tail = max(0, int(centers[-1]) + half + 1 - len(audio))
    padded = np.pad(audio, (half, half + tail))
    mel_fb = mel_filterbank(sr, win, cfg.n_mels)
    hann = hann_window(win)
    m = cfg.n_mels
    for lo in range(0, n_frames, _CHUNK_FRAMES):
        c = centers[lo : lo + _CHUNK_FRAMES]
        hi = lo + len(c)
        short = _frames(padded, c, half, win)
        spec = scipy.fft.rfft(short * hann, axis=1)
        power = (spec * spec.conj()).real
        out[lo:hi, :m] = np.log(power @ mel_fb.T + MEL_FLOOR)
        rms = np.sqrt(np.mean(short * short, axis=1))
        out[lo:hi, m + 1] = np.log(np.maximum(rms, RMS_FLOOR))
        f0, voiced = _pitch(_frames(padded, c, half, pwin), sr, cfg.pitch_fmin, cfg.pitch_fmax)
        out[lo:hi, m + 2] = np.where(voiced, np.log(np.maximum(f0, 1.0)), 0.0)
        out[lo:hi, m + 3] = voiced
    flux = np.maximum(np.diff(out[:, :m], axis=0), 0.0).mean(axis=1)
    out[1:, m] = flux
    return out


# -- onsets ----------------------------------------------------------------------------------
def _peak_pick(env: np.ndarray, fps: float, delta: float) -> np.ndarray:
    """Indices of onset peaks in an envelope ``(Ta,)`` (librosa-style rules, in numpy)."""
    n = len(env)
    env = env.astype(np.float64) - env.min()
    top = env.max()
    if n < 3 or top <= 0:
        return np.zeros(0, np.int64)
    env = env / top
    pre_max = post_max = max(1, int(round(0.03 * fps)))
    avg = max(1, int(round(0.10 * fps)))
    wait = max(1, int(round(0.03 * fps)))
    padded = np.pad(env, (pre_max, post_max), constant_values=-np.inf)
    local_max = np.lib.stride_tricks.sliding_window_view(padded, pre_max + post_max + 1).max(axis=1)
    csum = np.concatenate([[0.0], np.cumsum(env)])
    lo = np.clip(np.arange(n) - avg, 0, n)
    hi = np.clip(np.arange(n) + avg + 1, 0, n)
    local_mean = (csum[hi] - csum[lo]) / (hi - lo)
    cand = np.flatnonzero((env >= local_max) & (env >= local_mean + delta) & (env > 0))
    keep: list[int] = []
    for k in cand:
        if not keep or k - keep[-1] > wait:
            keep.append(int(k))
    return np.asarray(keep, np.int64)


def energy_envelope(audio: np.ndarray, sr: int) -> np.ndarray:
    """Log RMS ``(H,)`` of Hann frames of :data:`ONSET_WINDOW` samples every :data:`ONSET_HOP`.

    Frame ``j`` is centred on sample ``j * ONSET_HOP``. Energy below the loudest frame minus
    :data:`ONSET_FLOOR_DB` (and below :data:`RMS_FLOOR`) is clamped there, so noise in
    near-silence does not rise.
    """
    x = np.asarray(audio, np.float64).reshape(-1)
    n_hops = len(x) // ONSET_HOP + 1
    w2 = hann_window(ONSET_WINDOW).astype(np.float64) ** 2
    padded = np.pad(x * x, (ONSET_WINDOW // 2, ONSET_WINDOW))
    power = scipy.signal.oaconvolve(padded, w2[::-1], mode="valid")  # power[i]: frame at i
    ms = np.maximum(power[: n_hops * ONSET_HOP : ONSET_HOP] / w2.sum(), 0.0)
    rms = np.sqrt(ms)
    floor = max(RMS_FLOOR, float(rms.max(initial=0.0)) * 10 ** (-ONSET_FLOOR_DB / 20))
    return np.log(np.maximum(rms, floor))


def detect_onsets(
    audio: np.ndarray, cfg: DataConfig, sr: int | None = None, n_frames: int | None = None
) -> np.ndarray:
    """Onset target ``(Ta,)`` float32 from the waveform: 1 at detected onsets, else 0.

    An energy-envelope detector, independent of the feature channels (the target the onset
    encoder learns must not be a function of its own input, such as ``onset_strength``):

    1. log RMS at 200 Hz (:func:`energy_envelope`: 16 ms Hann frames every 5 ms, finer than
       the 32 ms / 60 Hz feature frames);
    2. its rise over :data:`ONSET_LAG` hops (10 ms), clipped at 0;
    3. peaks of the rise (scaled to ``[0, 1]`` over the clip) that are local maxima within
       +-30 ms, exceed the +-100 ms local mean by ``cfg.onset_delta``, lie more than 30 ms
       after the previous onset and rise by at least :data:`ONSET_MIN_RISE` (2 dB in 10 ms);
    4. each peak backtracked to the local energy minimum before it (the start of the rise,
       as librosa's ``onset_backtrack``), timed at the leading edge of that frame's window
       plus half a hop, and placed on the nearest feature frame.

    A change of spectrum at constant energy (a pitch jump, a formant move) is no onset here,
    while the ``onset_strength`` channel (log-mel flux) peaks there.

    Args:
        audio: ``(S,)`` mono waveform (resampled to ``cfg.sample_rate`` first).
        cfg: data config (rates, ``onset_delta``).
        sr: its sample rate (default ``cfg.sample_rate``).
        n_frames: Ta; default ``ceil(duration * audio_fps)``, as :func:`compute_audio_features`.

    Raises:
        ValueError: ``audio`` is not one-dimensional (features are not accepted).
    """
    x = np.asarray(audio, np.float32)
    if x.ndim != 1:
        raise ValueError(f"the onset target is computed from a waveform (S,), got {x.shape}")
    x = resample_audio(x, sr or cfg.sample_rate, cfg.sample_rate)
    sr = cfg.sample_rate
    if n_frames is None:
        n_frames = int(math.ceil(len(x) * cfg.audio_fps / sr - 1e-9))
    out = np.zeros(n_frames, np.float32)
    if n_frames == 0 or len(x) == 0:
        return out
    log_rms = energy_envelope(x, sr)
    rise = np.zeros_like(log_rms)
    rise[ONSET_LAG:] = np.maximum(log_rms[ONSET_LAG:] - log_rms[:-ONSET_LAG], 0.0)
    hop_fps = sr / ONSET_HOP
    peaks = _peak_pick(rise, hop_fps, cfg.onset_delta)
    peaks = peaks[rise[peaks] >= ONSET_MIN_RISE]
    if len(peaks) == 0:
        return out
    inner = log_rms[1:-1]
    minima = np.flatnonzero((inner <= log_rms[:-2]) & (inner < log_rms[2:])) + 1
    minima = np.concatenate([[0], minima])
    starts = minima[np.searchsorted(minima, peaks, side="right") - 1]
    # the minimum frame is the last one whose window the rise has not entered: the onset lies
    # between its window's leading edge and the next frame's (half a hop later on average)
    seconds = (starts * ONSET_HOP + ONSET_WINDOW // 2 + ONSET_HOP / 2) / sr
    frames = np.rint(seconds * cfg.audio_fps).astype(np.int64)
    out[np.clip(frames, 0, n_frames - 1)] = 1.0
    return out
