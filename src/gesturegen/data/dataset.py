"""Reading a prepared dataset: torch ``Dataset`` over the memory-mapped arrays, collate, samplers.

The dataset only reads what ``prepare`` wrote (no models, no GPU, no downloads); the manifest
through its format module :mod:`gesturegen.io.prepared`, never through the writer. Memmaps open
lazily on first access, so a dataset pickles cheaply into DataLoader workers.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from gesturegen.config import DataConfig
from gesturegen.data.batch import ARRAY_FIELDS, OPTIONAL_FIELDS, GestureBatch
from gesturegen.data.normalization import AudioStats, Normalizer
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import SPLITS
from gesturegen.io.prepared import DatasetManifest, read_manifest

log = logging.getLogger(__name__)

INDEX_FIELDS = ("clip_index", "start_frame")  # where a window comes from (clips.json)
ITEM_FIELDS = ARRAY_FIELDS + INDEX_FIELDS


# -- metadata ----------------------------------------------------------------------------------
def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise UserError(f"{path}: missing (run `gesturegen prepare` first)")
    try:
        return json.loads(path.read_text("utf-8"))
    except ValueError as exc:
        raise UserError(f"{path}: not valid JSON ({exc})") from None


def load_manifest(root: str | Path) -> dict:
    """``manifest.json`` of a complete prepared dataset, as its JSON object.

    The dict view for code that still reads keys by name; the typed record is
    :func:`gesturegen.io.prepared.read_manifest` (this is its ``to_json()``).

    Raises:
        UserError: missing, not a prepared dataset, incomplete, another format version or
            malformed.
    """
    return read_manifest(root).to_json()


def load_vocab(root: str | Path) -> dict:
    """``vocab.json``: ``{"words": [...], "speakers": [...], "corpora": [...]}``.

    ``gesturegen.data.features.text.Vocabulary.from_json(load_vocab(root))`` gives the word encoder;
    speaker id ``i`` is ``speakers[i]`` (0 = ``"unknown"``), corpus id ``i`` is ``corpora[i]``.
    """
    return _read_json(Path(root) / "vocab.json")


def load_normalizer(root: str | Path) -> Normalizer:
    """The train-split :class:`Normalizer` saved with the dataset."""
    return Normalizer.load(Path(root) / "normalizer.npz")


def load_clips(root: str | Path) -> dict[str, list[dict]]:
    """``clips.json``: per split, ``{clip_id, corpus, dir, n_frames, first_window, n_windows}``.

    ``dir`` is stored relative to the dataset folder and returned resolved against ``root``.
    """
    clips = _read_json(Path(root) / "clips.json")
    for entries in clips.values():
        for entry in entries:
            entry["dir"] = str(Path(root) / entry["dir"])  # an absolute dir stays as it is
    return clips


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")


def corpus_indices(root: str | Path, split: str) -> dict[str, np.ndarray]:
    """Window indices ``{corpus name: (n,) int64}`` of ``split`` (every manifest corpus)."""
    _check_split(split)
    manifest = read_manifest(root)
    path = Path(root) / split / "corpus.npy"
    ids = np.load(path) if manifest.n_windows(split) else np.zeros(0, np.int16)
    return {c.name: np.flatnonzero(ids == i) for i, c in enumerate(manifest.corpora)}


# -- dataset -------------------------------------------------------------------------------
class PreparedDataset(Dataset):
    """Windows of one split of a prepared dataset.

    ``dataset[i]`` is a dict of numpy arrays, one per field (``ITEM_FIELDS`` plus any optional
    pretrained-feature field present): ``motion (T, J, 3) float32``, ``audio (S,) float16``,
    ``audio_features (Ta, F)`` (float32, standardised with the dataset's ``audio_stats.npz``:
    the one place training data is standardised; float16 as stored for a dataset prepared
    without it), ``onsets (Ta,) uint8``, ``words (T,) int32``,
    ``labels (G, T) float32``, scalars ``speaker``, ``corpus``, ``annotated``, ``clip_index``,
    ``start_frame``; when prepared with pretrained encoders also ``text_features (T, Dt)`` /
    ``speech_features (T, Ds)`` float16 (:func:`collate` makes them float32).

    Args:
        root: the prepared dataset folder.
        split: ``train``, ``val`` or ``test``.
        corpus: restrict to the windows of this corpus (name from the manifest).

    Attributes:
        info: the dataset's typed :class:`~gesturegen.io.prepared.DatasetManifest`.
        audio_stats: the dataset's audio statistics (None: prepared before they were stored).
    """

    def __init__(self, root: str | Path, split: str, corpus: str | None = None) -> None:
        _check_split(split)
        self.root = Path(root)
        self.split = split
        self.info: DatasetManifest = read_manifest(self.root)
        self.n_total = self.info.n_windows(split)
        folder = self.root / split
        self.fields = [f for f in ITEM_FIELDS + OPTIONAL_FIELDS if (folder / f"{f}.npy").is_file()]
        required = ITEM_FIELDS + tuple(f for f in OPTIONAL_FIELDS if f in self.info.fields)
        missing = [f for f in required if f not in self.fields]
        if missing:
            raise UserError(f"{folder}: missing arrays {', '.join(missing)}")
        self.audio_stats = AudioStats.load_or_none(self.root)
        self.corpus = corpus
        self.index: np.ndarray | None = None
        if corpus is not None:
            per = corpus_indices(self.root, split)
            if corpus not in per:
                raise UserError(f"{self.root}: no corpus {corpus!r} (have {', '.join(per)})")
            self.index = per[corpus]
        self._arrays: dict[str, np.ndarray] | None = None

    @property
    def manifest(self) -> dict:
        """The manifest as its JSON object (key access); typed: :attr:`info`."""
        return self.info.to_json()

    def _open(self) -> dict[str, np.ndarray]:
        if self._arrays is None:
            folder = self.root / self.split
            self._arrays = {f: np.load(folder / f"{f}.npy", mmap_mode="r") for f in self.fields}
        return self._arrays

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_arrays"] = None  # reopened lazily in the worker
        return state

    def __len__(self) -> int:
        return self.n_total if self.index is None else len(self.index)

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"window {i} out of range for {n} windows")
        j = int(i % n) if self.index is None else int(self.index[i])
        item = {f: np.array(a[j]) for f, a in self._open().items()}
        if self.audio_stats is not None:
            item["audio_features"] = self.audio_stats.standardize(item["audio_features"])
        return item

    def annotated_mask(self) -> np.ndarray:
        """``(len(self),)`` bool: whether each window comes from an annotated clip."""
        if self.n_total == 0:
            return np.zeros(0, bool)
        mask = np.asarray(self._open()["annotated"], bool)
        return mask if self.index is None else mask[self.index]


_FLOAT_FIELDS = {"motion", "audio", "audio_features", "onsets", "labels", *OPTIONAL_FIELDS}


def collate(items: Sequence[dict[str, np.ndarray]]) -> GestureBatch:
    """Stack dataset items into a :class:`GestureBatch` (float16/uint8 -> float32 where the
    batch is float, integers -> int64, ``annotated`` -> bool). Index fields are dropped."""
    if not items:
        raise ValueError("cannot collate an empty list of windows")
    out: dict[str, torch.Tensor | None] = {}
    for name in ARRAY_FIELDS + OPTIONAL_FIELDS:
        if name not in items[0]:
            out[name] = None
            continue
        stacked = np.stack([it[name] for it in items])
        if name in _FLOAT_FIELDS:
            out[name] = torch.from_numpy(stacked.astype(np.float32, copy=False))
        elif name == "annotated":
            out[name] = torch.from_numpy(stacked.astype(bool, copy=False))
        else:
            out[name] = torch.from_numpy(stacked.astype(np.int64, copy=False))
    return GestureBatch(**out)


# -- samplers ------------------------------------------------------------------------------
def _cyclic_draw(rng: np.random.Generator, pool: np.ndarray, k: int) -> np.ndarray:
    """``k`` items of ``pool``: consecutive random permutations (no repeat before exhaustion)."""
    if k == 0 or len(pool) == 0:
        return np.zeros(0, np.int64)
    reps = -(-k // len(pool))
    return np.concatenate([rng.permutation(pool) for _ in range(reps)])[:k]


class MixedCorpusSampler(Sampler[int]):
    """Epoch-seeded sampler mixing an annotated and an unannotated pool of windows.

    Each epoch draws ``total = ceil(num_samples / world_size) * world_size`` indices; each
    comes from the annotated pool with probability ``ratio`` when both pools are non-empty
    (else from the one pool). Within a pool, indices follow random permutations, so no window
    repeats before the pool is exhausted. The draw depends only on ``(seed, epoch)``; rank
    ``r`` takes positions ``r::world_size``, so ranks see disjoint positions and equal counts.

    Args:
        annotated: ``(N,)`` bool per dataset index.
        ratio: share of annotated samples (``data.annotated_ratio``; paper: 0.2).
        num_samples: samples per epoch over all ranks (before rounding up).
        seed: base seed.
        rank: this process's rank.
        world_size: number of ranks.
        start_offset: samples of this rank's epoch sequence to skip (resume mid-epoch).
    """

    def __init__(
        self,
        annotated: np.ndarray,
        ratio: float,
        num_samples: int,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
        start_offset: int = 0,
    ) -> None:
        annotated = np.asarray(annotated, bool).reshape(-1)
        if len(annotated) == 0:
            raise ValueError("MixedCorpusSampler needs a non-empty dataset")
        if not 0.0 <= ratio <= 1.0:
            raise ValueError(f"ratio must be in [0, 1], got {ratio}")
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world size {world_size}")
        self.annotated_pool = np.flatnonzero(annotated)
        self.unannotated_pool = np.flatnonzero(~annotated)
        self.ratio = float(ratio)
        self.num_samples = int(num_samples)
        self.seed = int(seed)
        self.rank = int(rank)
        self.world_size = int(world_size)
        self.epoch = 0
        self.start_offset = int(start_offset)
        self._position = self.start_offset

    @property
    def per_rank(self) -> int:
        """Samples per rank per epoch."""
        return math.ceil(self.num_samples / self.world_size)

    def epoch_indices(self, epoch: int | None = None) -> np.ndarray:
        """The full draw ``(per_rank * world_size,)`` int64 of ``epoch`` (all ranks)."""
        epoch = self.epoch if epoch is None else int(epoch)
        total = self.per_rank * self.world_size
        rng = np.random.default_rng([self.seed, epoch])
        has_a, has_u = len(self.annotated_pool) > 0, len(self.unannotated_pool) > 0
        if has_a and has_u:
            from_a = rng.random(total) < self.ratio
        else:
            from_a = np.full(total, has_a)
        out = np.empty(total, np.int64)
        out[from_a] = _cyclic_draw(rng, self.annotated_pool, int(from_a.sum()))
        out[~from_a] = _cyclic_draw(rng, self.unannotated_pool, int((~from_a).sum()))
        return out

    def rank_indices(self, epoch: int | None = None) -> np.ndarray:
        """This rank's sequence ``(per_rank,)`` of ``epoch``."""
        return self.epoch_indices(epoch)[self.rank :: self.world_size]

    def __iter__(self) -> Iterator[int]:
        seq = self.rank_indices()
        self._position = self.start_offset
        for k in range(self.start_offset, len(seq)):
            self._position = k + 1
            yield int(seq[k])
        self.start_offset = 0  # a later pass over the same epoch starts from its beginning

    def __len__(self) -> int:
        """Samples this rank still yields this epoch (``per_rank`` unless resumed mid-epoch)."""
        return max(0, self.per_rank - self.start_offset)

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch's draw and start it from the beginning."""
        self.epoch = int(epoch)
        self.start_offset = 0
        self._position = 0

    def state_dict(self, consumed: int | None = None) -> dict:
        """``{"epoch", "offset", ...}`` to resume mid-epoch.

        Args:
            consumed: samples of this rank's epoch sequence actually consumed. Default: what the
                sampler has yielded, exact with ``num_workers=0`` (workers prefetch ahead).
        """
        offset = self._position if consumed is None else int(consumed)
        return {
            "epoch": self.epoch,
            "offset": offset,
            "seed": self.seed,
            "num_samples": self.num_samples,
            "rank": self.rank,
            "world_size": self.world_size,
        }

    def load_state_dict(self, state: dict) -> None:
        """Continue the epoch ``state["epoch"]`` after ``state["offset"]`` samples."""
        for key in ("seed", "num_samples", "world_size"):
            if key in state and int(state[key]) != getattr(self, key):
                log.warning(
                    "sampler %s changed since the checkpoint (%s -> %s)",
                    key,
                    state[key],
                    getattr(self, key),
                )
        self.epoch = int(state["epoch"])
        self.start_offset = int(state["offset"])
        self._position = self.start_offset


class ShardedSequentialSampler(Sampler[int]):
    """``rank, rank + world_size, ...`` over ``range(n)`` in order (validation / test)."""

    def __init__(self, n: int, rank: int = 0, world_size: int = 1) -> None:
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world size {world_size}")
        self.n, self.rank, self.world_size = int(n), int(rank), int(world_size)

    def __iter__(self) -> Iterator[int]:
        return iter(range(self.rank, self.n, self.world_size))

    def __len__(self) -> int:
        return len(range(self.rank, self.n, self.world_size))


def make_loader(
    root: str | Path,
    split: str,
    batch_size: int,
    data_cfg: DataConfig,
    *,
    shuffle: bool = True,
    seed: int = 0,
    rank: int = 0,
    world_size: int = 1,
    num_workers: int = 0,
    drop_last: bool = True,
    corpus: str | None = None,
) -> DataLoader:
    """A DataLoader of :class:`GestureBatch` over one split.

    ``train`` with ``shuffle``: a :class:`MixedCorpusSampler` (``data_cfg.annotated_ratio``,
    one dataset length per epoch; call ``loader.sampler.set_epoch(e)``). Otherwise windows in
    order, sharded by rank. ``corpus`` restricts to one corpus (per-corpus validation).
    """
    dataset = PreparedDataset(root, split, corpus=corpus)
    sampler: Sampler[int]
    if split == "train" and shuffle:
        sampler = MixedCorpusSampler(
            dataset.annotated_mask(),
            data_cfg.annotated_ratio,
            num_samples=len(dataset),
            seed=seed,
            rank=rank,
            world_size=world_size,
        )
    else:
        sampler = ShardedSequentialSampler(len(dataset), rank, world_size)
    return DataLoader(
        dataset,
        batch_size=batch_size,
        sampler=sampler,
        collate_fn=collate,
        num_workers=num_workers,
        drop_last=drop_last,
        persistent_workers=num_workers > 0,
    )
