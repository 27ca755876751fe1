"""Loading a prepared dataset: batches, per-corpus views, the mixing sampler and its resume."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from gesturegen.config import load_config
from gesturegen.data.batch import GestureBatch
from gesturegen.data.dataset import (
    MixedCorpusSampler,
    PreparedDataset,
    collate,
    corpus_indices,
    load_clips,
    load_manifest,
    load_normalizer,
    load_vocab,
    make_loader,
)
from gesturegen.data.features.text import Vocabulary
from gesturegen.data.prepare import prepare_dataset
from gesturegen.errors import UserError
from gesturegen.io.prepared import (
    FORMAT,
    FORMAT_VERSION,
    DatasetManifest,
    is_prepared_dataset,
    read_manifest,
    write_manifest,
)
from gesturegen.labels import load_schema
from gesturegen.skeleton import UPPER_BODY
from helpers_corpus import make_two_corpora

CFG = load_config()


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("ds")
    corpora = make_two_corpora(base / "corpora", seconds=3.0, n_annotated=6, n_unannotated=12)
    prepare_dataset(base / "data", corpora, CFG, progress=False)
    return base / "data"


def test_batch_shapes_and_dtypes(root):
    m = load_manifest(root)
    loader = make_loader(root, "train", 5, CFG.data, seed=1)
    batch = next(iter(loader))
    assert isinstance(batch, GestureBatch) and len(batch) == 5
    t, ta = CFG.data.window_frames, CFG.data.window_frames * CFG.data.audio_frames_per_motion_frame
    expect = {
        "motion": ((5, t, UPPER_BODY.n_joints, 3), torch.float32),
        "audio": ((5, m["audio_samples"]), torch.float32),
        "audio_features": ((5, ta, m["audio_feature_dim"]), torch.float32),
        "onsets": ((5, ta), torch.float32),
        "words": ((5, t), torch.int64),
        "labels": ((5, load_schema().n_groups, t), torch.float32),
        "speaker": ((5,), torch.int64),
        "corpus": ((5,), torch.int64),
        "annotated": ((5,), torch.bool),
    }
    for name, (shape, dtype) in expect.items():
        x = getattr(batch, name)
        assert tuple(x.shape) == shape and x.dtype == dtype, name
    assert batch.text_features is None and batch.speech_features is None
    assert torch.isfinite(batch.audio_features).all()
    vocab = load_vocab(root)
    assert int(batch.words.max()) < len(vocab["words"])
    assert int(batch.speaker.max()) < len(vocab["speakers"])
    assert len(loader) == len(PreparedDataset(root, "train")) // 5  # one dataset length per epoch


def test_unannotated_labels_are_minus_one(root):
    ds = PreparedDataset(root, "train")
    batch = collate([ds[i] for i in range(len(ds))])
    unann = ~batch.annotated
    assert unann.any() and batch.annotated.any()
    assert torch.all(batch.labels[unann] == -1)
    assert torch.all(batch.labels[batch.annotated] >= 0)
    names = load_vocab(root)["corpora"]
    assert torch.all(batch.annotated == (batch.corpus == names.index("saga")))


def test_items_pickle_and_reopen_lazily(root):
    ds = PreparedDataset(root, "val")
    first = ds[0]
    assert set(first) >= {"motion", "clip_index", "start_frame"}
    clone = pickle.loads(pickle.dumps(ds))
    assert clone._arrays is None
    for k, v in clone[0].items():
        np.testing.assert_array_equal(v, first[k])
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_loader_with_a_worker_process(root):
    loader = make_loader(root, "val", 4, CFG.data, num_workers=1, drop_last=False)
    batches = list(loader)
    assert sum(len(b) for b in batches) == len(PreparedDataset(root, "val"))


def test_per_corpus_views(root):
    idx = corpus_indices(root, "val")
    assert set(idx) == {"saga", "bige"}
    n = len(PreparedDataset(root, "val"))
    assert sorted(np.concatenate(list(idx.values())).tolist()) == list(range(n))
    saga = PreparedDataset(root, "val", corpus="saga")
    assert len(saga) == len(idx["saga"]) > 0 and saga.annotated_mask().all()
    batches = list(make_loader(root, "val", 3, CFG.data, corpus="bige", drop_last=False))
    corpus_ids = torch.cat([b.corpus for b in batches])
    assert len(corpus_ids) == len(idx["bige"]) and torch.all(corpus_ids == 1)
    with pytest.raises(UserError, match="no corpus"):
        PreparedDataset(root, "val", corpus="nope")


def test_val_loader_is_sequential_and_rank_sharded(root):
    ds = PreparedDataset(root, "val")
    full = torch.cat([b.motion for b in make_loader(root, "val", 2, CFG.data, drop_last=False)])
    np.testing.assert_array_equal(full.numpy(), np.stack([ds[i]["motion"] for i in range(len(ds))]))
    parts = [
        make_loader(root, "val", 1, CFG.data, rank=r, world_size=2, drop_last=False)
        for r in range(2)
    ]
    assert list(parts[0].sampler) == list(range(0, len(ds), 2))
    assert list(parts[1].sampler) == list(range(1, len(ds), 2))


def test_metadata_helpers(root, tmp_path):
    vocab = Vocabulary.from_json(load_vocab(root))
    assert vocab.encode("church") > 1
    assert load_normalizer(root).std.min() > 0
    clips = load_clips(root)
    assert sum(c["n_windows"] for c in clips["train"]) == len(PreparedDataset(root, "train"))
    with pytest.raises(UserError, match="manifest.json: missing"):
        load_manifest(tmp_path)


def test_typed_manifest_round_trips_the_json_on_disk(root, tmp_path):
    on_disk = json.loads((root / "manifest.json").read_text("utf-8"))
    m = read_manifest(root)
    assert m == read_manifest(root / "manifest.json")  # the folder or the file
    assert m.to_json() == on_disk and list(m.to_json()) == list(on_disk)  # same keys, order
    assert m == DatasetManifest.from_json(on_disk)
    assert load_manifest(root) == on_disk  # the dict view of the same record
    assert m.format == FORMAT and m.format_version == FORMAT_VERSION and m.complete
    assert m.window_frames == CFG.data.window_frames and m.n_label_groups == 17
    assert m.fields["labels"].shape == (17, CFG.data.window_frames)
    assert [c.name for c in m.corpora] == ["saga", "bige"] and m.corpora[0].annotated
    assert m.n_windows("train") == len(PreparedDataset(root, "train")) and m.pretrained is None
    copy = tmp_path / "copy"
    copy.mkdir()
    assert write_manifest(copy, m) == copy / "manifest.json"
    assert (copy / "manifest.json").read_bytes() == (root / "manifest.json").read_bytes()
    assert [p.name for p in copy.iterdir()] == ["manifest.json"]  # no temporary left


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m.update(format_version=FORMAT_VERSION + 1), "format version 2, but this"),
        (lambda m: m.update(format_version=0), "format version 0, but this gesturegen reads"),
        (lambda m: m.pop("format_version"), "format version None"),
        (lambda m: m.update(complete=False), "not a complete prepared dataset"),
        (lambda m: m.update(format="something-else"), "not a gesturegen prepared dataset"),
        (lambda m: m.pop("fps"), "manifest.json: fps: missing"),
        (lambda m: m.update(stride="8"), "manifest.json: stride: must be an integer"),
        (lambda m: m.update(extra=1), "manifest.json: extra: unknown key"),
        (lambda m: m["corpora"][1].pop("dir"), r"manifest.json: corpora\[1\].dir: missing"),
        (lambda m: m["splits"]["val"].update(n_windows=1.5), "splits.val.n_windows: must be an"),
    ],
)
def test_manifest_errors_name_the_file_and_key(root, tmp_path, edit, message):
    data = json.loads((root / "manifest.json").read_text("utf-8"))
    edit(data)
    (tmp_path / "manifest.json").write_text(json.dumps(data), "utf-8")
    with pytest.raises(UserError, match=message):
        read_manifest(tmp_path)
    with pytest.raises(UserError, match=message):
        PreparedDataset(tmp_path, "train")


def test_manifest_missing_or_not_json(tmp_path):
    with pytest.raises(UserError, match=r"manifest.json: missing \(run `gesturegen prepare`"):
        read_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json", "utf-8")
    with pytest.raises(UserError, match="manifest.json: not valid JSON"):
        read_manifest(tmp_path)
    assert not is_prepared_dataset(tmp_path)


# -- sampler -----------------------------------------------------------------------------------
def pools(n: int = 3000, share: float = 0.1, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random(n) < share


def test_sampler_ratio_holds_within_two_percent(root):
    annotated = PreparedDataset(root, "train").annotated_mask()
    for ratio in (0.2, 0.5):
        sampler = MixedCorpusSampler(annotated, ratio, num_samples=40_000, seed=3)
        idx = np.fromiter(iter(sampler), np.int64)
        assert len(idx) == len(sampler) == 40_000
        assert abs(annotated[idx].mean() - ratio) < 0.02
    # the dataset itself has far fewer annotated windows than 50%: the sampler does the mixing
    assert 0.0 < annotated.mean() < 0.5


def test_sampler_single_pool_and_determinism():
    only_unann = np.zeros(50, bool)
    s = MixedCorpusSampler(only_unann, 0.2, num_samples=120, seed=0)
    idx = list(s)
    assert len(idx) == 120 and set(idx) == set(range(50))  # cycles through the one pool
    ann = pools()
    a, b = MixedCorpusSampler(ann, 0.2, 500, seed=7), MixedCorpusSampler(ann, 0.2, 500, seed=7)
    np.testing.assert_array_equal(list(a), list(b))
    b.set_epoch(1)
    assert list(a) != list(b)
    a.set_epoch(1)
    np.testing.assert_array_equal(list(a), list(b))
    # inside a pool no window repeats before the pool is exhausted
    draw = a.epoch_indices()
    unann = draw[~ann[draw]]
    assert len(np.unique(unann)) == len(unann)


def test_sampler_ranks_are_disjoint_and_cover_the_draw():
    ann = pools(3000, 0.2)
    world = 3
    samplers = [
        MixedCorpusSampler(ann, 0.2, 1000, seed=1, rank=r, world_size=world) for r in range(world)
    ]
    seqs = [np.fromiter(iter(s), np.int64) for s in samplers]
    assert [len(x) for x in seqs] == [len(s) for s in samplers] == [334] * world
    full = samplers[0].epoch_indices()
    for r in range(world):
        np.testing.assert_array_equal(seqs[r], full[r::world])
    for i in range(world):
        for j in range(i + 1, world):
            assert not set(seqs[i].tolist()) & set(seqs[j].tolist())


def test_sampler_state_round_trip_continues_the_sequence():
    ann = pools()
    s = MixedCorpusSampler(ann, 0.2, 300, seed=4, rank=1, world_size=2)
    s.set_epoch(2)
    expected = list(s)
    it = iter(s)
    head = [next(it) for _ in range(37)]
    state = s.state_dict()
    assert state["epoch"] == 2 and state["offset"] == 37
    resumed = MixedCorpusSampler(ann, 0.2, 300, seed=4, rank=1, world_size=2)
    resumed.load_state_dict(state)
    assert len(resumed) == len(expected) - 37
    assert head + list(resumed) == expected
    assert len(resumed) == len(expected)  # the next pass over the epoch starts at 0 again
    # start_offset (as a trainer sets it after set_epoch) skips the same way
    other = MixedCorpusSampler(ann, 0.2, 300, seed=4, rank=1, world_size=2, start_offset=10)
    other.epoch = 2
    assert list(other) == expected[10:]


def test_loader_resume_skips_consumed_batches(root):
    loader = make_loader(root, "train", 4, CFG.data, seed=2)
    loader.sampler.set_epoch(5)
    all_batches = [b.motion for b in loader]
    it = iter(loader)
    for _ in range(2):
        next(it)
    state = loader.sampler.state_dict()
    assert state["offset"] == 8
    again = make_loader(root, "train", 4, CFG.data, seed=2)
    again.sampler.load_state_dict(state)
    rest = [b.motion for b in again]
    assert len(rest) == len(all_batches) - 2
    for x, y in zip(rest, all_batches[2:]):
        torch.testing.assert_close(x, y)
