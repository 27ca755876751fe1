"""What the studio serves of a stored version: its positions as JSON, the labels the model
received at one frame, and its export files (npz, json, bvh, mp4)."""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError
from gesturegen.io.motion_file import MotionFile, load_motion_npz
from gesturegen.labels import NONE, UNANNOTATED, LabelSchema
from gesturegen.records import WordTiming

EXPORT_FORMATS = ("npz", "json", "bvh", "mp4")
MEDIA_TYPES = {
    "npz": "application/x-npz",
    "json": "application/json",
    "bvh": "application/x-bvh",
    "mp4": "video/mp4",
}
UNANNOTATED_NAME = "unannotated"
NONE_NAME = "none"


def motion_json(motion: MotionFile, digits: int = 4) -> dict:
    """``{"fps", "frames", "positions": T x J x [x, y, z]}`` (floats rounded to ``digits``)."""
    return {
        "fps": float(motion.fps),
        "frames": motion.n_frames,
        "positions": np.round(np.asarray(motion.positions, np.float64), digits).tolist(),
    }


def word_at(words: Sequence[WordTiming], t: float) -> str:
    """The word spoken at time ``t`` (``[start, end)``), else ``""``."""
    for w in words:
        if w.start <= t < w.end:
            return w.word
    return ""


def explain_frame(motion: MotionFile, frame: int, schema: LabelSchema) -> dict:
    """What the model received at ``frame``: ``{"frame", "time", "word", "labels"}``.

    ``labels`` lists every group of the schema in order as ``{"group", "value", "gloss"}``:
    ``value`` is the class name, ``"none"`` for 0, ``"unannotated"`` for -1 (also for a motion
    stored without a label table), the number for the continuous group; ``gloss`` is the
    class's English gloss (``""`` otherwise).

    Args:
        motion: the stored version (its ``labels`` ``(G, T)`` and ``label_groups``).
        frame: a frame index in ``[0, T)`` (checked by the caller).
        schema: the label schema.
    """
    rows = {g: i for i, g in enumerate(motion.label_groups)}
    labels = []
    for g in schema.groups:
        v = float(UNANNOTATED)
        if motion.labels is not None and g.name in rows:
            v = float(motion.labels[rows[g.name], frame])
        if v == UNANNOTATED:
            value, gloss = UNANNOTATED_NAME, ""
        elif not g.categorical:
            value, gloss = f"{v:.2f}", ""
        elif int(round(v)) == NONE:
            value, gloss = NONE_NAME, ""
        else:
            cls = g.classes[int(round(v)) - 1]
            value, gloss = cls.name, cls.gloss
        labels.append({"group": g.name, "value": value, "gloss": gloss})
    t = frame / motion.fps
    return {
        "frame": frame,
        "time": round(t, 4),
        "word": word_at(motion.words, t),
        "labels": labels,
    }


def export_format(raw: str | None) -> str:
    """The ``format`` query parameter of a version export."""
    fmt = (raw or "npz").strip().lower().lstrip(".")
    if fmt not in EXPORT_FORMATS:
        raise UserError(f"format must be {', '.join(EXPORT_FORMATS)}, got {str(raw)[:40]!r}")
    return fmt


def export_bytes(
    path: Path, fmt: str, audio: Path | None = None, title: str | None = None
) -> bytes:
    """The stored motion ``path`` as a file in ``fmt``.

    Args:
        path: the version's ``.npz``.
        fmt: ``npz`` (the file as stored), ``json`` (``save_motion_json``), ``bvh``
            (``write_bvh``) or ``mp4`` (the stick-figure video, with ``audio`` muxed in).
        audio: the project's audio file (``mp4``).
        title: the video's panel title.

    Raises:
        UserError: an unreadable motion file, ffmpeg failing.
    """
    if fmt == "npz":
        return path.read_bytes()
    motion = load_motion_npz(path)
    with tempfile.TemporaryDirectory(prefix="gesturegen-studio-") as tmp:
        out = Path(tmp) / f"motion.{fmt}"
        if fmt == "json":
            from gesturegen.io.motion_file import save_motion_json

            labels = motion.labels if motion.labels is not None else None
            save_motion_json(out, motion.positions, motion.fps, labels, motion.words)
        elif fmt == "bvh":
            from gesturegen.io.bvh import write_bvh

            write_bvh(out, motion.positions, motion.fps)
        else:
            from gesturegen.render import render_motion_file

            render_motion_file(path, out, audio=audio, title=title)
        return out.read_bytes()
