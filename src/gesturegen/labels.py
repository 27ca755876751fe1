"""The label schema: 17 form-and-meaning groups, string normalisation and per-frame encoding.

The schema is data (``resources/label_schema.yaml``); this module is its typed API. Encoding
per frame and group: ``-1`` unannotated, ``0`` annotated but nothing, ``1..C`` class id.
``entity_occurrence`` is a float ramp in ``[0, 1]`` (``-1`` when unannotated).

:func:`rasterise` is the one rule that turns labels in time (a clip's intervals or a steering
timeline) into the per-frame table ``(G, T)``: ``prepare`` uses it for training and the
inference engine for ``generate --labels``, so the model is steered with the rasterisation
it was trained on.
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

from gesturegen.errors import UserError
from gesturegen.records import (
    LabelInterval,
    Timeline,
    TimelineSpan,
    WordEntry,
    WordTiming,
    normalize_word,
)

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

    @property
    def sequential(self) -> bool:
        """Whether the classes are the successive phases of one movement (a grammar: prep ->
        [pre.hold] -> stroke -> [post.hold] -> retr), not alternatives: one run cannot take
        another class without breaking the sequence around it."""
        return self.vocabulary == "phase"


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

    @property
    def mirror_order(self) -> np.ndarray:
        """``(G,)`` row permutation of a label array that exchanges every ``*_left`` group with
        its ``*_right`` twin (the labels of the mirror-image motion; both hands share their
        vocabularies)."""
        names = self.names
        out = []
        for name in names:
            twin = name
            for a, b in (("_left", "_right"), ("_right", "_left")):
                if name.endswith(a) and name[: -len(a)] + b in names:
                    twin = name[: -len(a)] + b
            out.append(names.index(twin))
        return np.asarray(out, np.int64)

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
    ) -> np.ndarray:
        """A clip's intervals -> ``(G, T)`` float32: :func:`rasterise` of ``intervals``.

        Kept for callers that hold a clip's ``labels`` and ``annotated`` flag;
        ``annotated=False`` gives all ``-1``. New code calls :func:`rasterise` directly.
        """
        return rasterise(list(intervals) if annotated else None, (), n_frames, fps, self)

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


LabelSource = Timeline | Sequence[LabelInterval] | np.ndarray | None
"""What :func:`rasterise` accepts: a timeline, a clip's intervals, a ready table or nothing."""


def rasterise(
    source: LabelSource,
    words: Sequence[WordTiming],
    n_frames: int,
    fps: float,
    schema: LabelSchema,
    groups: Sequence[str] | None = None,
) -> np.ndarray:
    """The one rasteriser: labels in time -> the per-frame label table ``(G, T)`` float32.

    ``prepare`` rasterises every clip with it and the inference engine every
    ``generate --labels`` timeline, so the model is steered with the table it was trained on.

    Args:
        source: ``None`` (all ``-1``: unannotated); a ``(G, T)`` array (checked, returned as
            float32); a clip's :class:`~gesturegen.records.LabelInterval` list (an annotated
            clip: the groups in ``groups`` are annotated, ``0`` where no interval says
            otherwise; values are encoded here); or a :class:`~gesturegen.records.Timeline`
            (only the groups it mentions are annotated).
        words: the transcript with times; a timeline's word entries are looked up in it.
        n_frames: ``T``.
        fps: frame rate; frame ``k`` sits at time ``k / fps``.
        schema: the label schema that gives rows and class ids.
        groups: for an interval list, the groups the clip annotates
            (:attr:`~gesturegen.records.Clip.annotated_groups`); ``None``: every group. A
            group outside it (and without an interval) is not given: ``-1`` (review L4).
            Ignored for other sources.

    Rules, the same for training and inference:

    * Order: annotated groups start at ``0``, then the defaults, the intervals in the order
      given and the word entries in the order given; a later entry overrides an earlier one
      where they overlap. A group never mentioned stays ``-1``.
    * Spans are ``[start, end)``: frame ``k`` takes the value of a span holding its time. A
      span that holds no frame time (shorter than a frame, between two frames) still labels
      the frame nearest to its midpoint when it overlaps the clip, so no label is lost between
      frames, but never a frame whose time lies inside a span of the same group (a 20 ms
      SaGA hold between a stroke and a preparation leaves both intact).
    * A word entry covers ``[start - pad_before, end + pad_after)`` of the ``occurrence``-th
      occurrence of its word (several tokens match consecutive words; case and punctuation
      are ignored).
    * ``entity_occurrence``, when not given explicitly, is derived per *span*, as training
      always did: :func:`occurrence_ramp` around every span (interval, word entry, or a
      default over the whole clip) that gives a source group (``occurrence.sources``) a
      class, at the span's exact times, overlapping ramps taking the maximum. It is ``0``
      when source groups are annotated but hold no class, and ``-1`` when no source group
      is annotated (the timeline then says nothing about entities). ``docs/decisions.md``
      says why these two rules were chosen.

    Raises:
        LabelError: an unknown group or value, or a table of the wrong shape.
        UserError: a word entry whose word (occurrence) is not in the transcript.
    """
    if source is None:
        return np.full((schema.n_groups, n_frames), UNANNOTATED, np.float32)
    if isinstance(source, np.ndarray):
        if source.shape != (schema.n_groups, n_frames):
            raise LabelError(
                f"label table must be ({schema.n_groups}, {n_frames}), got {source.shape}"
            )
        return source.astype(np.float32)
    if isinstance(source, Timeline):
        timeline = source
    else:
        timeline = _clip_timeline(source, schema, groups)
    return _rasterise_timeline(timeline, words, n_frames, fps, schema)


def _clip_timeline(
    intervals: Iterable[LabelInterval],
    schema: LabelSchema,
    groups: Sequence[str] | None = None,
) -> Timeline:
    """A clip's intervals as a timeline: the clip's groups annotated, values encoded.

    ``groups`` (default: all) are the groups the clip annotates; a group with an interval is
    annotated as well. ``entity_occurrence`` counts as annotated only when an interval gives it
    explicitly; otherwise :func:`rasterise` derives it from the source groups.
    """
    spans, with_intervals = [], set()
    for i, iv in enumerate(intervals):
        g = schema.group(iv.group)
        spans.append(
            TimelineSpan(g.name, schema.encode(g.name, iv.value), iv.start, iv.end, f"labels[{i}]")
        )
        with_intervals.add(g.name)
    given = set(schema.names) if groups is None else {schema.group(n).name for n in groups}
    given = (given - {OCCURRENCE}) | with_intervals
    return Timeline(
        source="clip labels",
        intervals=tuple(spans),
        groups=tuple(n for n in schema.names if n in given),
    )


def _rasterise_timeline(
    timeline: Timeline,
    words: Sequence[WordTiming],
    n_frames: int,
    fps: float,
    schema: LabelSchema,
) -> np.ndarray:
    out = np.full((schema.n_groups, n_frames), UNANNOTATED, np.float32)
    covered = np.zeros(out.shape, bool)  # frame time inside a span of the group
    times = np.arange(n_frames) / fps
    sources = set(schema.occurrence_sources)
    spans: list[tuple[float, float]] = []  # spans giving a source group a class

    def note(group: str, value: float, start: float, end: float) -> None:
        if group in sources and value > 0:
            spans.append((start, end))

    def put(group: str, value: float, start: float, end: float) -> None:
        row = schema.group(group).index
        inside = (times >= start) & (times < end)
        if inside.any():
            out[row, inside] = value
            covered[row] |= inside
        elif (k := _nearest_frame(times, start, end)) is not None and not covered[row, k]:
            out[row, k] = value
        note(group, value, start, end)

    for name in timeline.groups:
        out[schema.group(name).index] = NONE
    for name, value in timeline.defaults:
        out[schema.group(name).index] = value
        note(name, value, 0.0, n_frames / fps)
    for span in timeline.intervals:
        put(span.group, span.value, span.start, span.end)
    for entry, (start, end) in zip(timeline.words, word_entry_spans(timeline, words)):
        for name, value in entry.labels:
            put(name, value, start - entry.pad_before, end + entry.pad_after)
    annotated = set(timeline.groups)
    if OCCURRENCE not in annotated and annotated & sources:
        out[schema.group(OCCURRENCE).index] = occurrence_ramp(
            spans, n_frames, fps, schema.rise_s, schema.fall_s
        )
    return out


def _nearest_frame(times: np.ndarray, start: float, end: float) -> int | None:
    """The frame nearest to the midpoint of ``[start, end)``; None when it misses the clip."""
    if not len(times) or end <= start or start > times[-1] or end < 0:
        return None
    return int(np.argmin(np.abs(times - 0.5 * (start + end))))


def _match_key(word: str) -> str:
    return re.sub(r"[\W_]+", "", normalize_word(word).casefold())


def _find_word(
    source: str, entry: WordEntry, words: Sequence[WordTiming], keys: list[str]
) -> tuple[float, float]:
    """``(start, end)`` of the ``entry.occurrence``-th match of ``entry.word`` in ``words``."""
    target = [_match_key(t) for t in entry.word.split()]
    target = [t for t in target if t] or [_match_key(entry.word)]
    n = len(target)
    hits = [i for i in range(len(keys) - n + 1) if keys[i : i + n] == target]
    if len(hits) < entry.occurrence:
        found = f"it occurs {len(hits)} time(s)" if hits else "it does not occur"
        raise UserError(
            f"{source}: {entry.where}: word {entry.word!r} (occurrence "
            f"{entry.occurrence}) not found in the transcript ({found})"
        )
    i = hits[entry.occurrence - 1]
    return words[i].start, words[i + n - 1].end


def word_entry_spans(timeline: Timeline, words: Sequence[WordTiming]) -> list[tuple[float, float]]:
    """``(start, end)`` in seconds of every ``timeline.words`` entry in the transcript (its
    ``occurrence``-th match, case and punctuation ignored), before the entry's padding.

    Raises:
        UserError: an entry whose word does not occur that often in ``words``.
    """
    words = list(words)
    keys = [_match_key(w.word) for w in words]
    return [_find_word(timeline.source, entry, words, keys) for entry in timeline.words]


def schema_difference(recorded: dict, current: dict) -> str | None:
    """The first difference between two schemas in :meth:`LabelSchema.to_json` form.

    Returns:
        ``None`` when a model trained under ``recorded`` reads labels encoded under ``current``
        identically (same groups in the same rows, same classes with the same ids, same
        occurrence rule); otherwise one phrase naming the difference.
    """
    if recorded.get("version") != current.get("version"):
        return f"schema version {recorded.get('version')} vs {current.get('version')}"
    if recorded.get("occurrence") != current.get("occurrence"):
        return f"occurrence rule {recorded.get('occurrence')} vs {current.get('occurrence')}"
    old, new = recorded.get("groups", []), current.get("groups", [])
    if [g["name"] for g in old] != [g["name"] for g in new]:
        return (
            f"label groups [{', '.join(g['name'] for g in old)}] vs "
            f"[{', '.join(g['name'] for g in new)}]"
        )
    for g_old, g_new in zip(old, new):
        names_old = [c["name"] for c in g_old.get("classes", [])]
        names_new = [c["name"] for c in g_new.get("classes", [])]
        if names_old != names_new:
            gone = [c for c in names_old if c not in names_new]
            added = [c for c in names_new if c not in names_old]
            what = "; ".join(
                s
                for s in (
                    f"run has {', '.join(gone[:5])} that this schema lacks" if gone else "",
                    f"this schema adds {', '.join(added[:5])}" if added else "",
                )
                if s
            )
            return f"group {g_old['name']}: classes differ ({what or 'order changed'})"
        if g_old.get("kind") != g_new.get("kind"):
            return f"group {g_old['name']}: kind {g_old.get('kind')} vs {g_new.get('kind')}"
    return None
