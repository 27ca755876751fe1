"""The numpy onset detector of beat consistency: librosa's onsets, on real and synthetic audio."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from conftest import fixture_path
from gesturegen.metrics import onsets
from gesturegen.metrics.beat import audio_onsets
from gesturegen.metrics.spectrum import power_spectrogram


def _speech_like(sr: int, seconds: float, seed: int) -> np.ndarray:
    """Noise bursts of varying loudness and spectrum with pauses between them."""
    rng = np.random.default_rng(seed)
    y = np.zeros(int(sr * seconds), np.float32)
    t = 0.2
    while t < seconds - 0.5:
        n = int(sr * rng.uniform(0.05, 0.3))
        s = int(sr * t)
        burst = rng.normal(size=n) * np.hanning(n) * rng.uniform(0.05, 0.8)
        if rng.random() < 0.5:  # a voiced burst: a harmonic tone under it
            f0 = rng.uniform(90, 250)
            burst = burst * 0.2 + np.sin(2 * np.pi * f0 * np.arange(n) / sr) * np.hanning(n)
        y[s : s + n] += burst[: len(y) - s].astype(np.float32)
        t += rng.uniform(0.08, 0.5)
    return y


def _librosa_onsets(librosa, y: np.ndarray, sr: int, backtrack_rms: bool) -> np.ndarray:
    y = y.astype(np.float32)
    if not backtrack_rms:
        return librosa.onset.onset_detect(y=y, sr=sr, hop_length=512, units="time")
    env = librosa.onset.onset_strength(y=y, sr=sr, hop_length=512)
    frames = librosa.onset.onset_detect(onset_envelope=env, sr=sr, hop_length=512)
    rms = librosa.feature.rms(S=np.abs(librosa.stft(y=y, hop_length=512)), hop_length=512)[0]
    frames = librosa.onset.onset_backtrack(frames, rms)
    return librosa.frames_to_time(frames, sr=sr, hop_length=512)


@pytest.mark.xdist_group("librosa")  # one worker pays librosa's compile
@pytest.mark.parametrize("backtrack_rms", [False, True])
def test_the_onsets_are_librosas_on_real_speech(backtrack_rms):
    librosa = pytest.importorskip("librosa")
    y, sr = sf.read(fixture_path("speech", "2_scott_0_2_2.wav"), dtype="float32")
    y = y if y.ndim == 1 else y.mean(axis=1)
    ours = audio_onsets(y, sr, backtrack_rms=backtrack_rms)
    ref = _librosa_onsets(librosa, y, sr, backtrack_rms)
    assert len(ref) > 100  # a minute of speech
    np.testing.assert_allclose(ours, ref, atol=1e-9)


@pytest.mark.xdist_group("librosa")
@pytest.mark.parametrize("sr", [8000, 16000, 22050, 44100])
def test_the_onsets_are_librosas_on_synthetic_audio_at_any_rate(sr):
    librosa = pytest.importorskip("librosa")
    y = _speech_like(sr, 6.0, seed=sr)
    env = onsets.onset_strength(power_spectrogram(y, 512, onsets.N_FFT), sr, 512)
    np.testing.assert_allclose(
        env, librosa.onset.onset_strength(y=y, sr=sr, hop_length=512), rtol=1e-4, atol=1e-4
    )
    for backtrack_rms in (False, True):
        ours = onsets.detect_onset_times(y, sr, 512, backtrack_rms)
        np.testing.assert_allclose(ours, _librosa_onsets(librosa, y, sr, backtrack_rms))


def test_clicks_are_found_at_their_times_and_silence_has_none():
    sr = 16000
    times = np.array([0.5, 1.1, 1.8, 2.4])
    y = np.zeros(3 * sr, np.float32)
    for t in times:  # 10 ms decaying clicks
        s = int(t * sr)
        y[s : s + 160] = np.exp(-np.arange(160) / 30.0)
    found = onsets.detect_onset_times(y, sr)
    # every click found and nothing else, within two of the detector's 32 ms frames (at
    # 16 kHz its wait is 0 frames, so a click's onset and its decay can both count)
    gap = np.abs(found[:, None] - times[None, :])
    assert np.all(gap.min(axis=0) <= 2 * 512 / sr) and np.all(gap.min(axis=1) <= 2 * 512 / sr)
    backtracked = onsets.detect_onset_times(y, sr, backtrack_rms=True)
    assert np.all(backtracked <= found + 1e-12)
    assert onsets.detect_onset_times(np.zeros(sr), sr).size == 0
    assert onsets.detect_onset_times(np.ones(100), sr).size == 0  # shorter than two hops


def test_peaks_wait_and_rise_above_the_local_mean():
    sr, hop = 16000, 160  # 100 frames per second: pre_max 3, wait 3, pre_avg 10
    x = np.zeros(60, np.float32)
    x[[10, 12, 30, 45]] = [1.0, 0.9, 0.5, 0.05]
    # 12 is not the maximum of frames 9..12; 45 rises less than delta above its neighbourhood
    assert onsets.peak_frames(x, sr, hop, normalize=False).tolist() == [10, 30]
    x[12] = 1.0  # a tie within the window: the first one counts, 12 still waits
    assert onsets.peak_frames(x, sr, hop, normalize=False).tolist() == [10, 30]
    x[16] = 1.0  # past the wait
    assert onsets.peak_frames(x, sr, hop, normalize=False).tolist() == [10, 16, 30]


def test_backtrack_moves_each_onset_to_the_energy_minimum_before_it():
    energy = np.array([5.0, 3.0, 1.0, 4.0, 6.0, 2.0, 2.0, 7.0, 8.0])
    # minima: frame 2 (1 < 4) and frame 6 (2 <= 2 and 2 < 7); frame 0 when none is before
    assert onsets.backtrack(np.array([1, 3, 4, 6, 8]), energy).tolist() == [0, 2, 2, 6, 6]
