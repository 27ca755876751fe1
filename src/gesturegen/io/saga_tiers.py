"""The SaGA ELAN layout: which tier is which, and how a label tier's intervals are read.

The one ELAN tier resolver (:func:`resolve_tiers`, review L3) for ``gesturegen import saga``
(:mod:`gesturegen.corpora.readers.saga`) and for ``generate --labels file.eaf``
(:mod:`gesturegen.io.timeline`), so the same file maps the same way in both: no other code
matches tier names.

Tier names are compared by :func:`tier_key` (casefolded, letters and digits only), so
``R.G.Right.Phase``, ``R.G.Right Phase`` and ``r.g.right.phase`` are one tier. Roles:

* label tiers ``R.G.{Left,Right}.{Phase, Phrase, HandShapeShape (or HandShape), WristDistance,
  Extent, Practice}`` -> the groups ``phase``, ``phrase``, ``hand_shape``, ``wrist_distance``,
  ``extent``, ``practice`` of that hand (:data:`HAND_TIERS`);
* the words tier ``R.S.Form`` and an English tier parallel to it (a name containing
  "english"/"englisch" or ending in ``.en``/``_en``);
* semantic-feature tiers: spoken ``R.S.Semantic Feature`` and gesture ``R.G.{Left,Right}
  Semantic`` (also the SaGA typos "Sematic", "Semantik", ...). Their values name a feature
  type ("Entity", "Shape", "RelPos"), not a label: the entity and position labels come from the
  words around each interval and the lexicons, which only ``import saga`` applies;
* group tiers: a tier named after a label group or its title (``phase_right``,
  ``Spoken Entity``), holding that group's values directly.

A label tier is read the same way everywhere (:func:`label_tier`): aligned intervals sorted by
start, values through the schema, empty and "nothing" values skipped. Values the schema does
not know are counted and dropped in a SaGA tier (real annotations hold typos and private
tags) and are an error in a group tier (written for gesturegen, so a typo is a mistake).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gesturegen.errors import UserError
from gesturegen.labels import LabelError, LabelSchema, canonical_string
from gesturegen.records import LabelInterval

HAND_TIERS: dict[str, tuple[str, ...]] = {
    "phase": ("phase",),
    "phrase": ("phrase",),
    "hand_shape": ("handshapeshape", "handshape"),
    "wrist_distance": ("wristdistance",),
    "extent": ("extent",),
    "practice": ("practice",),
}
"""Group stem -> tier name endings (after ``rg<hand>``) in canonical tier keys, preferred first."""

HANDS = ("left", "right")
_SPOKEN_SEMANTIC = re.compile(r"^rsse(m|ma|man)[a-z]*$")
_GESTURE_SEMANTIC = re.compile(r"^rg(left|right)se(m|ma|man)[a-z]*$")
_ENGLISH = re.compile(r"(english|englisch|[._ -]en$)", re.IGNORECASE)


def tier_key(name: str) -> str:
    """Canonical tier name: casefolded, only letters and digits (``R.G.Right Phase`` ->
    ``rgrightphase``)."""
    return re.sub(r"[^0-9a-z]", "", name.casefold())


@dataclass(frozen=True)
class SagaTiers:
    """The SaGA tiers of one ELAN file, resolved by role (tier names as written in the file)."""

    labels: dict[str, str]  # group (e.g. "phase_left") -> label tier name
    words: str | None  # R.S.Form
    english: str | None  # an English tier parallel to R.S.Form
    spoken_semantic: tuple[str, ...]  # R.S.Semantic Feature (and typos)
    gesture_semantic: dict[str, tuple[str, ...]]  # "left"/"right" -> R.G.<hand> Semantic
    groups: dict[str, str] = field(default_factory=dict)  # group tier name -> group
    order: tuple[str, ...] = ()  # every tier name, in file order

    @property
    def semantic(self) -> tuple[str, ...]:
        """Every semantic-feature tier, spoken first."""
        return self.spoken_semantic + tuple(t for h in HANDS for t in self.gesture_semantic[h])

    @property
    def found(self) -> bool:
        """Whether the file has any SaGA label, semantic-feature or group tier."""
        return bool(self.labels or self.semantic or self.groups)

    def label_tiers(self) -> list[tuple[str, str, bool]]:
        """``(tier, group, strict)`` for every label tier in file order; ``strict`` for group
        tiers (unknown values are errors), not for SaGA tiers (they are dropped)."""
        saga = {tier: group for group, tier in self.labels.items()}
        out = []
        for name in self.order:
            if name in saga:
                out.append((name, saga[name], False))
            elif name in self.groups:
                out.append((name, self.groups[name], True))
        return out

    @property
    def annotated(self) -> tuple[str, ...]:
        """The groups with a label tier (SaGA or group tier), in file order, unique."""
        return tuple(dict.fromkeys(group for _, group, _ in self.label_tiers()))

    @property
    def unused(self) -> tuple[str, ...]:
        """Tiers of no role (words, translations and other tiers are read by ``import saga``
        only, so they count as unused for a timeline)."""
        used = {t for t, _, _ in self.label_tiers()} | set(self.semantic)
        return tuple(n for n in self.order if n not in used)


def schema_group(schema: LabelSchema, name: str) -> str | None:
    """The label group ``name`` means (a group name such as ``phase_right``, any case and
    ``-``/space spelling, or a group title such as ``Spoken Entity``), else None."""
    try:
        return schema.group(name).name
    except LabelError:
        key = canonical_string(name)
        return next((g.name for g in schema.groups if canonical_string(g.title) == key), None)


def resolve_tiers(names: Sequence[str], schema: LabelSchema | None = None) -> SagaTiers:
    """Find the SaGA tiers among ``names`` (exact SaGA names, spacing variants, typos).

    For a group with several candidate tiers the first ending of :data:`HAND_TIERS` wins
    (``HandShapeShape`` before ``HandShape``). With a ``schema``, tiers named after a label
    group or its title (:func:`schema_group`) are group tiers (``SagaTiers.groups``).
    """
    names = [str(n) for n in names]
    keys = {tier_key(n): n for n in names}
    labels: dict[str, str] = {}
    for hand in HANDS:
        for group, endings in HAND_TIERS.items():
            for end in endings:
                if f"rg{hand}{end}" in keys:
                    labels[f"{group}_{hand}"] = keys[f"rg{hand}{end}"]
                    break
    words = keys.get("rsform")
    english = next((n for n in names if n != words and _ENGLISH.search(n)), None)
    spoken = tuple(n for k, n in keys.items() if _SPOKEN_SEMANTIC.match(k))
    gesture = {
        h: tuple(
            n for k, n in keys.items() if (m := _GESTURE_SEMANTIC.match(k)) and m.group(1) == h
        )
        for h in HANDS
    }
    roles = set(labels.values()) | {words, english} | set(spoken)
    roles |= {n for hand in gesture.values() for n in hand}
    groups = {}
    if schema is not None:
        for n in names:
            if n not in roles and (group := schema_group(schema, n)) is not None:
                groups[n] = group
    return SagaTiers(labels, words, english, spoken, gesture, groups, tuple(names))


def open_eaf(path: str | Path):
    """The ELAN file at ``path`` as a ``pympi.Elan.Eaf``.

    Raises:
        UserError: pympi-ling missing, or the file is not readable ELAN XML.
    """
    try:
        import pympi
    except ImportError:  # pragma: no cover - pympi-ling is a dependency
        raise UserError(f"{path}: reading ELAN files needs pympi-ling") from None
    try:
        return pympi.Elan.Eaf(str(path), suppress_version_warning=True)
    except Exception as exc:  # pympi raises ParseError, KeyError, ... on bad XML
        raise UserError(f"{path}: not a readable ELAN file ({exc})") from None


def tier_intervals(eaf, tier: str) -> list[tuple[float, float, str]]:
    """``(start_s, end_s, value)`` of a tier, sorted; unaligned annotations are skipped."""
    out = []
    for item in eaf.get_annotation_data_for_tier(tier):
        start, end, value = item[0], item[1], item[2]
        if start is None or end is None:
            continue
        out.append((start / 1000.0, end / 1000.0, str(value or "")))
    return sorted(out)


def label_tier(
    eaf,
    tier: str,
    group: str,
    schema: LabelSchema,
    strict: bool = False,
    source: str = "",
) -> tuple[list[LabelInterval], Counter[str]]:
    """The label intervals of one label tier, read alike by ``import saga`` and ``--labels``.

    Args:
        eaf: the open ELAN file.
        tier: the tier name (as in the file).
        group: the schema group it annotates (``phase_right``, ...).
        schema: the label schema.
        strict: an unknown value is an error (group tiers) instead of dropped (SaGA tiers).
        source: the file, for error messages.

    Returns:
        ``(intervals, unknown)``: intervals sorted by start with the value's canonical class
        name (empty, "nothing" and zero-length intervals skipped), and the count of each
        stripped value the schema does not know (dropped).

    Raises:
        UserError: with ``strict``, a value the schema does not know (file, tier, interval).
    """
    out: list[LabelInterval] = []
    unknown: Counter[str] = Counter()
    for k, (start, end, value) in enumerate(tier_intervals(eaf, tier), 1):
        try:
            cid = schema.encode(group, value)
        except (LabelError, ValueError) as exc:
            if strict:
                msg = str(exc).removeprefix(f"{group}: ")
                raise UserError(f"{source}: tier {tier!r} interval {k}: {msg}") from None
            unknown[value.strip()] += 1
            continue
        if cid > 0 and end > start:
            out.append(LabelInterval(group, start, end, schema.decode(group, cid)))
    return out, unknown
