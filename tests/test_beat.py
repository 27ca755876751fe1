"""Beat consistency: kernel closed forms, direction, motion-beat detectors, variants, onsets."""

from __future__ import annotations

import numpy as np
import pytest

from gesturegen.metrics import (
    BEAT_VARIANTS,
    EMAGE_JOINTS,
    BeatScore,
    audio_onsets,
    beat_consistency,
    bone_angle_change,
    clip_beat_consistency,
    dataset_mean_angle_change,
    get_variant,
    motion_beats,
    pooled_beat_consistency,
)
from gesturegen.skeleton import UPPER_BODY, template_pose

FPS = 15.0
RIGHT_WRIST = UPPER_BODY.index("right_wrist")


def _still(n_frames: int) -> np.ndarray:
    return np.repeat(template_pose(UPPER_BODY)[None], n_frames, axis=0)


def _elliptic(n_frames: int, freq: float, joints=None) -> np.ndarray:
    """Joints move on an ellipse: speed never reaches 0, minima where cos(2 pi f t) = 0."""
    t = np.arange(n_frames) / FPS
    x = _still(n_frames)
    w = 2 * np.pi * freq
    offset = np.stack([0.2 * np.sin(w * t), 0.1 * np.cos(w * t), np.zeros_like(t)], -1)
    sel = slice(None) if joints is None else joints
    x[:, sel] += offset[:, None, :]
    return x


def _minima_times(freq: float, duration: float) -> np.ndarray:
    k = np.arange(int(4 * freq * duration) + 2)
    times = (2 * k + 1) / (4 * freq)  # speed minima of the ellipse
    return times[times < duration]


def test_identical_trains_score_one() -> None:
    beats = np.array([0.4, 1.1, 2.5, 3.0])
    assert beat_consistency(beats, beats) == pytest.approx(1.0)
    assert beat_consistency(beats, [beats, beats], variant="ha2g") == pytest.approx(1.0)


@pytest.mark.parametrize("sigma", [0.1, 0.3, 0.5])
@pytest.mark.parametrize("shift", [0.05, 0.2, 0.6])
def test_single_beat_shift_closed_form(sigma: float, shift: float) -> None:
    score = beat_consistency(np.array([1.0]), np.array([1.0 + shift]), sigma=sigma)
    assert score == pytest.approx(np.exp(-(shift**2) / (2 * sigma**2)), rel=1e-12)


def test_score_falls_with_offset() -> None:
    onsets = np.arange(0.5, 10, 0.7)
    scores = [beat_consistency(onsets, onsets + d) for d in (0.0, 0.05, 0.1, 0.2, 0.4)]
    assert all(a > b for a, b in zip(scores, scores[1:], strict=False))


def test_direction_audio_to_nearest_motion_beat() -> None:
    onsets = np.array([1.0, 2.0])
    # extra motion beats cost nothing (each onset still finds its beat) ...
    assert beat_consistency(onsets, np.array([0.3, 1.0, 1.5, 2.0, 2.7])) == pytest.approx(1.0)
    # ... but an onset without a nearby motion beat does
    sigma = 0.3
    expected = (1.0 + np.exp(-1.0 / (2 * sigma**2))) / 2
    assert beat_consistency(np.array([1.0, 3.0]), np.array([1.0, 2.0])) == pytest.approx(expected)


def test_random_beats_score_lower_than_aligned() -> None:
    rng = np.random.default_rng(0)
    onsets = np.sort(rng.uniform(0, 30, 40))
    aligned = onsets + rng.normal(0, 0.03, onsets.size)
    random = np.sort(rng.uniform(0, 30, 40))
    assert beat_consistency(onsets, aligned) > beat_consistency(onsets, random) + 0.2


def test_empty_train_scores_zero_and_channels_average() -> None:
    onsets = np.array([1.0, 2.0])
    assert beat_consistency(onsets, np.array([])) == 0.0
    assert beat_consistency(onsets, [onsets, np.array([])]) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="audio onset"):
        beat_consistency(np.array([]), onsets)


def test_variant_defaults() -> None:
    assert get_variant("emage").sigma == 0.3 and len(EMAGE_JOINTS) == 13
    assert get_variant("ha2g").sigma == 0.1 and get_variant("beat2022").sigma == 0.3
    assert get_variant("beat2022").joints == ("right_wrist",)
    assert set(EMAGE_JOINTS) <= set(UPPER_BODY.names) and len(set(EMAGE_JOINTS)) == 13
    assert get_variant("emage").order_frames(30.0) == 7
    assert get_variant("emage").order_frames(15.0) == 4
    with pytest.raises(ValueError, match="unknown"):
        get_variant("bailando")
    # the default sigma follows the variant
    one, shifted = np.array([1.0]), np.array([1.1])
    assert beat_consistency(one, shifted, variant="ha2g") == pytest.approx(np.exp(-0.5))


@pytest.mark.parametrize("freq", [0.375, 0.4, 0.75])
def test_motion_beats_find_ellipse_speed_minima(freq: float) -> None:
    n = 150
    x = _elliptic(n, freq, joints=[RIGHT_WRIST])
    (beats,) = motion_beats(x, FPS, joints=["right_wrist"])
    expected = _minima_times(freq, (n - 1) / FPS)
    assert beats.size == expected.size
    assert np.abs(beats - expected).max() <= 1.0 / FPS + 1e-9


def test_emage_threshold_rejects_rest_minima_beat2022_keeps_them() -> None:
    # a plain sinusoid: speed minima are at zero speed (turning points / rest)
    n, freq = 150, 0.5
    t = np.arange(n) / FPS
    x = _still(n)
    x[:, RIGHT_WRIST, 0] += 0.2 * np.sin(2 * np.pi * freq * t)
    (emage,) = motion_beats(x, FPS, joints=["right_wrist"], variant="emage")
    (beat2022,) = motion_beats(x, FPS, variant="beat2022")
    assert emage.size == 0  # normalised speed at the minima is ~0 < 0.3
    expected = _minima_times(freq, (n - 1) / FPS)
    expected = expected[(expected > 0.3) & (expected < (n - 1) / FPS - 0.3)]
    assert beat2022.size == expected.size
    assert np.abs(beat2022 - expected).max() <= 1.0 / FPS + 1e-9


def test_emage_normaliser_and_static_joints() -> None:
    x = _elliptic(120, 0.375, joints=[RIGHT_WRIST])
    trains = motion_beats(x, FPS)  # own-clip normalisation: static joints are left out
    assert len(trains) == 1 and trains[0].size > 0
    # a dataset mean speed for all 53 joints: static joints now score an empty train
    trains = motion_beats(x, FPS, mean_speed=np.full(UPPER_BODY.n_joints, 0.3))
    assert len(trains) == 13 and sum(t.size > 0 for t in trains) == 1
    # a very large dataset mean puts every minimum below the 0.3 threshold
    (none,) = motion_beats(x, FPS, joints=["right_wrist"], mean_speed=100.0)
    assert none.size == 0
    with pytest.raises(ValueError, match="normaliser"):
        motion_beats(x, FPS, mean_speed=np.ones(5))


def test_ha2g_angle_beats_at_elbow_turning_points() -> None:
    n, freq = 150, 0.5
    t = np.arange(n) / FPS
    x = _still(n)
    elbow, wrist = UPPER_BODY.index("right_elbow"), UPPER_BODY.index("right_wrist")
    angle = 0.6 + 0.5 * np.sin(2 * np.pi * freq * t)  # forearm swings in the x-y plane
    forearm = 0.075 * np.stack([np.sin(angle), -np.cos(angle), np.zeros(n)], -1)
    x[:, wrist] = x[:, elbow] + forearm
    change = bone_angle_change(x)
    assert change.shape == (n - 1, 4) and change[:, :3].max() < 1e-9  # only the right elbow
    (beats,) = motion_beats(x, FPS, variant="ha2g")
    expected = _minima_times(freq, (n - 1) / FPS)
    expected = expected[(expected > 0.3) & (expected < (n - 1) / FPS - 0.3)]
    assert beats.size == expected.size
    assert np.abs(beats - expected).max() <= 1.0 / FPS + 1e-9
    mean = dataset_mean_angle_change([x, x[:50]])
    assert mean.shape == (4,) and mean[3] > 0 and mean[:3].max() < 1e-9
    with pytest.raises(ValueError, match="angles"):
        motion_beats(x, FPS, variant="ha2g", joints=["right_wrist"])


def test_clip_beat_consistency_emage_end_to_end() -> None:
    n, freq = 180, 0.375  # 12 s; speed minima fall on frames (every 20 frames from frame 10)
    x = _elliptic(n, freq)  # every joint moves the same way
    duration = n / FPS
    beats = _minima_times(freq, duration)
    aligned = clip_beat_consistency(x, FPS, beats)
    assert isinstance(aligned, BeatScore)
    assert aligned.score > 0.97  # beats within one frame: exp(-(1/15)^2 / 0.18) = 0.976
    assert aligned.weight == n - 2 * 30  # EMAGE: frames left after trimming 2 s each end
    off = clip_beat_consistency(x, FPS, beats + 0.667)  # half way between motion beats
    assert off.score < 0.3
    assert np.isnan(clip_beat_consistency(x, FPS, np.array([0.5, 11.8])).score)  # trimmed
    pooled = pooled_beat_consistency([aligned, off, BeatScore(float("nan"), 0.0, 0, 0)])
    expected = (aligned.score * aligned.weight + off.score * off.weight) / (2 * aligned.weight)
    assert pooled == pytest.approx(expected)
    with pytest.raises(ValueError):
        pooled_beat_consistency([BeatScore(float("nan"), 0.0, 0, 0)])


def test_clip_beat_consistency_other_variants() -> None:
    n = 150
    x = _still(n)  # no motion at all
    onsets = np.array([1.0, 2.0, 3.0])
    ha2g = clip_beat_consistency(x, FPS, onsets, variant="ha2g")
    assert ha2g.weight == 0.0  # HA2G skips clips without motion beats
    # forward-difference speed: minima between frames give a unique slowest step
    moving = _elliptic(n, 0.4, joints=[RIGHT_WRIST])
    b22 = clip_beat_consistency(moving, FPS, _minima_times(0.4, n / FPS), variant="beat2022")
    assert b22.weight == 1.0 and b22.score > 0.9
    assert set(BEAT_VARIANTS) == {"emage", "ha2g", "beat2022"}


def test_audio_onsets_find_clicks() -> None:
    import librosa

    sr = 16000
    clicks = np.array([0.5, 1.2, 2.0, 2.6])
    y = librosa.clicks(times=clicks, sr=sr, length=3 * sr)
    for backtrack in (False, True):
        found = audio_onsets(y, sr, backtrack_rms=backtrack)
        assert found.ndim == 1 and found.size >= clicks.size
        nearest = np.abs(clicks[:, None] - found[None, :]).min(axis=1)
        assert nearest.max() < 0.1
    assert audio_onsets(np.zeros(sr), sr).size == 0
