"""The recognisers' own corpora: ``synth --judge-clips / --guide-clips`` and
``recognizer.corpus`` / ``recognizer.guide_corpus`` (training/judge_data.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from tests.conftest import ONE_STEP_EMBEDDER

from gesturegen.config import load_config, packaged_config_path
from gesturegen.errors import UserError


@pytest.fixture(scope="module")
def judge_corpus(tmp_path_factory):
    """A 3-clip annotated corpus and 3-clip judge and guide corpora of the same seed (8 s)."""
    from gesturegen.corpora.synthetic import synthesize_corpora

    out = tmp_path_factory.mktemp("judge")
    summary = synthesize_corpora(
        out,
        annotated_clips=3,
        unannotated_clips=0,
        judge_clips=3,
        guide_clips=3,
        seconds=8.0,
        progress=False,
    )
    return out, summary


def test_synth_writes_a_judge_corpus_from_its_own_streams(judge_corpus):
    from gesturegen.io.corpus_folder import list_clips, read_clip

    out, summary = judge_corpus
    clips = {}
    for name in ("saga", "judge", "guide"):
        clips[name] = {c: read_clip(out / name / c) for c in list_clips(out / name)}
    for name in ("judge", "guide"):
        assert summary["corpora"][name]["clips"] == 3
        splits = json.loads((out / name / "splits.json").read_text())
        assert set(splits.values()) == {"train"}  # the recogniser trains on every clip
        assert all(c.annotated for c in clips[name].values())
        speakers = {c.speaker for c in clips[name].values()}
        assert speakers <= {c.speaker for c in clips["saga"].values()}
    for a, b in (("saga", "judge"), ("saga", "guide"), ("judge", "guide")):
        shared = sorted(set(clips[a]) & set(clips[b]))
        assert shared  # the same clip ids (speaker, recording, clip) ...
        for cid in shared:  # ... but other words, gestures and motion: no clip repeats
            x, y = clips[a][cid], clips[b][cid]
            assert [w.word for w in x.words] != [w.word for w in y.words]
            n = min(len(x.positions), len(y.positions))
            assert not np.allclose(x.positions[:n], y.positions[:n])


def test_judge_windows_are_the_windows_prepare_writes(judge_corpus, tmp_path):
    """Prepared as a corpus of its own, the judge corpus gives the same motion and label
    windows as judge_windows reads with that dataset's normaliser."""
    from gesturegen.data.dataset import PreparedDataset, load_normalizer
    from gesturegen.data.prepare import prepare_dataset
    from gesturegen.labels import load_schema
    from gesturegen.training.judge_data import judge_windows

    out, _ = judge_corpus
    cfg = load_config(packaged_config_path("tiny"))
    prepare_dataset(tmp_path / "data", [("saga", out / "judge")], cfg, progress=False)
    train = PreparedDataset(tmp_path / "data", "train")
    motion, labels = judge_windows(
        out / "judge", cfg, load_normalizer(tmp_path / "data"), load_schema()
    )
    assert motion.shape == (len(train), cfg.data.window_frames, *motion.shape[2:])
    assert labels.shape == (len(train), load_schema().n_groups, cfg.data.window_frames)
    want_motion = np.stack([train[i]["motion"] for i in range(len(train))])
    want_labels = np.stack([train[i]["labels"] for i in range(len(train))])
    np.testing.assert_allclose(motion, want_motion, atol=1e-5)
    np.testing.assert_array_equal(labels, want_labels)
    assert (labels >= 1).any()  # gestures, not only "none"


def test_judge_windows_refuse_a_folder_without_annotated_train_clips(judge_corpus, tmp_path):
    from gesturegen.data.normalization import Normalizer
    from gesturegen.labels import load_schema
    from gesturegen.training.judge_data import judge_windows

    out, _ = judge_corpus
    cfg = load_config(packaged_config_path("tiny"))
    norm = Normalizer(np.zeros((53, 3), np.float32), np.ones((53, 3), np.float32))
    with pytest.raises(UserError, match="not a corpus folder"):
        judge_windows(tmp_path / "missing", cfg, norm, load_schema())
    only_test = tmp_path / "test_only"
    only_test.mkdir()
    (only_test / "splits.json").write_text(json.dumps({"s01_r01_c001": "test"}))
    with pytest.raises(UserError, match="no annotated train-split clip"):
        judge_windows(only_test, cfg, norm, load_schema())


def _stage_steps(data, tmp, overrides):
    from safetensors.torch import load_file

    from gesturegen.checkpoint import RunDir
    from gesturegen.training.run import train

    base = [
        *ONE_STEP_EMBEDDER,
        "recognizer.channels=8",
        "recognizer.res_channels=8",
        "recognizer.n_blocks=1",
        "train.recognizer.epochs=1",
        "train.recognizer.batch_size=16",
        "loss.control=1",  # trains the guide too
    ]
    train(tmp, data, load_config(None, base + overrides), "embedder")
    run = RunDir(tmp)
    meta = run.meta()["stages"]["embedder"]
    weights = load_file(run.weights_path("recognizer"))
    return meta["recognizer"]["step"], meta["guide"]["step"], weights


@pytest.mark.xdist_group("tiny_run")
def test_each_recogniser_reads_its_own_corpus(tiny_run, judge_corpus, tmp_path):
    """recognizer.corpus adds the judge corpus's windows to the judge's epochs (more steps,
    other weights) and not to the guide's; recognizer.guide_corpus the other way round."""
    _, data, _ = tiny_run
    out, _ = judge_corpus
    plain_steps, plain_guide, plain = _stage_steps(data, tmp_path / "a", [])
    steps, guide, judged = _stage_steps(
        data, tmp_path / "b", [f"recognizer.corpus={out / 'judge'}"]
    )
    assert steps > plain_steps and guide == plain_guide
    assert any(not torch.equal(plain[k], judged[k]) for k in plain)
    steps, guide, same = _stage_steps(
        data, tmp_path / "c", [f"recognizer.guide_corpus={out / 'guide'}"]
    )
    assert steps == plain_steps and guide > plain_guide
    assert all(torch.equal(plain[k], same[k]) for k in plain)  # the judge is untouched


def test_recognizer_corpus_that_does_not_exist_is_one_line_and_exit_2(tiny_run, tmp_path, capsys):
    from gesturegen.cli import main

    _, data, _ = tiny_run
    rc = main(
        [
            "train",
            str(tmp_path / "run"),
            "--data",
            str(data),
            "--config",
            str(packaged_config_path("tiny")),
            "--stage",
            "embedder",
            "--set",
            f"recognizer.corpus={tmp_path / 'nowhere'}",
            *[x for o in ONE_STEP_EMBEDDER for x in ("--set", o)],
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2
    assert "recognizer.corpus" in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()  # refused before any stage trained
