"""Words: the one text normalisation, a JSON-serialisable vocabulary, words -> frame token ids.

Token ids: ``0`` is padding / silence (no word at this frame), ``1`` an unknown word, ``2..``
the vocabulary built from the training split (most frequent first).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gesturegen.records import WordTiming, normalize_word

PAD = 0
UNKNOWN = 1
PAD_TOKEN = "<pad>"
UNKNOWN_TOKEN = "<unk>"


@dataclass(frozen=True)
class Vocabulary:
    """Word <-> id table; ``words[0]`` is padding/silence, ``words[1]`` the unknown word."""

    words: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.words[:2] != (PAD_TOKEN, UNKNOWN_TOKEN):
            raise ValueError(f"vocabulary must start with {PAD_TOKEN!r}, {UNKNOWN_TOKEN!r}")
        object.__setattr__(self, "_index", {w: i for i, w in enumerate(self.words)})

    @classmethod
    def build(cls, counts: Mapping[str, int], max_size: int) -> Vocabulary:
        """The ``max_size`` most frequent words (ties alphabetical), special tokens included.

        Args:
            counts: normalised word -> occurrences (training split only).
            max_size: size cap including the two special ids (at least 2).
        """
        if max_size < 2:
            raise ValueError("max_size must be at least 2 (pad and unknown)")
        ranked = sorted(
            ((w, c) for w, c in counts.items() if w and w not in (PAD_TOKEN, UNKNOWN_TOKEN)),
            key=lambda wc: (-wc[1], wc[0]),
        )
        return cls((PAD_TOKEN, UNKNOWN_TOKEN, *(w for w, _ in ranked[: max_size - 2])))

    @classmethod
    def from_words(cls, words: Iterable[str], max_size: int) -> Vocabulary:
        """Build from raw words (normalised here)."""
        return cls.build(Counter(normalize_word(w) for w in words), max_size)

    def __len__(self) -> int:
        return len(self.words)

    def encode(self, word: str) -> int:
        """Id of ``word`` after :func:`normalize_word`: ``0`` if nothing is left, ``1`` unknown."""
        key = normalize_word(word)
        if not key:
            return PAD
        return self._index.get(key, UNKNOWN)  # type: ignore[attr-defined]

    def decode(self, token: int) -> str:
        return self.words[int(token)]

    def to_json(self) -> dict:
        return {"words": list(self.words)}

    @classmethod
    def from_json(cls, data: Mapping) -> Vocabulary:
        """Inverse of :meth:`to_json` (extra keys such as ``speakers`` are ignored)."""
        return cls(tuple(str(w) for w in data["words"]))


def count_words(words: Iterable[WordTiming], counts: Counter | None = None) -> Counter:
    """Add the normalised words of ``words`` to ``counts`` (a new Counter when None)."""
    counts = Counter() if counts is None else counts
    for w in words:
        key = normalize_word(w.word)
        if key:
            counts[key] += 1
    return counts


def words_to_frame_index(words: Sequence[WordTiming], n_frames: int, fps: float) -> np.ndarray:
    """Per frame the index into ``words`` of the word sounding there, else ``-1``: ``(T,)`` int64.

    The one word -> frame rule (token ids, pretrained word vectors). Frame ``k`` sits at time
    ``k / fps`` and belongs to the word whose ``[start, end)`` holds it; where words overlap the
    later one in ``words`` wins. A word that holds no frame time (shorter than a frame, between
    two frames) still owns one frame, as a label span does (:func:`gesturegen.labels.rasterise`):
    the frame nearest to its midpoint, or the other frame beside the midpoint when the nearest
    one is the only frame of another word. A word that misses the clip owns nothing.

    Args:
        words: word timings in seconds from the clip start.
        n_frames: T.
        fps: frame rate of the output.
    """
    out = np.full(max(n_frames, 0), -1, np.int64)
    if n_frames <= 0 or not len(words):
        return out
    times = np.arange(n_frames) / float(fps)
    short = []
    for i, w in enumerate(words):
        lo = int(np.searchsorted(times, w.start, side="left"))
        hi = int(np.searchsorted(times, w.end, side="left"))
        if hi > lo:
            out[lo:hi] = i
        elif w.end >= w.start and w.start <= times[-1] and w.end >= 0:
            short.append(i)
    if short:
        owned = np.bincount(out[out >= 0], minlength=len(words))
        for i in short:
            mid = 0.5 * (words[i].start + words[i].end)
            right = int(np.clip(np.searchsorted(times, mid, side="left"), 0, n_frames - 1))
            left = max(right - 1, 0)
            by_distance = sorted({left, right}, key=lambda k: (abs(times[k] - mid), k))
            for k in by_distance:
                holder = out[k]
                if holder < 0 or owned[holder] > 1:
                    if holder >= 0:
                        owned[holder] -= 1
                    out[k] = i
                    owned[i] += 1
                    break
    return out


def words_to_frames(
    words: Sequence[WordTiming], n_frames: int, fps: float, vocab: Vocabulary
) -> np.ndarray:
    """Per-frame token ids ``(T,)`` int64 (``0`` where no word sounds).

    Frames follow :func:`words_to_frame_index`: frame ``k`` at ``k / fps`` gets the id of the
    word whose ``[start, end)`` holds it (a later word wins where words overlap), and a word
    shorter than a frame still owns the frame nearest to its midpoint.

    Args:
        words: word timings in seconds from the clip start.
        n_frames: T.
        fps: frame rate of the output.
        vocab: the vocabulary that encodes each word.
    """
    index = words_to_frame_index(words, n_frames, fps)
    ids = np.array([PAD] + [vocab.encode(w.word) for w in words], np.int64)
    return ids[index + 1]
