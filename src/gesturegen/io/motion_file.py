"""Motion output files: ``.npz`` (ours, round-trips) and ``.json`` (for game engines).

The ``.npz`` holds::

    positions    (T, J, 3) float32, y up
    fps          () float32
    joint_names  (J,) str
    parents      (J,) int64, -1 for the root
    labels       (G, T) float32 label table used (-1 unannotated, 0 none, class ids), optional
    label_groups (G,) str, group names of the label rows (present with labels)
    word_start, word_end (W,) float64 seconds; word_text (W,) str
    meta_json    () str, JSON object of the JSON-serialisable ``extra`` values
    x_<name>     arrays passed in ``extra`` (e.g. ``x_confidence``)

A corpus clip's ``motion.npz`` (positions, fps, joint_names, [confidence]) loads too.
Everything is stored without pickling, and written to a temporary name, then renamed.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError
from gesturegen.labels import UNANNOTATED, LabelSchema, load_schema
from gesturegen.records import WordTiming
from gesturegen.skeleton import UPPER_BODY, Skeleton

__all__ = ["MotionFile", "save_motion_npz", "load_motion_npz", "save_motion_json"]

FORMAT = "gesturegen-motion"
VERSION = 1


@dataclass
class MotionFile:
    """The contents of a motion ``.npz``."""

    positions: np.ndarray  # (T, J, 3) float32
    fps: float
    joint_names: tuple[str, ...]
    parents: np.ndarray  # (J,) int64
    labels: np.ndarray | None = None  # (G, T) float32
    label_groups: tuple[str, ...] = ()
    words: list[WordTiming] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds covered by the frames (``T / fps``)."""
        return self.n_frames / self.fps


def _check(positions: np.ndarray, fps: float, labels: np.ndarray | None, skeleton: Skeleton):
    if positions.ndim != 3 or positions.shape[1:] != (skeleton.n_joints, 3):
        raise ValueError(f"positions must be (T, {skeleton.n_joints}, 3), got {positions.shape}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if labels is not None and (labels.ndim != 2 or labels.shape[1] != positions.shape[0]):
        raise ValueError(f"labels must be (G, {positions.shape[0]}), got {labels.shape}")


def _atomic_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def save_motion_npz(
    path: str | Path,
    positions: np.ndarray,
    fps: float,
    labels: np.ndarray | None = None,
    words: Sequence[WordTiming] = (),
    extra: Mapping[str, object] | None = None,
    skeleton: Skeleton = UPPER_BODY,
    schema: LabelSchema | None = None,
) -> Path:
    """Write a motion ``.npz`` atomically.

    Args:
        path: output file.
        positions: ``(T, J, 3)`` joint positions on ``skeleton``.
        fps: frame rate.
        labels: ``(G, T)`` label table the motion was generated with, or ``None``.
        words: the transcript with times.
        extra: more data: arrays are stored as ``x_<name>``, other values (JSON-serialisable:
            seed, speaker, checkpoint, ...) in ``meta_json``.
        schema: names the label rows (default: the packaged schema).

    Returns:
        The written path.
    """
    path = Path(path)
    positions = np.asarray(positions, np.float32)
    labels = None if labels is None else np.asarray(labels, np.float32)
    _check(positions, fps, labels, skeleton)
    arrays: dict[str, np.ndarray] = {
        "positions": positions,
        "fps": np.float32(fps),
        "joint_names": np.asarray(skeleton.names),
        "parents": np.asarray(skeleton.parents, np.int64),
        "word_start": np.asarray([w.start for w in words], np.float64),
        "word_end": np.asarray([w.end for w in words], np.float64),
        "word_text": np.asarray([w.word for w in words], dtype=np.str_),
    }
    if labels is not None:
        names = (schema or load_schema()).names
        if labels.shape[0] != len(names):
            raise ValueError(f"labels must have {len(names)} rows, got {labels.shape[0]}")
        arrays["labels"] = labels
        arrays["label_groups"] = np.asarray(names)
    meta = {}
    for key, value in (extra or {}).items():
        if isinstance(value, np.ndarray):
            arrays[f"x_{key}"] = value
        else:
            meta[key] = value
    try:
        arrays["meta_json"] = np.asarray(json.dumps(meta, sort_keys=True))
    except TypeError as exc:
        raise ValueError(f"extra values must be arrays or JSON-serialisable: {exc}") from None
    return _atomic_npz(path, arrays)


def load_motion_npz(path: str | Path, skeleton: Skeleton = UPPER_BODY) -> MotionFile:
    """Read a motion ``.npz`` (ours or a corpus clip's ``motion.npz``).

    Raises:
        UserError: missing file, not an ``.npz``, missing or inconsistent arrays.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise UserError(f"{path}: not a readable .npz file ({exc})") from None
    for key in ("positions", "fps"):
        if key not in data:
            raise UserError(f"{path}: missing array '{key}'")
    positions = np.asarray(data["positions"], np.float32)
    if positions.ndim != 3 or positions.shape[-1] != 3 or positions.shape[0] < 1:
        raise UserError(f"{path}: positions must be (T, J, 3), got {positions.shape}")
    if not np.isfinite(positions).all():
        raise UserError(f"{path}: positions contain NaN or inf")
    try:
        fps = float(data["fps"])
    except (TypeError, ValueError):
        raise UserError(f"{path}: fps is not a number") from None
    if not fps > 0:
        raise UserError(f"{path}: fps must be positive, got {fps}")
    n_joints = positions.shape[1]
    names = tuple(str(n) for n in data.get("joint_names", skeleton.names))
    if len(names) != n_joints:
        raise UserError(f"{path}: {len(names)} joint names for {n_joints} joints")
    if "parents" in data:
        parents = np.asarray(data["parents"], np.int64)
    elif names == skeleton.names:
        parents = np.asarray(skeleton.parents, np.int64)
    else:
        raise UserError(f"{path}: no 'parents' array and the joints are not the 53-joint skeleton")
    if parents.shape != (n_joints,):
        raise UserError(f"{path}: parents must be ({n_joints},), got {parents.shape}")
    labels, groups = None, ()
    if "labels" in data:
        labels = np.asarray(data["labels"], np.float32)
        groups = tuple(str(g) for g in data.get("label_groups", load_schema().names))
        if labels.ndim != 2 or labels.shape != (len(groups), positions.shape[0]):
            raise UserError(
                f"{path}: labels must be ({len(groups)}, {positions.shape[0]}), got {labels.shape}"
            )
    words = []
    if "word_text" in data:
        starts, ends, texts = data.get("word_start"), data.get("word_end"), data["word_text"]
        if starts is None or ends is None or not (len(starts) == len(ends) == len(texts)):
            raise UserError(f"{path}: word_start / word_end / word_text differ in length")
        words = [WordTiming(float(s), float(e), str(w)) for s, e, w in zip(starts, ends, texts)]
    extra: dict = {}
    if "meta_json" in data:
        try:
            extra.update(json.loads(str(data["meta_json"])))
        except json.JSONDecodeError:
            raise UserError(f"{path}: meta_json is not valid JSON") from None
    for key, value in data.items():
        if key.startswith("x_"):
            extra[key[2:]] = value
    if "confidence" in data:
        extra["confidence"] = np.asarray(data["confidence"], np.float32)
    return MotionFile(positions, fps, names, parents, labels, groups, words, extra)


def frame_label_names(
    labels: np.ndarray, groups: Sequence[str], schema: LabelSchema | None = None
) -> list[dict[str, str | float]]:
    """Per frame, the annotated groups by name: ``[{group: class name or "" }, ...]`` (T,).

    Unannotated (``-1``) groups are left out; the continuous occurrence value stays a float.
    Rows whose group the schema does not know are skipped.
    """
    schema = schema or load_schema()
    known = [(i, schema.group(g)) for i, g in enumerate(groups) if g in schema.names]
    out: list[dict[str, str | float]] = []
    for k in range(labels.shape[1]):
        frame: dict[str, str | float] = {}
        for i, g in known:
            v = float(labels[i, k])
            if v == UNANNOTATED:
                continue
            frame[g.name] = round(v, 5) if not g.categorical else schema.decode(g.name, v)
        out.append(frame)
    return out


def save_motion_json(
    path: str | Path,
    positions: np.ndarray,
    fps: float,
    labels: np.ndarray | None = None,
    words: Sequence[WordTiming] = (),
    skeleton: Skeleton = UPPER_BODY,
    schema: LabelSchema | None = None,
) -> Path:
    """Write motion as JSON for engines (atomic write).

    The object holds ``format``, ``version``, ``fps``, ``n_frames``, ``joint_names``,
    ``parents``, ``frames`` (``T`` lists of ``J`` ``[x, y, z]``, 5 decimals), ``labels``
    (per frame ``{group: value name}`` for annotated groups; ``[]`` without labels) and
    ``words`` (``[{start, end, word}]``).

    Args:
        positions: ``(T, J, 3)``; labels: ``(G, T)`` or ``None``.
    """
    path = Path(path)
    positions = np.asarray(positions, np.float64)
    labels = None if labels is None else np.asarray(labels, np.float32)
    _check(positions, fps, labels, skeleton)
    schema = schema or load_schema()
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "fps": float(fps),
        "n_frames": int(positions.shape[0]),
        "joint_names": list(skeleton.names),
        "parents": [int(p) for p in skeleton.parents],
        "frames": np.round(positions, 5).tolist(),
        "labels": [] if labels is None else frame_label_names(labels, schema.names, schema),
        "words": [{"start": w.start, "end": w.end, "word": w.word} for w in words],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(json.dumps(doc, ensure_ascii=False, separators=(",", ":")), "utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
