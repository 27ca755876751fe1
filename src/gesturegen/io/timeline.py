"""Label timelines: parsing the steering input of ``generate --labels`` (architecture §5).

A timeline is JSON or YAML::

    {"intervals": [{"start": 1.2, "end": 2.0,
                    "labels": {"phase_right": "stroke", "practice_right": "shaping"}}],
     "words":     [{"word": "church", "occurrence": 1, "pad_before": 0.2,
                    "labels": {"hand_shape_right": "C", "extent_right": "LARGE"}}],
     "defaults":  {"phrase_right": "iconic"}}

or an ELAN ``.eaf``: with SaGA tier names, resolved exactly as ``gesturegen import saga`` does
(:mod:`gesturegen.io.saga_tiers`: ``R.G.Right.Phase``, ``R.G.Left Phrase``,
``R.G.Right.HandShapeShape``, ``R.G.Right.WristDistance``, ``R.G.Right.Extent``,
``R.G.Right.Practice``, ... in dotted or spaced spelling), or with tiers named after our groups
(``phase_right``, ``Spoken Entity``).

This module only parses: :func:`load_timeline` validates a file into a
:class:`~gesturegen.records.Timeline` record (values encoded by the schema), and
:func:`gesturegen.labels.rasterise` turns that into the per-frame table, with the rules
``prepare`` uses for training. What a timeline means:

* A group never mentioned (in ``defaults``, any interval, any word entry, or as an ELAN tier) is
  unannotated: ``-1`` in every frame, so the model gestures freely there.
* A mentioned group is annotated: its default value (or ``0`` = "nothing") everywhere, then the
  intervals in the order listed, then the word entries in the order listed; later entries win.
* A word entry covers ``[start - pad_before, end + pad_after)`` of the ``occurrence``-th
  (1-based) occurrence of its word in the transcript; a word of several tokens (``"town hall"``)
  matches consecutive transcript words. Matching ignores case and punctuation.
* ``entity_occurrence`` follows the explicit values when the timeline gives any; otherwise it is
  derived from the source groups (see :func:`~gesturegen.labels.rasterise`).

SaGA label tiers are lenient as in ``import saga``: a value the schema does not know is dropped
(logged). SaGA semantic-feature tiers (``R.S.Semantic Feature``, ``R.G.Left Semantic``) hold
feature types, not labels; ``import saga`` derives entity and position labels from them with
the words and lexicons, which a timeline does not do, so they are reported and not used.

Group and value names go through the schema: SaGA names, English glosses and known variants.
Errors name the file and entry, e.g. ``timeline.json: intervals[2].labels.phase_right: unknown
value 'strok' (known: prep, stroke, ...)``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import yaml

from gesturegen.errors import UserError, one_line
from gesturegen.io.saga_tiers import label_tier, open_eaf, resolve_tiers, schema_group
from gesturegen.labels import (
    OCCURRENCE,
    UNANNOTATED,
    LabelError,
    LabelSchema,
    load_schema,
)
from gesturegen.records import Timeline, TimelineSpan, WordEntry, WordTiming

log = logging.getLogger(__name__)

__all__ = ["load_timeline", "explain_table"]

_TOP_KEYS = ("intervals", "words", "defaults")
_INTERVAL_KEYS = ("start", "end", "labels")
_WORD_KEYS = ("word", "occurrence", "labels", "pad_before", "pad_after")


# ----------------------------------------------------------------------------- loading


def _resolve_group(schema: LabelSchema, name: str) -> str:
    group = schema_group(schema, name)
    if group is None:
        schema.group(name)  # raises the LabelError that names the known groups
    return str(group)


def _label_error(exc: LabelError, group: str) -> str:
    msg = str(exc)
    prefix = f"{group}: "
    return msg[len(prefix) :] if msg.startswith(prefix) else msg


def _in_schema_order(schema: LabelSchema, names: set[str]) -> tuple[str, ...]:
    return tuple(n for n in schema.names if n in names)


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
            except (LabelError, ValueError, OverflowError) as exc:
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
        try:
            seconds = float(value)
        except OverflowError:
            seconds = float("inf")
        if not math.isfinite(seconds):  # JSON NaN/Infinity and YAML .nan/.inf parse as floats
            shown = value if isinstance(value, float) else f"{str(value)[:12]}..."
            raise self.fail(f"{where}.{key}", f"must be a finite number (seconds), got {shown}")
        return seconds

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
            groups=_in_schema_order(self.schema, self.annotated),
        )


def _parse_text(path: Path, text: str) -> object:
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            problem = one_line(getattr(exc, "problem", None) or exc)
            raise UserError(f"{path}: not valid YAML{at}: {problem}") from None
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
        raw = path.read_bytes()
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({one_line(exc.strerror or exc)})") from None
    try:
        utf16 = raw.startswith((b"\xff\xfe", b"\xfe\xff"))
        text = raw.decode("utf-16") if utf16 else raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(
            f"{path}: not UTF-8 text (byte {exc.start}); save the timeline as UTF-8"
        ) from None
    try:
        data = _parse_text(path, text)
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to be a label timeline") from None
    return _Parser(str(path), schema).parse(data)


def parse_timeline(data: object, source: str, schema: LabelSchema | None = None) -> Timeline:
    """A timeline from an already decoded mapping (the JSON/YAML object of ``--labels``).

    Args:
        data: the decoded object (``{"intervals": [...], "words": [...], "defaults": {...}}``).
        source: what to name in error messages (a file name, ``"start message"``).
        schema: the label schema (default: the packaged one).

    Raises:
        UserError: one line naming ``source`` and the problem.
    """
    return _Parser(source, schema or load_schema()).parse(data)


# ----------------------------------------------------------------------------- ELAN


def _load_eaf(path: Path, schema: LabelSchema) -> Timeline:
    """An ELAN file -> timeline: its label tiers as :func:`~gesturegen.io.saga_tiers.resolve_tiers`
    finds them for ``import saga`` too (SaGA tiers and group tiers), read by ``label_tier``."""
    eaf = open_eaf(path)
    tiers = resolve_tiers(list(eaf.get_tier_names()), schema)
    spans: list[TimelineSpan] = []
    for tier, group, strict in tiers.label_tiers():  # file order: a later tier wins on overlap
        intervals, unknown = label_tier(eaf, tier, group, schema, strict, str(path))
        where = f"tier {tier!r}"
        spans += [
            TimelineSpan(group, schema.encode(group, iv.value), iv.start, iv.end, where)
            for iv in intervals
        ]
        if unknown:
            log.warning(
                "%s: tier %r: %d value(s) not in the schema dropped: %s",
                path,
                tier,
                sum(unknown.values()),
                ", ".join(sorted(unknown)[:8]),
            )
    for tier in tiers.semantic:
        log.warning(
            "%s: SaGA semantic-feature tier %r not used: entity and position labels are "
            "derived from it only by `gesturegen import saga` (words + lexicons)",
            path,
            tier,
        )
    if tiers.unused:
        log.info("%s: ignored ELAN tiers without a label group: %s", path, ", ".join(tiers.unused))
    return Timeline(
        source=str(path),
        intervals=tuple(spans),
        groups=_in_schema_order(schema, set(tiers.annotated)),
    )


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
        frames: ``(G, T)`` label table from :func:`gesturegen.labels.rasterise`.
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
