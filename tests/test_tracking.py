"""``gesturegen track``: landmark mapping, quality control, scene cuts, the pipeline, MediaPipe.

The mapping / QC / scene tests and a full pipeline run with a fake tracker need no MediaPipe.
The acceptance test tracks a real photo of a person (scikit-image's ``astronaut``, else
matplotlib's ``grace_hopper``) with MediaPipe Holistic; it skips without the tracking extra.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from gesturegen.cli import main
from gesturegen.config import ConfigError, TrackingConfig, load_config
from gesturegen.corpora.tracking.holistic import mediapipe_available
from gesturegen.corpora.tracking.mapping import (
    N_HAND_LANDMARKS,
    N_POSE_LANDMARKS,
    POSE_INDEX,
    FrameLandmarks,
    LandmarkSequence,
    map_landmarks,
    to_skeleton_axes,
)
from gesturegen.corpora.tracking.quality import quality_report, static_frames
from gesturegen.corpora.tracking.scenes import (
    CutDetector,
    detect_cuts,
    grey_thumbnail,
    scene_ranges,
)
from gesturegen.corpora.tracking.track import track_videos
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.skeleton import UPPER_BODY, bone_lengths, template_pose

S = UPPER_BODY
FPS = 25.0

# ----------------------------------------------------------------------------- synthetic landmarks


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def synthetic_frame(t: float, rng: np.random.Generator, hands=(True, True), wave=0.15):
    """One MediaPipe-like frame (MediaPipe axes: x right, y down, z away), arms waving."""
    world = rng.normal(0, 0.3, (N_POSE_LANDMARKS, 3))  # unused landmarks: noise
    pts = {
        "left_hip": (0.1, 0.0, 0.0),
        "right_hip": (-0.1, 0.0, 0.02),
        "left_shoulder": (0.18, -0.5, 0.0),
        "right_shoulder": (-0.18, -0.5, 0.01),
        "left_elbow": (0.24, -0.26, 0.02),
        "right_elbow": (-0.23, -0.27, 0.0),
        "nose": (0.0, -0.66, -0.1),
        "left_eye": (0.03, -0.69, -0.08),
        "right_eye": (-0.03, -0.69, -0.08),
        "left_ear": (0.07, -0.67, 0.0),
        "right_ear": (-0.07, -0.67, 0.0),
        "mouth_left": (0.02, -0.62, -0.09),
        "mouth_right": (-0.02, -0.62, -0.09),
    }
    for name, xyz in pts.items():
        world[POSE_INDEX[name]] = xyz
    phase = 2 * np.pi * 0.8 * t
    world[POSE_INDEX["left_wrist"]] = (
        0.22 + wave * np.sin(phase),
        -0.05 - wave * np.cos(phase),
        -0.15,
    )
    world[POSE_INDEX["right_wrist"]] = (-0.2, -0.04 + wave * np.sin(phase), -0.12)
    world += rng.normal(0, 1e-4, world.shape)
    image = world * 400.0 + np.array([320.0, 420.0, 0.0])  # pixels, same axes
    hand_arrays = []
    for side, present in zip(("left", "right"), hands):
        if not present:
            hand_arrays.append(np.full((N_HAND_LANDMARKS, 3), np.nan))
            continue
        wrist = image[POSE_INDEX[f"{side}_wrist"]]
        h = np.zeros((N_HAND_LANDMARKS, 3))
        h[0] = wrist
        for f in range(5):
            spread = (f - 2) * 0.3 + 0.1 * np.sin(phase + f)
            d = np.array([np.sin(spread), 1.0, 0.2 * np.cos(spread)])  # fingers point down
            base = wrist + 20 * _unit(d) + rng.normal(0, 1, 3)
            for k in range(4):
                h[1 + 4 * f + k] = base + k * 9 * _unit(d + rng.normal(0, 0.1, 3))
        hand_arrays.append(h)
    return FrameLandmarks(
        world.astype(np.float32),
        image.astype(np.float32),
        np.full(N_POSE_LANDMARKS, 0.95, np.float32),
        *(a.astype(np.float32) for a in hand_arrays),
    )


def synthetic_sequence(n: int, seed: int = 0, **kw) -> LandmarkSequence:
    rng = np.random.default_rng(seed)
    return LandmarkSequence.stack([synthetic_frame(i / FPS, rng, **kw) for i in range(n)])


# ----------------------------------------------------------------------------- mapping


def test_mapping_has_template_bone_lengths_and_tracked_directions():
    seq = synthetic_sequence(20)
    out = map_landmarks(seq, smooth_window=1)
    assert out.positions.shape == (20, S.n_joints, 3) and out.confidence.shape == (20, S.n_joints)
    np.testing.assert_allclose(
        bone_lengths(out.positions)[:, 1:],
        np.broadcast_to(S.bone_lengths[1:], (20, S.n_joints - 1)),
        atol=1e-5,
    )
    np.testing.assert_allclose(out.positions[:, S.index("neck")], 0.0, atol=1e-6)
    world = to_skeleton_axes(seq.pose_world.astype(np.float64))
    # forearm: body wrist - elbow keeps the tracker's direction
    for side in ("left", "right"):
        want = _unit(world[:, POSE_INDEX[f"{side}_wrist"]] - world[:, POSE_INDEX[f"{side}_elbow"]])
        got = _unit(
            out.positions[:, S.index(f"{side}_wrist")] - out.positions[:, S.index(f"{side}_elbow")]
        )
        np.testing.assert_allclose(got, want, atol=1e-5)
    # y up, subject's left at +x, nose in front (+z)
    p = out.positions
    assert (p[:, S.index("head_top"), 1] > p[:, S.index("nose"), 1]).all()
    assert (p[:, S.index("pelvis"), 1] < -0.15).all()
    assert (p[:, S.index("left_shoulder"), 0] > 0).all() and (
        p[:, S.index("right_shoulder"), 0] < 0
    ).all()
    assert (p[:, S.index("nose"), 2] > 0).all()
    # finger bones keep the hand landmarks' directions (same 21-keypoint order)
    for side in ("left", "right"):
        hand = to_skeleton_axes(getattr(seq, f"{side}_hand").astype(np.float64))
        base = S.parts[f"{side}_hand"].start
        for f in range(5):
            for k in range(2, 5):  # keypoint 4f+k and its parent 4f+k-1
                j = 4 * f + k
                want = _unit(hand[:, j] - hand[:, j - 1])
                got = _unit(p[:, base + j] - p[:, base + j - 1])
                np.testing.assert_allclose(got, want, atol=1e-4)
        assert (out.confidence[:, S.parts[f"{side}_hand"]] == 1.0).all()
    assert out.hand_present.all()


def test_mapping_is_invariant_to_scale_and_position_of_the_person():
    seq = synthetic_sequence(8, seed=3)
    moved = LandmarkSequence(
        seq.pose_world * 1.7 + 0.3,
        seq.pose_image * 0.5 + 40.0,
        seq.visibility,
        seq.left_hand * 0.5 + 40.0,
        seq.right_hand * 0.5 + 40.0,
    )
    a, b = map_landmarks(seq), map_landmarks(moved)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-4)


def test_missing_hand_gets_template_hand_at_the_wrist_and_zero_confidence():
    seq = synthetic_sequence(10, hands=(True, False))
    out = map_landmarks(seq, smooth_window=1)
    right = S.parts["right_hand"]
    assert (out.confidence[:, right] == 0).all() and (
        out.confidence[:, S.parts["left_hand"]] == 1
    ).all()
    assert out.hand_present[:, 0].all() and not out.hand_present[:, 1].any()
    assert np.isfinite(out.positions).all()
    tmpl = template_pose()
    wrist = S.index("right_wrist")
    want = tmpl[right] - tmpl[wrist]
    got = out.positions[:, right] - out.positions[:, wrist, None]
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), atol=1e-5)


def test_frames_without_a_person_are_interpolated_with_zero_confidence():
    frames = [synthetic_frame(i / FPS, np.random.default_rng(i)) for i in range(9)]
    frames[4] = FrameLandmarks.empty()
    out = map_landmarks(LandmarkSequence.stack(frames), smooth_window=1)
    assert np.isfinite(out.positions).all()
    assert (out.confidence[4] == 0).all() and (out.confidence[3, :11] > 0.9).all()
    assert not out.pose_present[4] and not out.hand_present[4].any()
    mid = 0.5 * (out.positions[3, :11] + out.positions[5, :11])
    assert np.abs(out.positions[4, :11] - mid).max() < 0.02
    nobody = map_landmarks(LandmarkSequence.stack([FrameLandmarks.empty()] * 3))
    np.testing.assert_allclose(
        nobody.positions[:, :11], np.broadcast_to(template_pose()[:11], (3, 11, 3)), atol=1e-5
    )
    assert (nobody.confidence == 0).all()


def test_smoothing_reduces_jitter_and_keeps_bone_lengths():
    seq = synthetic_sequence(40, seed=1)
    jitter = np.random.default_rng(0).normal(0, 0.01, seq.pose_world.shape).astype(np.float32)
    noisy = LandmarkSequence(
        seq.pose_world + jitter, seq.pose_image, seq.visibility, seq.left_hand, seq.right_hand
    )
    raw, smoothed = map_landmarks(noisy, smooth_window=1), map_landmarks(noisy, smooth_window=5)

    def jerk(p):
        return np.abs(np.diff(p[:, :11], n=2, axis=0)).mean()

    assert jerk(smoothed.positions) < 0.5 * jerk(raw.positions)
    np.testing.assert_allclose(
        bone_lengths(smoothed.positions)[:, 1:].mean(0), S.bone_lengths[1:], atol=1e-5
    )


# ----------------------------------------------------------------------------- quality


def test_quality_reports_missing_hands_body_and_low_confidence_shares():
    cfg = TrackingConfig()
    n = 50
    seq = synthetic_sequence(n)
    out = map_landmarks(seq)
    conf = out.confidence.copy()
    conf[:30, S.parts["left_hand"]] = 0.0  # left hand missing in 60 % of frames
    conf[:10, S.index("left_wrist")] = 0.2  # a required joint lost in 20 %
    conf[40:, :] = 0.1  # everything weak in the last 20 %
    q = quality_report(out.positions, conf, FPS, cfg)
    assert q.n_frames == n
    assert q.missing_left_hand == pytest.approx(0.8) and q.missing_right_hand == pytest.approx(0.2)
    assert q.missing_hands == pytest.approx(0.8)
    assert q.missing_body == pytest.approx(0.4)
    assert q.low_confidence == pytest.approx(0.2)
    assert not q.passed and any("missing hands" in r for r in q.reasons)
    assert any("missing body" in r for r in q.reasons)
    loose = TrackingConfig(max_missing_hands=0.9, max_missing_body=0.5)
    assert quality_report(out.positions, conf, FPS, loose).passed
    assert json.loads(json.dumps(q.to_dict()))["missing_hands"] == pytest.approx(0.8)


def test_static_frames_tell_stillness_from_gesturing():
    cfg = TrackingConfig()
    still = map_landmarks(synthetic_sequence(50, wave=0.0))
    moving = map_landmarks(synthetic_sequence(50, wave=0.15))
    assert static_frames(still.positions, still.confidence, FPS, cfg).mean() > 0.9
    assert static_frames(moving.positions, moving.confidence, FPS, cfg).mean() < 0.1
    assert quality_report(moving.positions, moving.confidence, FPS, cfg).passed
    q = quality_report(still.positions, still.confidence, FPS, cfg)
    assert not q.passed and q.static > 0.9


def test_tracking_config_is_part_of_the_experiment_config():
    cfg = load_config(None, ["tracking.max_static=0.5", "tracking.smooth_window=3"])
    assert cfg.tracking.max_static == 0.5 and cfg.tracking.smooth_window == 3
    with pytest.raises(ConfigError, match="smooth_window"):
        load_config(None, ["tracking.smooth_window=4"])
    with pytest.raises(ConfigError, match="required_joints"):
        quality_report(
            np.zeros((3, 53, 3)), np.ones((3, 53)), FPS, TrackingConfig(required_joints=("elbow",))
        )


# ----------------------------------------------------------------------------- scene cuts


def _scene_frames(n: int, seed: int, pan: float = 1.5, size: int = 96) -> list[np.ndarray]:
    """A smooth random texture panned by ``pan`` pixels per frame."""
    rng = np.random.default_rng(seed)
    big = rng.uniform(0, 255, (size // 8 + 2, (size + int(pan * n)) // 8 + 2, 3))
    big = np.kron(big, np.ones((8, 8, 1)))  # blocky texture
    out = []
    for i in range(n):
        x = int(pan * i)
        out.append(big[:size, x : x + size].astype(np.uint8))
    return out


def test_cut_detection_finds_the_cut_and_ignores_panning():
    frames = _scene_frames(30, seed=1) + _scene_frames(25, seed=2)
    thumbs = [grey_thumbnail(f, 32) for f in frames]
    assert thumbs[0].shape == (32, 32) and 0.0 <= thumbs[0].min() <= thumbs[0].max() <= 1.0
    diffs = np.r_[0.0, [np.abs(a - b).mean() for a, b in zip(thumbs[1:], thumbs[:-1])]]
    cuts = detect_cuts(diffs, threshold=TrackingConfig().scene_threshold)
    assert cuts == [30]
    assert scene_ranges(len(frames), cuts) == [(0, 30), (30, 55)]
    det = CutDetector(TrackingConfig().scene_threshold, 32)
    assert [t for t, f in enumerate(frames) if det.update(f)] == [30]
    assert diffs[30] > 3 * diffs[1:30].max()


# ----------------------------------------------------------------------------- pipeline


class FakeTracker:
    """Synthetic landmarks for every frame (moving arms; hands per ``hands``); counts resets."""

    description = "fake tracker"

    def __init__(self, hands=(True, True)) -> None:
        self.hands, self.frame, self.resets = hands, 0, 0
        self.rng = np.random.default_rng(0)

    def process(self, frame: np.ndarray) -> FrameLandmarks:
        self.frame += 1
        return synthetic_frame(self.frame / FPS, self.rng, hands=self.hands)

    def reset(self) -> None:
        self.resets += 1

    def close(self) -> None:
        pass


def _write_video(path: Path, frames: list[np.ndarray], fps: float, seconds_audio: float) -> None:
    import imageio_ffmpeg

    sr = 16000
    wav = path.with_suffix(".tone.wav")
    t = np.arange(int(seconds_audio * sr)) / sr
    sf.write(wav, (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sr)
    h, w = frames[0].shape[:2]
    writer = imageio_ffmpeg.write_frames(
        str(path), (w, h), fps=fps, audio_path=str(wav), audio_codec="aac", ffmpeg_log_level="error"
    )
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()
    wav.unlink()


def test_pipeline_splits_scenes_writes_clips_and_prepares(tmp_path):
    from gesturegen.data.prepare import prepare_dataset

    frames = _scene_frames(65, seed=1) + _scene_frames(60, seed=2)  # 2.6 s + 2.4 s at 25 fps
    video = tmp_path / "talk.mp4"
    _write_video(video, frames, FPS, len(frames) / FPS)
    (tmp_path / "talk.tsv").write_text("0.5\t0.9\thello\n3.0\t3.4\tworld\n", "utf-8")
    cfg = TrackingConfig(min_clip_seconds=1.0)
    trackers: list[FakeTracker] = []

    def factory(c):
        trackers.append(FakeTracker())
        return trackers[-1]

    out = tmp_path / "corpus"
    report = track_videos([video], out, cfg, tracker_factory=factory, progress=False)
    assert report.written == ["talk_s000", "talk_s001"] and report.frames == 125
    assert trackers[0].resets == 1  # reset at the cut
    a, b = read_clip(out / "talk_s000"), read_clip(out / "talk_s001")
    assert a.positions.shape == (65, S.n_joints, 3) and b.positions.shape == (60, S.n_joints, 3)
    assert a.fps == FPS and a.sample_rate == 16000
    assert abs(len(a.audio) - 65 / FPS * 16000) <= 1 and abs(len(b.audio) - 60 / FPS * 16000) <= 1
    assert np.abs(a.audio).max() > 0.2  # the tone, not silence
    assert [w.word for w in a.words] == ["hello"] and [w.word for w in b.words] == ["world"]
    assert b.words[0].start == pytest.approx(3.0 - 65 / FPS, abs=1e-3)
    assert a.confidence is not None and (a.confidence[:, S.parts["left_hand"]] == 1).all()
    assert a.extra_meta["quality"]["passed"] and a.extra_meta["tracker"] == "fake tracker"
    assert set(read_splits(out)) == {"talk_s000", "talk_s001"}
    result = prepare_dataset(tmp_path / "data", [("tracked", out)], load_config(), progress=False)
    assert result.n_clips == 2 and sum(result.windows.values()) > 0


def test_pipeline_skips_failing_clips_unless_the_filter_is_off(tmp_path, caplog):
    frames = _scene_frames(60, seed=4)
    video = tmp_path / "nohands.mp4"
    _write_video(video, frames, FPS, len(frames) / FPS)
    cfg = TrackingConfig(min_clip_seconds=1.0)

    def factory(c):
        return FakeTracker(hands=(False, False))

    report = track_videos([video], tmp_path / "c1", cfg, tracker_factory=factory, progress=False)
    assert report.written == [] and report.clips[0].quality.missing_hands == 1.0
    assert "missing hands 1.00 > 0.50" in "\n".join(report.lines())
    with caplog.at_level("WARNING"):
        report = track_videos(
            [video],
            tmp_path / "c2",
            cfg,
            tracker_factory=factory,
            quality_filter=False,
            progress=False,
        )
    assert report.written == ["nohands_s000"]
    assert "quality filter OFF" in caplog.text
    meta = json.loads((tmp_path / "c2" / "nohands_s000" / "meta.json").read_text())
    assert meta["quality"]["passed"] is False and meta["quality_filter"] is False


def test_track_without_mediapipe_exits_2_with_the_install_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mediapipe", None)  # import mediapipe -> ImportError
    code = main(["track", str(tmp_path / "missing.mp4"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and 'pip install "gesturegen[tracking]"' in err[0]
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------- acceptance (MediaPipe)


def _person_photo() -> np.ndarray:
    """A real photo of a person: scikit-image's astronaut, else matplotlib's Grace Hopper."""
    try:
        from skimage import data

        return np.asarray(data.astronaut())
    except ImportError:
        import matplotlib.cbook as cbook
        import matplotlib.image as mimage

        img = mimage.imread(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))
        return np.asarray(img)[:592, :512]  # a multiple of 16 on both sides


NO_MEDIAPIPE = 'MediaPipe not importable (pip install "gesturegen[tracking]")'


@pytest.mark.skipif(not mediapipe_available(), reason=NO_MEDIAPIPE)
def test_acceptance_tracks_a_real_photo_with_mediapipe(tmp_path, capsys):
    photo = _person_photo()
    n = 75  # 3 s at 25 fps: the photo panned left and right
    frames = [np.roll(photo, int(round(10 * np.sin(2 * np.pi * i / n))), axis=1) for i in range(n)]
    video = tmp_path / "person.mp4"
    _write_video(video, frames, FPS, n / FPS)
    corpus = tmp_path / "corpus"
    assert (
        main(
            [
                "track",
                str(video),
                "--out",
                str(corpus),
                "--no-progress",
                "--no-quality-filter",
                "--set",
                "tracking.min_clip_seconds=2.5",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    clip = read_clip(corpus / "person_s000")
    assert clip.positions.shape == (n, S.n_joints, 3)  # every frame, one scene
    conf = clip.confidence
    assert conf is not None and conf.shape == (n, S.n_joints)
    assert np.isfinite(clip.positions[conf > 0.5]).all() and np.isfinite(clip.positions).all()
    assert (conf[:, [S.index("nose"), S.index("neck")]] > 0.5).mean() > 0.9  # the face is seen
    np.testing.assert_allclose(
        bone_lengths(clip.positions)[:, 1:].mean(0), S.bone_lengths[1:], atol=1e-4
    )
    q = clip.extra_meta["quality"]
    assert q["missing_hands"] > 0.8 and not q["passed"]  # hands out of frame: reported honestly
    assert "missing hands" in " ".join(q["reasons"]) and "quality filter OFF" in printed
    assert clip.extra_meta["tracker"].startswith("mediapipe")
    assert (
        main(["prepare", str(tmp_path / "data"), "--corpus", f"tracked={corpus}", "--no-progress"])
        == 0
    )
    assert (
        main(
            ["render", str(corpus / "person_s000" / "motion.npz"), "--out", str(tmp_path / "x.mp4")]
        )
        == 0
    )
    assert (tmp_path / "x.mp4").stat().st_size > 1000
