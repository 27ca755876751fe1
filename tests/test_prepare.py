"""``gesturegen prepare``: layout, train-only statistics, skipping, atomicity, determinism.

Also the pure pieces it is built from: words, vocabulary, windows, normaliser.
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from gesturegen.cli import main
from gesturegen.config import DataConfig, load_config
from gesturegen.data import dataset as ds
from gesturegen.data import prepare as prep
from gesturegen.data.features.loudness import LoudnessSettings, normalize_loudness
from gesturegen.data.features.text import Vocabulary, words_to_frames
from gesturegen.data.normalization import Normalizer, NormalizerAccumulator, clip_directions
from gesturegen.data.windows import gather_windows, n_windows, window_starts
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import SPLITS, read_clip, read_splits, write_clip
from gesturegen.io.prepared import FORMAT
from gesturegen.labels import load_schema
from gesturegen.records import WordTiming, normalize_word
from gesturegen.skeleton import UPPER_BODY, bone_lengths
from helpers_corpus import make_corpus, smooth_motion

CFG = load_config()
SECONDS = 3.0


@pytest.fixture(scope="module")
def corpora(tmp_path_factory) -> list[tuple[str, Path]]:
    root = tmp_path_factory.mktemp("corpora")
    a = make_corpus(root, "saga", n_clips=6, seconds=SECONDS, annotated=True, seed=1)
    b = make_corpus(
        root,
        "bige",
        n_clips=6,
        seconds=SECONDS,
        annotated=False,
        seed=2,
        fps=25.0,
        sample_rate=22050,
        speakers=("ted_1", "ted_2"),
    )
    return [("saga", a), ("bige", b)]


@pytest.fixture(scope="module")
def prepared(corpora, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("prepared") / "data"
    prep.prepare_dataset(out, corpora, CFG, progress=False)
    return out


def load(out: Path, split: str, field: str) -> np.ndarray:
    return np.load(out / split / f"{field}.npy")


def copy_corpora(corpora, dst: Path) -> list[tuple[str, Path]]:
    out = []
    for name, path in corpora:
        shutil.copytree(path, dst / name)
        out.append((name, dst / name))
    return out


# -- layout ------------------------------------------------------------------------------------
def test_layout_shapes_and_dtypes(prepared):
    m = json.loads((prepared / "manifest.json").read_text())
    assert m["format"] == FORMAT and m["complete"] and m["version"]
    assert (m["fps"], m["window_frames"], m["stride"], m["audio_fps"]) == (15, 34, 8, 60)
    assert m["audio_samples"] == round(34 / 15 * 16000)
    t, ta, f = m["window_frames"], 34 * 4, m["audio_feature_dim"]
    expected = {
        "motion": ((t, UPPER_BODY.n_joints, 3), np.float32),
        "audio": ((m["audio_samples"],), np.float16),
        "audio_features": ((ta, f), np.float16),
        "onsets": ((ta,), np.uint8),
        "words": ((t,), np.int32),
        "labels": ((load_schema().n_groups, t), np.float32),
        "speaker": ((), np.int32),
        "corpus": ((), np.int16),
        "annotated": ((), np.bool_),
        "clip_index": ((), np.int32),
        "start_frame": ((), np.int32),
    }
    # 3 s clips: 46 frames at 15 fps -> floor((46 - 34) / 8) + 1 = 2 windows per clip
    per_clip = n_windows(int(SECONDS * 15) + 1, 34, 8)
    assert per_clip == 2
    for split, n_clips in (("train", 8), ("val", 2), ("test", 2)):
        n = m["splits"][split]["n_windows"]
        assert n == n_clips * per_clip
        for field, (shape, dtype) in expected.items():
            arr = np.load(prepared / split / f"{field}.npy", mmap_mode="r")
            assert arr.shape == (n, *shape), field
            assert arr.dtype == dtype, field
            assert m["fields"][field]["shape"] == list(shape)
    assert [c["name"] for c in m["corpora"]] == ["saga", "bige"]
    assert [c["annotated"] for c in m["corpora"]] == [True, False]
    assert all(len(c["source_sha1"]) == 40 for c in m["corpora"])
    assert m["skipped"] == []
    vocab = json.loads((prepared / "vocab.json").read_text())
    assert vocab["speakers"][0] == "unknown" and set(vocab["speakers"][1:]) == {
        "spk_a",
        "spk_b",
        "ted_1",
        "ted_2",
    }
    assert vocab["words"][:2] == ["<pad>", "<unk>"] and "church" in vocab["words"]
    assert vocab["corpora"] == ["saga", "bige"]
    assert json.loads((prepared / "labels.json").read_text()) == load_schema().to_json()
    assert load_config(prepared / "config.yaml") == CFG
    assert Normalizer.load(prepared / "normalizer.npz").mean.shape == (UPPER_BODY.n_joints, 3)


def test_clips_json_indexes_windows(prepared):
    clips = json.loads((prepared / "clips.json").read_text())
    for split in SPLITS:
        ci, sf = load(prepared, split, "clip_index"), load(prepared, split, "start_frame")
        for i, c in enumerate(clips[split]):
            rows = slice(c["first_window"], c["first_window"] + c["n_windows"])
            assert np.all(ci[rows] == i)
            np.testing.assert_array_equal(sf[rows], window_starts(c["n_frames"], 34, 8))
            folder = prepared / c["dir"]  # stored relative to the dataset folder
            assert folder.is_dir() and c["corpus"] in ("saga", "bige")
            assert read_splits(folder.parent)[c["clip_id"]] == split


def test_labels_words_motion_content(prepared):
    corpus, labels = load(prepared, "train", "corpus"), load(prepared, "train", "labels")
    annotated = load(prepared, "train", "annotated")
    np.testing.assert_array_equal(annotated, corpus == 0)
    assert np.all(labels[corpus == 1] == -1)  # unannotated corpus: every group, every frame
    ann = labels[corpus == 0]
    assert ann.min() >= 0 and ann.max() >= 1
    occ = load_schema().group("entity_occurrence").index
    assert ann[:, occ].max() <= 1.0
    words = load(prepared, "train", "words")
    assert (words > 1).mean() > 0.3 and (words == 0).mean() > 0.05  # words and pauses
    # denormalised motion = direction vectors with template bone lengths
    norm = Normalizer.load(prepared / "normalizer.npz")
    dirs = norm.denormalize(load(prepared, "val", "motion"))
    lengths = np.linalg.norm(dirs, axis=-1)
    np.testing.assert_allclose(
        lengths, np.broadcast_to(UPPER_BODY.bone_lengths, lengths.shape), rtol=1e-3, atol=1e-5
    )
    # training windows are standardised by construction
    train = load(prepared, "train", "motion").reshape(-1, UPPER_BODY.n_joints, 3)
    assert abs(train.mean()) < 0.2 and 0.5 < train.std() < 1.5
    onsets = load(prepared, "train", "onsets")
    assert set(np.unique(onsets)) <= {0, 1} and onsets.sum() > 0


def test_window_audio_matches_the_clip(prepared):
    c = ds.load_clips(prepared)["train"][0]
    clip = read_clip(c["dir"])
    w = c["first_window"] + 1  # second window of the clip
    start = int(load(prepared, "train", "start_frame")[w])
    s0 = int(round(start / 15 * clip.sample_rate))
    audio = load(prepared, "train", "audio")[w].astype(np.float32)
    level = normalize_loudness(clip.audio, clip.sample_rate, LoudnessSettings.from_config(CFG.data))
    np.testing.assert_allclose(audio[:1000], level[s0 : s0 + 1000], atol=2e-3)


# -- train-only statistics, determinism ----------------------------------------------------------
def test_normalizer_and_vocab_fitted_on_train_only(corpora, prepared, tmp_path):
    changed = copy_corpora(corpora, tmp_path)
    saga = changed[0][1]
    rng = np.random.default_rng(5)
    for cid, split in read_splits(saga).items():
        if split == "val":
            clip = read_clip(saga / cid)
            clip.positions = smooth_motion(len(clip.positions), clip.fps, rng, amp=0.3)
            clip.words = [WordTiming(0.2, 0.6, "zebra")]
            write_clip(saga, clip)
    out = tmp_path / "data"
    prep.prepare_dataset(out, changed, CFG, progress=False)
    a, b = (Normalizer.load(p / "normalizer.npz") for p in (prepared, out))
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.std, b.std)
    assert "zebra" not in json.loads((out / "vocab.json").read_text())["words"]
    beat = [
        json.loads((p / "manifest.json").read_text())["beat_normalisers"] for p in (prepared, out)
    ]
    assert beat[0] == beat[1] and set(beat[0]) == {"saga", "bige"}  # the training split's
    assert (
        beat[0]["saga"]["split"] == "train"
        and len(beat[0]["saga"]["mean_speed"]) == UPPER_BODY.n_joints
    )
    assert not np.array_equal(load(prepared, "val", "motion"), load(out, "val", "motion"))
    np.testing.assert_array_equal(load(prepared, "train", "motion"), load(out, "train", "motion"))


def test_rerun_is_deterministic(corpora, prepared, tmp_path, monkeypatch):
    monkeypatch.setattr(prep, "_WINDOWS_PER_WRITE", 1)  # chunked writes give the same bytes
    out = tmp_path / "again"
    prep.prepare_dataset(out, corpora, CFG, progress=False)
    files = sorted(p.relative_to(prepared) for p in prepared.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    for rel in files:
        assert (prepared / rel).read_bytes() == (out / rel).read_bytes(), rel


# -- bad input ---------------------------------------------------------------------------------
def test_bad_clips_are_skipped_with_a_warning_and_counted(corpora, tmp_path, caplog):
    bad = copy_corpora(corpora, tmp_path)
    saga, bige = bad[0][1], bad[1][1]
    ids = sorted(read_splits(saga))
    nan_clip = read_clip(saga / ids[0])
    nan_clip.positions[3, 5, 1] = np.nan
    write_clip(saga, nan_clip)
    (bige / sorted(read_splits(bige))[1] / "audio.wav").unlink()
    out = tmp_path / "data"
    with caplog.at_level(logging.WARNING, logger="gesturegen.data.prepare"):
        result = prep.prepare_dataset(out, bad, CFG, progress=False)
    text = caplog.text
    assert "motion.npz: positions contain NaN" in text and ids[0] in text
    assert "audio.wav: missing" in text
    assert "skipped 2 of 12 clips" in text
    assert len(result.skipped) == 2 and result.n_seen == 12 and result.n_clips == 10
    m = json.loads((out / "manifest.json").read_text())
    assert len(m["skipped"]) == 2 and [c["n_skipped"] for c in m["corpora"]] == [1, 1]
    assert sum(s["n_windows"] for s in m["splits"].values()) == 10 * 2


def test_missing_corpus_or_splits_is_a_user_error(corpora, tmp_path, capsys):
    with pytest.raises(UserError, match="nowhere.*not found"):
        prep.prepare_dataset(tmp_path / "o", [("x", tmp_path / "nowhere")], CFG)
    no_splits = copy_corpora(corpora[:1], tmp_path)
    (no_splits[0][1] / "splits.json").unlink()
    with pytest.raises(UserError, match="splits.json: missing"):
        prep.prepare_dataset(tmp_path / "o", no_splits, CFG)
    with pytest.raises(UserError, match="unique"):
        prep.prepare_dataset(tmp_path / "o", [corpora[0], corpora[0]], CFG)
    rc = main(["prepare", str(tmp_path / "o"), "--corpus", f"x={tmp_path / 'nowhere'}"])
    assert rc == 2 and "gesturegen prepare: error:" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    with pytest.raises(UserError, match="/models/bert.*not found"):
        prep.check_pretrained_features(DataConfig(text_encoder_path="/models/bert"))


def test_refuses_to_overwrite_a_non_dataset_folder(corpora, tmp_path):
    out = tmp_path / "precious"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(UserError, match="not a prepared dataset"):
        prep.prepare_dataset(out, corpora, CFG, progress=False)
    assert (out / "notes.txt").read_text() == "keep me"


# -- atomicity -----------------------------------------------------------------------------------
def test_interrupted_prepare_leaves_nothing_that_looks_complete(
    corpora, prepared, tmp_path, monkeypatch
):
    real = prep.compute_audio_features
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise RuntimeError("simulated crash in pass 2")
        return real(*args, **kwargs)

    monkeypatch.setattr(prep, "compute_audio_features", flaky)
    out = tmp_path / "data"
    with pytest.raises(RuntimeError, match="simulated crash"):
        prep.prepare_dataset(out, corpora, CFG, progress=False)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # the temporary folder is gone too
    # an existing dataset survives a crashed re-run untouched
    shutil.copytree(prepared, out)
    before = (out / "manifest.json").read_bytes()
    calls["n"] = 0
    with pytest.raises(RuntimeError):
        prep.prepare_dataset(out, corpora, CFG, progress=False)
    assert (out / "manifest.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]
    # and a successful run replaces it
    monkeypatch.setattr(prep, "compute_audio_features", real)
    prep.prepare_dataset(out, corpora, load_config(None, ["data.stride=16"]), progress=False)
    assert json.loads((out / "manifest.json").read_text())["stride"] == 16


def test_cli_prepare(corpora, tmp_path, capsys):
    out = tmp_path / "cli"
    args = ["prepare", str(out), "--no-progress", "--set", "data.stride=16"]
    for name, path in corpora:
        args += ["--corpus", f"{name}={path}"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert f"prepared {out}" in printed and "train 8, val 2, test 2 windows" in printed
    m = json.loads((out / "manifest.json").read_text())
    assert m["stride"] == 16 and m["splits"]["train"]["n_windows"] == 8  # 1 window per clip


# -- pure pieces -----------------------------------------------------------------------------------
def test_normalize_word():
    assert normalize_word("Kirche,") == "kirche"
    assert normalize_word("Don’t") == "don't"
    assert normalize_word("Café") == "cafe"
    assert normalize_word("'quoted'") == "quoted"
    assert normalize_word("R2-D2!") == "r2d2"
    assert normalize_word("...") == ""


def test_vocabulary_build_encode_json():
    vocab = Vocabulary.from_words(["the", "The", "church", "tower", "the", "church", "a"], 4)
    assert vocab.words == ("<pad>", "<unk>", "the", "church")  # by count, capped at 4
    assert vocab.encode("THE") == 2 and vocab.encode("tower") == 1 and vocab.encode("?!") == 0
    again = Vocabulary.from_json(json.loads(json.dumps(vocab.to_json())))
    assert again == vocab and again.encode("church") == 3


def test_words_to_frames_hand_case():
    vocab = Vocabulary(("<pad>", "<unk>", "go", "left"))
    words = [WordTiming(0.0, 0.2, "go"), WordTiming(0.2, 0.45, "left"), WordTiming(0.6, 0.7, "x")]
    # fps 10: frames at 0.0 0.1 | 0.2 0.3 0.4 | 0.5 | 0.6 | 0.7 ...
    np.testing.assert_array_equal(words_to_frames(words, 9, 10, vocab), [2, 2, 3, 3, 3, 0, 1, 0, 0])
    assert words_to_frames(words, 9, 10, vocab).dtype == np.int64


def test_window_starts_and_gather():
    for k in (33, 34, 41, 42, 100):
        starts = window_starts(k, 34, 8)
        assert len(starts) == (0 if k < 34 else (k - 34) // 8 + 1) == n_windows(k, 34, 8)
        assert len(starts) == 0 or starts[-1] + 34 <= k
    got = gather_windows(np.arange(5), np.array([0, 3]), 4)
    np.testing.assert_array_equal(got, [[0, 1, 2, 3], [3, 4, 0, 0]])  # zero-padded


def test_normalizer_streaming_fit_and_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    chunks = [rng.normal(2.0, 3.0, (n, 53, 3)) for n in (5, 17, 1, 40)]
    chunks[0][:, 7, 2] = 0.5  # a constant coordinate -> floored std
    acc = NormalizerAccumulator(53)
    for c in chunks:
        acc.update(c)
    norm = acc.finalize()
    allx = np.concatenate(chunks)
    allx[:, 7, 2] = 0.5
    acc2 = NormalizerAccumulator(53)
    acc2.update(allx)
    np.testing.assert_allclose(acc2.finalize().mean, allx.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.mean[:, :2], np.concatenate(chunks).mean(0)[:, :2], rtol=1e-5)
    # one angular scale: std_j = s * bone_length_j, s = pooled std of unit directions
    lengths = UPPER_BODY.bone_lengths.astype(np.float64)[:, None]
    s = np.sqrt((np.concatenate(chunks).var(0) / lengths**2).mean())
    np.testing.assert_allclose(norm.std, np.broadcast_to(s * lengths, (53, 3)), rtol=1e-5)
    x = rng.normal(size=(4, 53, 3)).astype(np.float32)
    np.testing.assert_allclose(norm.denormalize(norm.normalize(x)), x, atol=1e-5)
    xt = torch.from_numpy(x)
    yt = norm.normalize(xt)
    assert isinstance(yt, torch.Tensor) and yt.dtype == torch.float32
    np.testing.assert_allclose(yt.numpy(), norm.normalize(x), atol=1e-6)
    np.testing.assert_allclose(norm.denormalize(yt).numpy(), x, atol=1e-5)
    norm.save(tmp_path / "normalizer.npz")
    with np.load(tmp_path / "normalizer.npz", allow_pickle=False) as z:
        assert set(z.files) == {"mean", "std"}
    loaded = Normalizer.load(tmp_path / "normalizer.npz")
    np.testing.assert_array_equal(loaded.std, norm.std)
    with pytest.raises(UserError, match="nope.npz"):
        Normalizer.load(tmp_path / "nope.npz")


def test_clip_directions_are_neck_centred_and_reboned():
    rng = np.random.default_rng(3)
    pos = smooth_motion(10, 15, rng, amp=0.05) * 1.7 + np.array([1.0, 2.0, 3.0], np.float32)
    d = clip_directions(pos)
    assert d.shape == pos.shape and d.dtype == np.float32
    np.testing.assert_allclose(
        np.linalg.norm(d, axis=-1), np.broadcast_to(UPPER_BODY.bone_lengths, (10, 53)), rtol=1e-4
    )
    assert not np.allclose(bone_lengths(pos), UPPER_BODY.bone_lengths)  # input was not reboned
    shifted = clip_directions(pos + 5.0)  # translation invariant (neck-centred)
    np.testing.assert_allclose(shifted, d, atol=1e-5)


def test_dataset_records_its_inputs_relative_to_itself(corpora, prepared, tmp_path):
    """No absolute paths in the dataset: it still finds its corpora after both move together."""
    import shutil

    raw = json.loads((prepared / "clips.json").read_text())
    manifest = json.loads((prepared / "manifest.json").read_text())
    dirs = [e["dir"] for entries in raw.values() for e in entries]
    dirs += [c["dir"] for c in manifest["corpora"]]
    assert dirs and not any(Path(d).is_absolute() for d in dirs)
    moved = tmp_path / "moved"
    # move the dataset and the corpora together, keeping their relative layout
    shutil.copytree(prepared.parent, moved / prepared.parent.name)
    shutil.copytree(corpora[0][1].parent, moved / corpora[0][1].parent.name)
    relocated = moved / prepared.parent.name / prepared.name
    entries = [e for split in ds.load_clips(relocated).values() for e in split]
    assert entries and all(Path(e["dir"]).is_dir() for e in entries)
    assert all(str(Path(e["dir"])).startswith(str(moved)) for e in entries)


def test_unseen_speakers_map_to_the_unknown_id_in_prepare_and_inference(tmp_path):
    """L10: one rule: a speaker outside the training split is id 0 ("unknown") when a dataset
    is prepared and when a run generates (the pipeline's default speaker)."""
    from types import SimpleNamespace

    from gesturegen.data.speakers import UNKNOWN_SPEAKER, speaker_index, speaker_table
    from gesturegen.pipeline import GesturePipeline

    def split_of(i: int) -> str:  # spk_new (clips 2 and 5) is only in val and test
        return {2: "val", 5: "test"}.get(i, "train")

    corpus = make_corpus(
        tmp_path, "saga", n_clips=6, seconds=SECONDS, speakers=("spk_a", "spk_b", "spk_new"),
        split_of=split_of, seed=3,
    )  # fmt: skip
    out = tmp_path / "data"
    prep.prepare_dataset(out, [("saga", corpus)], CFG, progress=False)
    speakers = json.loads((out / "vocab.json").read_text())["speakers"]
    assert (
        speakers
        == speaker_table(["spk_b", "spk_a", "spk_a"])
        == [UNKNOWN_SPEAKER, "spk_a", "spk_b"]
    )
    clips = json.loads((out / "clips.json").read_text())
    for split in ("val", "test"):
        ids = load(out, split, "speaker")
        assert len(ids) > 0 and set(ids.tolist()) == {0}, (split, ids)
        assert [c["speaker"] for c in clips[split]] == ["spk_new"]
    assert set(load(out, "train", "speaker").tolist()) == {1, 2}
    # inference: no speaker (the evaluation and steering default for clips of unknown
    # speakers) resolves by the same rule
    assert speaker_index(speakers, "spk_new") == speaker_index(speakers, None) == 0
    assert speaker_index(speakers, "spk_b") == 2
    pipe = SimpleNamespace(speakers=speakers)
    assert GesturePipeline.speaker_id(pipe, None) == (0, UNKNOWN_SPEAKER)
    assert GesturePipeline.speaker_id(pipe, "spk_b") == (2, "spk_b")
    with pytest.raises(UserError, match="unknown speaker 'typo'"):
        GesturePipeline.speaker_id(pipe, "typo")
