"""Audio features: frame placement, onsets on a click train, pitch, loading and resampling."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from gesturegen.config import DataConfig
from gesturegen.data.features.audio import (
    channel,
    compute_audio_features,
    detect_onsets,
    feature_dim,
    feature_names,
    load_audio,
    mel_filterbank,
    n_audio_frames,
    resample_audio,
)
from gesturegen.errors import UserError

CFG = DataConfig()
SR = CFG.sample_rate


def sine(freq: float, seconds: float, sr: int = SR, amp: float = 0.3) -> np.ndarray:
    t = np.arange(int(round(seconds * sr))) / sr
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def test_layout_and_frame_count():
    assert feature_dim(CFG) == CFG.n_mels + 4 == len(feature_names(CFG))
    assert CFG.audio_fps == 60 and n_audio_frames(34, CFG) == 136
    k = 51  # motion frames
    feats = compute_audio_features(sine(200, 3.0), SR, CFG, n_frames=n_audio_frames(k, CFG))
    assert feats.shape == (n_audio_frames(k, CFG), feature_dim(CFG))
    assert feats.dtype == np.float32 and np.isfinite(feats).all()
    # default: every frame centred inside the audio
    assert compute_audio_features(sine(200, 2.0), SR, CFG).shape[0] == 120
    # audio at another rate gives the same frame count (resampled first)
    assert compute_audio_features(sine(200, 2.0, 22050), 22050, CFG).shape[0] == 120


def test_frame_k_is_centred_at_k_over_audio_fps():
    audio = np.zeros(SR, np.float32)
    k = 31  # 16000 * 31 / 60 is not an integer
    audio[int(round(k * SR / CFG.audio_fps))] = 1.0
    energy = compute_audio_features(audio, SR, CFG)[:, channel(CFG, "log_rms")]
    assert int(np.argmax(energy)) in (k - 1, k, k + 1)
    # symmetric neighbourhood: frames k-1 and k+1 see the impulse equally off-centre
    assert abs(energy[k - 1] - energy[k + 1]) < 1e-3


def test_onsets_hit_clicks_within_one_frame():
    rng = np.random.default_rng(0)
    audio = (1e-3 * rng.standard_normal(3 * SR)).astype(np.float32)
    times = np.array([0.31, 0.77, 1.20, 1.65, 2.10, 2.53])
    for t in times:
        i = int(t * SR)
        audio[i : i + 40] += 0.8 * np.hanning(40) * np.sign(rng.standard_normal(40))
    feats = compute_audio_features(audio, SR, CFG)
    onsets = detect_onsets(audio, CFG)
    assert onsets.shape == (feats.shape[0],) and onsets.dtype == np.float32
    found = np.flatnonzero(onsets)
    expected = times * CFG.audio_fps
    assert len(found) == len(times)
    assert np.all(np.abs(found - expected) <= 1.0 + 1e-9)
    # the onset-strength channel peaks there too (the two detectors agree on clicks)
    env = feats[:, channel(CFG, "onset_strength")]
    near = np.stack([env[found - 1], env[found], env[found + 1]]).max(axis=0)
    assert near.min() > 10 * np.median(env)
    # audio at another rate gives the same target; an explicit frame count pads or cuts
    audio_22k = resample_audio(audio, SR, 22050)
    np.testing.assert_array_equal(detect_onsets(audio_22k, CFG, 22050), onsets)
    assert detect_onsets(audio, CFG, n_frames=200)[: len(onsets)].tolist() == onsets.tolist()
    # silence: no onsets
    assert detect_onsets(np.zeros(SR, np.float32), CFG).sum() == 0


def test_onset_target_is_not_a_function_of_the_onset_strength_channel(monkeypatch):
    """The target comes from the waveform by its own detector (L6), never from the features.

    A tone that jumps in pitch at constant loudness: the ``onset_strength`` channel (log-mel
    flux) peaks at both jumps and peak-picking it (the old target) finds them; the energy
    detector finds no onset there. Clicks added at other times are found by both.
    """
    from gesturegen.data.features import audio as audio_module

    rng = np.random.default_rng(1)
    t = np.arange(3 * SR) / SR
    freq = np.where(t < 1.0, 200.0, np.where(t < 2.0, 700.0, 300.0))
    tone = 0.3 * np.sin(2 * np.pi * np.cumsum(freq) / SR)
    tone[: SR // 4] *= np.linspace(0.0, 1.0, SR // 4) ** 8  # no onset at the very start either
    clicks = (0.5, 1.5, 2.5)
    for c in clicks:
        i = int(c * SR)
        tone[i : i + 40] += 0.9 * np.hanning(40) * np.sign(rng.standard_normal(40))
    tone = (tone + 1e-3 * rng.standard_normal(len(tone))).astype(np.float32)
    feats = compute_audio_features(tone, SR, CFG)
    old = audio_module._peak_pick(
        feats[:, channel(CFG, "onset_strength")], CFG.audio_fps, CFG.onset_delta
    )
    jumps = np.array([1.0, 2.0]) * CFG.audio_fps
    assert all(np.abs(old - j).min() <= 1 for j in jumps), old  # the channel peaks at the jumps
    found = np.flatnonzero(detect_onsets(tone, CFG))
    assert all(np.abs(found - j).min() > 3 for j in jumps), found  # the target does not
    assert all(np.abs(found - c * CFG.audio_fps).min() <= 1 for c in clicks), found

    # the target never looks at the features: it does not compute them, and refuses them
    def no_features(*args, **kwargs):
        raise AssertionError("detect_onsets computed the audio features")

    monkeypatch.setattr(audio_module, "compute_audio_features", no_features)
    np.testing.assert_array_equal(np.flatnonzero(audio_module.detect_onsets(tone, CFG)), found)
    with pytest.raises(ValueError, match="waveform"):
        detect_onsets(feats, CFG)


@pytest.mark.parametrize("freq", [200.0, 110.0, 330.0])
def test_pitch_of_sine_within_5_percent(freq):
    feats = compute_audio_features(sine(freq, 1.5), SR, CFG)
    inner = feats[10:-10]
    voiced = inner[:, channel(CFG, "voiced")]
    assert voiced.mean() > 0.95
    f0 = np.exp(inner[voiced > 0, channel(CFG, "log_f0")])
    assert np.all(np.abs(f0 / freq - 1) < 0.05)


def test_pitch_of_harmonic_tone_is_the_fundamental():
    tone = sine(150, 1.0) + sine(300, 1.0, amp=0.25) + sine(450, 1.0, amp=0.2)
    f0 = np.exp(compute_audio_features(tone, SR, CFG)[10:-10, channel(CFG, "log_f0")])
    assert np.median(np.abs(f0 / 150 - 1)) < 0.05


def test_silence_and_noise_are_unvoiced():
    rng = np.random.default_rng(1)
    silence = np.zeros(SR, np.float32)
    noise = (0.1 * rng.standard_normal(SR)).astype(np.float32)
    for audio in (silence, noise):
        f = compute_audio_features(audio, SR, CFG)
        assert f[:, channel(CFG, "voiced")].mean() < 0.1
        unvoiced = f[:, channel(CFG, "voiced")] == 0
        assert np.all(f[unvoiced, channel(CFG, "log_f0")] == 0)
    quiet, loud = (compute_audio_features(sine(200, 1.0, amp=a), SR, CFG) for a in (0.01, 0.5))
    rms = channel(CFG, "log_rms")
    assert loud[10:-10, rms].mean() > quiet[10:-10, rms].mean() + 3  # ln(50) ~ 3.9


def test_resample_keeps_duration_and_pitch():
    y = resample_audio(sine(200, 1.0, 44100), 44100, SR)
    assert abs(len(y) - SR) <= 1
    f0 = np.exp(compute_audio_features(y, SR, CFG)[10:-10, channel(CFG, "log_f0")])
    assert np.all(np.abs(f0 / 200 - 1) < 0.05)
    assert len(resample_audio(sine(200, 1.0, 16001), 16001, SR)) in (SR - 1, SR, SR + 1)


def test_load_audio_resamples_and_rejects_bad_files(tmp_path):
    stereo = np.stack([sine(200, 0.5, 48000), sine(200, 0.5, 48000)], axis=1)
    sf.write(tmp_path / "a.wav", stereo, 48000)
    y = load_audio(tmp_path / "a.wav", CFG)
    assert y.ndim == 1 and y.dtype == np.float32 and abs(len(y) - SR // 2) <= 1
    with pytest.raises(UserError, match="missing.wav: audio file not found"):
        load_audio(tmp_path / "missing.wav", CFG)
    (tmp_path / "junk.wav").write_bytes(b"this is not a wav file")
    with pytest.raises(UserError, match="junk.wav: unreadable audio"):
        load_audio(tmp_path / "junk.wav", CFG)
    sf.write(tmp_path / "empty.wav", np.zeros(0, np.float32), SR)
    with pytest.raises(UserError, match="empty.wav: empty audio"):
        load_audio(tmp_path / "empty.wav", CFG)


@pytest.mark.parametrize(("sr", "n_fft", "n_mels"), [(16000, 512, 40), (22050, 1024, 64)])
def test_mel_filterbank_matches_librosa(sr, n_fft, n_mels):
    librosa = pytest.importorskip("librosa")
    ref = librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels)
    np.testing.assert_allclose(mel_filterbank(sr, n_fft, n_mels), ref, rtol=1e-4, atol=1e-7)


def test_config_changes_the_layout():
    cfg = DataConfig(n_mels=24, audio_frames_per_motion_frame=2)
    feats = compute_audio_features(sine(200, 1.0), SR, cfg, n_frames=n_audio_frames(15, cfg))
    assert feats.shape == (30, 28)
