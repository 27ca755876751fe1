"""A label timeline planned from any speech: the gestures ``generate`` asks for when the user
gives audio (and words) but no timeline.

A model trained in the demo has learnt gesture from label tables that the synthetic corpus's
planner (:mod:`gesturegen.corpora.synthetic.planner`) wrote from words: a representational
gesture on an entity or position mention, action, hedging and discourse gestures on motion
verbs, hedges and connectors, beats on other accented words, a self-adaptor in a long pause,
each stroke on the accented syllable, the hands resting between units. That planner needs
only the words, their times and where each is accented, so it plans real speech too:

1. every word is classified by the lexicon of the label schema (``church``, ``windows``,
   ``town hall`` -> entity; ``left``, ``next to`` -> position; the glosses the grammar speaks),
   small closed word lists (motion verbs, hedges, connectors, number words, size adjectives)
   and a function-word list; every other word of three letters or more is a content word;
2. its accent is the loudest 10 ms of the word (short-time RMS energy of the audio), 35% into
   the word where no audio is given or the word is silent;
3. prosodic phrases are the runs of words between pauses of at least
   :data:`PHRASE_PAUSE_S` (an entity and a position in one phrase may make an
   iconic-deictic gesture, as in the corpus);
4. :func:`~gesturegen.corpora.synthetic.planner.plan_labels` plans the gesture units with
   :data:`PLAN_STYLE` (a speaker who gestures on every mention, beats on most accents and uses
   both hands alike) and a generator seeded by ``seed``; the speaking rate is the words'
   syllable rate.

The result is an annotated clip's label intervals: every hand group is "none" where no gesture
is planned, so the hands rest in the pauses. :func:`plan_timeline_json` gives the same plan as
a timeline object (architecture section 5) that a user can save, edit and pass back with
``--labels``; it rasterises to the same table. Why this exists, and what it changes on a real
voice, is measured in ``docs/decisions.md`` ("A timeline planned from the speech").
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from gesturegen.corpora.synthetic import grammar as g
from gesturegen.corpora.synthetic.planner import plan_labels
from gesturegen.corpora.synthetic.style import SpeakerStyle
from gesturegen.io.timeline_export import label_intervals_to_json
from gesturegen.labels import LabelSchema, load_schema
from gesturegen.records import LabelInterval, WordTiming

PLANS = ("speech", "none")
"""``generate --plan``: plan the gestures from the words, or leave every label group to the model."""
PHRASE_PAUSE_S = 0.3  # a silence between two words at least this long ends a prosodic phrase
ACCENT_FALLBACK = 0.35  # where in a word its accent sits without usable audio (share of it)
RMS_HOP_S = 0.01  # hop and window of the energy that places the accents
PLAN_STYLE = SpeakerStyle(
    "plan",
    gesture_rate=1.0,
    beat_rate=0.8,
    right_handed=0.5,
    two_handed=1.5,
    hold_prob=0.5,
    adaptor_rate=0.3,
)
"""The planning speaker: every mention gets a gesture, 80% of the other accents a beat, either
hand alike (a user who wants one hand writes it in a timeline)."""

MOTION_VERBS = frozenset(
    "go goes going went walk walks walking walked turn turns turning turned come comes coming "
    "came cross crosses crossed follow follows followed pass passes passed drive drives drove "
    "run runs ran move moves moved climb climbs climbed enter enters entered leave leaves "
    "take takes took bring brings brought put puts push pushes pull pulls throw throws".split()
)
HEDGE_WORDS = frozenset("maybe perhaps probably roughly somehow kind sort guess".split())
CONNECTOR_WORDS = frozenset("so then now okay ok anyway also but because".split())
NUMBER_WORDS = {"two": 2, "three": 3, "four": 4, "five": 5}
FUNCTION_WORDS = frozenset(
    "a an the of to in on at and or is are was were be been being am i you he she it we they "
    "me him her us them my your his its our their this that these those there here with for "
    "from by as not no do does did have has had will would can could should shall may might "
    "must just like um uh er ah oh yeah yes well than what which who whom whose if when while "
    "very really into onto about up out off over all any some such own same too more most "
    "much many each both few other it's i'm don't that's there's you're we're they're".split()
)
_PLURAL = (("ies", "y"), ("es", ""), ("s", ""))


def _token(word: str) -> str:
    return re.sub(r"[^a-z']", "", word.lower())


def _gloss(tokens: Sequence[str], glosses: Sequence[str]) -> tuple[str, int] | None:
    """The longest lexicon gloss that the tokens start with (singular or plural), and how
    many tokens it takes."""
    for gloss in sorted(glosses, key=lambda s: -len(s.split())):
        parts = gloss.split()
        if len(tokens) < len(parts) or list(tokens[: len(parts) - 1]) != parts[:-1]:
            continue
        last = tokens[len(parts) - 1]
        forms = {last} | {last[: -len(a)] + b for a, b in _PLURAL if last.endswith(a)}
        if parts[-1] in forms:
            return gloss, len(parts)
    return None


def _accent_times(
    words: Sequence[WordTiming], audio: np.ndarray | None, sample_rate: int
) -> list[float]:
    """The loudest ``RMS_HOP_S`` frame of each word (its centre, seconds)."""
    out = [w.start + ACCENT_FALLBACK * (w.end - w.start) for w in words]
    if audio is None or len(audio) == 0:
        return out
    x = np.asarray(audio, dtype=np.float64).reshape(-1)
    hop = max(1, int(round(RMS_HOP_S * sample_rate)))
    n = len(x) // hop
    if n == 0:
        return out
    rms = np.sqrt((x[: n * hop].reshape(n, hop) ** 2).mean(axis=1))
    for k, w in enumerate(words):
        a, b = int(w.start / RMS_HOP_S), int(np.ceil(w.end / RMS_HOP_S))
        a, b = max(a, 0), min(b, n)
        if b > a and rms[a:b].max() > 0.0:
            out[k] = (a + int(np.argmax(rms[a:b])) + 0.5) * RMS_HOP_S
    return out


def speech_utterance(
    words: Sequence[WordTiming],
    duration: float,
    audio: np.ndarray | None = None,
    sample_rate: int = 16000,
) -> g.Utterance:
    """The words as the planner's :class:`~gesturegen.corpora.synthetic.grammar.Utterance`:
    items with kinds, accents and phrase indices (rules 1-3 of the module docstring).

    Args:
        words: word timings in seconds, in time order.
        duration: length of the speech in seconds.
        audio: ``(S,)`` mono waveform at ``sample_rate`` that places the accents, or None.
        sample_rate: rate of ``audio`` in Hz.
    """
    words = sorted(words, key=lambda w: w.start)
    lex = g.lexicon()
    tokens = [_token(w.word) for w in words]
    accents = _accent_times(words, audio, sample_rate)
    phrase, phrases = 0, []
    spoken: list[g.SpokenWord] = []
    items: list[g.SpokenItem] = []
    span_start = words[0].start if words else 0.0
    k = 0
    while k < len(words):
        if k and words[k].start - words[k - 1].end >= PHRASE_PAUSE_S:
            phrases.append((span_start, words[k - 1].end))
            phrase, span_start = phrase + 1, words[k].start
        tok, count, size = tokens[k], 0, ""
        found = _gloss(tokens[k:], lex["entity"]) or _gloss(tokens[k:], lex["position"])
        n = 1
        if found is not None:
            gloss, n = found
            kind = g.ENTITY if gloss in lex["entity"] else g.POSITION
            if kind == g.ENTITY:
                before = tokens[max(0, k - 2) : k]
                count = next((NUMBER_WORDS[t] for t in before if t in NUMBER_WORDS), 0)
                if any(t in g.LARGE_ADJECTIVES for t in before):
                    size = "large"
                elif any(t in g.SMALL_ADJECTIVES for t in before):
                    size = "small"
        elif tok in MOTION_VERBS:
            kind, gloss = g.VERB, tok
        elif tok in HEDGE_WORDS:
            kind, gloss = g.HEDGE, tok
        elif tok in CONNECTOR_WORDS:
            kind, gloss = g.CONNECTOR, tok
        elif tok in NUMBER_WORDS:
            kind, gloss, count = g.NUMBER, tok, NUMBER_WORDS[tok]
        elif tok in FUNCTION_WORDS or len(tok) < 3:
            kind, gloss = g.FUNCTION, tok
        else:
            kind, gloss = g.CONTENT, tok
        span = words[k : k + n]
        for w in span:
            spoken.append(g.SpokenWord(w.word, w.start, w.end, len(items)))
        accent = None if kind == g.FUNCTION else max(accents[k : k + n])
        items.append(
            g.SpokenItem(
                kind,
                gloss,
                tuple(range(k, k + n)),
                span[0].start,
                span[-1].end,
                accent,
                phrase,
                count=count,
                size=size,
            )
        )
        k += n
    if words:
        phrases.append((span_start, words[-1].end))
    return g.Utterance(tuple(spoken), tuple(items), (), tuple(phrases), float(duration))


def _speaking_rate(words: Sequence[WordTiming]) -> float:
    """Syllables per second of speaking time, clipped to the corpus speakers' 4.2-6.0."""
    spoken = sum(max(w.end - w.start, 0.0) for w in words)
    if spoken <= 0.0:
        return PLAN_STYLE.speaking_rate
    syllables = sum(g.count_syllables(_token(w.word) or "a") for w in words)
    return float(np.clip(syllables / spoken, 4.2, 6.0))


def plan_timeline(
    words: Sequence[WordTiming],
    duration: float,
    audio: np.ndarray | None = None,
    sample_rate: int = 16000,
    seed: int = 0,
    style: SpeakerStyle | None = None,
) -> list[LabelInterval]:
    """Plan the gestures of a speech: label intervals of an annotated clip (every group
    annotated, "none" where nothing is planned), for :class:`~gesturegen.pipeline.
    GenerationRequest`'s ``timeline``.

    Args:
        words: word timings in seconds; none gives an empty plan (hands at rest).
        duration: length of the speech in seconds; nothing is planned past it.
        audio: ``(S,)`` mono waveform at ``sample_rate`` (places the accents), or None.
        sample_rate: rate of ``audio`` in Hz.
        seed: seed of the planner's choices (same words, audio and seed: the same plan).
        style: the planning speaker (default :data:`PLAN_STYLE`, its speaking rate measured
            from the words).

    Returns:
        Label intervals sorted by start, then group (values by class name).
    """
    if not words or duration <= 0.0:
        return []
    style = style or replace(PLAN_STYLE, speaking_rate=_speaking_rate(words))
    utterance = speech_utterance(words, duration, audio, sample_rate)
    return plan_labels(utterance, style, np.random.default_rng(seed))


def plan_timeline_json(
    intervals: Sequence[LabelInterval], schema: LabelSchema | None = None
) -> dict:
    """A plan as the timeline object of architecture section 5 (what ``--plan-out`` writes
    and ``--labels`` reads back): one interval per planned span, every other group "none"."""
    return label_intervals_to_json(intervals, schema or load_schema())


def planned_timeline_json(
    words: Sequence[WordTiming],
    duration: float,
    audio: np.ndarray | None = None,
    sample_rate: int = 16000,
    seed: int = 0,
) -> dict | None:
    """:func:`plan_timeline` as a timeline object (:func:`plan_timeline_json`), or None when
    nothing could be planned (no words): the planner ``generate`` and ``serve`` call."""
    intervals = plan_timeline(words, duration, audio, sample_rate, seed)
    return plan_timeline_json(intervals) if intervals else None


def plan_strokes(plan: dict) -> tuple[int, int]:
    """``(right, left)``: the stroke intervals of each hand in a plan's timeline object."""
    spans = [(group, value) for iv in plan["intervals"] for group, value in iv["labels"].items()]
    right = sum(1 for span in spans if span == ("phase_right", "stroke"))
    left = sum(1 for span in spans if span == ("phase_left", "stroke"))
    return right, left


def plan_summary(plan: dict) -> str:
    """One line on a plan's timeline object: its strokes per hand."""
    right, left = plan_strokes(plan)
    return f"{right} right-hand and {left} left-hand strokes"
