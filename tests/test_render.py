"""Stick-figure renders, MP4 writing, motion files and the ``gesturegen render`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf

from gesturegen.cli import main
from gesturegen.errors import UserError
from gesturegen.io.motion_file import load_motion_npz, save_motion_json, save_motion_npz
from gesturegen.labels import load_schema
from gesturegen.records import WordTiming
from gesturegen.render import RenderStyle, frame_captions, probe_video, render_frames, write_video
from gesturegen.render.stick_figure import LEFT_COLOR, RIGHT_COLOR
from gesturegen.skeleton import UPPER_BODY as S
from gesturegen.skeleton import template_pose

FPS = 15.0
T = 24
WORDS = [WordTiming(0.2, 0.8, "church"), WordTiming(0.9, 1.4, "left")]


def _motion(n=T, lift="left"):
    """Rest pose with one arm raised over time (so left and right differ)."""
    pos = np.repeat(template_pose()[None].astype(np.float64), n, 0)
    wrist = S.index(f"{lift}_wrist")
    elbow = S.index(f"{lift}_elbow")
    hand = list(range(S.parts[f"{lift}_hand"].start, S.parts[f"{lift}_hand"].stop))
    lift_by = np.linspace(0, 0.12, n)[:, None]
    for j in [wrist, *hand]:
        pos[:, j, 1] += lift_by[:, 0]
    pos[:, elbow, 1] += 0.5 * lift_by[:, 0]
    return pos.astype(np.float32)


def _labels():
    schema = load_schema()
    lab = np.full((schema.n_groups, T), -1, np.float32)
    lab[schema.group("phase_right").index] = 0
    lab[schema.group("phase_right").index, 5:15] = schema.encode("phase_right", "stroke")
    return lab


def _mask(frame, color, tol=40):
    return np.abs(frame.astype(int) - np.array(color)).sum(-1) < tol


def test_frames_shape_and_left_right_placement():
    frames = list(render_frames(_motion(), FPS))
    assert len(frames) == T
    assert frames[0].shape == (480, 640, 3) and frames[0].dtype == np.uint8
    body = frames[0][:, : int(0.7 * 640)]  # exclude the hand insets
    left_x = np.flatnonzero(_mask(body, LEFT_COLOR).any(0)).mean()
    right_x = np.flatnonzero(_mask(body, RIGHT_COLOR).any(0)).mean()
    assert left_x > right_x + 20  # the person's left hand is on the viewer's right
    # the raised left wrist moves the blue pixels up over time
    y0 = np.flatnonzero(_mask(frames[0][:, :448], LEFT_COLOR).any(1)).max()
    y1 = np.flatnonzero(_mask(frames[-1][:, :448], LEFT_COLOR).any(1)).max()
    assert y1 < y0 - 10


def test_a_shared_camera_films_the_same_pose_identically():
    """``camera_poses``: the camera is fitted to the given poses, not to the drawn motion, so
    one pose looks the same in every video that shares them (the study stimuli)."""
    still = np.repeat(_motion()[:1], 3, axis=0)  # the first pose, held
    moving = _motion().copy()  # the same first pose, then the figure walks to one side
    moving[:, :, 0] += np.linspace(0, 0.5, T)[:, None]
    first_alone = next(render_frames(still, FPS))
    first_in_motion = next(render_frames(moving, FPS))
    assert np.abs(first_alone.astype(int) - first_in_motion).max() > 0  # own fits differ
    poses = np.concatenate([still, moving])
    a = next(render_frames(still, FPS, camera_poses=poses))
    b = next(render_frames(moving, FPS, camera_poses=poses))
    body = slice(40, None)  # below the time stamp
    assert np.array_equal(a[body], b[body])


def test_side_by_side_and_captions():
    caps = frame_captions(T, FPS, WORDS, _labels())
    assert caps[5].startswith("church\n") and "R: stroke" in caps[5]
    assert caps[0] == "" and caps[16].startswith("left\n") and "stroke" not in caps[16]
    style = RenderStyle(width=320, height=240, font_size=11)
    frames = list(
        render_frames(_motion(), FPS, caps, "ours", _motion(lift="right"), caps, "reference", style)
    )
    assert frames[0].shape == (240, 640, 3)
    plain = next(render_frames(_motion(), FPS, None, "", _motion(lift="right"), None, "", style))
    bottom = slice(240 - 30, 240)
    assert (frames[5][bottom] != plain[bottom]).any()  # captions drawn
    with pytest.raises(ValueError, match="positions must be"):
        next(render_frames(np.zeros((3, 5, 3)), FPS))


def _wav(path, seconds=2.0, sr=16000):
    t = np.arange(int(seconds * sr)) / sr
    sf.write(path, (0.2 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sr)
    return path


def test_write_video_with_audio(tmp_path):
    frames = list(render_frames(_motion(), FPS, style=RenderStyle(width=320, height=240)))
    out = write_video(tmp_path / "v.mp4", frames, FPS, audio_path=_wav(tmp_path / "a.wav"))
    info = probe_video(out)
    assert abs(info["frames"] - T) <= 1 and info["audio"]
    assert info["seconds"] == pytest.approx(T / FPS, abs=0.2)  # audio cut to the motion
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav", "v.mp4"]  # no temp left
    odd = [np.zeros((101, 99, 3), np.uint8)] * 3  # odd sizes are padded for yuv420p
    assert probe_video(write_video(tmp_path / "o.mp4", odd, FPS))["frames"] == 3
    with pytest.raises(UserError, match="audio file not found"):
        write_video(tmp_path / "w.mp4", frames, FPS, audio_path=tmp_path / "none.wav")
    assert not (tmp_path / "w.mp4").exists()


def test_motion_npz_round_trip_and_json(tmp_path):
    pos, lab = _motion(), _labels()
    conf = np.ones((T, S.n_joints), np.float32)
    path = save_motion_npz(
        tmp_path / "m.npz", pos, FPS, lab, WORDS, {"seed": 3, "speaker": "a", "confidence": conf}
    )
    m = load_motion_npz(path)
    np.testing.assert_array_equal(m.positions, pos)
    assert m.fps == FPS and m.joint_names == S.names and (m.parents == S.parents).all()
    np.testing.assert_array_equal(m.labels, lab)
    assert m.label_groups == load_schema().names and m.words == WORDS
    assert m.extra["seed"] == 3 and m.extra["speaker"] == "a"
    np.testing.assert_array_equal(m.extra["confidence"], conf)
    bare = load_motion_npz(save_motion_npz(tmp_path / "b.npz", pos, FPS))
    assert bare.labels is None and bare.words == []
    np.savez(tmp_path / "clip.npz", positions=pos, fps=np.float32(25), joint_names=S.names)
    clip = load_motion_npz(tmp_path / "clip.npz")  # a corpus clip's motion.npz
    assert clip.fps == 25 and (clip.parents == S.parents).all()
    doc = json.loads(save_motion_json(tmp_path / "m.json", pos, FPS, lab, WORDS).read_text())
    assert doc["n_frames"] == T and len(doc["frames"]) == T and len(doc["frames"][0]) == S.n_joints
    assert doc["frames"][3][7] == [round(float(v), 5) for v in pos[3, 7]]
    assert doc["labels"][6] == {"phase_right": "stroke"} and doc["labels"][0] == {"phase_right": ""}
    assert doc["words"][0]["word"] == "church"


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"not a zip", "not a readable .npz"), (None, "missing array 'positions'")],
)
def test_bad_motion_files(tmp_path, content, message):
    p = tmp_path / "bad.npz"
    if content is None:
        np.savez(p, fps=np.float32(15))
    else:
        p.write_bytes(content)
    with pytest.raises(UserError, match=message):
        load_motion_npz(p)


def test_cli_render_with_audio_and_compare(tmp_path, capsys):
    a = save_motion_npz(tmp_path / "a.npz", _motion(), FPS, _labels(), WORDS)
    b = save_motion_npz(tmp_path / "b.npz", _motion(T + 2, lift="right"), FPS)
    wav = _wav(tmp_path / "a.wav", seconds=T / FPS)
    out = tmp_path / "out" / "video.mp4"
    argv = [
        "render",
        str(a),
        "--audio",
        str(wav),
        "--compare",
        str(b),
        "--title",
        "generated",
        "--compare-title",
        "truth",
        "--width",
        "320",
        "--height",
        "240",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    info = probe_video(out)
    assert abs(info["frames"] - (T + 2)) <= 1 and info["audio"]
    assert "wrote" in capsys.readouterr().out


def test_cli_render_bad_input_exits_2(tmp_path, capsys):
    out = tmp_path / "x.mp4"
    assert main(["render", str(tmp_path / "missing.npz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "gesturegen render: error:" in err and "missing.npz" in err
    assert not out.exists()
    a = save_motion_npz(tmp_path / "a.npz", _motion(), FPS)
    assert main(["render", str(a), "--audio", str(tmp_path / "no.wav"), "--out", str(out)]) == 2
    assert "no.wav" in capsys.readouterr().err and not out.exists()
    (tmp_path / "bad.wav").write_text("not audio")
    assert main(["render", str(a), "--audio", str(tmp_path / "bad.wav"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.wav: not a readable audio file" in err and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "bad.wav"]


def test_render_motion_file_is_a_library_function(tmp_path):
    from gesturegen.render import render_motion_file

    a = save_motion_npz(tmp_path / "a.npz", _motion(), FPS, _labels(), WORDS)
    b = save_motion_npz(tmp_path / "b.npz", _motion(T + 4, lift="right"), 2 * FPS)
    video = render_motion_file(a, tmp_path / "v.mp4", compare=b, width=160, height=120)
    assert video.n_frames == T and video.fps == FPS and not video.with_audio
    assert abs(probe_video(video.path)["frames"] - T) <= 1
    assert video.summary().startswith(f"wrote {video.path} ({T} frames")
    with pytest.raises(UserError, match="at least 64 pixels"):
        render_motion_file(a, tmp_path / "w.mp4", width=32)
    assert not (tmp_path / "w.mp4").exists()
