"""What the stages need from a prepared dataset: loaders per split and corpus, model dims."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import DataLoader

from gesturegen.config import ExperimentConfig, StageConfig
from gesturegen.data import dataset as ds
from gesturegen.data.batch import GestureBatch
from gesturegen.data.normalization import AudioStats
from gesturegen.dims import ModelDims
from gesturegen.errors import UserError
from gesturegen.io.prepared import CorpusInfo, DatasetManifest, read_manifest

log = logging.getLogger(__name__)


class _RecordingDataset(torch.utils.data.Dataset):
    """A dataset view that appends every index it serves to ``sink`` (``num_workers=0``)."""

    def __init__(self, dataset: torch.utils.data.Dataset, sink: list[int]) -> None:
        self.dataset = dataset
        self.sink = sink

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int):
        self.sink.append(int(i))
        return self.dataset[i]


@dataclass
class TrainingData:
    """A prepared dataset opened for training (rank-aware).

    Attributes:
        record: when True, training loaders append the dataset indices they serve to
            ``consumed`` (exact with ``num_workers=0``; used by the per-rank record).
        consumed: indices served since the last :meth:`reset_consumed`, in order.
    """

    root: Path
    cfg: ExperimentConfig
    manifest: DatasetManifest
    vocab: dict
    rank: int = 0
    world_size: int = 1
    record: bool = False
    consumed: list[int] = field(default_factory=list)

    @classmethod
    def open(
        cls,
        root: str | Path,
        cfg: ExperimentConfig,
        rank: int = 0,
        world_size: int = 1,
        record: bool = False,
    ) -> TrainingData:
        """Open the prepared dataset at ``root`` for this rank.

        Raises:
            UserError: ``root`` has no ``manifest.json``.
        """
        root = Path(root)
        if not (root / "manifest.json").is_file():
            raise UserError(f"{root / 'manifest.json'}: missing (run `gesturegen prepare` first)")
        if rank == 0:
            AudioStats.load_or_none(root, note=True)  # one line for a dataset without them
        return cls(root, cfg, read_manifest(root), ds.load_vocab(root), rank, world_size, record)

    def reset_consumed(self) -> None:
        """Forget the recorded indices (a stage starts)."""
        self.consumed.clear()

    # -- dimensions -----------------------------------------------------------------------
    def dims(self) -> ModelDims:
        m = self.manifest
        return ModelDims.from_config(
            self.cfg,
            audio_feature_dim=m.audio_feature_dim,
            vocab_size=len(self.vocab["words"]),
            n_speakers=len(self.vocab["speakers"]),
            text_feature_dim=m.text_feature_dim,
            speech_feature_dim=m.speech_feature_dim,
            n_joints=m.n_joints,
        )

    def corpora(self) -> list[CorpusInfo]:
        return list(self.manifest.corpora)

    def has_annotated(self, split: str = "train") -> bool:
        idx = self.corpus_indices(split)
        return any(c.annotated and len(idx.get(c.name, [])) for c in self.corpora())

    def corpus_indices(self, split: str) -> dict[str, np.ndarray]:
        return ds.corpus_indices(self.root, split)

    # -- loaders --------------------------------------------------------------------------
    def train_loader(
        self, stage: StageConfig, epoch: int, start_batch: int, annotated_only: bool = False
    ) -> DataLoader:
        """Batches of one training epoch, skipping ``start_batch`` (resume), rank-sharded.

        Args:
            stage: the stage's settings (batch size).
            epoch: the epoch (the sampler's shuffle).
            start_batch: batches of the epoch already consumed.
            annotated_only: draw from the annotated windows only.
        """
        dataset = ds.PreparedDataset(self.root, "train")
        annotated = np.asarray(dataset.annotated_mask(), bool)
        ratio = self.cfg.data.annotated_ratio
        if annotated_only:
            ratio = 1.0
        n = len(dataset) if not annotated_only else int(annotated.sum())
        sampler = ds.MixedCorpusSampler(
            annotated,
            ratio,
            num_samples=max(n, stage.batch_size),
            seed=self.cfg.train.seed,
            rank=self.rank,
            world_size=self.world_size,
        )
        sampler.set_epoch(epoch)
        sampler.start_offset = start_batch * stage.batch_size
        if self.record:
            if self.cfg.train.num_workers:
                log.warning("recording consumed indices needs train.num_workers=0")
            dataset = _RecordingDataset(dataset, self.consumed)
        return torch.utils.data.DataLoader(
            dataset,
            batch_size=stage.batch_size,
            sampler=sampler,
            collate_fn=ds.collate,
            num_workers=self.cfg.train.num_workers,
            drop_last=True,
            generator=torch.Generator().manual_seed(epoch),
        )

    def steps_per_epoch(self, stage: StageConfig, annotated_only: bool = False) -> int:
        dataset = ds.PreparedDataset(self.root, "train")
        n = len(dataset) if not annotated_only else int(np.sum(dataset.annotated_mask()))
        per_rank = max(n, stage.batch_size) // self.world_size
        return max(1, per_rank // stage.batch_size)

    def val_batches(
        self, stage: StageConfig, split: str = "val", annotated_only: bool = False
    ) -> dict[str, DataLoader]:
        """``{corpus_name: loader of GestureBatch}`` for per-corpus validation.

        Args:
            stage: the stage's settings (batch size).
            split: the split to validate on.
            annotated_only: only the annotated corpora.
        """
        out = {}
        dataset = ds.PreparedDataset(self.root, split)
        annotated = {c.name for c in self.corpora() if c.annotated}
        for name, idx in self.corpus_indices(split).items():
            if len(idx) == 0 or (annotated_only and name not in annotated):
                continue
            sub = torch.utils.data.Subset(dataset, idx.tolist())
            loader = torch.utils.data.DataLoader(
                sub, batch_size=stage.batch_size, shuffle=False, collate_fn=ds.collate
            )
            out[name] = loader
        return out


def per_corpus_mean(
    fn: Callable[[GestureBatch], dict[str, Tensor]],
    loaders: dict[str, Iterable[GestureBatch]],
    max_batches: int,
    device: torch.device | str,
) -> dict[str, float]:
    """Evaluate ``fn(batch)`` per corpus, weighted by batch size.

    Args:
        fn: metrics of one batch (already on ``device``), including ``loss``.
        loaders: batches per corpus name.
        max_batches: at most this many batches per corpus (0 = all).
        device: where the batches go.

    Returns:
        ``<corpus>/<key>`` means, and ``val_loss``: the mean of the corpus losses.
    """
    results: dict[str, float] = {}
    corpus_losses = []
    for name, loader in loaders.items():
        sums: dict[str, float] = {}
        count = 0
        for i, batch in enumerate(loader):
            if max_batches and i >= max_batches:
                break
            batch = batch.to(device)
            m = fn(batch)
            n = len(batch)
            for k, v in m.items():
                sums[k] = sums.get(k, 0.0) + float(v) * n
            count += n
        if not count:
            continue
        for k, v in sums.items():
            results[f"{name}/{k}"] = v / count
        corpus_losses.append(sums["loss"] / count)
    results["val_loss"] = float(np.mean(corpus_losses)) if corpus_losses else float("nan")
    return results
