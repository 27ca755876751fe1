"""Embedder stage and ``gesturegen evaluate`` on the shared tiny run (conftest ``tiny_run``)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import ONE_STEP_EMBEDDER
from gesturegen.checkpoint import RunDir
from gesturegen.cli import main
from gesturegen.config import load_config
from gesturegen.data import dataset as ds
from gesturegen.data.motion_space import MotionSpace
from gesturegen.evaluation.clips import clip_windows, load_eval_clip
from gesturegen.evaluation.evaluate import (
    BEAT_VARIANT_NAMES,
    NORMALISERS_FROM_EVALUATED,
    NORMALISERS_FROM_TRAIN,
    evaluate,
    select_clips,
    split_halves,
    write_report,
)
from gesturegen.evaluation.joins import unblended_sequence
from gesturegen.evaluation.report import csv_rows, fmt, markdown_table
from gesturegen.io.prepared import read_manifest, write_manifest
from gesturegen.labels import load_schema
from gesturegen.metrics import beat_normalisers
from gesturegen.models.loaders import load_embedder, load_recognizer
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.runtime import file_sha1
from gesturegen.training.run import stages_for

pytestmark = pytest.mark.xdist_group("tiny_run")

ROWS = ("ground_truth", "model")


def _numbers(x):
    """Every float/int leaf of a nested report section."""
    if isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _numbers(v)
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield x


@pytest.fixture(scope="module")
def evaluated(tiny_run, tmp_path_factory):
    """``gesturegen evaluate`` through the CLI: (report dict, printed stdout, report path)."""
    _, data, run = tiny_run
    out = tmp_path_factory.mktemp("evaluate") / "reports" / "report.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            [
                "evaluate",
                "--checkpoint",
                str(run),
                "--data",
                str(data),
                "--out",
                str(out),
                "--seed",
                "3",
                "--diversity-repeats",
                "5",
            ]
        )
    assert rc == 0
    return json.loads(out.read_text()), buf.getvalue(), out


def test_embedder_stage_writes_both_networks(tiny_run):
    _, _, run_dir = tiny_run
    run = RunDir(run_dir)
    cfg = run.config()
    assert "embedder" in stages_for("all", cfg)
    assert run.has_weights("embedder") and run.has_weights("recognizer")
    info = run.meta()["stages"]["embedder"]
    assert info["step"] > 0 and info["recognizer"]["step"] > 0
    assert (run.root / "logs" / "embedder.csv").is_file()
    assert (run.root / "logs" / "recognizer.csv").is_file()
    n_joints = run.meta()["dims"]["n_joints"]
    emb = load_embedder(run, cfg, n_joints)
    x = torch.randn(3, cfg.data.gen_frames, n_joints, 3)
    mu = emb.encode(x)
    assert mu.shape == (3, cfg.embedder.latent)
    emb.train()  # features are the mean: same in train mode, per sample
    assert torch.allclose(emb.encode(x), mu)
    assert torch.allclose(emb.encode(x[:1]), mu[:1], atol=1e-6)
    rec = load_recognizer(run, cfg, n_joints)
    pred = rec.predict(torch.randn(1, 20, n_joints, 3))
    assert pred.shape == (1, len(load_schema().categorical_groups), 20)


def test_embedder_stage_skips_recognizer_without_annotated_corpus(tiny_run, tmp_path, caplog):
    from gesturegen.data.prepare import prepare_dataset
    from gesturegen.training.run import train

    corpus, _, _ = tiny_run
    cfg = load_config(
        None,
        [*ONE_STEP_EMBEDDER, "train.embedder.batch_size=8"],
    )
    prepare_dataset(tmp_path / "data", [("bige", corpus / "bige")], cfg, progress=False)
    caplog.set_level("INFO")
    train(tmp_path / "run", tmp_path / "data", cfg, "embedder")
    run = RunDir(tmp_path / "run")
    assert run.has_weights("embedder")
    assert not run.has_weights("recognizer")
    assert run.meta()["stages"]["embedder"]["recognizer"] is None
    assert "recogniser is skipped" in caplog.text


def test_report_has_every_section(evaluated, tiny_run):
    report, _, _ = evaluated
    _, data, run = tiny_run
    card = report["config_card"]
    assert card["checkpoint_sha1"] == file_sha1(run / "generator.safetensors")
    assert card["embedder_sha1"] == file_sha1(run / "embedder.safetensors")
    assert card["data_manifest_sha1"] == file_sha1(data / "manifest.json")
    assert card["split"] == "test" and card["seed"] == 3
    assert card["package_version"]
    n_test = len(ds.load_clips(data)["test"])
    assert card["n_samples"] == card["n_clips"] == n_test
    assert card["n_windows"] == sum(c["n_windows"] for c in report["corpora"].values()) > 0
    assert set(report["corpora"]) == {"saga", "bige"}
    assert report["corpora"]["saga"]["annotated"] and not report["corpora"]["bige"]["annotated"]
    for sec in report["corpora"].values():
        gt, model = sec["rows"]["ground_truth"], sec["rows"]["model"]
        assert gt["fgd"] == 0.0 and gt["maje"] == 0.0  # by definition
        assert model["fgd"] > 0 and model["maje"] > 0
        lo, hi = model["fgd_ci"]
        assert 0.0 <= lo <= hi and lo < model["fgd"] * 1.5 and hi > model["fgd"] / 1.5
        assert gt["fgd_split_half"] > 0
        assert sec["beat_normalisers"]["source"] == NORMALISERS_FROM_TRAIN
        joins = model["joins"]
        assert joins["n_joins"] > 0 and gt["joins"]["n_joins"] == joins["n_joins"]
        for row in (joins, joins["blended"], gt["joins"]):
            assert row["velocity"] > 0 and row["jerk"] > 0 and row["rest_reversion"] > 0
        for row in (gt, model):
            assert row["diversity"] > 0
            assert row["diversity_repeats"]["n"] == 5 and row["diversity_repeats"]["std"] >= 0
            assert set(row["beat_consistency"]) == set(BEAT_VARIANT_NAMES)
            assert row["bc"] == row["beat_consistency"]["emage"]
            for v in row["beat_consistency"].values():
                assert v is None or 0.0 <= v <= 1.0
        assert all(math.isfinite(x) for x in _numbers(sec))
        if sec["annotated"]:
            for row in (gt, model):  # gt: the recogniser's ceiling on ground truth
                c = row["control"]
                assert 0.0 <= c["accuracy"] <= 1.0 and 0.0 <= c["macro_f1"] <= 1.0
                assert 0.0 < c["majority_rate"] <= 1.0
                assert "phase_right" in c["per_group"] and "entity_occurrence" not in c["per_group"]
        else:
            assert gt["control"] is None and model["control"] is None


def test_markdown_table_is_printed(evaluated):
    _, text, _ = evaluated
    first = text.split("\n\n")[0]  # the comparison table; the counterfactual one follows
    lines = [ln for ln in first.splitlines() if ln.startswith("|")]
    assert lines[0].startswith("| Method |") and "saga FGD" in lines[0] and "bige BC" in lines[0]
    assert lines[2].startswith("| GT | 0.000 (split-half ")
    assert "saga Join vel." in lines[0] and "bige Rest rev." in lines[0]
    assert len(lines) == 4  # header, rule, GT, model
    assert "ceil." in lines[3]


def test_counterfactual_control_is_scored_against_the_edited_request(evaluated):
    report, text, _ = evaluated
    assert report["config_card"]["counterfactual_draws"] == 1
    assert "counterfactual_control" not in report["corpora"]["bige"]["rows"]["model"]
    cf = report["corpora"]["saga"]["rows"]["model"]["counterfactual_control"]
    ceiling = report["corpora"]["saga"]["rows"]["ground_truth"]["control"]["per_group"]
    assert cf["n_clips"] == report["corpora"]["saga"]["n_clips"]
    assert set(cf["per_kind"]) == {"swap_hands", "set_class", "retime", "other_clip"}
    assert cf["shift_frames"] == round(0.5 * 15)  # retime: a hand's gestures moved 0.5 s
    assert "phase_right" not in cf["per_kind"]["set_class"]["per_group"]  # phase keeps order
    assert "phase_right" in cf["per_kind"]["retime"]["per_group"]
    # per kind, per group: the edits of each kind alone add up to the pooled edits
    for name in ("phase_right", "hand_shape_left"):
        kinds = [k["per_group"][name] for k in cf["per_kind"].values() if name in k["per_group"]]
        assert sum(k["n_edits"] for k in kinds) == cf["per_group"][name]["n_edits"]
        assert sum(k["n_edited"] for k in kinds) == cf["per_group"][name]["n_edited"]
    for name in ("phase_right", "hand_shape_left", "practice_right", "extent_left"):
        sc = cf["per_group"][name]
        assert sc["ceiling"] == ceiling[name]["accuracy"]
        assert sc["n"] > 0 and 0 < sc["n_edited"] <= sc["n"] and sc["n_edits"] >= 1
        for key in ("accuracy", "macro_f1", "majority_rate", "edited_accuracy"):
            assert 0.0 <= sc[key] <= 1.0
        moved = sc["changed_to_requested"]
        assert moved is None or 0.0 <= moved <= 1.0
    schema = load_schema()
    hands = {g.name for g in schema.categorical_groups if g.hand is not None}
    assert hands <= set(cf["per_group"]) <= {g.name for g in schema.categorical_groups}
    assert cf["hand_groups"]["n_groups"] == len(hands)
    assert "Counterfactual control, saga" in text and "| hand_shape_right |" in text


def test_evaluate_twice_gives_identical_numbers(evaluated, tiny_run):
    report, _, path = evaluated
    _, data, run = tiny_run
    again = evaluate(run, data, seed=3, diversity_repeats=5, progress=False)
    assert again["corpora"] == report["corpora"]
    second = path.with_name("again.json")  # same folder: the same relative provenance paths
    write_report(second, again)
    assert json.loads(second.read_text())["config_card"] == report["config_card"]


def test_report_records_no_absolute_paths(evaluated, tiny_run):
    report, _, path = evaluated
    _, data, run = tiny_run
    card = report["config_card"]
    for key, target in (("checkpoint", run), ("data", data)):
        assert not Path(card[key]).is_absolute()
        assert (path.parent / card[key]).resolve() == Path(target).resolve()


def test_ground_truth_windows_equal_the_prepared_windows(tiny_run):
    _, data, run = tiny_run
    cfg = RunDir(run).config()
    entry = ds.load_clips(data)["test"][0]
    clip = load_eval_clip(entry, cfg, MotionSpace(ds.load_normalizer(data)), load_schema())
    starts = clip_windows(len(clip.gt_directions), cfg)
    assert len(starts) == entry["n_windows"]
    prepared = ds.PreparedDataset(data, "test")
    for k, s in enumerate(starts):
        window = prepared[entry["first_window"] + k]["motion"]
        mine = clip.gt_directions[s : s + cfg.data.window_frames]
        np.testing.assert_allclose(mine, window, atol=1e-4)


def test_missing_embedder_exits_2_naming_the_file(tiny_run, tmp_path, capsys):
    _, data, run = tiny_run
    broken = tmp_path / "run"
    shutil.copytree(
        run, broken, ignore=shutil.ignore_patterns("embedder.safetensors", "state", "tb", "logs")
    )
    out = tmp_path / "report.json"
    rc = main(["evaluate", "--checkpoint", str(broken), "--data", str(data), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "embedder.safetensors" in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_select_clips_caps_per_corpus():
    clips = [{"corpus": c, "clip_id": str(i)} for i, c in enumerate("aabbba")]
    got = select_clips(clips, 2)
    assert [c["clip_id"] for c in got] == ["0", "1", "2", "3"]
    assert select_clips(clips, None) == clips


def test_table_helpers():
    assert fmt(None) == "-" and fmt(float("nan")) == "-" and fmt(0.5, 2) == "0.50"
    assert fmt(1e-6, 3) == "1.00e-06"
    table = markdown_table(["a", "b"], [["1", "2"]])
    assert table.splitlines() == ["| a | b |", "| --- | --- |", "| 1 | 2 |"]


def test_diversity_across_seeds_is_zero_at_temperature_zero_only(tiny_run):
    _, data, run = tiny_run
    kwargs = dict(max_clips=1, diversity_repeats=2, progress=False, takes=2)
    means = evaluate(run, data, temperature=0.0, **kwargs)
    sampled = evaluate(run, data, temperature=1.0, **kwargs)
    assert means["config_card"]["takes"] == 2 and sampled["config_card"]["temperature"] == 1.0
    for name in means["corpora"]:
        assert means["corpora"][name]["rows"]["model"]["take_diversity"] == 0.0
        assert sampled["corpora"][name]["rows"]["model"]["take_diversity"] > 0.0
    single = evaluate(run, data, max_clips=1, diversity_repeats=2, progress=False)
    assert all(c["rows"]["model"]["take_diversity"] is None for c in single["corpora"].values())


def test_table_and_csv_show_the_mean_diversity_and_the_fgd_interval(evaluated):
    report, text, _ = evaluated
    sec = report["corpora"]["saga"]
    model = sec["rows"]["model"]
    row = next(r for r in csv_rows("m", report) if r["corpus"] == "saga")
    assert row["diversity_mean"] == model["diversity_repeats"]["mean"]
    assert row["diversity_single_draw"] == model["diversity"]
    assert [row["fgd_ci_lo"], row["fgd_ci_hi"]] == model["fgd_ci"]
    assert row["rest_reversion"] == model["joins"]["rest_reversion"]
    model_line = [ln for ln in text.splitlines() if ln.startswith("|")][3]
    assert fmt(model["diversity_repeats"]["mean"]) in model_line
    assert f"{fmt(model['fgd'])} [{fmt(model['fgd_ci'][0])}, " in model_line


def test_raw_chunks_leave_the_motion_unchanged_and_tile(tiny_run):
    _, data, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    rng = np.random.default_rng(0)
    request = GenerationRequest(audio=rng.normal(0, 0.1, 16000 * 6).astype(np.float32))
    plain = pipe.generate(request)
    kept = pipe.generate(request, keep_raw_chunks=True)
    assert plain.raw_chunks is None
    np.testing.assert_array_equal(kept.positions, plain.positions)
    m, n = pipe.seed_frames, pipe.gen_frames
    raw = kept.raw_chunks
    assert raw.shape == (len(kept.chunk_starts), m + n, pipe.motion_space.n_joints, 3)
    seq, joins = unblended_sequence(raw, kept.chunk_starts, m, len(plain.positions))
    assert len(seq) == len(plain.positions) and joins == [s + m for s in kept.chunk_starts[1:]]
    np.testing.assert_array_equal(seq[: m + n], raw[0])
    np.testing.assert_array_equal(seq[joins[0] : joins[0] + n], raw[1, m:])
    # the blended motion keeps the previous chunk's frames up to the join: the same as raw
    np.testing.assert_allclose(kept.directions[: joins[0]], seq[: joins[0]], atol=1e-5)


def test_unblended_sequence_and_split_halves_closed_form():
    raw = np.arange(3 * 6, dtype=float).reshape(3, 6, 1, 1) * np.ones((1, 1, 2, 3))
    seq, joins = unblended_sequence(raw, [0, 4, 8], seed_frames=2, n_frames=13)
    assert joins == [6, 10]
    np.testing.assert_array_equal(seq[:, 0, 0], [0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 14, 15, 16])
    with np.testing.assert_raises(ValueError):
        unblended_sequence(raw, [0, 3, 8], seed_frames=2, n_frames=13)
    np.testing.assert_array_equal(
        split_halves(np.array([0, 8, 16, 24, 32]), 50, 10), [0, 0, -1, -1, 1]
    )


def test_beat_normalisers_come_from_the_training_split(evaluated, tiny_run):
    report, _, _ = evaluated
    _, data, run = tiny_run
    cfg = RunDir(run).config()
    space, schema = MotionSpace(ds.load_normalizer(data)), load_schema()
    stored = read_manifest(data).beat_normalisers
    assert set(stored) == {"saga", "bige"}
    clips = ds.load_clips(data)
    for name, sec in report["corpora"].items():
        assert stored[name].split == "train"

        def fit(split, corpus=name):
            entries = [e for e in clips[split] if e["corpus"] == corpus]
            gt = [load_eval_clip(e, cfg, space, schema).gt_positions for e in entries]
            return beat_normalisers(gt, cfg.data.fps)

        train, test = fit("train"), fit("test")
        # prepare's statistics are those of the training clips in evaluate's representation
        np.testing.assert_allclose(stored[name].mean_speed, train.mean_speed, rtol=1e-4)
        np.testing.assert_allclose(
            stored[name].mean_angle_change, train.mean_angle_change, rtol=1e-4
        )
        used = sec["beat_normalisers"]
        np.testing.assert_allclose(used["mean_speed"], train.mean_speed, rtol=1e-4)
        assert not np.allclose(used["mean_speed"], test.mean_speed, rtol=1e-3)


def test_dataset_without_stored_normalisers_falls_back_with_a_note(tiny_run, caplog):
    _, data, run = tiny_run
    old = data.parent / "data_without_beat_normalisers"  # a sibling: clips.json paths hold
    if not old.exists():
        shutil.copytree(data, old)
        manifest = read_manifest(old)
        write_manifest(old, dataclasses.replace(manifest, beat_normalisers=None))
    assert "beat_normalisers" not in json.loads((old / "manifest.json").read_text())
    caplog.set_level("WARNING")
    report = evaluate(run, old, max_clips=1, diversity_repeats=2, progress=False)
    assert "training-split beat normalisers" in caplog.text
    assert any("training-split beat normalisers" in n for n in report["notes"])
    for sec in report["corpora"].values():
        assert sec["beat_normalisers"]["source"] == NORMALISERS_FROM_EVALUATED
