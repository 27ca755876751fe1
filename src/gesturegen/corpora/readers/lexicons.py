"""Entity and relative-position lexicons (German, English), semantic-feature kinds, the vote.

The AQ-GT-A paper derives its "Spoken Entity", "Spoken Relative Position" and "Gesture
Relative Position" labels from hand-made word groups: 18 noun groups for entities and 13
adverb/adjective groups for relative positions. The paper never published those word lists, so
the lexicons shipped here are **reconstructed** (each file's header names its sources: the
class names of the reference implementation's vocabularies, its few example words, and our own
word choices; ``docs/decisions.md``, "Lexicons"). They ship as data
(``resources/lexicon_{entities,positions}_{de,en}.yaml``); this module loads them and looks
words up:

* words and entries are compared after :func:`gesturegen.data.features.text.normalize_word`;
* an entry of several words matches consecutive words (longest match first);
* an entry ``*suffix`` matches any word ending in ``suffix`` (German compounds);
* the group ``_none`` holds words that are recognised but have no class ("weg" / "away").

:func:`vote` counts the classes found among the words of a window: the most frequent class
wins; a tie (or a win of ``_none``) gives no label.

:func:`semantic_kinds` says which lexicon a SaGA semantic-feature value calls for
(``resources/saga_semantic_features.yaml``): ``Entity`` -> ``entities``, ``RelPos`` ->
``positions``, any other feature (``Shape``, ``Size``, ...) -> none.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources

import yaml

from gesturegen.io.saga_tiers import tier_key
from gesturegen.labels import load_schema
from gesturegen.records import normalize_word

NONE_GROUP = "_none"
ENTITIES = "entities"
POSITIONS = "positions"
KINDS = (ENTITIES, POSITIONS)
LANGUAGES = ("de", "en")
_VOCAB = {"entities": "entity", "positions": "position"}


@dataclass(frozen=True)
class Lexicon:
    """A word -> class lexicon for one vocabulary (``entity`` or ``position``) and language.

    Attributes:
        phrases: normalised word tuple -> class name (or ``_none``).
        suffixes: ``(suffix, class)`` pairs, longest suffix first.
    """

    kind: str
    language: str
    vocabulary: str
    phrases: dict[tuple[str, ...], str]
    suffixes: tuple[tuple[str, str], ...]

    @property
    def max_len(self) -> int:
        return max((len(p) for p in self.phrases), default=1)

    def classes(self) -> set[str]:
        return {c for c in self.phrases.values() if c != NONE_GROUP} | {
            c for _, c in self.suffixes if c != NONE_GROUP
        }

    def match(self, words: Sequence[str]) -> list[str]:
        """Classes (``_none`` included) found in ``words``, in order; longest phrase first."""
        norm = [normalize_word(w) for w in words]
        norm = [w for w in norm if w]
        found, k = [], 0
        while k < len(norm):
            for n in range(min(self.max_len, len(norm) - k), 0, -1):
                cls = self.phrases.get(tuple(norm[k : k + n]))
                if cls is not None:
                    found.append(cls)
                    k += n
                    break
            else:
                for suffix, cls in self.suffixes:
                    if norm[k].endswith(suffix):
                        found.append(cls)
                        break
                k += 1
        return found


def _lexicon_text(kind: str, language: str) -> str:
    name = f"resources/lexicon_{kind}_{language}.yaml"
    return resources.files("gesturegen").joinpath(name).read_text("utf-8")


def parse_lexicon(text: str, kind: str, language: str, where: str = "lexicon") -> Lexicon:
    """Build a :class:`Lexicon` from the YAML text of a lexicon file.

    Raises:
        ValueError: a group that is not a class of the schema, or a word in two groups.
    """
    raw = yaml.safe_load(text)
    vocab = raw.get("vocabulary", _VOCAB[kind])
    schema = load_schema()
    group = next(g for g in schema.groups if g.vocabulary == vocab)
    names = {c.name for c in group.classes}
    phrases: dict[tuple[str, ...], str] = {}
    suffixes: dict[str, str] = {}
    for cls, entries in (raw.get("groups") or {}).items():
        cls = str(cls)
        if cls != NONE_GROUP and cls not in names:
            raise ValueError(
                f"{where}: group {cls!r} is not a {vocab} class ({', '.join(sorted(names))})"
            )
        for entry in entries or []:
            entry = str(entry)
            if entry.startswith("*"):
                key = normalize_word(entry[1:])
                if suffixes.get(key, cls) != cls:
                    raise ValueError(f"{where}: suffix {entry!r} in two groups")
                suffixes[key] = cls
                continue
            words = tuple(w for w in (normalize_word(t) for t in entry.split()) if w)
            if not words:
                continue
            if phrases.get(words, cls) != cls:
                raise ValueError(f"{where}: {entry!r} is in {phrases[words]!r} and {cls!r}")
            phrases[words] = cls
    ordered = tuple(sorted(suffixes.items(), key=lambda kv: (-len(kv[0]), kv[0])))
    return Lexicon(kind, language, vocab, phrases, ordered)


@cache
def load_lexicon(kind: str, language: str = "de") -> Lexicon:
    """The packaged lexicon ``kind`` (``entities``/``positions``) in ``language`` (de/en)."""
    if kind not in KINDS:
        raise ValueError(f"lexicon kind must be one of {KINDS}, got {kind!r}")
    if language not in LANGUAGES:
        raise ValueError(f"lexicon language must be one of {LANGUAGES}, got {language!r}")
    return parse_lexicon(
        _lexicon_text(kind, language), kind, language, f"lexicon_{kind}_{language}.yaml"
    )


def vote(found: Sequence[str]) -> str | None:
    """Majority class of ``found``; ``None`` on a tie, on no match or when ``_none`` wins."""
    if not found:
        return None
    counts = Counter(found).most_common()
    if len(counts) > 1 and counts[0][1] == counts[1][1]:
        return None
    best = counts[0][0]
    return None if best == NONE_GROUP else best


@cache
def _semantic_table() -> tuple[dict[str, str], str]:
    text = resources.files("gesturegen").joinpath("resources/saga_semantic_features.yaml")
    raw = yaml.safe_load(text.read_text("utf-8"))
    table: dict[str, str] = {}
    for kind, values in raw["kinds"].items():
        if kind not in KINDS:
            raise ValueError(f"saga_semantic_features.yaml: unknown lexicon kind {kind!r}")
        for value in values:
            key = _feature_key(value)
            if table.get(key, kind) != kind:
                raise ValueError(f"saga_semantic_features.yaml: {value!r} in two kinds")
            table[key] = kind
    return table, str(raw.get("separators", ","))


def _feature_key(value: str) -> str:
    """Casefolded, accents stripped, letters and digits only (``Rel. Pos`` -> ``relpos``)."""
    return tier_key(normalize_word(str(value)))


def semantic_kinds(value: str) -> frozenset[str]:
    """The lexicon kinds a SaGA semantic-feature value calls for (review H3).

    ``"Entity"`` -> ``{"entities"}``, ``"RelPos"`` / ``"Relative Position"`` ->
    ``{"positions"}``, ``"Shape, RelPos"`` -> ``{"positions"}``, ``"Shape"`` or ``""`` -> the
    empty set. Spelling variants and separators are in ``resources/saga_semantic_features.yaml``.
    """
    table, separators = _semantic_table()
    whole = _feature_key(value)
    if whole in table:
        return frozenset({table[whole]})
    kinds = set()
    parts = [str(value)]
    for sep in separators:
        parts = [q for p in parts for q in p.split(sep)]
    for part in parts:
        key = _feature_key(part)
        if key in table:
            kinds.add(table[key])
            continue
        kinds.update(table[k] for k in map(_feature_key, part.split()) if k in table)
    return frozenset(kinds)
