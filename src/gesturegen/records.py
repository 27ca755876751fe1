"""The in-memory records every floor shares: word timings, label intervals, clips.

They are plain values on the ground floor of the package; the on-disk formats that read and write them live in :mod:`gesturegen.io`, the rules that interpret them in
:mod:`gesturegen.labels` and :mod:`gesturegen.data`.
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
