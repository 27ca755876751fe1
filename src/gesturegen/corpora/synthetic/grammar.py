"""Direction-giving English for the synthetic corpus: sentences, syllables and word times.

Sentences come from a small template grammar over the 18 entity nouns and 13 relative-position
words of the label schema (their English glosses), e.g. "then you go left past the church |
and the fountain is behind the town hall". Each word is split into syllables (vowel groups of
its letters); syllable durations follow the speaker's speaking rate, stressed syllables are
longer, phrase-final syllables are lengthened and phrases are separated by pauses. Entity and
position words carry a pitch accent on their stressed syllable; verbs, adjectives, numbers,
hedges and connectors carry a weaker accent (the beat candidates).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache, lru_cache

import numpy as np

from gesturegen.labels import load_schema
from gesturegen.records import WordTiming

# Accent levels of a syllable.
UNSTRESSED, STRESSED, ACCENTED = 0, 1, 2

# Item kinds. Entities and positions are the labelled mentions; the others are accented words
# that may carry beats, action, hedging or discourse gestures.
ENTITY, POSITION = "entity", "position"
VERB, ADJECTIVE, NUMBER, HEDGE, CONNECTOR, CONTENT, FUNCTION = (
    "verb",
    "adjective",
    "number",
    "hedge",
    "connector",
    "content",
    "function",
)
ACCENTED_KINDS = (ENTITY, POSITION)

CONNECTORS = ("then", "and then", "so", "now", "after that", "okay")
HEDGES = ("I think", "roughly", "more or less", "maybe", "somehow")
ADJECTIVES = ("big", "small", "old", "round", "tall", "long", "wide", "huge", "little", "white")
LARGE_ADJECTIVES = ("big", "tall", "long", "wide", "huge")
SMALL_ADJECTIVES = ("small", "little")
NUMBERS = {"two": 2, "three": 3, "four": 4, "five": 5}
# Entities that can be counted in "has three windows" (their plural is the gloss + s).
COUNTABLE = ("window", "door", "lamp", "floor", "tower", "sculpture", "fountain", "hedge", "roof")
CONTAINERS = ("building", "town hall", "church", "tower")

# Which syllable of a word carries the stress (default: the first).
STRESS_SYLLABLE = {
    "behind": 1,
    "below": 1,
    "around": 1,
    "between": 1,
    "towards": 1,
    "together": 1,
    "inside": 1,
    "okay": 1,
    "across": 1,
}
# Which word of a multi-word unit carries the accent (default: the first).
ACCENT_WORD = {"in front": 1, "on top": 1, "and then": 1, "I think": 1, "more or less": 2}

# The grammar. Tokens: ``|`` phrase break; ``C`` optional connector; ``H`` hedge; ``A``
# optional adjective; ``N`` number; ``E`` entity (``E[a|b]`` restricted); ``E*`` plural
# countable entity; ``P[a|b]`` position; ``V[a|b]`` motion verb; ``~w`` accented content
# word; anything else is a function word. ``_`` joins multi-word glosses; ``a`` becomes
# ``an`` before a vowel.
TEMPLATES = (
    "C you V[go|walk] P[left|right] ~past the A E",
    "C you V[turn] P[left|right] at the A E",
    "C you V[walk|go] ~straight P[towards] the E",
    "C the E is P[behind|next_to|below|inside] the A E",
    "C the E is P[in_front|on_top|left|right] of the E",
    "C on the P[left|right] | there is a A E",
    "C P[here] | you ~see the A E",
    "the E ~stands P[between] the E and the E",
    "C you V[go|walk] P[around] the A E",
    "the E and the E are ~close P[together]",
    "C the A E[building|town_hall|church|tower] has N E*",
    "H the E is P[behind|in_front] of the E",
    "C you V[come] to a A E | with a A E",
    "C you V[cross] the E | and P[here] is the A E",
    "and the E ~has a A E P[on_top]",
    "C you ~see a A E | on the P[left|right]",
    "H you V[follow] the E | P[towards] the E",
    "P[below] the E | there is a A E",
    "P[inside] the A E | you ~find N E*",
    "C there are N E* | P[next_to] the E",
    "H it is a A E | with a E P[on_top]",
)


@dataclass(frozen=True)
class Syllable:
    """One syllable: time span, vowel class, onset consonant type and accent level."""

    start: float
    end: float
    vowel: str  # one of "aeiou"
    onset: int  # 0 none, 1 plosive, 2 fricative
    stress: int  # UNSTRESSED, STRESSED or ACCENTED
    phrase: int


@dataclass(frozen=True)
class SpokenWord:
    """One word with its time span and the index of the item it belongs to."""

    text: str
    start: float
    end: float
    item: int


@dataclass(frozen=True)
class SpokenItem:
    """A lexical unit of one or more words (``"town hall"``, ``"next to"``, ``"church"``).

    ``gloss`` is the schema gloss for entities and positions (singular for plural nouns),
    otherwise the words. ``accent`` is the centre time of the accented syllable, ``None`` for
    function words. ``count`` is the number of a number word, ``size`` is ``"large"``,
    ``"small"`` or ``""`` for the adjective that qualifies an entity.
    """

    kind: str
    gloss: str
    words: tuple[int, ...]
    start: float
    end: float
    accent: float | None
    phrase: int
    count: int = 0
    size: str = ""


@dataclass(frozen=True)
class Utterance:
    """The spoken content of one clip: words, items, syllables and phrase spans (seconds)."""

    words: tuple[SpokenWord, ...]
    items: tuple[SpokenItem, ...]
    syllables: tuple[Syllable, ...]
    phrases: tuple[tuple[float, float], ...]
    duration: float

    def word_timings(self) -> list[WordTiming]:
        """The words as :class:`WordTiming` (what ``words.tsv`` stores)."""
        return [WordTiming(w.start, w.end, w.text) for w in self.words]

    def mentions(self) -> list[SpokenItem]:
        """Entity and position items in time order."""
        return [it for it in self.items if it.kind in ACCENTED_KINDS]


@lru_cache(maxsize=1)
def lexicon() -> dict[str, tuple[str, ...]]:
    """The schema glosses the grammar speaks: ``{"entity": (...18), "position": (...13)}``."""
    schema = load_schema()
    return {
        ENTITY: tuple(c.gloss for c in schema.group("spoken_entity").classes),
        POSITION: tuple(c.gloss for c in schema.group("spoken_position").classes),
    }


@cache
def gloss_to_name(kind: str, gloss: str) -> str:
    """Schema class name (SaGA string) of an entity or position gloss (``church`` -> ``Kirche``)."""
    group = "spoken_entity" if kind == ENTITY else "spoken_position"
    for c in load_schema().group(group).classes:
        if c.gloss == gloss:
            return c.name
    raise KeyError(f"{gloss!r} is not a {kind} gloss of the label schema")


def count_syllables(word: str) -> int:
    """Syllables of an English word from its vowel groups (silent final ``e`` dropped)."""
    return len(_syllable_parts(word))


def _syllable_parts(word: str) -> list[tuple[str, str]]:
    """Split a word into ``(onset consonants, vowel group)`` pairs, one per syllable."""
    w = word.lower()
    parts: list[tuple[str, str]] = []
    pos = 0
    for m in re.finditer(r"[aeiou]+|(?<=[^aeiou])y", w):
        parts.append((w[pos : m.start()], m.group()))
        pos = m.end()
    if len(parts) > 1 and parts[-1][1] == "e" and w.endswith("e") and not w.endswith("le"):
        parts.pop()  # silent final e
    if not parts:
        parts = [(w, "e")]
    return parts


def _onset_class(consonants: str) -> int:
    if not consonants:
        return 0
    return 2 if any(c in "sfhzvcjx" for c in consonants) else 1


_VOWEL_CLASS = {"a": "a", "e": "e", "i": "i", "o": "o", "u": "u", "y": "i"}


@dataclass
class Slot:
    """A template token expanded to words before timing."""

    kind: str
    gloss: str
    words: list[str]
    accent_word: int | None
    count: int = 0
    size: str = ""


_TimedSlot = tuple[Slot, list[tuple[str, list[Syllable]]]]  # a slot with its words' syllables


@dataclass
class TimedSentence:
    """One sentence with a time span for every syllable, as a sentence timer returns it.

    Attributes:
        slots: every slot of the sentence with its words and their syllables.
        phrases: ``(start, end)`` of every phrase in seconds.
        end: end of the last word (s).
        audio: speech for the sentence as ``(start_s, samples (N,) float32)`` pieces, when
            the timer speaks it (the text-to-speech timer); empty for the grammar's timer.
    """

    slots: list[_TimedSlot]
    phrases: list[tuple[float, float]]
    end: float
    audio: list[tuple[float, np.ndarray]] = field(default_factory=list)


# ``timer(phrases, t0, phrase0, rng) -> TimedSentence``: times a sentence that starts at ``t0``.
SentenceTimer = Callable[[list[list[Slot]], float, int, np.random.Generator], TimedSentence]


def _options(token: str) -> list[str] | None:
    m = re.search(r"\[(.*)\]", token)
    return [o.replace("_", " ") for o in m.group(1).split("|")] if m else None


def _pick(rng: np.random.Generator, options: tuple[str, ...] | list[str]) -> str:
    return options[int(rng.integers(len(options)))]


def _plural(gloss: str) -> str:
    return gloss + ("es" if gloss.endswith(("ch", "sh", "s")) else "s")


def _expand_template(
    template: str, rng: np.random.Generator, topic: tuple[str, ...] | None = None
) -> list[list[Slot]]:
    """Fill a template with words: a list of phrases, each a list of slots.

    Entities in one sentence are distinct. ``topic`` entities are preferred (70%).
    """
    lex = lexicon()
    used: list[str] = []

    def entity(options: list[str] | None) -> str:
        pool = [e for e in (options or lex[ENTITY]) if e not in used] or list(lex[ENTITY])
        if options is None and topic and rng.random() < 0.7:
            pool = [e for e in topic if e not in used] or pool
        e = _pick(rng, pool)
        used.append(e)
        return e

    phrases: list[list[Slot]] = [[]]
    pending_size = ""
    pending_count = 0
    for token in template.split():
        slots = phrases[-1]
        if token == "|":
            phrases.append([])
            continue
        if token == "C":
            if rng.random() < 0.6:
                c = _pick(rng, CONNECTORS)
                slots.append(Slot(CONNECTOR, c, c.split(), ACCENT_WORD.get(c, 0)))
        elif token == "H":
            h = _pick(rng, HEDGES)
            slots.append(Slot(HEDGE, h, h.split(), ACCENT_WORD.get(h, 0)))
        elif token == "A":
            if rng.random() < 0.5:
                a = _pick(rng, ADJECTIVES)
                pending_size = (
                    "large" if a in LARGE_ADJECTIVES else "small" if a in SMALL_ADJECTIVES else ""
                )
                slots.append(Slot(ADJECTIVE, a, [a], 0))
        elif token == "N":
            n = _pick(rng, tuple(NUMBERS))
            pending_count = NUMBERS[n]
            slots.append(Slot(NUMBER, n, [n], 0))
        elif token.startswith("E*"):
            e = entity([c for c in COUNTABLE if c in lex[ENTITY]])
            words = _plural(e).split()
            slots.append(Slot(ENTITY, e, words, ACCENT_WORD.get(e, 0), count=pending_count))
            pending_count = 0
        elif token.startswith("E"):
            e = entity(_options(token))
            slots.append(Slot(ENTITY, e, e.split(), ACCENT_WORD.get(e, 0), size=pending_size))
            pending_size = ""
        elif token.startswith("P"):
            p = _pick(rng, _options(token) or list(lex[POSITION]))
            slots.append(Slot(POSITION, p, p.split(), ACCENT_WORD.get(p, 0)))
        elif token.startswith("V"):
            v = _pick(rng, _options(token) or ["go"])
            slots.append(Slot(VERB, v, [v], 0))
        elif token.startswith("~"):
            slots.append(Slot(CONTENT, token[1:], [token[1:]], 0))
        else:
            slots.append(Slot(FUNCTION, token, [token], None))
    # "a" -> "an" before a vowel
    flat = [s for p in phrases for s in p]
    for s, nxt in zip(flat, flat[1:]):
        if s.kind == FUNCTION and s.words == ["a"] and nxt.words[0][0] in "aeiou":
            s.words = ["an"]
            s.gloss = "an"
    return [p for p in phrases if p]


def accent_level(slot: Slot, word_index: int) -> int:
    """Accent level of the stressed syllable of word ``word_index`` of ``slot`` (the other
    syllables are :data:`UNSTRESSED`): entity and position words are :data:`ACCENTED`, the
    accent word of other accented items :data:`STRESSED`, every other word unstressed."""
    if slot.accent_word is None or word_index != slot.accent_word:
        return UNSTRESSED
    return ACCENTED if slot.kind in ACCENTED_KINDS else STRESSED


def stress_syllable(word: str, n_syllables: int) -> int:
    """Index of the stressed syllable of ``word`` when it has ``n_syllables``."""
    return STRESS_SYLLABLE.get(word.lower(), 0) % max(n_syllables, 1)


def _time_sentence(
    phrases: list[list[Slot]],
    t0: float,
    rate: float,
    phrase0: int,
    rng: np.random.Generator,
) -> TimedSentence:
    """Give every syllable of a sentence a time span starting at ``t0`` (the grammar's own
    timing at ``rate`` syllables per second)."""
    base = 1.0 / rate
    t = t0
    out = []
    spans = []
    for k, phrase in enumerate(phrases):
        p_start = t
        n_slots = len(phrase)
        for si, slot in enumerate(phrase):
            words = []
            for wi, word in enumerate(slot.words):
                parts = _syllable_parts(word)
                stress_at = stress_syllable(word, len(parts))
                sylls = []
                for pi, (onset, vowel) in enumerate(parts):
                    level = accent_level(slot, wi) if pi == stress_at else UNSTRESSED
                    factor = (0.8, 1.1, 1.35)[level]
                    factor *= float(np.exp(rng.normal(0.0, 0.1)))
                    last = si == n_slots - 1 and wi == len(slot.words) - 1 and pi == len(parts) - 1
                    if last:
                        factor *= 1.35  # phrase-final lengthening
                    dur = base * factor + min(0.05, 0.015 * len(onset))
                    sylls.append(
                        Syllable(
                            t,
                            t + dur,
                            _VOWEL_CLASS[vowel[0]],
                            _onset_class(onset),
                            level,
                            phrase0 + k,
                        )
                    )
                    t += dur
                words.append((word, sylls))
                t += float(rng.uniform(0.0, 0.03))  # tiny gap between words
            out.append((slot, words))
        spans.append((p_start, t))
        if k < len(phrases) - 1:
            t += phrase_pause(rng)
    return TimedSentence(out, spans, t)


def phrase_pause(rng: np.random.Generator) -> float:
    """A pause between two phrases of one sentence: 0.2-0.45 s."""
    return float(rng.uniform(0.2, 0.45))


def generate_utterance(
    duration: float,
    rate: float,
    rng: np.random.Generator,
    topic: tuple[str, ...] | None = None,
) -> Utterance:
    """Direction-giving monologue filling ``duration`` seconds at ``rate`` syllables/s.

    Sentences are drawn from :data:`TEMPLATES` until the next one no longer fits (the clip
    ends with silence then). Leading silence is 0.2-0.6 s, sentence pauses 0.45-0.9 s.
    """

    def timer(slots, t0, phrase0, r):
        return _time_sentence(slots, t0, rate, phrase0, r)

    return compose_utterance(duration, rng, timer, topic)[0]


def sentence_pause(rng: np.random.Generator) -> float:
    """A pause between two sentences: 0.45-0.9 s."""
    return float(rng.uniform(0.45, 0.9))


def compose_utterance(
    duration: float,
    rng: np.random.Generator,
    timer: SentenceTimer,
    topic: tuple[str, ...] | None = None,
    pause: Callable[[np.random.Generator], float] = sentence_pause,
) -> tuple[Utterance, list[TimedSentence]]:
    """Like :func:`generate_utterance`, with the syllable times given by ``timer`` and the
    pauses between sentences drawn by ``pause``.

    A timer that speaks the sentences (text-to-speech) decides the times of the words; the
    sentences, the pauses between phrases and the fitting rule stay the grammar's.

    Returns:
        ``(utterance, the timed sentences that were kept, in time order)``.
    """
    kept: list[TimedSentence] = []
    words: list[SpokenWord] = []
    items: list[SpokenItem] = []
    sylls: list[Syllable] = []
    phrases: list[tuple[float, float]] = []
    t = float(rng.uniform(0.2, 0.6))
    failures = 0
    while failures < 8:
        template = _pick(rng, TEMPLATES)
        slots = _expand_template(template, rng, topic)
        sentence = timer(slots, t, len(phrases), rng)
        timed, spans, end = sentence.slots, sentence.phrases, sentence.end
        if end > duration - 0.2:
            failures += 1
            continue
        kept.append(sentence)
        phrase_of = {id(s): k for k, p in enumerate(slots) for s in p}
        for slot, slot_words in timed:
            first = len(words)
            accent = None
            for wi, (text, ws) in enumerate(slot_words):
                words.append(SpokenWord(text, ws[0].start, ws[-1].end, len(items)))
                sylls.extend(ws)
                for s in ws:
                    if s.stress > UNSTRESSED and wi == slot.accent_word:
                        accent = 0.5 * (s.start + s.end)
            items.append(
                SpokenItem(
                    kind=slot.kind,
                    gloss=slot.gloss,
                    words=tuple(range(first, len(words))),
                    start=words[first].start,
                    end=words[-1].end,
                    accent=accent,
                    phrase=len(phrases) + phrase_of[id(slot)],
                    count=slot.count,
                    size=slot.size,
                )
            )
        phrases.extend(spans)
        t = end + pause(rng)
    utterance = Utterance(tuple(words), tuple(items), tuple(sylls), tuple(phrases), float(duration))
    return utterance, kept
