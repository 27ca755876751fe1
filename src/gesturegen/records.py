"""The in-memory records every floor shares: word timings, label intervals, clips, timelines.

They are plain values on the ground floor of the package (this module imports nothing from
``gesturegen``); the on-disk formats that read and write them live in :mod:`gesturegen.io`,
the rules that interpret them in :mod:`gesturegen.labels` (the one label rasteriser,
:func:`gesturegen.labels.rasterise`) and :mod:`gesturegen.data`.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass, field

import numpy as np

_APOSTROPHES = str.maketrans({"\u2019": "'", "\u2018": "'", "\u02bc": "'", "`": "'"})


@dataclass(frozen=True)
class WordTiming:
    start: float  # seconds from clip start
    end: float
    word: str


@dataclass
class Clip:
    """One clip in memory (positions at their own fps, audio at its own rate)."""

    clip_id: str
    positions: np.ndarray  # (T, 53, 3) float32, y up
    fps: float
    audio: np.ndarray  # (S,) float32 mono
    sample_rate: int
    words: list[WordTiming]
    labels: list[LabelInterval] | None  # None: not annotated
    speaker: str = "unknown"
    corpus: str = "corpus"
    language: str = "en"
    confidence: np.ndarray | None = None  # (T, 53) in [0, 1]
    extra_meta: dict = field(default_factory=dict)
    # the label groups an annotated clip annotates; None: all of them. A group left out is not
    # given (-1 in every frame), e.g. a SaGA recording without that tier (review L4)
    annotated_groups: tuple[str, ...] | None = None

    @property
    def annotated(self) -> bool:
        return self.labels is not None

    @property
    def duration(self) -> float:
        return len(self.audio) / self.sample_rate


@dataclass(frozen=True)
class LabelInterval:
    """One labelled time span: ``value`` is a class name, gloss or variant (or a float)."""

    group: str
    start: float  # seconds from clip start
    end: float
    value: str


@dataclass(frozen=True)
class TimelineSpan:
    """One labelled time span ``[start, end)`` of one group; ``value`` is already encoded.

    ``value`` is a class id (``0`` = annotated, nothing) or, for ``entity_occurrence``, a
    float in ``[0, 1]``.
    """

    group: str  # schema group name
    value: float
    start: float  # seconds from clip start
    end: float
    where: str  # for error messages, e.g. "intervals[2].labels.phase_right"


@dataclass(frozen=True)
class WordEntry:
    """Labels bound to the ``occurrence``-th (1-based) occurrence of ``word`` in the transcript.

    The entry covers ``[word start - pad_before, word end + pad_after)``; ``word`` may hold
    several tokens (``"town hall"``), matched against consecutive transcript words.
    """

    word: str
    occurrence: int
    labels: tuple[tuple[str, float], ...]  # (group name, encoded value)
    pad_before: float  # seconds
    pad_after: float
    where: str  # e.g. "words[0]"


@dataclass(frozen=True)
class Timeline:
    """A validated label timeline: the steering input of ``generate --labels``.

    A plain record; :func:`gesturegen.labels.rasterise` turns it into the per-frame label
    table and :mod:`gesturegen.io.timeline` parses files into it.

    Attributes:
        source: where it came from (a file name), for error messages.
        intervals: labelled spans, in the order listed (later ones win).
        words: word-bound entries, applied after the intervals.
        defaults: ``(group, value)`` holding over the whole clip before anything else.
        groups: the annotated groups (every group the timeline mentions), in schema order;
            all other groups are unannotated (``-1``).
    """

    source: str
    intervals: tuple[TimelineSpan, ...] = ()
    words: tuple[WordEntry, ...] = ()
    defaults: tuple[tuple[str, float], ...] = ()
    groups: tuple[str, ...] = ()


def normalize_word(word: str) -> str:
    """The project's one word normalisation.

    Lowercase, strip accents (NFKD, combining marks dropped), keep letters, digits and
    apostrophes (typographic apostrophes become ``'``); apostrophes at either end are dropped
    (quotes). ``"Kirche,"`` -> ``"kirche"``, ``"Don’t"`` -> ``"don't"``, ``"Café"`` -> ``"cafe"``.

    Args:
        word: a raw transcript token.

    Returns:
        The normalised word; ``""`` when nothing is left (punctuation only).
    """
    text = unicodedata.normalize("NFKD", str(word).translate(_APOSTROPHES)).lower()
    kept = "".join(c for c in text if c == "'" or c.isalpha() or c.isdigit())
    return kept.strip("'")
