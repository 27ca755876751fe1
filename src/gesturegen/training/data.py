"""What the stages need from a prepared dataset: loaders per split and corpus, model dims."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from gesturegen.config import ExperimentConfig, StageConfig
from gesturegen.data import dataset as ds
from gesturegen.data.batch import GestureBatch
from gesturegen.errors import UserError
from gesturegen.models.builders import ModelDims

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
    manifest: dict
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
    ):
        root = Path(root)
        if not (root / "manifest.json").is_file():
            raise UserError(f"{root / 'manifest.json'}: missing (run `gesturegen prepare` first)")
        return cls(root, cfg, ds.load_manifest(root), ds.load_vocab(root), rank, world_size, record)

    def reset_consumed(self) -> None:
        """Forget the recorded indices (a stage starts)."""
        self.consumed.clear()

    # -- dimensions -----------------------------------------------------------------------
    def dims(self) -> ModelDims:
        m = self.manifest
        return ModelDims.from_config(
            self.cfg,
            audio_feature_dim=int(m["audio_feature_dim"]),
            vocab_size=len(self.vocab["words"]),
            n_speakers=len(self.vocab["speakers"]),
            text_feature_dim=int(m.get("text_feature_dim", 0)),
            speech_feature_dim=int(m.get("speech_feature_dim", 0)),
            n_joints=int(m.get("n_joints", 53)),
        )

    def split_size(self, split: str) -> int:
        return (
            int(self.manifest["splits"][split]["n_windows"])
            if split in self.manifest.get("splits", {})
            else 0
        )

    def corpora(self) -> list[dict]:
        return list(self.manifest["corpora"])

    def has_annotated(self, split: str = "train") -> bool:
        idx = self.corpus_indices(split)
        return any(c["annotated"] and len(idx.get(c["name"], [])) for c in self.corpora())

    def corpus_indices(self, split: str) -> dict[str, np.ndarray]:
        return ds.corpus_indices(self.root, split)

    # -- loaders --------------------------------------------------------------------------
    def train_loader(
        self, stage: StageConfig, epoch: int, start_batch: int, annotated_only: bool = False
    ):
        """Batches of one training epoch, skipping ``start_batch`` (resume), rank-sharded."""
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

    def val_batches(self, stage: StageConfig, split: str = "val"):
        """``{corpus_name: list-like of GestureBatch}`` for per-corpus validation."""
        out = {}
        dataset = ds.PreparedDataset(self.root, split)
        for name, idx in self.corpus_indices(split).items():
            if len(idx) == 0:
                continue
            sub = torch.utils.data.Subset(dataset, idx.tolist())
            loader = torch.utils.data.DataLoader(
                sub, batch_size=stage.batch_size, shuffle=False, collate_fn=ds.collate
            )
            out[name] = loader
        return out


def per_corpus_mean(fn, loaders: dict, max_batches: int, device) -> dict[str, float]:
    """Evaluate ``fn(batch) -> dict[str, float]`` per corpus; ``val_loss`` = mean over corpora."""
    results: dict[str, float] = {}
    corpus_losses = []
    for name, loader in loaders.items():
        sums: dict[str, float] = {}
        count = 0
        for i, batch in enumerate(loader):
            if max_batches and i >= max_batches:
                break
            batch: GestureBatch = batch.to(device)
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
