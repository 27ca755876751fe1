"""Test clips as the evaluation jobs need them: 16 kHz audio, words, requested labels, and the
ground-truth motion in the two forms the metrics use.

Ground truth follows ``prepare`` exactly: positions resampled to ``cfg.data.fps`` (linear),
then :meth:`MotionSpace.encode <gesturegen.data.motion_space.MotionSpace.encode>` (neck-centred,
template bone lengths, normalised), so the normalised directions of a clip cut at the dataset's
window starts equal the prepared ``motion`` windows. Generated motion goes through the same
:func:`model_space` function (the same :class:`~gesturegen.data.motion_space.MotionSpace`), so
both sides are compared in one representation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gesturegen.config import ExperimentConfig
from gesturegen.data import dataset as ds
from gesturegen.data.features.audio import resample_audio
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.windows import WindowLayout
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import ClipError, read_clip
from gesturegen.labels import UNANNOTATED, LabelError, LabelSchema, rasterise
from gesturegen.records import WordTiming
from gesturegen.skeleton import resample


@dataclass
class EvalClip:
    """One clip of a split, ready to generate and score.

    Attributes:
        clip_id: clip folder name.
        corpus: corpus name from ``clips.json``.
        annotated: whether the clip carries labels (its labels are requested).
        speaker: speaker name of the clip.
        audio: ``(S,)`` float32 mono at ``sample_rate``.
        sample_rate: ``cfg.data.sample_rate``.
        words: word timings in seconds.
        n_frames: frames the pipeline generates for ``audio`` (``round(duration * fps)``).
        labels: ``(G, n_frames)`` requested labels (``-1`` unannotated, ``0`` none, ``1..C``)
            for annotated clips, ``None`` otherwise.
        gt_positions: ``(T, J, 3)`` ground-truth positions (neck at the origin, template bone
            lengths) at ``fps``.
        gt_directions: ``(T, J, 3)`` normalised ground-truth direction vectors.
    """

    clip_id: str
    corpus: str
    annotated: bool
    speaker: str
    audio: np.ndarray
    sample_rate: int
    words: list[WordTiming]
    n_frames: int
    labels: np.ndarray | None
    gt_positions: np.ndarray
    gt_directions: np.ndarray


def model_space(positions: np.ndarray, space: MotionSpace) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(T, J, 3)`` -> ``(positions, directions)``, both ``(T, J, 3)`` float32.

    ``positions``: neck-centred and reboned to template bone lengths (what MAJE and the beat
    detectors read); ``directions``: the normalised direction vectors (what the embedder and
    the recogniser read).
    """
    raw = space.directions(positions)
    return space.to_positions(raw), space.normalize(raw)


def load_eval_clip(
    entry: dict, cfg: ExperimentConfig, space: MotionSpace, schema: LabelSchema
) -> EvalClip:
    """Read the clip folder of one ``clips.json`` entry.

    Raises:
        UserError: the folder is missing or unreadable, or its labels are invalid.
    """
    d = cfg.data
    folder = Path(entry["dir"])
    if not folder.is_dir():
        raise UserError(
            f"{folder}: clip folder of {entry['clip_id']} not found (clips.json "
            "points to the corpus the dataset was prepared from)"
        )
    try:
        clip = read_clip(folder)
    except (ClipError, OSError) as exc:
        raise UserError(f"{folder}: unreadable clip ({exc})") from None
    audio = resample_audio(clip.audio, clip.sample_rate, d.sample_rate)
    n_frames = max(1, int(round(len(audio) / d.sample_rate * d.fps)))
    labels = None
    if clip.annotated:
        try:
            labels = rasterise(
                clip.labels or [], clip.words, n_frames, d.fps, schema, clip.annotated_groups
            )
        except LabelError as exc:
            raise UserError(f"{folder / 'labels.tsv'}: {exc}") from None
    gt15 = resample(np.asarray(clip.positions, np.float32), clip.fps, d.fps)
    pos, dirs = model_space(gt15, space)
    return EvalClip(
        clip_id=str(entry["clip_id"]),
        corpus=str(entry["corpus"]),
        annotated=bool(clip.annotated),
        speaker=clip.speaker,
        audio=audio,
        sample_rate=d.sample_rate,
        words=list(clip.words),
        n_frames=n_frames,
        labels=labels,
        gt_positions=pos,
        gt_directions=dirs,
    )


def annotated_eval_clips(
    data_dir: str | Path,
    split: str,
    cfg: ExperimentConfig,
    space: MotionSpace,
    schema: LabelSchema,
) -> list[EvalClip]:
    """The annotated clips of ``split`` of a prepared dataset, read by :func:`load_eval_clip`
    (each has its ``labels``)."""
    clips = [load_eval_clip(e, cfg, space, schema) for e in ds.load_clips(data_dir)[split]]
    return [c for c in clips if c.labels is not None]


def clip_windows(n_frames: int, cfg: ExperimentConfig) -> np.ndarray:
    """Start frames ``(W,)`` of the dataset's windows (``M + N`` frames, ``cfg.data.stride``)."""
    return WindowLayout.from_config(cfg.data).window_starts(n_frames)


@torch.no_grad()
def embed_windows(
    embedder, directions: np.ndarray, starts: np.ndarray, seed_frames: int, batch_size: int = 256
) -> np.ndarray:
    """FGD features ``(W, latent)`` float64: the embedder's ``mu`` of frames ``M..M+N`` of each
    window of ``directions (T, J, 3)`` starting at ``starts (W,)``."""
    n = embedder.gen_frames
    device = next(embedder.parameters()).device
    if len(starts) == 0:
        return np.zeros((0, embedder.feature_dim))
    idx = np.asarray(starts)[:, None] + seed_frames + np.arange(n)[None, :]  # (W, N)
    out = []
    for lo in range(0, len(idx), batch_size):
        x = torch.from_numpy(np.ascontiguousarray(directions[idx[lo : lo + batch_size]]))
        out.append(embedder.encode(x.to(device)).cpu().double().numpy())
    return np.concatenate(out)


@torch.no_grad()
def recognise(recognizer, directions: np.ndarray, schema: LabelSchema) -> np.ndarray:
    """Recognised labels ``(G, T)`` of ``directions (T, J, 3)`` in the label-array layout.

    Categorical rows hold class ids ``0..C_g``; the continuous row (``entity_occurrence``)
    is ``-1`` (not recognised).
    """
    device = next(recognizer.parameters()).device
    x = torch.from_numpy(np.ascontiguousarray(directions))[None].to(device)
    pred = recognizer.predict(x)[0].cpu().numpy()  # (G_cat, T)
    out = np.full((schema.n_groups, directions.shape[0]), UNANNOTATED, np.int64)
    for row, g in zip(pred, schema.categorical_groups):
        out[g.index] = row
    return out
