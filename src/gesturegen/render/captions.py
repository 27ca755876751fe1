"""Per-frame caption text for renders: the word being spoken and the active labels."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gesturegen.labels import OCCURRENCE, UNANNOTATED, LabelSchema, load_schema
from gesturegen.records import WordTiming

__all__ = ["frame_captions"]

_MAX_GLOSS = 12  # show the English gloss when it is at most this long, else the class name


def _short(schema: LabelSchema, group: str, value: float) -> str:
    g = schema.group(group)
    cls = g.classes[int(round(value)) - 1]
    return cls.gloss if len(cls.gloss) <= _MAX_GLOSS else cls.name


def _label_line(column: np.ndarray, groups: Sequence[str], schema: LabelSchema) -> str:
    hands: dict[str, list[str]] = {"right": [], "left": []}
    spoken: list[str] = []
    occurrence = None
    for name, value in zip(groups, column):
        if name not in schema.names or value == UNANNOTATED:
            continue
        g = schema.group(name)
        if name == OCCURRENCE:
            occurrence = float(value)
            continue
        if int(round(value)) <= 0:
            continue
        text = _short(schema, name, float(value))
        (hands[g.hand] if g.hand in hands else spoken).append(text)
    parts = [f"{side[0].upper()}: {' '.join(v)}" for side, v in hands.items() if v]
    if spoken:
        parts.append("said: " + " ".join(spoken))
    if occurrence is not None and occurrence > 0:
        parts.append(f"occ {occurrence:.1f}")
    return "   ".join(parts)


def frame_captions(
    n_frames: int,
    fps: float,
    words: Sequence[WordTiming] = (),
    labels: np.ndarray | None = None,
    label_groups: Sequence[str] | None = None,
    schema: LabelSchema | None = None,
) -> list[str]:
    """Two-line captions per frame: the current word, then the active labels in short form.

    Labels read e.g. ``R: stroke iconic C LARGE shaping   L: prep   said: church   occ 0.8``
    (right hand, left hand, spoken entity/position, occurrence ramp).

    Args:
        n_frames: ``T``; fps: frame rate (frame ``k`` at ``k / fps``).
        words: transcript with times.
        labels: ``(G, T)`` label table or ``None``.
        label_groups: names of the label rows (default: the schema's groups).

    Returns:
        ``T`` strings ``"word\\nlabels"`` (either line may be empty).
    """
    schema = schema or load_schema()
    groups = list(label_groups) if label_groups is not None else list(schema.names)
    times = np.arange(n_frames) / fps
    current = [""] * n_frames
    for w in words:
        for k in np.flatnonzero((times >= w.start) & (times < w.end)):
            current[k] = w.word
    out = []
    cache: dict[bytes, str] = {}
    for k in range(n_frames):
        line = ""
        if labels is not None and k < labels.shape[1]:
            col = np.asarray(labels[:, k], np.float32)
            key = col.round(1).tobytes()
            if key not in cache:
                cache[key] = _label_line(col, groups, schema)
            line = cache[key]
        out.append(f"{current[k]}\n{line}" if (current[k] or line) else "")
    return out
