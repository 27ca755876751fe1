"""Inference: long-form chunking, blended joins, streaming, determinism, exports, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from gesturegen.cli import main
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.pipeline import GenerationRequest, GesturePipeline

pytestmark = pytest.mark.xdist_group("tiny_run")


@pytest.fixture(scope="module")
def pipe_and_clip(tiny_run):
    corpus, _, run = tiny_run
    saga = corpus / "saga"
    test = sorted(c for c, s in read_splits(saga).items() if s == "test")
    return GesturePipeline.from_checkpoint(run), read_clip(saga / test[0]), run, saga / test[0]


def test_length_matches_audio_and_is_deterministic(pipe_and_clip):
    pipe, clip, _, _ = pipe_and_clip
    for seconds in (0.5, 2.3, 7.9):
        audio = clip.audio[: int(seconds * clip.sample_rate)]
        res = pipe.generate(
            GenerationRequest(audio, clip.sample_rate, clip.words, None, clip.speaker, 3)
        )
        assert abs(len(res.positions) - seconds * 15) <= 1
        assert res.positions.shape[1:] == (53, 3) and np.isfinite(res.positions).all()
    request = GenerationRequest(clip.audio, clip.sample_rate, clip.words, None, clip.speaker, 1)
    a = pipe.generate(request)
    b = pipe.generate(request)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_any_sample_rate_is_resampled(pipe_and_clip):
    import scipy.signal

    pipe, clip, _, _ = pipe_and_clip
    audio44 = scipy.signal.resample_poly(clip.audio, 441, 160).astype(np.float32)
    res = pipe.generate(GenerationRequest(audio44, 44100, clip.words, speaker=clip.speaker))
    assert abs(len(res.positions) - clip.duration * 15) <= 1


def test_joins_have_no_jump(pipe_and_clip, tiny_run):
    """Largest frame-to-frame speed at chunk joins <= 99th percentile inside chunks.

    Pooled over every test clip of both corpora. A join step is the step into the first
    frame the new chunk generated (frame ``start + M``) and the step after it.
    """
    pipe = pipe_and_clip[0]
    corpus = tiny_run[0]
    m = pipe.seed_frames
    at_joins, inside = [], []
    for name in ("saga", "bige"):
        for cid, split in sorted(read_splits(corpus / name).items()):
            if split != "test":
                continue
            clip = read_clip(corpus / name / cid)
            request = GenerationRequest(
                clip.audio, clip.sample_rate, clip.words, None, clip.speaker
            )
            res = pipe.generate(request)
            speed = np.linalg.norm(np.diff(res.positions, axis=0), axis=-1).max(axis=1)
            joins = {i for s in res.chunk_starts[1:] for i in (s + m - 1, s + m)}
            assert len(res.chunk_starts) >= 3
            at_joins += [speed[i] for i in sorted(joins) if i < len(speed)]
            inside += [v for i, v in enumerate(speed) if i not in joins]
    assert max(at_joins) <= np.percentile(inside, 99), (max(at_joins), np.percentile(inside, 99))


def test_stream_equals_generate(pipe_and_clip):
    pipe, clip, _, _ = pipe_and_clip
    request = GenerationRequest(clip.audio, clip.sample_rate, clip.words, speaker=clip.speaker)
    full = pipe.generate(request)
    chunks = list(pipe.stream(request))
    assert len(chunks) == len(full.chunk_starts)
    assert [c.start for c in chunks] == full.chunk_starts
    np.testing.assert_array_equal(np.concatenate([c.positions for c in chunks]), full.positions)


def test_temperature_samples_the_latents_from_the_seed(pipe_and_clip):
    """T > 0: one seed repeats exactly, another seed differs; T = 0: the seed changes nothing."""
    pipe, clip, _, _ = pipe_and_clip
    audio = clip.audio[: 6 * clip.sample_rate]

    def run(seed: int, temperature: float) -> np.ndarray:
        request = GenerationRequest(
            audio, clip.sample_rate, clip.words, None, clip.speaker, seed, temperature
        )
        return pipe.generate(request).positions

    mean_0, mean_1 = run(0, 0.0), run(1, 0.0)
    np.testing.assert_array_equal(mean_0, mean_1)
    hot_0, hot_0_again, hot_1 = run(0, 1.0), run(0, 1.0), run(1, 1.0)
    np.testing.assert_array_equal(hot_0, hot_0_again)
    assert np.abs(hot_0 - hot_1).mean() > 1e-4
    assert np.abs(hot_0 - mean_0).mean() > 1e-4
    # more noise moves the motion further from the latent means, on average over seeds
    warm = np.mean([np.abs(run(s, 0.3) - mean_0).mean() for s in range(3)])
    hot = np.mean([np.abs(run(s, 1.0) - mean_0).mean() for s in range(3)])
    assert hot > warm > 0
    # streaming draws the same noise as generate
    request = GenerationRequest(audio, clip.sample_rate, clip.words, None, clip.speaker, 0, 1.0)
    chunks = np.concatenate([c.positions for c in pipe.stream(request)])
    np.testing.assert_array_equal(chunks, hot_0)


def test_temperature_must_be_a_finite_non_negative_number():
    from gesturegen.errors import UserError

    for bad in (-1.0, float("nan"), float("inf"), True):
        with pytest.raises(UserError, match="temperature"):
            GenerationRequest(np.zeros(10, np.float32), temperature=bad)


def test_generate_cli_outputs(pipe_and_clip, tmp_path):
    _, clip, run, clip_dir = pipe_and_clip
    timeline = tmp_path / "tl.yaml"
    timeline.write_text(
        "intervals:\n  - {start: 1.0, end: 2.5, labels: {phase_right: stroke, "
        "practice_right: indexing}}\ndefaults: {phrase_right: deictic}\n"
    )
    out = tmp_path / "m.npz"
    rc = main(
        [
            "generate",
            "--checkpoint",
            str(run),
            "--audio",
            str(clip_dir / "audio.wav"),
            "--words",
            str(clip_dir / "words.tsv"),
            "--labels",
            str(timeline),
            "--out",
            str(out),
            "--bvh",
            str(tmp_path / "m.bvh"),
            "--json",
            str(tmp_path / "m.json"),
            "--explain",
        ]
    )
    assert rc == 0
    z = np.load(out)
    assert z["positions"].shape[1:] == (53, 3) and float(z["fps"]) == 15
    assert "labels" in z.files and "parents" in z.files and "joint_names" in z.files
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["n_frames"] == len(z["positions"])
    import bvhio

    root = bvhio.readAsHierarchy(str(tmp_path / "m.bvh"))
    assert root is not None
    rc = main(
        [
            "generate",
            "--checkpoint",
            str(run),
            "--audio",
            str(clip_dir / "audio.wav"),
            "--text",
            "go left at the church",
            "--out",
            str(tmp_path / "t.npz"),
        ]
    )
    assert rc == 0 and (tmp_path / "t.npz").is_file()


@pytest.mark.parametrize(
    "case",
    [
        "missing_audio",
        "empty_audio",
        "corrupt_audio",
        "bad_timeline",
        "unknown_group",
        "unknown_value",
        "missing_weights",
        "negative_temperature",
    ],
)
def test_bad_input_exit_2_one_line(pipe_and_clip, tmp_path, case):
    _, clip, run, clip_dir = pipe_and_clip
    audio = clip_dir / "audio.wav"
    args = ["--checkpoint", str(run)]
    if case == "missing_audio":
        audio = tmp_path / "nope.wav"
    elif case == "empty_audio":
        audio = tmp_path / "empty.wav"
        audio.write_bytes(b"")
    elif case == "corrupt_audio":
        audio = tmp_path / "bad.wav"
        audio.write_bytes(b"RIFF1234WAVEjunkjunkjunk")
    elif case in ("bad_timeline", "unknown_group", "unknown_value"):
        tl = tmp_path / "tl.json"
        tl.write_text(
            {
                "bad_timeline": "{not json",
                "unknown_group": '{"defaults": {"phase_middle": "stroke"}}',
                "unknown_value": '{"defaults": {"phase_right": "wiggle"}}',
            }[case]
        )
        args += ["--labels", str(tl)]
    elif case == "missing_weights":
        broken = tmp_path / "run"
        broken.mkdir()
        for f in run.iterdir():
            if f.is_file() and f.name != "generator.safetensors":
                (broken / f.name).write_bytes(f.read_bytes())
        args = ["--checkpoint", str(broken)]
    elif case == "negative_temperature":
        args += ["--temperature", "-0.5"]
    out = tmp_path / "o.npz"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gesturegen",
            "generate",
            *args,
            "--audio",
            str(audio),
            "--out",
            str(out),
            "--bvh",
            str(tmp_path / "o.bvh"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert not out.exists() and not (tmp_path / "o.bvh").exists()


def test_beat2_speech_fixture_with_textgrid(pipe_and_clip, tmp_path):
    """Real 62 s conversational speech with its Praat alignment goes through `generate`."""
    from conftest import fixture_path

    wav = fixture_path("speech", "2_scott_0_2_2.wav")
    grid = fixture_path("speech", "2_scott_0_2_2.TextGrid")
    run = pipe_and_clip[2]
    out = tmp_path / "beat2.npz"
    rc = main(
        [
            "generate",
            "--checkpoint",
            str(run),
            "--audio",
            str(wav),
            "--words",
            str(grid),
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    import soundfile as sf

    duration = sf.info(str(wav)).duration
    z = np.load(out)
    assert abs(len(z["positions"]) - duration * 15) <= 1
    assert len(z["word_text"]) > 50  # the TextGrid words were used
