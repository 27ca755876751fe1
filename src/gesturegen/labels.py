"""The label schema: 17 form-and-meaning groups, string normalisation and per-frame encoding.

The schema is data (``resources/label_schema.yaml``); this module is its typed API. Encoding
per frame and group: ``-1`` unannotated, ``0`` annotated but nothing, ``1..C`` class id.
``entity_occurrence`` is a float ramp in ``[0, 1]`` (``-1`` when unannotated).
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache, lru_cache
from importlib import resources

import numpy as np
import yaml

from gesturegen.records import LabelInterval

UNANNOTATED = -1
NONE = 0
OCCURRENCE = "entity_occurrence"


class LabelError(ValueError):
    """An unknown group or label value."""


@dataclass(frozen=True)
class LabelClass:
    id: int  # 1..C
    name: str  # SaGA string (canonical)
    gloss: str  # English gloss


@dataclass(frozen=True)
class LabelGroup:
    name: str
    index: int
    kind: str  # "categorical" | "continuous"
    title: str
    hand: str | None
    vocabulary: str | None
    classes: tuple[LabelClass, ...]

    @property
    def n_classes(self) -> int:
        """Number of real classes C (ids 1..C); 0 for the continuous group."""
        return len(self.classes)

    @property
    def categorical(self) -> bool:
        return self.kind == "categorical"


def canonical_string(text: str) -> str:
    """The one string normalisation for label values: NFC, casefold, collapse whitespace."""
    text = unicodedata.normalize("NFC", str(text))
    text = re.sub(r"\s+", " ", text).strip()
    return text.casefold()


@dataclass(frozen=True)
class LabelSchema:
    version: int
    groups: tuple[LabelGroup, ...]
    rise_s: float
    fall_s: float
    occurrence_sources: tuple[str, ...]

    @property
    def n_groups(self) -> int:
        return len(self.groups)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.groups)

    @property
    def categorical_groups(self) -> tuple[LabelGroup, ...]:
        return tuple(g for g in self.groups if g.categorical)

    def group(self, name: str) -> LabelGroup:
        key = canonical_string(name).replace(" ", "_").replace("-", "_")
        for g in self.groups:
            if g.name == key:
                return g
        raise LabelError(f"unknown label group {name!r} (known: {', '.join(self.names)})")

    def encode(self, group: str, value: str | int | float) -> float:
        """Class id for ``value`` in ``group`` (name, gloss, known variant or id).

        ``""``/``"none"``/``0`` give 0. Raises :class:`LabelError` on an unknown value.
        """
        g = self.group(group)
        if not g.categorical:
            v = float(value)
            if not (v == UNANNOTATED or 0.0 <= v <= 1.0):
                raise LabelError(f"{g.name}: value {value!r} outside [0, 1]")
            return v
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            if 0 <= int(value) <= g.n_classes or int(value) == UNANNOTATED:
                return float(value)
            raise LabelError(f"{g.name}: class id {value} outside 0..{g.n_classes}")
        key = canonical_string(value)
        lookup = _lookup_table(self, g.name)
        if key in lookup:
            return float(lookup[key])
        if key in ("", "none", "null", "-"):
            return float(NONE)
        raise LabelError(
            f"{g.name}: unknown value {value!r} (known: {', '.join(c.name for c in g.classes)})"
        )

    def decode(self, group: str, class_id: float) -> str:
        """Class name for an id; ``""`` for 0 and ``"-"`` for unannotated."""
        g = self.group(group)
        if not g.categorical:
            return f"{class_id:.2f}"
        i = int(round(class_id))
        if i == UNANNOTATED:
            return "-"
        if i == NONE:
            return ""
        return g.classes[i - 1].name

    def intervals_to_frames(
        self,
        intervals: Iterable[LabelInterval],
        n_frames: int,
        fps: float,
        annotated: bool = True,
        derive_occurrence: bool = True,
    ) -> np.ndarray:
        """Intervals -> per-frame label array ``(G, T)`` float32 at ``fps``.

        Frame ``k`` sits at time ``k / fps`` and belongs to ``[start, end)``. A later interval
        of the same group overrides an earlier one. Unannotated clips give all ``-1``. The
        occurrence row is derived from the source groups unless an explicit
        ``entity_occurrence`` interval is given.
        """
        out = np.full((self.n_groups, n_frames), UNANNOTATED if not annotated else NONE, np.float32)
        if not annotated:
            return out
        times = np.arange(n_frames) / fps
        explicit_occ = False
        source_spans: list[tuple[float, float]] = []
        for iv in intervals:
            g = self.group(iv.group)
            value = self.encode(g.name, iv.value)
            mask = (times >= iv.start) & (times < iv.end)
            out[g.index, mask] = value
            if g.name == OCCURRENCE:
                explicit_occ = True
            elif g.name in self.occurrence_sources and value > 0:
                source_spans.append((iv.start, iv.end))
        if derive_occurrence and not explicit_occ:
            out[self.group(OCCURRENCE).index] = occurrence_ramp(
                source_spans, n_frames, fps, self.rise_s, self.fall_s
            )
        return out

    def to_json(self) -> dict:
        return {
            "version": self.version,
            "occurrence": {
                "rise_s": self.rise_s,
                "fall_s": self.fall_s,
                "sources": list(self.occurrence_sources),
            },
            "groups": [
                {
                    "name": g.name,
                    "index": g.index,
                    "kind": g.kind,
                    "title": g.title,
                    "hand": g.hand,
                    "classes": [{"id": c.id, "name": c.name, "gloss": c.gloss} for c in g.classes],
                }
                for g in self.groups
            ],
        }


def occurrence_ramp(
    spans: Sequence[tuple[float, float]],
    n_frames: int,
    fps: float,
    rise_s: float = 2.0,
    fall_s: float = 2.0,
) -> np.ndarray:
    """The paper's occurrence label ``(T,)`` in ``[0, 1]``.

    For each span ``[s, e)``: 0 before ``s - rise_s``, a linear rise to 1 at ``s``, 1 until
    ``e``, a linear fall to 0 at ``e + fall_s``. Overlapping ramps take the maximum.
    """
    t = np.arange(n_frames, dtype=np.float64) / fps
    out = np.zeros(n_frames, np.float64)
    for s, e in spans:
        rise = np.clip((t - (s - rise_s)) / rise_s, 0.0, 1.0) if rise_s > 0 else (t >= s) * 1.0
        fall = np.clip(1.0 - (t - e) / fall_s, 0.0, 1.0) if fall_s > 0 else (t < e) * 1.0
        ramp = np.where(t < s, rise, np.where(t < e, 1.0, fall))
        out = np.maximum(out, ramp)
    return out.astype(np.float32)


@cache
def _lookup_table(schema: LabelSchema, group: str) -> dict[str, int]:
    g = schema.group(group)
    table: dict[str, int] = {}
    raw = _raw_schema()
    entries = raw["vocabularies"][g.vocabulary]
    for cls, entry in zip(g.classes, entries):
        for s in (cls.name, cls.gloss, *entry.get("variants", [])):
            table.setdefault(canonical_string(s), cls.id)
            table.setdefault(canonical_string(s).replace("_", " "), cls.id)
    return table


@lru_cache(maxsize=1)
def _raw_schema() -> dict:
    text = resources.files("gesturegen").joinpath("resources/label_schema.yaml").read_text("utf-8")
    return yaml.safe_load(text)


@lru_cache(maxsize=1)
def load_schema() -> LabelSchema:
    """The packaged label schema (cached; immutable)."""
    raw = _raw_schema()
    groups = []
    for i, g in enumerate(raw["groups"]):
        vocab = g.get("vocabulary")
        classes: tuple[LabelClass, ...] = ()
        if vocab:
            classes = tuple(
                LabelClass(id=k + 1, name=str(c["name"]), gloss=str(c.get("gloss", c["name"])))
                for k, c in enumerate(raw["vocabularies"][vocab])
            )
        groups.append(
            LabelGroup(
                name=g["name"],
                index=i,
                kind=g["kind"],
                title=g.get("title", g["name"]),
                hand=g.get("hand"),
                vocabulary=vocab,
                classes=classes,
            )
        )
    occ = raw["occurrence"]
    return LabelSchema(
        version=int(raw["version"]),
        groups=tuple(groups),
        rise_s=float(occ["rise_s"]),
        fall_s=float(occ["fall_s"]),
        occurrence_sources=tuple(occ["sources"]),
    )


def rasterise(
    source,
    words: Sequence,
    n_frames: int,
    fps: float,
    schema: LabelSchema,
) -> np.ndarray:
    """The one rasteriser: label intervals or a timeline -> the per-frame table ``(G, T)``.

    ``source`` is ``None`` (all unannotated), a ``(G, T)`` array (checked and returned), a
    sequence of :class:`~gesturegen.records.LabelInterval` or a timeline record.
    """
    if source is None:
        return np.full((schema.n_groups, n_frames), UNANNOTATED, np.float32)
    if isinstance(source, np.ndarray):
        if source.shape != (schema.n_groups, n_frames):
            raise LabelError(
                f"label table must be ({schema.n_groups}, {n_frames}), got {source.shape}"
            )
        return source.astype(np.float32)
    if hasattr(source, "to_frames"):
        return source.to_frames(list(words), n_frames, fps, schema)
    return schema.intervals_to_frames(list(source), n_frames, fps)
