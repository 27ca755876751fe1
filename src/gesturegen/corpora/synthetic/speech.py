"""Speech-like audio for the synthetic corpus: voiced syllables, pitch accents, pauses.

Every syllable is a consonant onset (a short burst of high-passed noise, longer for
fricatives) followed by a voiced nucleus: a sum of harmonics of an f0 contour (cumulative
phase), each weighted by the gain of three formant resonances of the syllable's vowel. Formants
glide between syllables. The f0 contour declines over each phrase and rises on accented
syllables, which are also louder; pauses hold only a low noise floor. So onsets, energy and
pitch all carry the rhythm of the words. Everything is vectorised over samples; the random
parts come from the given generator only.
"""

from __future__ import annotations

import numpy as np

from gesturegen.corpora.synthetic.grammar import ACCENTED, STRESSED, Utterance
from gesturegen.corpora.synthetic.style import SpeakerStyle
from gesturegen.corpora.synthetic.timeseries import gaussian_bumps

SAMPLE_RATE = 16000
CONTROL_HZ = 200  # rate of the f0, envelope and formant tracks before upsampling
N_HARMONICS = 12
# (F1, F2, F3) in Hz per vowel class (adult male averages, Peterson & Barney style).
FORMANTS = {
    "a": (730.0, 1090.0, 2440.0),
    "e": (530.0, 1840.0, 2480.0),
    "i": (390.0, 1990.0, 2550.0),
    "o": (570.0, 840.0, 2410.0),
    "u": (440.0, 1020.0, 2240.0),
}
_VOWELS = tuple(FORMANTS)
BANDWIDTHS_HZ = (90.0, 110.0, 170.0)
FORMANT_WEIGHTS = (1.0, 0.6, 0.3)
STRESS_GAIN = (0.45, 0.75, 1.0)  # unstressed, stressed, accented
ACCENT_RISE = {STRESSED: 0.1, ACCENTED: 0.3}  # relative f0 rise at the syllable centre
ACCENT_WIDTH_S = 0.08
NOISE_FLOOR = 0.003  # relative to the peak
PEAK = 0.8


def _upsample(track: np.ndarray, samples: np.ndarray, hop: int) -> np.ndarray:
    """Linear interpolation of a control-rate track ``(K, ...)`` at sample indices ``(M,)``."""
    pos = samples / hop
    i0 = np.minimum(pos.astype(np.int64), track.shape[0] - 2)
    frac = (pos - i0).reshape((-1,) + (1,) * (track.ndim - 1))
    return track[i0] * (1.0 - frac) + track[i0 + 1] * frac


def _harmonic_sum(phase: np.ndarray, gains: np.ndarray, samples: np.ndarray, hop: int):
    """``sum_h g_h * sin(h * phase)`` at ``samples (M,)``; ``phase (M,)``, control-rate gains
    ``(K, H)`` interpolated per harmonic (memory stays ``O(M)``).

    Uses the Chebyshev recurrence ``sin((h+1)x) = 2cos(x) sin(hx) - sin((h-1)x)``: two trig
    calls instead of H, and only exact IEEE arithmetic after them.
    """
    pos = samples / hop
    i0 = np.minimum(pos.astype(np.int64), gains.shape[0] - 2)
    frac = pos - i0
    s_prev, s_cur = np.zeros_like(phase), np.sin(phase)
    c2 = 2.0 * np.cos(phase)
    out = np.zeros_like(phase)
    for h in range(gains.shape[1]):
        if h:
            s_prev, s_cur = s_cur, c2 * s_cur - s_prev
        g = gains[i0, h] * (1.0 - frac) + gains[i0 + 1, h] * frac
        out += g * s_cur
    return out


def synthesize_speech(
    utterance: Utterance,
    style: SpeakerStyle,
    rng: np.random.Generator,
    sample_rate: int = SAMPLE_RATE,
) -> np.ndarray:
    """Render an utterance as a mono waveform ``(round(duration * sample_rate),)`` float32.

    The waveform peaks at 0.8 and is rounded to the 16-bit grid, so writing it as PCM_16 is
    exact (and identical on every machine).
    """
    n = int(round(utterance.duration * sample_rate))
    hop = sample_rate // CONTROL_HZ
    k = n // hop + 2
    tc = np.arange(k) * (hop / sample_rate)
    sy = utterance.syllables
    noise = rng.standard_normal(n)
    floor = rng.standard_normal(n)
    if not sy:
        return (NOISE_FLOOR * floor).astype(np.float32)
    starts = np.array([s.start for s in sy])
    ends = np.array([s.end for s in sy])
    stress = np.array([s.stress for s in sy])
    onset = np.array([s.onset for s in sy])
    vowel = np.array([_VOWELS.index(s.vowel) for s in sy])
    gain = np.asarray(STRESS_GAIN)[stress] * rng.uniform(0.85, 1.15, len(sy))
    onset_frac = np.array([0.0, 0.12, 0.25])[onset] * rng.uniform(0.8, 1.2, len(sy))

    # position of every control frame inside its syllable
    idx = np.clip(np.searchsorted(starts, tc, side="right") - 1, 0, len(sy) - 1)
    u = (tc - starts[idx]) / (ends[idx] - starts[idx])
    inside = (u >= 0.0) & (u < 1.0)
    of = onset_frac[idx]
    uv = np.clip((u - of) / (1.0 - of), 0.0, 1.0)
    voiced_env = np.where(inside & (u >= of), np.sin(np.pi * uv**0.75) ** 0.7, 0.0) * gain[idx]
    un = np.clip(u / np.maximum(of, 1e-6), 0.0, 1.0)
    noise_level = np.array([0.0, 0.25, 0.4])[onset[idx]]
    noise_env = np.where(inside & (u < of), np.sin(np.pi * un) ** 2, 0.0) * noise_level

    # f0: speaker pitch, declination over each phrase, accents, slow jitter
    decl = np.ones(k)
    for p0, p1 in utterance.phrases:
        m = (tc >= p0) & (tc < p1)
        decl[m] = 1.08 - 0.18 * (tc[m] - p0) / max(p1 - p0, 1e-3)
    acc = stress >= STRESSED
    centres = 0.5 * (starts[acc] + ends[acc])
    heights = np.array([ACCENT_RISE[int(s)] for s in stress[acc]]) * rng.uniform(
        0.8, 1.2, acc.sum()
    )
    bumps = gaussian_bumps(tc, centres, heights, ACCENT_WIDTH_S)
    knots = np.arange(0.0, utterance.duration + 0.2, 0.1)
    jitter = np.interp(tc, knots, rng.normal(0.0, 0.02, len(knots)))
    f0 = style.f0_hz * decl * (1.0 + bumps) * (1.0 + jitter)

    # formants: per-syllable vowel targets that glide between syllable centres
    targets = np.asarray([FORMANTS[v] for v in _VOWELS])[vowel] * style.formant_scale
    targets = targets * (1.0 + rng.normal(0.0, 0.03, targets.shape))
    mid = 0.5 * (starts + ends)
    formants = np.stack([np.interp(tc, mid, targets[:, j]) for j in range(3)], axis=1)  # (K,3)
    h = np.arange(1, N_HARMONICS + 1)
    fh = f0[:, None] * h  # (K, H)
    res = sum(
        w / (1.0 + ((fh - formants[:, j : j + 1]) / b) ** 2)
        for j, (w, b) in enumerate(zip(FORMANT_WEIGHTS, BANDWIDTHS_HZ))
    )
    harm_gain = res * h**-0.6 * (fh < 0.45 * sample_rate)
    harm_gain /= np.sqrt((harm_gain**2).sum(1, keepdims=True)) + 1e-9

    # sample-rate synthesis; harmonics only where the voicing envelope is open
    samples = np.arange(n)
    phase = np.mod(
        np.cumsum(_upsample(f0, samples, hop)) * (2.0 * np.pi / sample_rate), 2.0 * np.pi
    )
    env = _upsample(voiced_env, samples, hop)
    on = np.flatnonzero(env > 0.0)
    audio = np.diff(noise, prepend=0.0) * _upsample(noise_env, samples, hop)
    audio[on] += env[on] * _harmonic_sum(phase[on], harm_gain, on, hop)
    audio *= PEAK / max(float(np.abs(audio).max()), 1e-9)
    audio += NOISE_FLOOR * floor
    audio = np.clip(audio, -1.0, 1.0)
    return (np.round(audio * 32767.0) / 32767.0).astype(np.float32)
