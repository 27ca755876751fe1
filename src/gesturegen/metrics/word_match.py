"""How well do word timings from a recogniser match reference ones? A pure in-order match.

:func:`match_words` pairs reference and hypothesis words in order (a longest common
subsequence where two words pair when their normalised texts are equal and their starts differ
by at most ``tolerance_s``); :func:`word_match_rate` is the share of reference words paired.
This is the acceptance figure of transcription: ">= 80% of the TextGrid's words found with a
start within 0.3 s".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gesturegen.records import WordTiming, normalize_word

DEFAULT_TOLERANCE_S = 0.3


def match_words(
    reference: Sequence[WordTiming],
    hypothesis: Sequence[WordTiming],
    tolerance_s: float = DEFAULT_TOLERANCE_S,
) -> list[tuple[int, int]]:
    """The largest in-order pairing of reference and hypothesis words.

    Two words may pair when :func:`~gesturegen.records.normalize_word` gives the same non-empty
    text for both and ``|start_ref - start_hyp| <= tolerance_s``. Pairs keep the order of both
    sequences (no crossing), and their number is as large as possible (dynamic programming,
    ``O(len(reference) * len(hypothesis))``).

    Args:
        reference: the reference words (e.g. a TextGrid's), in time order.
        hypothesis: the words to check (e.g. a transcript), in time order.
        tolerance_s: the largest start difference of a pair, in seconds.

    Returns:
        ``[(i_ref, i_hyp), ...]`` index pairs, increasing in both indices.
    """
    if tolerance_s < 0:
        raise ValueError(f"tolerance_s must be >= 0, got {tolerance_s}")
    ref = [normalize_word(w.word) for w in reference]
    hyp = [normalize_word(w.word) for w in hypothesis]
    n, m = len(ref), len(hyp)
    if n == 0 or m == 0:
        return []
    ref_start = np.array([w.start for w in reference], np.float64)
    hyp_start = np.array([w.start for w in hypothesis], np.float64)
    # best[i, j]: most pairs among reference[:i] and hypothesis[:j]
    best = np.zeros((n + 1, m + 1), np.int64)
    for i in range(1, n + 1):
        row, prev = best[i], best[i - 1]
        for j in range(1, m + 1):
            pair = (
                ref[i - 1]
                and ref[i - 1] == hyp[j - 1]
                and abs(ref_start[i - 1] - hyp_start[j - 1]) <= tolerance_s
            )
            row[j] = max(prev[j], row[j - 1], prev[j - 1] + 1 if pair else 0)
    pairs: list[tuple[int, int]] = []
    i, j = n, m
    while i > 0 and j > 0:
        if best[i, j] == best[i - 1, j]:
            i -= 1
        elif best[i, j] == best[i, j - 1]:
            j -= 1
        else:  # the pair (i - 1, j - 1) made this cell
            pairs.append((i - 1, j - 1))
            i -= 1
            j -= 1
    return pairs[::-1]


def word_match_rate(
    reference: Sequence[WordTiming],
    hypothesis: Sequence[WordTiming],
    tolerance_s: float = DEFAULT_TOLERANCE_S,
) -> float:
    """Share of the reference words that :func:`match_words` pairs (``0.0`` without any).

    Args:
        reference: the reference words, in time order.
        hypothesis: the words to check, in time order.
        tolerance_s: the largest start difference of a pair, in seconds.
    """
    n = sum(1 for w in reference if normalize_word(w.word))
    if n == 0:
        return 0.0
    return len(match_words(reference, hypothesis, tolerance_s)) / n
