"""The judge's own corpus: annotated clips the label recogniser trains on beside the dataset's.

``recognizer.corpus`` names a corpus folder (the folder format ``prepare`` reads, with
``splits.json``). Its annotated **train-split** clips become extra training windows of the
evaluation recogniser (the judge, ``RUN/recognizer.safetensors``): motion resampled to
``data.fps`` and normalised with the prepared dataset's normaliser, cut into the dataset's
windows (``data.window_frames`` every ``data.stride`` frames), labels rasterised as ``prepare``
rasterises them. Only motion and labels are read; no audio feature is computed, so a corpus of
a few hundred clips costs seconds.

Nothing else reads these clips: the codec, the aPN, the embedder and the generator train on
the prepared dataset alone, and validation stays on its val split. So the judge that scores
control has seen more annotated motion than the model it judges, and none of it was the
model's training data. ``recognizer.guide_corpus`` gives the guide (the control term's
recogniser) a corpus of its own the same way; the demo leaves it empty, since a guide trained
on more data taught the generator cues that only it reads (docs/decisions.md, "A judge with
its own corpus").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from gesturegen.config import ExperimentConfig, StageConfig
from gesturegen.data import dataset as ds
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.normalization import Normalizer
from gesturegen.data.prepare import CLIP_ERRORS, clip_label_table, clip_motion
from gesturegen.data.windows import gather_windows, window_starts
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import list_clips, read_clip, read_splits
from gesturegen.labels import LabelError, LabelSchema
from gesturegen.training.data import TrainingData


def judge_windows(
    corpus: str | Path,
    cfg: ExperimentConfig,
    normalizer: Normalizer,
    schema: LabelSchema,
    key: str = "recognizer.corpus",
) -> tuple[np.ndarray, np.ndarray]:
    """The training windows of a judge corpus's annotated train-split clips.

    Args:
        corpus: corpus folder (clip folders and ``splits.json``).
        cfg: experiment config (``data.fps``, ``data.window_frames``, ``data.stride``).
        normalizer: the prepared dataset's normaliser (the recogniser's model space).
        schema: the label schema.
        key: the config key that named the corpus (for error messages).

    Returns:
        ``motion (N, T, J, 3) float32`` in model space and ``labels (N, G, T) float32``
        (-1 where a group has no tier), ``T = data.window_frames``.

    Raises:
        UserError: the folder, its ``splits.json`` or a clip cannot be read, or it holds no
            annotated train-split clip long enough for one window.
    """
    root = Path(corpus)
    if not root.is_dir():
        raise UserError(f"{key}: {root} is not a corpus folder")
    try:
        splits = read_splits(root)
    except (FileNotFoundError, ValueError, AttributeError) as exc:
        raise UserError(f"{key}: {root / 'splits.json'} unreadable ({exc})") from None
    data = cfg.data
    t_win = data.window_frames
    space = MotionSpace(normalizer)
    motion, labels = [], []
    for clip_id in list_clips(root):
        if splits.get(clip_id) != "train":
            continue
        try:
            clip = read_clip(root / clip_id)
        except CLIP_ERRORS as exc:
            raise UserError(f"{key}: {root / clip_id}: {exc}") from None
        if not clip.annotated:
            continue
        pos = clip_motion(clip, data)
        starts = window_starts(len(pos), t_win, data.stride)
        if not len(starts):
            continue
        try:
            table = clip_label_table(clip, len(pos), data, schema)  # (G, K)
        except LabelError as exc:
            raise UserError(f"{key}: {root / clip_id / 'labels.tsv'}: {exc}") from None
        motion.append(gather_windows(space.encode(pos).astype(np.float32), starts, t_win))
        labels.append(gather_windows(table.T, starts, t_win).transpose(0, 2, 1))
    if not motion:
        raise UserError(f"{key}: {root} holds no annotated train-split clip")
    return np.concatenate(motion), np.concatenate(labels).astype(np.float32)


class _JudgeWindows(Dataset):
    """Judge-corpus windows as dataset items: a template item of the prepared dataset (its
    audio and text fields, which the recogniser never reads) with this window's motion and
    labels."""

    def __init__(self, motion: np.ndarray, labels: np.ndarray, template: dict) -> None:
        self.motion, self.labels, self.template = motion, labels, template

    def __len__(self) -> int:
        return len(self.motion)

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        return {**self.template, "motion": self.motion[i], "labels": self.labels[i]}


class JudgeTrainingData:
    """The dataset's annotated training windows and a judge corpus's, shuffled together.

    Stands in for :class:`~gesturegen.training.data.TrainingData` where the recogniser stage
    trains (:meth:`~gesturegen.training.stage.Stage.training_data`): every epoch is one pass
    over both window sets in a permutation seeded by ``train.seed`` and the epoch, sharded over
    ranks; validation batches are the dataset's.

    Args:
        base: the prepared dataset's training data.
        motion: ``(N, T, J, 3)`` judge windows in model space (:func:`judge_windows`).
        labels: ``(N, G, T)`` their label tables.
    """

    def __init__(self, base: TrainingData, motion: np.ndarray, labels: np.ndarray) -> None:
        self.base = base
        train = ds.PreparedDataset(base.root, "train")
        index = np.flatnonzero(train.annotated_mask())
        if not len(index):
            raise UserError(f"{base.root}: no annotated training window for the recogniser")
        self.own = torch.utils.data.Subset(train, index.tolist())
        self.judge = _JudgeWindows(motion, labels, train[int(index[0])])
        self.items = torch.utils.data.ConcatDataset([self.own, self.judge])

    def __len__(self) -> int:
        return len(self.items)

    def steps_per_epoch(self, stage: StageConfig, annotated_only: bool = True) -> int:
        per_rank = max(len(self.items), stage.batch_size) // self.base.world_size
        return max(1, per_rank // stage.batch_size)

    def train_loader(
        self, stage: StageConfig, epoch: int, start_batch: int, annotated_only: bool = True
    ) -> DataLoader:
        """One epoch's batches, skipping the ``start_batch`` already consumed (resume)."""
        g = torch.Generator().manual_seed(self.base.cfg.train.seed * 1_000_003 + epoch)
        order = torch.randperm(len(self.items), generator=g)
        order = order[self.base.rank :: self.base.world_size][start_batch * stage.batch_size :]
        return DataLoader(
            torch.utils.data.Subset(self.items, order.tolist()),
            batch_size=stage.batch_size,
            shuffle=False,
            collate_fn=ds.collate,
            drop_last=True,
        )

    def val_batches(self, stage: StageConfig, split: str = "val", annotated_only: bool = False):
        return self.base.val_batches(stage, split, annotated_only)
