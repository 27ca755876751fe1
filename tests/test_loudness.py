"""Level-independent audio: loudness normalisation of the waveform, train-fitted standardisation
of the audio features, and a tiny trained run that gives the same motion for the same speech
12 dB quieter."""

from __future__ import annotations

import dataclasses
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import fixture_path
from gesturegen.config import ConfigError, DataConfig, load_config
from gesturegen.data import prepare as prep
from gesturegen.data.dataset import PreparedDataset, load_clips
from gesturegen.data.features.audio import feature_dim, load_audio
from gesturegen.data.features.loudness import (
    ABS_GATE_DB,
    LoudnessSettings,
    active_level_db,
    clip_gain_db,
    hop_samples,
    normalize_loudness,
    window_gain,
)
from gesturegen.data.normalization import (
    AUDIO_STATS,
    FEATURE_STD_FLOOR,
    AudioStats,
    FeatureStatsAccumulator,
)
from gesturegen.io.corpus_folder import read_clip
from helpers_corpus import make_two_corpora, speech_like_audio

SR = 16000
CLIP = LoudnessSettings.from_config(DataConfig())
WINDOW = dataclasses.replace(CLIP, mode="window")
QUIETER = 10 ** (-12 / 20)  # 12 dB


def speech(seconds: float, seed: int = 0) -> np.ndarray:
    """Speech-like syllables over a noise floor at -54 dBFS (above the absolute gate even
    12 dB quieter, so clean scaling keeps the gated block set)."""
    return speech_like_audio(seconds, SR, np.random.default_rng(seed))


def level(x: np.ndarray) -> float:
    out = active_level_db(x, SR)
    assert out is not None
    return out


# -- the normaliser ------------------------------------------------------------------------------
def test_defaults_turn_it_on():
    cfg = DataConfig()
    assert cfg.loudness == "clip" and LoudnessSettings.from_config(cfg) == CLIP


def test_level_of_a_sine_is_its_rms_and_the_target_is_reached():
    t = np.arange(2 * SR) / SR
    sine = 0.5 * np.sin(2 * np.pi * 220 * t)
    assert level(sine) == pytest.approx(20 * np.log10(0.5 / np.sqrt(2)), abs=0.01)
    x = speech(8.0)
    assert level(normalize_loudness(x, SR, CLIP)) == pytest.approx(CLIP.target_db, abs=0.01)


@pytest.mark.parametrize("gain_db", [-12.0, -6.0, 6.0])
def test_clean_scaling_changes_nothing(gain_db):
    x = speech(6.0)
    scaled = (x * 10 ** (gain_db / 20)).astype(np.float32)
    np.testing.assert_allclose(
        normalize_loudness(scaled, SR, CLIP), normalize_loudness(x, SR, CLIP), rtol=1e-5, atol=1e-8
    )
    # the window mode as well, once its look-back holds a block (after the first hop)
    hop = hop_samples(SR)
    a, b = (normalize_loudness(v, SR, WINDOW)[hop:] for v in (x, scaled))
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-8)


def test_target_key_sets_the_level():
    x = speech(6.0)
    quiet = dataclasses.replace(CLIP, target_db=-30.0)
    assert level(normalize_loudness(x, SR, quiet)) == pytest.approx(-30.0, abs=0.01)
    cfg = DataConfig(loudness_target_db=-30.0)
    assert LoudnessSettings.from_config(cfg).target_db == -30.0


def test_gain_is_capped_so_noise_is_not_blown_up():
    noise = (10 ** (-60 / 20) * np.random.default_rng(0).standard_normal(4 * SR)).astype(
        np.float32
    )  # -60 dBFS, above the absolute gate
    assert clip_gain_db(noise, SR, CLIP) == CLIP.max_gain_db  # 37 dB wanted, 30 given
    assert level(normalize_loudness(noise, SR, CLIP)) == pytest.approx(-30.0, abs=0.05)
    low_cap = LoudnessSettings.from_config(DataConfig(loudness_max_gain_db=10.0))
    assert level(normalize_loudness(noise, SR, low_cap)) == pytest.approx(-50.0, abs=0.05)
    # real speech that only needs a few dB is not affected by the cap
    x = speech(6.0) * QUIETER
    assert clip_gain_db(x, SR, CLIP) < CLIP.max_gain_db


@pytest.mark.parametrize("settings", [CLIP, WINDOW], ids=["clip", "window"])
def test_silence_stays_silent(settings):
    assert not normalize_loudness(np.zeros(3 * SR, np.float32), SR, settings).any()
    hum = (1e-4 * np.random.default_rng(1).standard_normal(3 * SR)).astype(np.float32)
    assert 20 * np.log10(hum.std()) < ABS_GATE_DB  # -80 dBFS: below the gate
    np.testing.assert_array_equal(normalize_loudness(hum, SR, settings), hum)
    assert normalize_loudness(np.zeros(0, np.float32), SR, settings).shape == (0,)


def test_none_leaves_the_audio_unchanged():
    x = speech(2.0)
    none = LoudnessSettings.from_config(DataConfig(loudness="none"))
    np.testing.assert_array_equal(normalize_loudness(x, SR, none), x)
    assert not np.allclose(normalize_loudness(x, SR, CLIP), x)


def test_bad_mode_is_refused():
    with pytest.raises(ConfigError, match="data.loudness"):
        DataConfig(loudness="loud")
    with pytest.raises(ConfigError, match="loudness_window_s"):
        DataConfig(loudness_window_s=0.0)


def test_window_gain_uses_one_hop_of_look_ahead_at_most():
    x = speech(12.0)
    hop = hop_samples(SR)
    full = window_gain(x, SR, WINDOW)
    for n in (7 * hop, 31 * hop + 555, len(x) - 3):
        m = (n // hop) * hop  # samples up to the last complete hop of the prefix
        np.testing.assert_array_equal(window_gain(x[:n], SR, WINDOW)[:m], full[:m])


def test_window_look_back_is_bounded():
    settings = dataclasses.replace(WINDOW, window_s=2.0)
    x = speech(10.0)
    y = x.copy()
    y[: 4 * SR] *= 4.0  # the first 4 s 12 dB louder
    gx, gy = window_gain(x, SR, settings), window_gain(y, SR, settings)
    after = int((4.0 + 2.0 + 0.4) * SR)  # past the look-back of every changed block
    np.testing.assert_array_equal(gx[after:], gy[after:])
    assert not np.allclose(gx[: 4 * SR], gy[: 4 * SR])


def test_window_key_changes_the_window_gain():
    x = np.concatenate([speech(6.0, seed=1), 4.0 * speech(6.0, seed=2)])  # a louder second half
    short = LoudnessSettings.from_config(DataConfig(loudness="window", loudness_window_s=1.0))
    g_long, g_short = window_gain(x, SR, WINDOW), window_gain(x, SR, short)
    assert np.abs(20 * np.log10(g_long / g_short)).max() > 3.0


def test_window_is_close_to_clip_on_long_stationary_speech():
    x = speech(60.0, seed=3)
    clip_db = clip_gain_db(x, SR, CLIP)
    gain_db = 20 * np.log10(window_gain(x, SR, WINDOW))
    settled = gain_db[int((WINDOW.window_s + 0.4) * SR) :]
    assert np.abs(settled - clip_db).max() < 1.0  # dB (0.34 dB measured)


def test_real_speech_12_db_quieter_gets_the_same_level():
    path = fixture_path("speech", "2_scott_0_2_2.wav")
    x = load_audio(path, DataConfig())
    quiet = (x * QUIETER).astype(np.float32)
    assert level(quiet) == pytest.approx(level(x) - 12.0, abs=0.01)
    a, b = normalize_loudness(x, SR, CLIP), normalize_loudness(quiet, SR, CLIP)
    np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6)
    assert level(a) == pytest.approx(CLIP.target_db, abs=0.01)


# -- feature statistics ----------------------------------------------------------------------
def test_feature_statistics_stream_and_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    parts = [rng.normal(3.0, 2.0, (n, 5)) for n in (7, 40, 1)]
    parts[0][:, 4] = 1.0  # a constant channel
    acc = FeatureStatsAccumulator(5)
    for p in parts:
        acc.update(p)
    stats = acc.finalize(WINDOW)
    allx = np.concatenate(parts)
    np.testing.assert_allclose(stats.mean, allx.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats.std, np.maximum(allx.std(0), FEATURE_STD_FLOOR), rtol=1e-6)
    z = stats.standardize(allx)
    np.testing.assert_allclose(z[:, :4].mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(z[:, :4].std(0), 1.0, atol=1e-5)
    stats.save(tmp_path / AUDIO_STATS)
    back = AudioStats.load(tmp_path / AUDIO_STATS)
    assert back.loudness == WINDOW
    np.testing.assert_array_equal(back.mean, stats.mean)
    np.testing.assert_array_equal(back.std, stats.std)
    with pytest.raises(ValueError, match="features"):
        stats.standardize(allx[:, :3])


# -- prepare, the dataset reader, old datasets and runs ---------------------------------------
KEYS = ("batch_size=8", "val_batches=1")
RUN_OVERRIDES = (
    [f"train.{s}.{k}" for s in ("codec", "generator") for k in KEYS]
    + ["train.codec.epochs=1", "train.codec.steps_per_epoch=2"]
    + ["train.generator.epochs=3", "train.generator.steps_per_epoch=10"]
    + ["train.gan_warmup_epochs=3", "generator.use_apn=false"]
    + ["data.loudness_target_db=-30.0"]  # the helper corpus sits near the default -23 dB
)


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    """Two small corpora prepared with the default rule (clip) and with ``none``."""
    root = tmp_path_factory.mktemp("loudness")
    corpora = make_two_corpora(root / "corpus", seconds=4.0, n_annotated=6, n_unannotated=6)
    cfg = load_config("tiny", RUN_OVERRIDES)
    prep.prepare_dataset(root / "data", corpora, cfg, progress=False)
    none = load_config("tiny", [*RUN_OVERRIDES, "data.loudness=none"])
    prep.prepare_dataset(root / "none", corpora, none, progress=False)
    return {"root": root, "cfg": cfg, "corpora": corpora}


def test_prepare_normalises_the_stored_waveform(prepared):
    root, cfg = prepared["root"], prepared["cfg"]
    entry = load_clips(root / "data")["train"][0]
    clip = read_clip(entry["dir"])
    assert clip.sample_rate == SR
    w = entry["first_window"]
    n = 2 * SR
    stored = {
        name: np.load(root / name / "train" / "audio.npy", mmap_mode="r")[w, :n].astype(np.float32)
        for name in ("data", "none")
    }
    np.testing.assert_allclose(stored["none"], clip.audio[:n], atol=1e-3)  # float16 storage
    settings = LoudnessSettings.from_config(cfg.data)
    gain = 10 ** (clip_gain_db(clip.audio, SR, settings) / 20)
    assert abs(20 * np.log10(gain)) > 5.0  # the corpus is not at the target level already
    np.testing.assert_allclose(stored["data"], clip.audio[:n] * gain, atol=1e-3)
    stats = AudioStats.load(root / "data" / AUDIO_STATS)
    assert stats.loudness == settings and settings.target_db == -30.0
    assert AudioStats.load(root / "none" / AUDIO_STATS).loudness.mode == "none"


def test_training_windows_see_standardised_features(prepared):
    ds = PreparedDataset(prepared["root"] / "data", "train")
    f = feature_dim(prepared["cfg"].data)
    x = np.stack([ds[i]["audio_features"] for i in range(len(ds))]).reshape(-1, f)
    assert x.dtype == np.float32
    assert np.abs(x.mean(0)).max() < 0.25  # fitted on all clip frames, windows overlap
    assert 0.6 < x.std(0).min() and x.std(0).max() < 1.3
    raw = np.load(prepared["root"] / "data" / "train" / "audio_features.npy")
    assert np.abs(raw.mean()) > 1.0  # log levels as stored


def test_a_dataset_prepared_before_the_statistics_still_reads(prepared, tmp_path, caplog):
    old = tmp_path / "old"
    shutil.copytree(prepared["root"] / "data", old)
    (old / AUDIO_STATS).unlink()
    ds = PreparedDataset(old, "train")
    stored = np.load(old / "train" / "audio_features.npy", mmap_mode="r")
    np.testing.assert_array_equal(ds[0]["audio_features"], stored[0])  # identity
    from gesturegen.training.data import TrainingData

    with caplog.at_level(logging.INFO, logger="gesturegen"):
        TrainingData.open(old, prepared["cfg"])
    assert any(AUDIO_STATS in r.getMessage() for r in caplog.records)


@pytest.fixture(scope="module")
def trained(prepared):
    from gesturegen.training.run import train

    run = prepared["root"] / "run"
    train(run, prepared["root"] / "data", prepared["cfg"], "codec")
    train(run, prepared["root"] / "data", prepared["cfg"], "generator")
    return run


def _motion(pipe, audio: np.ndarray) -> np.ndarray:
    from gesturegen.pipeline import GenerationRequest

    return pipe.generate(GenerationRequest(audio, SR)).positions


def test_same_speech_12_db_quieter_gives_the_same_motion(trained):
    """Real speech through a tiny trained run, at its level and 12 dB quieter.

    Inference applies the causal ``window`` rule (``docs/streaming.md``): a moment's gain comes
    from the speech heard so far, so near-silence before any speech has no level to be
    normalised to (the take's first 1.45 s lie below the -70 dB gate; the first 0.2 s after
    its first word still differ, measured 4.2e-4 over the motion). The take is cut to start
    0.15 s into its first word; from there the gated level is scale-free, and the two levels
    give the same motion up to float rounding, while the same weights with the rule switched
    off differ by about 1e-3 and the next 20 s of the take (other words) by about 2e-3.
    """
    from gesturegen.pipeline import GesturePipeline

    speech_path = fixture_path("speech", "2_scott_0_2_2.wav")
    pipe = GesturePipeline.from_checkpoint(trained)
    assert pipe.loudness == LoudnessSettings.from_config(pipe.cfg.data)
    take = load_audio(speech_path, pipe.cfg.data)
    start = int(1.6 * SR)  # 0.15 s into the first word
    x = take[start : start + 20 * SR]
    quiet = (x * QUIETER).astype(np.float32)
    base = _motion(pipe, x)
    same = np.abs(_motion(pipe, quiet) - base).max()
    other = np.abs(_motion(pipe, take[start + 20 * SR : start + 40 * SR]) - base)
    # the same weights without the loudness rule (the features still standardised)
    stats = pipe.audio_stats
    pipe.audio_stats = AudioStats(LoudnessSettings(mode="none"), stats.mean, stats.std)
    without = np.abs(_motion(pipe, quiet) - _motion(pipe, x)).max()
    assert same < 1e-5
    assert without > 1000 * same and without > 0.1 * other.max()


def test_a_run_prepared_before_the_statistics_still_generates(trained, tmp_path, caplog):
    from gesturegen.pipeline import GesturePipeline

    old = tmp_path / "old_run"
    shutil.copytree(trained, old)
    (old / AUDIO_STATS).unlink()
    with caplog.at_level(logging.INFO, logger="gesturegen"):
        pipe = GesturePipeline.from_checkpoint(old)
    assert any(AUDIO_STATS in r.getMessage() for r in caplog.records)
    assert pipe.audio_stats is None and pipe.loudness.mode == "none"
    x = speech(3.0)
    from gesturegen.pipeline import GenerationRequest

    prepared = pipe.prepare(GenerationRequest(x, SR))
    from gesturegen.data.features.audio import compute_audio_features

    raw = compute_audio_features(x, SR, pipe.cfg.data, n_frames=len(prepared.audio_features))
    np.testing.assert_array_equal(prepared.audio_features, raw)  # as the old run was trained
    assert np.isfinite(_motion(pipe, x)).all()


def test_run_copies_the_statistics_and_the_pipeline_applies_them(trained, prepared):
    from gesturegen.pipeline import GenerationRequest, GesturePipeline

    pipe = GesturePipeline.from_checkpoint(trained)
    assert (Path(trained) / AUDIO_STATS).is_file()
    x = speech(3.0)
    got = pipe.prepare(GenerationRequest(x, SR))
    from gesturegen.data.features.audio import compute_audio_features

    level_x = normalize_loudness(x, SR, pipe.loudness)
    raw = compute_audio_features(level_x, SR, pipe.cfg.data, n_frames=len(got.audio_features))
    np.testing.assert_allclose(got.audio_features, pipe.audio_stats.standardize(raw), atol=1e-6)
    np.testing.assert_allclose(got.chunk_audio[0][: len(x)], level_x[: got.chunk_audio.shape[1]])
