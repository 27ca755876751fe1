"""Forced alignment of a plain English transcript to audio (extra ``align``: pocketsphinx).

:func:`align_transcript` aligns the words of a transcript to 16 kHz speech with the US-English
acoustic model and CMU dictionary bundled in the ``pocketsphinx`` wheel (no download). Words
missing from the dictionary get a pronunciation from, in order: spelled-out numbers
("2023" -> "twenty twenty three"), letter names for acronyms ("TTS"), a split into dictionary
words ("DiffuseStyleGesture" -> diffuse style gesture), or simple letter-to-sound rules.

Without pocketsphinx, :func:`align_transcript` raises :class:`AlignerUnavailable` (a
:class:`~gesturegen.errors.UserError` that is also an ``ImportError``) with the one line
``forced alignment needs pocketsphinx: pip install gesturegen[align]``.
:func:`align_or_spread` is what callers use: it aligns when it can and otherwise spreads the
words over the voiced audio by letter count (:func:`gesturegen.io.word_timings.spread_text`),
logging which of the two it did.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from gesturegen.data.features.audio import resample_audio
from gesturegen.errors import UserError
from gesturegen.records import WordTiming, normalize_word

log = logging.getLogger(__name__)

SAMPLE_RATE = 16000
INSTALL_HINT = "forced alignment needs pocketsphinx: pip install gesturegen[align]"


class AlignerUnavailable(UserError, ImportError):
    """pocketsphinx is not installed (install the ``align`` extra)."""


class AlignmentError(UserError):
    """The decoder could not align the transcript to this audio."""


# ----------------------------------------------------------------------------- pronunciations

_LETTERS = {
    "a": "EY",
    "b": "B IY",
    "c": "S IY",
    "d": "D IY",
    "e": "IY",
    "f": "EH F",
    "g": "JH IY",
    "h": "EY CH",
    "i": "AY",
    "j": "JH EY",
    "k": "K EY",
    "l": "EH L",
    "m": "EH M",
    "n": "EH N",
    "o": "OW",
    "p": "P IY",
    "q": "K Y UW",
    "r": "AA R",
    "s": "EH S",
    "t": "T IY",
    "u": "Y UW",
    "v": "V IY",
    "w": "D AH B AH L Y UW",
    "x": "EH K S",
    "y": "W AY",
    "z": "Z IY",
}
_GRAPHEMES = [
    ("tch", "CH"),
    ("igh", "AY"),
    ("sch", "S K"),
    ("ch", "CH"),
    ("sh", "SH"),
    ("th", "TH"),
    ("ph", "F"),
    ("ng", "NG"),
    ("ck", "K"),
    ("qu", "K W"),
    ("wh", "W"),
    ("kn", "N"),
    ("ee", "IY"),
    ("ea", "IY"),
    ("oo", "UW"),
    ("ai", "EY"),
    ("ay", "EY"),
    ("ou", "AW"),
    ("ow", "OW"),
    ("oi", "OY"),
    ("oy", "OY"),
    ("au", "AO"),
    ("aw", "AO"),
    ("ie", "IY"),
    ("ei", "EY"),
    ("ey", "EY"),
    ("ue", "UW"),
    ("ew", "UW"),
    ("a", "AE"),
    ("b", "B"),
    ("d", "D"),
    ("e", "EH"),
    ("f", "F"),
    ("g", "G"),
    ("h", "HH"),
    ("i", "IH"),
    ("j", "JH"),
    ("k", "K"),
    ("l", "L"),
    ("m", "M"),
    ("n", "N"),
    ("o", "AA"),
    ("p", "P"),
    ("q", "K"),
    ("r", "R"),
    ("s", "S"),
    ("t", "T"),
    ("u", "AH"),
    ("v", "V"),
    ("w", "W"),
    ("x", "K S"),
    ("z", "Z"),
]
_ONES = (
    "zero one two three four five six seven eight nine ten eleven twelve thirteen "
    "fourteen fifteen sixteen seventeen eighteen nineteen"
).split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()


def number_words(n: int) -> list[str]:
    """English words for ``0 <= n < 10**6``; years 1100-2099 are read in pairs."""
    if n < 20:
        return [_ONES[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_ONES[n % 10]] if n % 10 else [])
    if 1100 <= n < 2100 and n % 100 and not 2000 <= n < 2010:
        return number_words(n // 100) + number_words(n % 100)
    if n < 1000:
        rest = number_words(n % 100) if n % 100 else []
        return [_ONES[n // 100], "hundred"] + rest
    rest = number_words(n % 1000) if n % 1000 else []
    return number_words(n // 1000) + ["thousand"] + rest


def letter_to_sound(word: str) -> str:
    """Crude English letter-to-sound rules: a phone string for any alphabetic ``word``."""
    w = re.sub(r"[^a-z]", "", word.lower())
    phones: list[str] = []
    k = 0
    while k < len(w):
        if w[k] == "e" and k == len(w) - 1 and k > 1:  # silent final e
            break
        multi = next(((g, p) for g, p in _GRAPHEMES if len(g) > 1 and w.startswith(g, k)), None)
        nxt = w[k + 1] if k + 1 < len(w) else ""
        if multi is None and w[k] in "cgy":  # soft c / g before e, i, y; y as a vowel at the end
            if w[k] == "c":
                phones.append("S" if nxt and nxt in "eiy" else "K")
            elif w[k] == "g":
                phones.append("JH" if nxt and nxt in "eiy" else "G")
            else:
                phones.append("IY" if not nxt and k > 0 else "Y")
            k += 1
            continue
        for g, p in _GRAPHEMES:
            if w.startswith(g, k):
                if not phones or phones[-1] != p or p in ("IY", "UW"):
                    phones.append(p)
                k += len(g)
                break
        else:
            k += 1
    return " ".join(phones) or "AH"


def _split_compound(word: str, lookup) -> list[str] | None:
    """Split ``word`` into the fewest dictionary words of at least 3 letters (or None)."""
    n = len(word)
    best: list[list[str] | None] = [None] * (n + 1)
    best[0] = []
    for end in range(3, n + 1):
        for start in range(0, end - 2):
            prev = best[start]
            if prev is None:
                continue
            piece = word[start:end]
            if lookup(piece) and (best[end] is None or len(prev) + 1 < len(best[end])):
                best[end] = prev + [piece]
    out = best[n]
    return out if out and len(out) > 1 else None


def pronunciation(token: str, raw: str, lookup) -> str:
    """A phone string for an out-of-dictionary ``token`` (``raw``: its original spelling)."""
    if token.isdigit():
        return " ".join(lookup(w) or letter_to_sound(w) for w in number_words(int(token) % 10**6))
    letters = re.sub(r"[^a-z]", "", token)
    if not letters:
        return "AH"
    if (raw.isupper() and len(letters) <= 5) or not re.search(r"[aeiouy]", letters):
        return " ".join(_LETTERS[c] for c in letters)
    parts = _split_compound(letters, lookup)
    if parts:
        return " ".join(lookup(p) for p in parts)
    return letter_to_sound(letters)


# ----------------------------------------------------------------------------- decoder


def _pocketsphinx():
    try:
        import pocketsphinx
    except ImportError:
        raise AlignerUnavailable(INSTALL_HINT) from None
    return pocketsphinx


@lru_cache(maxsize=1)
def _decoder():
    ps = _pocketsphinx()
    return ps.Decoder(lm=None, samprate=SAMPLE_RATE, loglevel="FATAL")


def pocketsphinx_available() -> bool:
    """True when the ``align`` extra (pocketsphinx) is importable."""
    try:
        _pocketsphinx()
    except AlignerUnavailable:
        return False
    return True


def _tokens(text: str) -> list[tuple[str, str]]:
    """``(dictionary key, raw token)`` for every word of ``text`` that survives normalising."""
    out = []
    for raw in text.split():
        key = normalize_word(raw)
        key = re.sub(r"[^a-z0-9']", "", key)
        if key:
            out.append((key, raw.strip('.,;:!?"()[]')))
    return out


def align_transcript(
    audio: np.ndarray,
    sample_rate: int,
    text: str,
    offset: float = 0.0,
) -> list[WordTiming]:
    """Align the words of ``text`` to ``audio`` (English).

    Args:
        audio: ``(S,)`` mono samples (any rate; resampled to 16 kHz).
        sample_rate: rate of ``audio`` in Hz.
        text: the transcript (plain words; punctuation is ignored).
        offset: seconds added to every time (when ``audio`` is a slice of a longer file).

    Returns:
        One :class:`WordTiming` per transcript word (normalised words, seconds).

    Raises:
        AlignerUnavailable: pocketsphinx is not installed.
        AlignmentError: the decoder found no alignment.
    """
    tokens = _tokens(text)
    decoder = _decoder()
    if not tokens:
        return []
    audio16 = resample_audio(np.asarray(audio, np.float32), int(sample_rate), SAMPLE_RATE)
    peak = float(np.max(np.abs(audio16))) if audio16.size else 0.0
    if peak <= 0:
        raise AlignmentError("cannot align silent audio")
    pcm = (np.clip(audio16 / peak * 0.9, -1, 1) * 32767).astype(np.int16).tobytes()

    def lookup(w: str) -> str | None:
        return decoder.lookup_word(w)

    for key, raw in tokens:
        if lookup(key) is None:
            decoder.add_word(key, pronunciation(key, raw, lookup), True)
    decoder.set_align_text(" ".join(k for k, _ in tokens))
    decoder.start_utt()
    decoder.process_raw(pcm, full_utt=True)
    decoder.end_utt()
    frate = float(decoder.config["frate"])
    segs = [(re.sub(r"\(\d+\)$", "", s.word), s.start_frame, s.end_frame) for s in decoder.seg()]
    segs = [s for s in segs if not s[0].startswith(("<", "["))]
    if [s[0] for s in segs] != [k for k, _ in tokens]:
        raise AlignmentError(f"no alignment found ({len(segs)} of {len(tokens)} words placed)")
    return [
        WordTiming(offset + a / frate, offset + (b + 1) / frate, normalize_word(raw) or key)
        for (key, a, b), (_, raw) in zip(segs, tokens)
    ]


def align_sentences(
    audio: np.ndarray,
    sample_rate: int,
    sentences: Sequence[tuple[float, float, str]],
    margin_s: float = 0.3,
) -> tuple[list[WordTiming], int]:
    """Align each ``(start, end, sentence)`` inside its own time span (plus ``margin_s``).

    A sentence that cannot be aligned is spread over its span by letter count.

    Returns:
        ``(words, number of sentences that fell back to the letter-count spread)``.

    Raises:
        AlignerUnavailable: pocketsphinx is not installed.
    """
    from gesturegen.io.word_timings import spread_text

    words: list[WordTiming] = []
    fallbacks = 0
    for start, end, text in sentences:
        a = max(0, int((start - margin_s) * sample_rate))
        b = min(len(audio), int(np.ceil((end + margin_s) * sample_rate)))
        try:
            words += align_transcript(audio[a:b], sample_rate, text, offset=a / sample_rate)
        except AlignmentError:
            fallbacks += 1
            words += spread_text(text, end, voiced=[(start, end)])
    return sorted(words, key=lambda w: (w.start, w.end)), fallbacks


def align_or_spread(audio: np.ndarray, sample_rate: int, text: str) -> tuple[list[WordTiming], str]:
    """Word timings for a plain transcript: forced alignment, else a letter-count spread.

    Returns:
        ``(words, method)`` with method ``"pocketsphinx"`` or ``"spread"``; the fallback is
        logged with its reason (pocketsphinx missing, or no alignment found).
    """
    from gesturegen.io.word_timings import spread_text, voiced_intervals

    try:
        return align_transcript(audio, sample_rate, text), "pocketsphinx"
    except (AlignerUnavailable, AlignmentError) as exc:
        log.warning("%s; spreading the words over the voiced audio by letter count instead", exc)
    duration = len(audio) / float(sample_rate)
    return spread_text(text, duration, voiced_intervals(audio, sample_rate)), "spread"
