"""``study make`` on real conditions: the tiny corpus's motion capture vs the tiny model.

Two test clips of the tiny corpus are cut to 4 s (``mocap``: a corpus folder) and the tiny run
generates motion for them with their words and labels (``model``: ``<clip>.npz`` files whose
``audio`` entry points at the 4-s speech). Studies are made once per module.
"""

from __future__ import annotations

import json
import subprocess
from collections import Counter
from dataclasses import replace
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
import soundfile as sf

import gesturegen.study
from gesturegen.cli import main
from gesturegen.io.corpus_folder import list_clips, read_clip, read_splits, write_clip
from gesturegen.io.motion_file import load_motion_npz, save_motion_npz
from gesturegen.labels import load_schema
from gesturegen.records import LabelInterval
from gesturegen.render.video import probe_video
from gesturegen.runtime import portable_path
from gesturegen.study.layout import KEY_FILE, read_design, read_key, read_responses
from gesturegen.study.make import describe_labels, make_study

pytestmark = pytest.mark.xdist_group("tiny_run")

SECONDS = 4.0
STATIC_DIR = Path(gesturegen.study.__file__).with_name("static")  # what the app serves


def _cut(clip, seconds: float):
    """``clip`` shortened to its first ``seconds``."""
    n = int(round(seconds * clip.fps)) + 1
    labels = None
    if clip.labels is not None:
        labels = [
            LabelInterval(iv.group, iv.start, min(iv.end, seconds), iv.value)
            for iv in clip.labels
            if iv.start < seconds - 0.05
        ]
    return replace(
        clip,
        positions=clip.positions[:n],
        confidence=None if clip.confidence is None else clip.confidence[:n],
        audio=clip.audio[: int(seconds * clip.sample_rate)],
        words=[w for w in clip.words if w.end <= seconds],
        labels=labels,
    )


@pytest.fixture(scope="module")
def conditions(tiny_run, tmp_path_factory) -> dict[str, Path]:
    """``{"mocap": corpus folder of two 4-s clips, "model": folder of generated .npz}``."""
    from gesturegen.pipeline import GenerationRequest, GesturePipeline

    corpus_dir, _, run_dir = tiny_run
    saga = corpus_dir / "saga"
    tests = sorted(c for c, s in read_splits(saga).items() if s == "test")[:2]
    root = tmp_path_factory.mktemp("study_conditions")
    mocap, model = root / "mocap", root / "model"
    pipe = GesturePipeline.from_checkpoint(run_dir)
    for clip_id in tests:
        clip = _cut(read_clip(saga / clip_id), SECONDS)
        write_clip(mocap, clip)
        result = pipe.generate(
            GenerationRequest(clip.audio, clip.sample_rate, clip.words, clip.labels)
        )
        save_motion_npz(
            model / f"{clip_id}.npz",
            result.positions,
            result.fps,
            result.labels,
            result.words,
            extra={"audio": portable_path(mocap / clip_id / "audio.wav", model)},
        )
    return {"mocap": mocap, "model": model}


@pytest.fixture(scope="module")
def pairwise(conditions, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("made") / "pairwise"
    made = make_study(out, "pairwise", conditions, seed=3, progress=False)
    assert made.path == out and made.conditions == ("mocap", "model")
    return out


@pytest.fixture(scope="module")
def match(conditions, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("made") / "match"
    make_study(out, "match", conditions, seed=4, control=True, progress=False)
    return out


def _frames(path: Path) -> np.ndarray:
    """Every frame of a video ``(N, H, W, 3)`` uint8."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader])


def _audio(path: Path, sr: int = 16000) -> np.ndarray:
    """The audio track of a video (or an audio file) as mono float32 at ``sr``."""
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-vn"]
    cmd += ["-ac", "1", "-ar", str(sr), "-f", "f32le", "-"]
    out = subprocess.run(cmd, capture_output=True, check=True).stdout
    return np.frombuffer(out, np.float32)


def test_every_stimulus_is_a_real_video_with_speech_of_equal_length(pairwise, conditions):
    design, key = read_design(pairwise), read_key(pairwise)
    sources = json.loads((pairwise / "private" / "sources.json").read_text())
    fps = sources["fps"]
    assert fps == 15.0  # the model's rate; the 30-fps capture is resampled to it
    assert set(design.stimuli) == set(key.stimuli)
    assert sorted(p.name for p in (pairwise / "stimuli").iterdir()) == sorted(
        Path(f).name for f in design.stimuli.values()
    )
    for sid, rel in design.stimuli.items():
        info = probe_video(pairwise / rel)
        assert info["audio"], f"{sid}: no audio stream"
        assert info["frames"] == sources["frames"][sid]
        assert abs(info["seconds"] - info["frames"] / fps) < 0.1
        assert info["seconds"] > SECONDS - 0.3
    for trial in design.trials.values():  # shown side by side: equally long
        assert len({sources["frames"][s] for s in trial.stimuli}) == 1


def test_the_design_is_balanced_over_sides_clips_and_sequences(pairwise):
    design, key = read_design(pairwise), read_key(pairwise)
    assert key.conditions == ["mocap", "model"]
    clips = {sk.clip for sk in key.stimuli.values()}
    assert len(clips) == 2
    sides, per_clip, lengths = Counter(), Counter(), set()
    for seq in design.sequences:
        real = [t for t in seq if t not in key.checks]
        lengths.add(len(real))
        assert sum(t in key.checks for t in seq) == 2
        for t in real:
            a, b = (key.stimuli[s] for s in design.trials[t].stimuli)
            assert a.clip == b.clip and a.kind == b.kind == "real" and a.condition != b.condition
            sides[a.condition] += 1
            per_clip[a.clip] += 1
    assert len(lengths) == 1
    assert sides["mocap"] == sides["model"] > 0
    assert len(set(per_clip.values())) == 1


def test_the_key_is_private_and_nothing_public_names_a_condition(pairwise):
    design, key = read_design(pairwise), read_key(pairwise)
    private = (pairwise / "private").resolve()
    assert (pairwise / KEY_FILE).resolve().parent == private
    served = {(pairwise / rel).resolve() for rel in design.stimuli.values()}  # all the app serves
    served |= {p.resolve() for p in STATIC_DIR.iterdir()}
    assert not any(p.is_relative_to(private) for p in served)
    assert {p.parent for p in served} == {(pairwise / "stimuli").resolve(), STATIC_DIR.resolve()}
    text = (pairwise / "study.json").read_text()
    for name in ("mocap", "model", *{sk.clip for sk in key.stimuli.values()}, "frozen"):
        assert name not in text
    assert read_responses(pairwise) == []


def test_a_frozen_check_holds_the_first_pose_of_its_real_stimulus(pairwise):
    design, key = read_design(pairwise), read_key(pairwise)
    real = {(sk.condition, sk.clip): sid for sid, sk in key.stimuli.items() if sk.kind == "real"}
    frozen = [(sid, sk) for sid, sk in key.stimuli.items() if sk.kind == "frozen"]
    assert frozen
    for sid, sk in frozen:
        still = _frames(pairwise / design.stimuli[sid]).astype(np.int16)
        moving = _frames(pairwise / design.stimuli[real[sk.condition, sk.clip]]).astype(np.int16)
        # the time stamp in the top right corner runs in both; the figure below it
        body = slice(40, None)
        assert np.abs(still[-1, body] - still[0, body]).mean() < 0.5
        assert np.abs(moving[-1, body] - moving[0, body]).mean() > 1.0
        # one camera for the study: the still figure sits where its real one's first pose does
        assert np.abs(_figure_box(still[0]) - _figure_box(moving[0])).max() <= 2


def _figure_box(frame: np.ndarray) -> np.ndarray:
    """``(x0, x1, y0, y1)`` pixels of the body panel's figure (left of the hand insets)."""
    body = frame[30:, : int(0.7 * frame.shape[1])].astype(np.int16)
    ys, xs = np.nonzero(np.abs(body - body[0, 0]).sum(-1) > 60)
    return np.array([xs.min(), xs.max(), ys.min(), ys.max()])


def test_mismatched_stimuli_carry_another_clips_speech(match, conditions):
    design, key = read_design(match), read_key(match)
    mismatched = [(sid, sk) for sid, sk in key.stimuli.items() if sk.kind == "mismatched"]
    assert mismatched
    speech = {
        c: _audio(conditions["mocap"] / c / "audio.wav") for c in list_clips(conditions["mocap"])
    }
    for sid, sk in mismatched:
        assert sk.audio_clip != sk.clip
        heard = _audio(match / design.stimuli[sid])
        n = min(len(heard), *(len(s) for s in speech.values())) - 4000
        corr = {
            c: float(np.corrcoef(heard[2000 : 2000 + n], s[2000 : 2000 + n])[0, 1])
            for c, s in speech.items()
        }
        assert corr[sk.audio_clip] > 0.9 > corr[sk.clip], (sid, corr)
    for trial in design.trials.values():
        kinds = sorted(key.stimuli[s].kind for s in trial.stimuli)
        if kinds == ["mismatched", "real"]:  # the same motion twice, once with its own speech
            a, b = (key.stimuli[s] for s in trial.stimuli)
            assert (a.condition, a.clip) == (b.condition, b.clip)


def test_control_trials_describe_the_labels_the_model_received(match, conditions):
    design, key = read_design(match), read_key(match)
    schema = load_schema()
    control = {t: tr for t, tr in design.trials.items() if tr.descriptions}
    assert control and set(control) == set(key.correct)
    for tid, trial in control.items():
        (sid,) = trial.stimuli
        sk = key.stimuli[sid]
        if sk.condition != "model":
            continue
        table = load_motion_npz(conditions["model"] / f"{sk.clip}.npz").labels
        assert trial.descriptions[key.correct[tid]] == describe_labels(table, schema)
        assert trial.descriptions[1 - key.correct[tid]] != describe_labels(table, schema)


def test_describe_labels_names_the_dominant_labels_per_hand():
    schema = load_schema()
    table = np.full((schema.n_groups, 100), -1, np.float32)
    row = {name: i for i, name in enumerate(schema.names)}
    for group, value in (
        ("phrase_right", "iconic"),
        ("hand_shape_right", "C"),
        ("extent_right", "LARGE"),
    ):
        table[row[group]] = schema.encode(group, value)
    table[row["phrase_right"], 80:] = 0  # rest for a fifth: the dominant phrase stays iconic
    table[row["extent_right"], :50] = schema.encode("extent_right", "0")  # "no value": left out
    table[row["phrase_left"], :5] = schema.encode("phrase_left", "beat")  # too rare: rest
    assert describe_labels(table, schema) == (
        "right hand: iconic gestures, C shape, large movements; left hand: rest"
    )


def _error_line(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("gesturegen study: error: "), err
    return err


def test_bad_inputs_end_with_one_line_and_leave_nothing(conditions, tmp_path, capsys):
    mocap, model = (f"{n}={p}" for n, p in conditions.items())
    out = tmp_path / "study"
    base = ["study", "make", str(out)]
    cases = [
        ([*base, "--type", "pairwise", "--condition", mocap], "at least 2 conditions"),
        ([*base, "--type", "pairwise", "--condition", mocap, "--condition", "model"], "NAME=PATH"),
        (
            [
                *base,
                "--type",
                "pairwise",
                "--condition",
                mocap,
                "--condition",
                f"model={tmp_path}/x",
            ],
            "no such file or folder",
        ),
        (
            [
                *base,
                "--type",
                "pairwise",
                "--condition",
                mocap,
                "--condition",
                model,
                "--clips",
                "nope",
            ],
            "has no clip nope",
        ),
        (
            [*base, "--type", "pairwise", "--condition", mocap, "--condition", model, "--control"],
            "only for --type match",
        ),
        ([*base, "--type", "pairwise", "--condition", mocap, "--condition", mocap], "given twice"),
        (
            [*base, "--type", "rating", "--condition", f"model={tmp_path}"],
            "no motions in it",
        ),
    ]
    for argv, message in cases:
        assert message in _error_line(capsys, argv)
    assert not out.exists()
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    argv = [*base, "--type", "rating", "--condition", mocap]
    assert "not empty" in _error_line(capsys, argv)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no temporary folder


def test_unreadable_speech_is_refused_before_anything_is_written(conditions, tmp_path, capsys):
    broken = tmp_path / "broken"
    broken.mkdir()
    (tmp_path / "speech").mkdir()
    for npz in sorted(conditions["model"].glob("*.npz")):
        motion = load_motion_npz(npz)
        (tmp_path / "speech" / f"{npz.stem}.wav").write_bytes(b"RIFF not really a wave file")
        save_motion_npz(
            broken / npz.name, motion.positions, motion.fps, extra={"audio": "none.wav"}
        )
    argv = ["study", "make", str(tmp_path / "s"), "--type", "rating"]
    argv += ["--condition", f"broken={broken}", "--audio-dir", str(tmp_path / "speech")]
    assert "unreadable audio" in _error_line(capsys, argv)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "speech"]
    silent = [
        "study",
        "make",
        str(tmp_path / "s"),
        "--type",
        "rating",
        "--condition",
        f"b={broken}",
    ]
    assert "no speech found" in _error_line(capsys, silent)


def test_audio_dir_supplies_the_speech_of_moved_motion_files(conditions, tmp_path):
    moved = tmp_path / "moved"
    moved.mkdir()
    speech = tmp_path / "speech"
    speech.mkdir()
    for npz in sorted(conditions["model"].glob("*.npz")):
        (moved / npz.name).write_bytes(npz.read_bytes())  # its relative audio entry now dangles
        audio, sr = sf.read(conditions["mocap"] / npz.stem / "audio.wav")
        sf.write(speech / f"{npz.stem}.wav", audio, sr)
    made = make_study(
        tmp_path / "s", "rating", {"model": moved}, seed=0, audio_dir=speech, progress=False
    )
    sources = json.loads((made.path / "private" / "sources.json").read_text())
    assert {Path(p).parent.name for p in sources["audio"].values()} == {"speech"}
    assert made.n_stimuli == len(list((made.path / "stimuli").iterdir()))
