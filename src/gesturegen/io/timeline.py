"""Label timelines: the user's steering input of ``generate --labels`` (architecture §5).

A timeline is JSON or YAML::

    {"intervals": [{"start": 1.2, "end": 2.0,
                    "labels": {"phase_right": "stroke", "practice_right": "shaping"}}],
     "words":     [{"word": "church", "occurrence": 1, "pad_before": 0.2,
                    "labels": {"hand_shape_right": "C", "extent_right": "LARGE"}}],
     "defaults":  {"phrase_right": "iconic"}}

or an ELAN ``.eaf`` with SaGA tier names (``R.G.Right.Phase``, ``R.G.Left.Phrase``,
``R.G.Right.HandShapeShape``, ``R.G.Right.WristDistance``, ``R.G.Right.Extent``,
``R.G.Right.Practice``, ...) or tiers named after our groups (``phase_right``, ``Spoken Entity``).

Semantics of :meth:`Timeline.to_frames` (per frame ``k`` at time ``k / fps``, spans ``[start,
end)``):

* A group never mentioned (in ``defaults``, any interval, any word entry, or as an ELAN tier) is
  unannotated: ``-1`` in every frame, so the model gestures freely there.
* A mentioned group is annotated: its default value (or ``0`` = "nothing") everywhere, then the
  intervals in the order listed, then the word entries in the order listed; later entries win.
* A word entry covers ``[start - pad_before, end + pad_after)`` of the ``occurrence``-th
  (1-based) occurrence of its word in the transcript; a word of several tokens (``"town hall"``)
  matches consecutive transcript words. Matching ignores case and punctuation.
* A span shorter than a frame still labels the frame nearest to its midpoint.
* ``entity_occurrence`` follows the explicit values when the timeline gives any. Otherwise it is
  derived: the schema's occurrence ramp (rise before, 1 during, fall after) around every run of
  frames where a source group (spoken entity/position, gesture position left/right) holds a
  class; ``0`` when source groups are annotated but empty; ``-1`` when no source group is
  annotated, since the timeline then says nothing about entities.

Group and value names go through the schema: SaGA names, English glosses and known variants.
Errors name the file and entry, e.g. ``timeline.json: intervals[2].labels.phase_right: unknown
value 'strok' (known: prep, stroke, ...)``.
"""

from __future__ import annotations

import json
import logging
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from gesturegen.errors import UserError
from gesturegen.io.word_timings import normalize
from gesturegen.labels import (
    OCCURRENCE,
    UNANNOTATED,
    LabelError,
    LabelSchema,
    canonical_string,
    load_schema,
    occurrence_ramp,
)
from gesturegen.records import WordTiming

log = logging.getLogger(__name__)

__all__ = ["Timeline", "TimelineSpan", "WordEntry", "load_timeline", "explain_table"]

_TOP_KEYS = ("intervals", "words", "defaults")
_INTERVAL_KEYS = ("start", "end", "labels")
_WORD_KEYS = ("word", "occurrence", "labels", "pad_before", "pad_after")


@dataclass(frozen=True)
class TimelineSpan:
    """One labelled time span of one group (value already encoded by the schema)."""

    group: str
    value: float
    start: float
    end: float
    where: str  # e.g. "intervals[2].labels.phase_right"


@dataclass(frozen=True)
class WordEntry:
    """Labels bound to the ``occurrence``-th occurrence of ``word`` in the transcript."""

    word: str
    occurrence: int
    labels: tuple[tuple[str, float], ...]  # (group name, encoded value)
    pad_before: float
    pad_after: float
    where: str  # e.g. "words[0]"


@dataclass(frozen=True)
class Timeline:
    """A validated label timeline; :meth:`to_frames` turns it into the model's label array."""

    source: str
    intervals: tuple[TimelineSpan, ...] = ()
    words: tuple[WordEntry, ...] = ()
    defaults: tuple[tuple[str, float], ...] = ()
    annotated: frozenset[str] = field(default_factory=frozenset)  # group names mentioned

    @property
    def groups(self) -> tuple[str, ...]:
        """Names of the annotated groups, in schema order."""
        schema = load_schema()
        return tuple(n for n in schema.names if n in self.annotated)

    def to_frames(
        self,
        words: Sequence[WordTiming],
        n_frames: int,
        fps: float,
        schema: LabelSchema | None = None,
    ) -> np.ndarray:
        """The per-frame label array ``(G, T)`` float32 (``-1`` unannotated, ``0`` none, ids).

        Args:
            words: the transcript with times (word entries are looked up in it).
            n_frames: ``T``.
            fps: frame rate; frame ``k`` is at ``k / fps`` seconds.
            schema: the label schema (default: the packaged one).

        Raises:
            UserError: a word entry whose word (occurrence) is not in the transcript.
        """
        schema = schema or load_schema()
        out = np.full((schema.n_groups, n_frames), UNANNOTATED, np.float32)
        times = np.arange(n_frames) / fps
        for name in self.annotated:
            out[schema.group(name).index] = 0.0
        for name, value in self.defaults:
            out[schema.group(name).index] = value
        for span in self.intervals:
            out[schema.group(span.group).index, _span_mask(times, span.start, span.end)] = (
                span.value
            )
        keys = [_match_key(w.word) for w in words]
        for entry in self.words:
            start, end = self._find_word(entry, words, keys)
            mask = _span_mask(times, start - entry.pad_before, end + entry.pad_after)
            for name, value in entry.labels:
                out[schema.group(name).index, mask] = value
        if OCCURRENCE not in self.annotated:
            out[schema.group(OCCURRENCE).index] = _derived_occurrence(out, fps, schema)
        return out

    def _find_word(
        self, entry: WordEntry, words: Sequence[WordTiming], keys: list[str]
    ) -> tuple[float, float]:
        target = [_match_key(t) for t in entry.word.split()]
        target = [t for t in target if t] or [_match_key(entry.word)]
        n = len(target)
        hits = [i for i in range(len(keys) - n + 1) if keys[i : i + n] == target]
        if len(hits) < entry.occurrence:
            found = f"it occurs {len(hits)} time(s)" if hits else "it does not occur"
            raise UserError(
                f"{self.source}: {entry.where}: word {entry.word!r} (occurrence "
                f"{entry.occurrence}) not found in the transcript ({found})"
            )
        i = hits[entry.occurrence - 1]
        return words[i].start, words[i + n - 1].end


def _match_key(word: str) -> str:
    return re.sub(r"[\W_]+", "", normalize(word).casefold())


def _span_mask(times: np.ndarray, start: float, end: float) -> np.ndarray:
    mask = (times >= start) & (times < end)
    if not mask.any() and len(times) and end > start and start <= times[-1] and end >= 0:
        mask[int(np.argmin(np.abs(times - 0.5 * (start + end))))] = True
    return mask


def _derived_occurrence(frames: np.ndarray, fps: float, schema: LabelSchema) -> np.ndarray:
    rows = [frames[schema.group(n).index] for n in schema.occurrence_sources]
    if all((r == UNANNOTATED).all() for r in rows):
        return np.full(frames.shape[1], UNANNOTATED, np.float32)
    active = np.any([r > 0 for r in rows], axis=0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(np.int8), [0]])))
    spans = [(on / fps, off / fps) for on, off in edges.reshape(-1, 2)]
    return occurrence_ramp(spans, frames.shape[1], fps, schema.rise_s, schema.fall_s)


# ----------------------------------------------------------------------------- loading


def _resolve_group(schema: LabelSchema, name: str) -> str:
    try:
        return schema.group(name).name
    except LabelError:
        key = canonical_string(name)
        for g in schema.groups:
            if canonical_string(g.title) == key:
                return g.name
        raise


def _label_error(exc: LabelError, group: str) -> str:
    msg = str(exc)
    prefix = f"{group}: "
    return msg[len(prefix) :] if msg.startswith(prefix) else msg


class _Parser:
    def __init__(self, source: str, schema: LabelSchema):
        self.source = source
        self.schema = schema
        self.annotated: set[str] = set()

    def fail(self, where: str, msg: str) -> UserError:
        return UserError(f"{self.source}: {where}: {msg}" if where else f"{self.source}: {msg}")

    def labels(self, raw: object, where: str) -> tuple[tuple[str, float], ...]:
        if not isinstance(raw, Mapping):
            raise self.fail(where, "must be a mapping {group: value}")
        out = []
        for key, value in raw.items():
            at = f"{where}.{key}"
            try:
                name = _resolve_group(self.schema, str(key))
            except LabelError as exc:
                raise self.fail(at, str(exc)) from None
            if isinstance(value, (list, dict)):
                raise self.fail(at, f"value must be a string or number, got {value!r}")
            try:
                encoded = self.schema.encode(name, "" if value is None else value)
            except (LabelError, ValueError) as exc:
                raise self.fail(at, _label_error(exc, name)) from None
            self.annotated.add(name)
            out.append((name, float(encoded)))
        return tuple(out)

    def number(self, entry: Mapping, key: str, where: str, default: float | None = None) -> float:
        if key not in entry:
            if default is None:
                raise self.fail(where, f"missing '{key}'")
            return default
        value = entry[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{where}.{key}", f"must be a number (seconds), got {value!r}")
        return float(value)

    @staticmethod
    def check_keys(entry: Mapping, known: Sequence[str]) -> str | None:
        for k in entry:
            if k not in known:
                return f"unknown key {k!r} (known: {', '.join(known)})"
        return None

    def parse(self, data: object) -> Timeline:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise self.fail("", "a timeline must be a mapping with intervals / words / defaults")
        if bad := self.check_keys(data, _TOP_KEYS):
            raise self.fail("", bad)
        defaults = self.labels(data.get("defaults") or {}, "defaults")
        spans = []
        raw_intervals = data.get("intervals") or []
        if not isinstance(raw_intervals, list):
            raise self.fail("intervals", "must be a list")
        for i, entry in enumerate(raw_intervals):
            where = f"intervals[{i}]"
            if not isinstance(entry, Mapping):
                raise self.fail(where, "must be a mapping with start, end, labels")
            if bad := self.check_keys(entry, _INTERVAL_KEYS):
                raise self.fail(where, bad)
            start, end = self.number(entry, "start", where), self.number(entry, "end", where)
            if start < 0 or end <= start:
                raise self.fail(where, f"needs 0 <= start < end, got start={start}, end={end}")
            for name, value in self.labels(entry.get("labels"), f"{where}.labels"):
                spans.append(TimelineSpan(name, value, start, end, f"{where}.labels.{name}"))
        entries = []
        raw_words = data.get("words") or []
        if not isinstance(raw_words, list):
            raise self.fail("words", "must be a list")
        for i, entry in enumerate(raw_words):
            where = f"words[{i}]"
            if not isinstance(entry, Mapping):
                raise self.fail(where, "must be a mapping with word, labels")
            if bad := self.check_keys(entry, _WORD_KEYS):
                raise self.fail(where, bad)
            word = entry.get("word")
            if not isinstance(word, (str, int)) or not str(word).strip():
                raise self.fail(where, "missing 'word'")
            occ = entry.get("occurrence", 1)
            if isinstance(occ, bool) or not isinstance(occ, int) or occ < 1:
                raise self.fail(f"{where}.occurrence", f"must be an integer >= 1, got {occ!r}")
            pads = [self.number(entry, k, where, 0.0) for k in ("pad_before", "pad_after")]
            if min(pads) < 0:
                raise self.fail(where, "pad_before / pad_after must be >= 0")
            labels = self.labels(entry.get("labels"), f"{where}.labels")
            entries.append(WordEntry(str(word), occ, labels, pads[0], pads[1], where))
        return Timeline(
            source=self.source,
            intervals=tuple(spans),
            words=tuple(entries),
            defaults=defaults,
            annotated=frozenset(self.annotated),
        )


def _parse_text(path: Path, text: str) -> object:
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            raise UserError(f"{path}: not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        if path.suffix.lower() == ".json":
            raise UserError(
                f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}): {exc.msg}"
            ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        raise UserError(f"{path}: neither valid JSON nor valid YAML") from None


def load_timeline(path: str | Path, schema: LabelSchema | None = None) -> Timeline:
    """Load and validate a label timeline (``.json``, ``.yaml``/``.yml`` or ELAN ``.eaf``).

    Raises:
        UserError: unreadable or malformed file, unknown group or value; the message names the
            file and entry.
    """
    path = Path(path)
    schema = schema or load_schema()
    if not path.is_file():
        raise UserError(f"{path}: file not found")
    if path.suffix.lower() == ".eaf":
        return _load_eaf(path, schema)
    try:
        text = path.read_text("utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    return _Parser(str(path), schema).parse(_parse_text(path, text))


# ----------------------------------------------------------------------------- ELAN

_SAGA_HAND_TIERS = {
    "phase": "phase",
    "phrase": "phrase",
    "handshapeshape": "hand_shape",
    "handshape": "hand_shape",
    "wristdistance": "wrist_distance",
    "extent": "extent",
    "practice": "practice",
}
_SAGA_TIER = re.compile(r"^r\.g\.(left|right)\.([a-z]+)$")
_SEMANTIC_TIER = re.compile(r"^r\.s\.(semantic|sematic)feature$")


def _tier_group(schema: LabelSchema, tier: str) -> tuple[str | None, bool]:
    """(group name, lenient) for an ELAN tier; lenient SaGA tiers map unknown values to 0."""
    key = re.sub(r"\s+", "", tier).casefold()
    m = _SAGA_TIER.match(key)
    if m and m.group(2) in _SAGA_HAND_TIERS:
        return f"{_SAGA_HAND_TIERS[m.group(2)]}_{m.group(1)}", True
    if _SEMANTIC_TIER.match(key):
        return "spoken_entity", True
    try:
        return _resolve_group(schema, tier), False
    except LabelError:
        return None, False


def _load_eaf(path: Path, schema: LabelSchema) -> Timeline:
    try:
        import pympi
    except ImportError:  # pragma: no cover - pympi-ling is a dependency
        raise UserError(f"{path}: reading ELAN files needs pympi-ling") from None
    try:
        eaf = pympi.Elan.Eaf(str(path))
    except Exception as exc:  # pympi raises ParseError, KeyError, ... on bad XML
        raise UserError(f"{path}: not a readable ELAN file ({exc})") from None
    spans: list[TimelineSpan] = []
    annotated: set[str] = set()
    ignored = []
    for tier in eaf.get_tier_names():
        group, lenient = _tier_group(schema, tier)
        if group is None:
            ignored.append(tier)
            continue
        unknown: Counter[str] = Counter()
        tier_spans = []
        for k, ann in enumerate(eaf.get_annotation_data_for_tier(tier)):
            start, end, value = ann[0] / 1000.0, ann[1] / 1000.0, str(ann[2])
            where = f"tier {tier!r} annotation {k + 1}"
            try:
                encoded = schema.encode(group, value)
            except (LabelError, ValueError) as exc:
                if not lenient:
                    raise UserError(f"{path}: {where}: {_label_error(exc, group)}") from None
                unknown[value.strip()] += 1
                encoded = 0.0
            if end > start:
                tier_spans.append(TimelineSpan(group, float(encoded), start, end, where))
        if group == "spoken_entity" and not any(s.value > 0 for s in tier_spans):
            ignored.append(tier)  # SaGA semantic features without entity names
            continue
        if unknown:
            log.warning(
                "%s: tier %r: %d value(s) not in the schema set to none: %s",
                path,
                tier,
                sum(unknown.values()),
                ", ".join(sorted(unknown)[:8]),
            )
        spans += tier_spans
        annotated.add(group)
    if ignored:
        log.info("%s: ignored ELAN tiers without a label group: %s", path, ", ".join(ignored))
    return Timeline(source=str(path), intervals=tuple(spans), annotated=frozenset(annotated))


# ----------------------------------------------------------------------------- explain


def _frame_word(words: Sequence[WordTiming], t: float) -> str:
    for w in words:
        if w.start <= t < w.end:
            return w.word
    return ""


def _frame_labels(frames: np.ndarray, k: int, schema: LabelSchema) -> list[str]:
    out = []
    for g in schema.groups:
        v = float(frames[g.index, k])
        if v == UNANNOTATED or (g.categorical and int(round(v)) == 0):
            continue
        out.append(f"{g.name}={schema.decode(g.name, v)}")
    return out


def explain_table(
    frames: np.ndarray,
    fps: float,
    schema: LabelSchema | None = None,
    words: Sequence[WordTiming] = (),
    every_frame: bool = False,
) -> str:
    """The per-frame label table the model receives, as text (``generate --explain``).

    Args:
        frames: ``(G, T)`` label array from :meth:`Timeline.to_frames`.
        fps: frame rate.
        words: transcript, to show the word spoken at each frame.
        every_frame: one row per frame; otherwise one row per change of word or labels
            (the occurrence value counts as changed in steps of 0.1).

    Returns:
        A header naming the annotated groups, then rows ``frame  time  word  labels``.
    """
    schema = schema or load_schema()
    frames = np.asarray(frames)
    if frames.ndim != 2 or frames.shape[0] != schema.n_groups:
        raise ValueError(f"frames must be ({schema.n_groups}, T), got {frames.shape}")
    annotated = [g.name for g in schema.groups if (frames[g.index] != UNANNOTATED).any()]
    lines = [
        f"annotated groups: {', '.join(annotated) if annotated else 'none'}"
        + ("; all others unannotated (-1)" if len(annotated) < schema.n_groups else ""),
        f"{'frame':>6} {'time':>8}  {'word':<16} labels",
    ]
    occ = schema.group(OCCURRENCE).index
    previous = None
    for k in range(frames.shape[1]):
        t = k / fps
        word = _frame_word(words, t)
        key_frame = frames[:, k].copy()
        key_frame[occ] = np.round(key_frame[occ] * 10)
        key = (word, key_frame.tobytes())
        if not every_frame and key == previous:
            continue
        previous = key
        labels = " ".join(_frame_labels(frames, k, schema)) or "-"
        lines.append(f"{k:>6} {t:>7.2f}s  {word or '-':<16} {labels}")
    return "\n".join(lines)
