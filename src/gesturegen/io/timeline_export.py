"""Writing label timelines: YAML, JSON or an ELAN ``.eaf`` that :func:`load_timeline` reads back.

The inverse of :mod:`gesturegen.io.timeline`. A timeline is either the decoded JSON object of
architecture §5 (``{"intervals": [...], "words": [...], "defaults": {...}}``, what the studio
page edits) or a parsed :class:`~gesturegen.records.Timeline` record; both export to

* ``yaml`` / ``json``: the timeline object itself (a record is converted by
  :func:`timeline_to_json`: one interval per labelled span, values by class name);
* ``eaf``: one ELAN tier per annotated group, named as ``import saga`` and ``--labels`` resolve
  them (:mod:`gesturegen.io.saga_tiers`): ``R.G.Right.Phase``, ``R.G.Left.HandShapeShape``, ...
  for the six hand tiers of each hand, the group name (``spoken_entity``,
  ``gesture_position_left``) for the others. ELAN tiers hold no overlapping annotations and
  know no defaults or word entries, so each group is *flattened* first: its default over the
  whole clip, then its intervals, then its word entries (placed on the transcript), later ones
  overwriting earlier ones in time, exactly the rule of :func:`~gesturegen.labels.rasterise`.
  An annotated group with nothing in it keeps an empty tier (annotated, "nothing"). The
  transcript, when given, is written to the words tier ``R.S.Form`` (ignored by the loader).
  Times are whole milliseconds.

So ``load_timeline(export)`` rasterises to the same per-frame table as the original (for
``eaf``: up to the millisecond rounding of the times).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

from gesturegen.errors import UserError
from gesturegen.io.saga_tiers import HAND_TIERS
from gesturegen.io.timeline import parse_timeline
from gesturegen.labels import (
    LabelError,
    LabelSchema,
    load_schema,
    word_entry_spans,
)
from gesturegen.records import LabelInterval, Timeline, WordTiming

__all__ = [
    "TIMELINE_FORMATS",
    "label_intervals_to_json",
    "timeline_eaf_bytes",
    "timeline_text",
    "timeline_to_json",
    "write_timeline",
]

TIMELINE_FORMATS = ("yaml", "json", "eaf")
MEDIA_TYPES = {"yaml": "application/yaml", "json": "application/json", "eaf": "application/xml"}
SUFFIXES = {".yaml": "yaml", ".yml": "yaml", ".json": "json", ".eaf": "eaf"}
WORDS_TIER = "R.S.Form"
_TIER_WORDS = {
    "phase": "Phase",
    "phrase": "Phrase",
    "hand_shape": "HandShapeShape",
    "wrist_distance": "WristDistance",
    "extent": "Extent",
    "practice": "Practice",
}


# ----------------------------------------------------------------------------- JSON objects


def _value_name(schema: LabelSchema, group: str, value: float) -> str | float:
    """A label value as the timeline names it: the class name (``"none"`` for 0), or the
    float of the continuous group."""
    g = schema.group(group)
    if not g.categorical:
        return round(float(value), 6)
    return schema.decode(group, value) or "none"


def timeline_to_json(timeline: Timeline, schema: LabelSchema | None = None) -> dict:
    """A parsed timeline as the timeline JSON object (``parse_timeline`` reads it back).

    Every labelled span becomes one interval with one label; word entries and defaults keep
    their form. A group the record counts as annotated without any value (an empty ELAN tier)
    is given the default ``"none"``, so it stays annotated.

    Args:
        timeline: the record (from :func:`~gesturegen.io.timeline.load_timeline`).
        schema: the label schema (default: the packaged one).

    Returns:
        ``{"intervals": [...], "words": [...], "defaults": {...}}``.
    """
    schema = schema or load_schema()
    defaults = {g: _value_name(schema, g, v) for g, v in timeline.defaults}
    intervals = [
        {
            "start": round(float(s.start), 6),
            "end": round(float(s.end), 6),
            "labels": {s.group: _value_name(schema, s.group, s.value)},
        }
        for s in timeline.intervals
    ]
    words = []
    for e in timeline.words:
        entry: dict = {
            "word": e.word,
            "occurrence": e.occurrence,
            "labels": {g: _value_name(schema, g, v) for g, v in e.labels},
        }
        if e.pad_before:
            entry["pad_before"] = e.pad_before
        if e.pad_after:
            entry["pad_after"] = e.pad_after
        words.append(entry)
    mentioned = set(defaults) | {s.group for s in timeline.intervals}
    mentioned |= {g for e in timeline.words for g, _ in e.labels}
    for g in timeline.groups:
        if g not in mentioned:
            defaults[g] = _value_name(schema, g, 0.0)
    return {"intervals": intervals, "words": words, "defaults": defaults}


def label_intervals_to_json(
    intervals: Sequence[LabelInterval],
    schema: LabelSchema | None = None,
    groups: Sequence[str] | None = None,
) -> dict:
    """A corpus clip's label intervals (``labels.tsv``) as a timeline JSON object.

    One interval per label interval, in file order, value by class name. The groups the clip
    annotates (``groups``, default all but ``entity_occurrence``) without any interval get
    the default ``"none"``, so the timeline rasterises to the table ``prepare`` trained on
    (:func:`~gesturegen.labels.rasterise` of the intervals). Empty intervals (end <= start,
    which label no frame) are left out; a start a little before the clip is moved to 0.

    Raises:
        UserError: an unknown group or value (naming it).
    """
    schema = schema or load_schema()
    out = []
    with_intervals = set()
    try:
        for iv in intervals:
            group = schema.group(iv.group).name
            value = schema.encode(group, iv.value)
            with_intervals.add(group)
            start, end = max(0.0, float(iv.start)), float(iv.end)
            if end <= start:
                continue
            name = _value_name(schema, group, value)
            out.append({"start": start, "end": end, "labels": {group: name}})
        given = schema.names if groups is None else [schema.group(g).name for g in groups]
    except LabelError as exc:
        raise UserError(f"clip labels: {exc}") from None
    occurrence = [g.name for g in schema.groups if not g.categorical]
    defaults = {
        g: "none" for g in schema.names if g in given and g not in with_intervals | set(occurrence)
    }
    return {"intervals": out, "words": [], "defaults": defaults}


def normalized_timeline_json(data: Mapping | None) -> dict:
    """``data`` with all three keys present (``intervals``, ``words``, ``defaults``)."""
    data = data or {}
    return {
        "intervals": list(data.get("intervals") or []),
        "words": list(data.get("words") or []),
        "defaults": dict(data.get("defaults") or {}),
    }


def timeline_text(data: Mapping, fmt: str) -> str:
    """The timeline JSON object as ``yaml`` or ``json`` text."""
    data = normalized_timeline_json(data)
    if fmt == "json":
        return json.dumps(data, indent=1, ensure_ascii=False) + "\n"
    if fmt == "yaml":
        return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    raise UserError(f"timeline text format must be yaml or json, got {fmt!r}")


# ----------------------------------------------------------------------------- ELAN


def tier_name(schema: LabelSchema, group: str) -> str:
    """The ELAN tier of a group: SaGA's ``R.G.<Hand>.<Tier>`` for the six hand tiers, else the
    group name (both resolve back to the group in :func:`~gesturegen.io.saga_tiers.resolve_tiers`)."""
    g = schema.group(group)
    if g.hand is not None:
        stem = g.name[: -len(f"_{g.hand}")]
        if stem in HAND_TIERS and stem in _TIER_WORDS:
            return f"R.G.{g.hand.capitalize()}.{_TIER_WORDS[stem]}"
    return g.name


def _paint(segments: list[tuple[float, float, float]], start: float, end: float, value: float):
    """``segments`` (disjoint, sorted) with ``[start, end)`` overwritten by ``value``."""
    out = []
    for a, b, v in segments:
        if b <= start or a >= end:
            out.append((a, b, v))
            continue
        if a < start:
            out.append((a, start, v))
        if b > end:
            out.append((end, b, v))
    out.append((start, end, value))
    return sorted(out)


def flatten_timeline(
    timeline: Timeline,
    schema: LabelSchema,
    words: Sequence[WordTiming] = (),
    duration: float | None = None,
) -> dict[str, list[tuple[float, float, float]]]:
    """Per annotated group, its disjoint ``(start, end, value)`` segments in time order.

    The default covers ``[0, duration)``, then the intervals and the word entries (on
    ``words``) overwrite it in order, as :func:`~gesturegen.labels.rasterise` applies them.
    Neighbours of equal value are merged; ``0`` ("nothing") segments are kept.

    Raises:
        UserError: a default without a ``duration``, a word entry not in ``words``.
    """
    segments: dict[str, list[tuple[float, float, float]]] = {g: [] for g in timeline.groups}
    for group, value in timeline.defaults:
        if duration is None or duration <= 0:
            raise UserError(
                f"{timeline.source}: default of {group} needs the clip's duration (load audio)"
            )
        segments[group] = _paint(segments.get(group, []), 0.0, float(duration), value)
    for span in timeline.intervals:
        segments[span.group] = _paint(
            segments.get(span.group, []), span.start, span.end, span.value
        )
    for entry, (start, end) in zip(timeline.words, word_entry_spans(timeline, words)):
        a, b = max(0.0, start - entry.pad_before), end + entry.pad_after
        for group, value in entry.labels:
            segments[group] = _paint(segments.get(group, []), a, b, value)
    merged: dict[str, list[tuple[float, float, float]]] = {}
    for group in schema.names:
        if group not in segments:
            continue
        out: list[tuple[float, float, float]] = []
        for a, b, v in segments[group]:
            if out and out[-1][2] == v and abs(out[-1][1] - a) < 1e-9:
                out[-1] = (out[-1][0], b, v)
            else:
                out.append((a, b, v))
        merged[group] = out
    return merged


def timeline_eaf_bytes(
    timeline: Timeline,
    schema: LabelSchema | None = None,
    words: Sequence[WordTiming] = (),
    duration: float | None = None,
    author: str = "gesturegen",
) -> bytes:
    """The timeline as an ELAN ``.eaf`` document (UTF-8 XML bytes); see the module docstring.

    Args:
        timeline: the parsed timeline.
        schema: the label schema (default: the packaged one).
        words: the transcript (places word entries; written to the ``R.S.Form`` tier).
        duration: seconds of the clip (needed when the timeline has defaults).
        author: the document's author field.

    Raises:
        UserError: a default without a duration, a word entry not in the transcript.
    """
    import xml.etree.ElementTree as ET

    import pympi

    schema = schema or load_schema()
    eaf = pympi.Elan.Eaf(author=author)
    eaf.remove_tier("default")
    for group, segs in flatten_timeline(timeline, schema, words, duration).items():
        tier = tier_name(schema, group)
        eaf.add_tier(tier)
        g = schema.group(group)
        for a, b, v in segs:
            start, end = int(round(a * 1000)), int(round(b * 1000))
            if v == 0 or end <= start:
                continue  # "nothing" is what an empty stretch of an annotated tier means
            value = schema.decode(group, v) if g.categorical else f"{v:.6g}"
            eaf.add_annotation(tier, start, end, value)
    if words:
        eaf.add_tier(WORDS_TIER)
        for w in words:
            start, end = int(round(w.start * 1000)), int(round(w.end * 1000))
            if end > start:
                eaf.add_annotation(WORDS_TIER, start, end, w.word)
    doc = pympi.Elan.to_adocument(eaf, True)
    return ET.tostring(doc, encoding="UTF-8", xml_declaration=True)


# ----------------------------------------------------------------------------- files


def export_format(path: str | Path, fmt: str | None = None) -> str:
    """``yaml``, ``json`` or ``eaf``: ``fmt`` when given, else from the file suffix.

    Raises:
        UserError: an unknown format or suffix.
    """
    if fmt is None:
        suffix = Path(path).suffix.lower()
        if suffix not in SUFFIXES:
            raise UserError(f"{path}: a timeline file ends in .yaml, .yml, .json or .eaf")
        return SUFFIXES[suffix]
    fmt = str(fmt).strip().lower().lstrip(".")
    fmt = "yaml" if fmt == "yml" else fmt
    if fmt not in TIMELINE_FORMATS:
        raise UserError(f"timeline format must be yaml, json or eaf, got {fmt[:40]!r}")
    return fmt


def timeline_bytes(
    timeline: Timeline | Mapping,
    fmt: str,
    schema: LabelSchema | None = None,
    words: Sequence[WordTiming] = (),
    duration: float | None = None,
) -> bytes:
    """The file content of ``timeline`` in ``fmt`` (``yaml``, ``json`` or ``eaf``).

    Args:
        timeline: a timeline JSON object (validated here) or a parsed record.
        fmt: the format.
        schema: the label schema (default: the packaged one).
        words: the transcript (``eaf``: places word entries).
        duration: seconds of the clip (``eaf`` with defaults).

    Raises:
        UserError: an invalid timeline object, or what :func:`timeline_eaf_bytes` raises.
    """
    schema = schema or load_schema()
    fmt = export_format("", fmt)
    if isinstance(timeline, Timeline):
        record, data = timeline, None
    else:
        record, data = parse_timeline(timeline, "timeline", schema), timeline
    if fmt == "eaf":
        return timeline_eaf_bytes(record, schema, words, duration)
    if data is None:
        data = timeline_to_json(record, schema)
    return timeline_text(data, fmt).encode("utf-8")


def write_timeline(
    path: str | Path,
    timeline: Timeline | Mapping,
    fmt: str | None = None,
    schema: LabelSchema | None = None,
    words: Sequence[WordTiming] = (),
    duration: float | None = None,
) -> Path:
    """Write a timeline file atomically (format from ``fmt`` or the suffix of ``path``).

    See :func:`timeline_bytes` for the arguments; returns ``path``.
    """
    path = Path(path)
    data = timeline_bytes(timeline, export_format(path, fmt), schema, words, duration)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
