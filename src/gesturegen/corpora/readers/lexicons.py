"""Entity and relative-position lexicons (German, English) and the majority-vote lookup.

The AQ-GT-A paper derives its "Spoken Entity", "Spoken Relative Position" and "Gesture
Relative Position" labels from hand-made word groups: 18 noun groups for entities and 13
adverb/adjective groups for relative positions. They ship as data
(``resources/lexicon_{entities,positions}_{de,en}.yaml``); this module loads them and looks
words up:

* words and entries are compared after :func:`gesturegen.data.features.text.normalize_word`;
* an entry of several words matches consecutive words (longest match first);
* an entry ``*suffix`` matches any word ending in ``suffix`` (German compounds);
* the group ``_none`` holds words that are recognised but have no class ("weg" / "away").

:func:`vote` counts the classes found among the words of a window: the most frequent class
wins; a tie (or a win of ``_none``) gives no label.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources

import yaml

from gesturegen.labels import load_schema
from gesturegen.records import normalize_word

NONE_GROUP = "_none"
KINDS = ("entities", "positions")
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
