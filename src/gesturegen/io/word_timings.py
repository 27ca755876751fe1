"""Word timings in: Praat TextGrid, Gentle JSON, ``start end word`` TSV, WebVTT, plain text.

Every reader returns ``list[WordTiming]`` (seconds from the start of the audio, sorted by start)
and sends each word through one normalisation function (:func:`normalize`; it uses
``gesturegen.data.features.text.normalize_word`` when that module exists, otherwise it only trims
whitespace). Words that normalise to the empty string (silence marks, pure punctuation) are
dropped. Bad files raise :class:`~gesturegen.errors.UserError` naming the file and line, in one
line: malformed or truncated files, undecodable bytes, and times that are not finite, negative,
beyond :data:`MAX_TIME_S` or that end before they start. Text is UTF-8 (a BOM is allowed), UTF-16
with a BOM, or else Latin-1.

:func:`spread_text` distributes a plain transcript over the voiced parts of the audio in
proportion to letter counts (the fallback of ``generate --text`` when no aligner is installed);
:func:`voiced_intervals` is the simple energy-based voice activity detector it uses.

Word timings out (``gesturegen transcribe``): :func:`write_word_timings` writes TSV, a Praat
TextGrid (tier ``words``) or Gentle-style JSON by suffix, atomically; each reads back through
:func:`read_word_timings` with the same words and times to the millisecond.
"""

from __future__ import annotations

import html
import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError
from gesturegen.records import WordTiming, normalize_word

log = logging.getLogger(__name__)

__all__ = [
    "normalize",
    "read_textgrid",
    "read_gentle_json",
    "read_tsv",
    "read_webvtt",
    "read_word_timings",
    "spread_text",
    "voiced_intervals",
    "write_gentle_json",
    "write_textgrid",
    "write_tsv",
    "write_word_timings",
]


MAX_TIME_S = 1e6
"""Word times past this (11.6 days) are corrupt numbers, not times in a recording."""


def check_times(where: str, start: float, end: float) -> None:
    """Raise :class:`UserError` (``where``: file and line) unless ``0 <= start <= end`` are
    finite seconds below :data:`MAX_TIME_S`."""
    for name, t in (("start", start), ("end", end)):
        if not (0.0 <= t <= MAX_TIME_S):  # False for NaN
            raise UserError(f"{where}: {name} time {t!r} is not a time in seconds (0 to 1e6)")
    if end < start:
        raise UserError(f"{where}: word ends before it starts ({start:g} > {end:g})")


def normalize(word: str) -> str:
    """The project's word normalisation (:func:`gesturegen.records.normalize_word`)."""
    return normalize_word(str(word)).strip()


def _finish(words: list[WordTiming]) -> list[WordTiming]:
    out = []
    for w in words:
        text = normalize(w.word)
        if text:
            out.append(WordTiming(float(w.start), float(w.end), text))
    out.sort(key=lambda w: (w.start, w.end))
    return out


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: file not found") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return raw.decode("utf-16")
        except UnicodeDecodeError:
            raise UserError(
                f"{path}: not valid UTF-16 text (its byte-order mark says UTF-16)"
            ) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


# ----------------------------------------------------------------------------- Praat TextGrid

_TG_TOKEN = re.compile(
    r'"(?P<str>(?:[^"]|"")*)"'  # quoted string ("" escapes a quote)
    r"|(?P<flag><\w+>)"  # <exists> / <absent>
    r"|(?P<skip>\[[^\]\n]*\]|[A-Za-z_][\w?]*)"  # long-format keys and [indices]
    r"|(?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
    r"|(?P<other>\S)"
)


def _tg_tokens(text: str) -> list[tuple[str, object, int]]:
    """Values of a TextGrid (long or short format) as ``(kind, value, line)`` tuples."""
    tokens: list[tuple[str, object, int]] = []
    line = 1
    pos = 0
    for m in _TG_TOKEN.finditer(text):
        line += text.count("\n", pos, m.start())
        pos = m.start()
        kind = m.lastgroup
        if kind == "str":
            tokens.append(("str", m.group("str").replace('""', '"'), line))
        elif kind == "num":
            tokens.append(("num", float(m.group("num")), line))
        elif kind == "flag":
            tokens.append(("flag", m.group("flag"), line))
    return tokens


def read_textgrid(path: str | Path, tier: str = "words") -> list[WordTiming]:
    """Read the intervals of one tier of a Praat TextGrid (long or short text format).

    Args:
        path: the ``.TextGrid`` file (UTF-8 or UTF-16).
        tier: name of the interval tier holding words (case-insensitive).

    Returns:
        One :class:`WordTiming` per non-empty interval, in seconds.
    """
    path = Path(path)
    tokens = _tg_tokens(_read_text(path))
    i = 0

    def take(kind: str, what: str):
        nonlocal i
        if i >= len(tokens):
            last = tokens[-1][2] if tokens else 1
            raise UserError(f"{path}:{last}: TextGrid ends early (expected {what})")
        k, v, ln = tokens[i]
        if k != kind:
            raise UserError(f"{path}:{ln}: malformed TextGrid (expected {what}, got {v!r})")
        i += 1
        return v, ln

    def count(what: str) -> int:
        value, ln = take("num", what)
        if not (0 <= value <= len(tokens)) or value != int(value):  # False for NaN
            raise UserError(f"{path}:{ln}: malformed TextGrid ({what} is {value!r})")
        return int(value)

    header, _ = take("str", "'ooTextFile'")
    kind_name, ln = take("str", "'TextGrid'")
    if not str(header).startswith("ooTextFile") or kind_name != "TextGrid":
        raise UserError(f"{path}:{ln}: not a Praat TextGrid text file")
    take("num", "xmin")
    take("num", "xmax")
    if i < len(tokens) and tokens[i][0] == "flag":
        if tokens[i][1] != "<exists>":
            return []
        i += 1
    n_tiers = count("number of tiers")
    names = []
    for _ in range(n_tiers):
        tier_class, _ = take("str", "tier class")
        name, tier_line = take("str", "tier name")
        names.append(str(name))
        take("num", "tier xmin")
        take("num", "tier xmax")
        n = count("number of intervals")
        wanted = str(name).strip().casefold() == tier.strip().casefold()
        words = []
        for _ in range(n):
            if tier_class == "IntervalTier":
                start, ln = take("num", "interval xmin")
                end, _ = take("num", "interval xmax")
            else:  # TextTier: points
                start, ln = take("num", "point time")
                end = start
            label, _ = take("str", "interval text")
            if wanted:
                check_times(f"{path}:{ln}", float(start), float(end))
                words.append(WordTiming(float(start), float(end), str(label)))
        if wanted:
            if tier_class != "IntervalTier":
                raise UserError(f"{path}:{tier_line}: tier {name!r} is not an IntervalTier")
            return _finish(words)
    raise UserError(f"{path}: no tier named {tier!r} (tiers: {', '.join(names) or 'none'})")


# ----------------------------------------------------------------------------- Gentle JSON


def read_gentle_json(path: str | Path) -> list[WordTiming]:
    """Read a Gentle forced-alignment JSON; words Gentle could not align are skipped."""
    path = Path(path)
    text = _read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("words"), list):
        raise UserError(f"{path}: not a Gentle alignment (no 'words' list)")
    out = []
    skipped = 0
    for k, w in enumerate(data["words"]):
        if not isinstance(w, dict):
            raise UserError(f"{path}: words[{k}] is not an object")
        if w.get("case", "success") != "success" or "start" not in w or "end" not in w:
            skipped += 1
            continue
        try:
            start, end = float(w["start"]), float(w["end"])
        except (TypeError, ValueError, OverflowError):
            raise UserError(f"{path}: words[{k}]: start/end are not numbers") from None
        check_times(f"{path}: words[{k}]", start, end)
        out.append(WordTiming(start, end, str(w.get("word", w.get("alignedWord", "")))))
    if skipped:
        log.info("%s: %d word(s) not aligned by Gentle were skipped", path, skipped)
    return _finish(out)


# ----------------------------------------------------------------------------- TSV


def _is_number(s: str) -> bool:
    try:
        float(s)
    except (ValueError, OverflowError):
        return False
    return True


def read_tsv(path: str | Path) -> list[WordTiming]:
    """Read ``start end word`` lines (tabs or spaces; seconds). A header line is allowed.

    Blank lines and lines starting with ``#`` are ignored; the word is the rest of the line.
    """
    path = Path(path)
    out = []
    for n, line in enumerate(_read_text(path).splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split("\t") if line.count("\t") >= 2 else line.split(None, 2)
        parts = [p.strip() for p in parts]
        if len(parts) < 3 or not (_is_number(parts[0]) and _is_number(parts[1])):
            if not out and n == 1 and len(parts) >= 2 and not _is_number(parts[0]):
                continue  # header line such as "start end word"
            raise UserError(f"{path}:{n}: expected 'start end word' (seconds), got {line!r}")
        start, end = float(parts[0]), float(parts[1])
        check_times(f"{path}:{n}", start, end)
        out.append(WordTiming(start, end, " ".join(parts[2:])))
    return _finish(out)


# ----------------------------------------------------------------------------- WebVTT

_VTT_TIME = r"(?:(\d+):)?(\d{1,2}):(\d{2})[.,](\d{1,3})"
_VTT_CUE = re.compile(rf"^\s*{_VTT_TIME}\s*-->\s*{_VTT_TIME}")
_VTT_INLINE = re.compile(r"<((?:\d+:)?\d{1,2}:\d{2}[.,]\d{1,3})>")
_TAG = re.compile(r"<[^>]*>")


def _vtt_seconds(h: str | None, m: str, s: str, frac: str) -> float:
    return int(h or 0) * 3600 + int(m) * 60 + int(s) + int(frac.ljust(3, "0")) / 1000


def _parse_inline_time(stamp: str) -> float:
    m = re.fullmatch(_VTT_TIME, stamp)
    assert m is not None
    return _vtt_seconds(*m.groups())


def _spread(tokens: Sequence[str], start: float, end: float) -> list[WordTiming]:
    """Spread ``tokens`` over ``[start, end]`` in proportion to their letter counts."""
    weights = np.array([max(len(t), 1) for t in tokens], np.float64)
    if len(weights) == 0:
        return []
    edges = start + (end - start) * np.concatenate([[0.0], np.cumsum(weights)]) / weights.sum()
    return [WordTiming(float(edges[k]), float(edges[k + 1]), t) for k, t in enumerate(tokens)]


def read_webvtt(path: str | Path) -> list[WordTiming]:
    """Read a WebVTT caption file.

    With inline word timestamps (``word<00:00:01.500><c> next</c>``, as in YouTube automatic
    captions) each word starts at its stamp (the first at the cue start) and ends at the next
    stamp (the last at the cue end); the repeated caption lines without stamps are ignored.
    Otherwise each cue's time is spread over its words in proportion to letter counts.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    if not lines or not lines[0].lstrip().startswith("WEBVTT"):
        raise UserError(f"{path}:1: not a WebVTT file (first line must start with 'WEBVTT')")
    cues: list[tuple[float, float, list[str], int]] = []
    k = 1
    while k < len(lines):
        m = _VTT_CUE.match(lines[k])
        if m is None:
            if "-->" in lines[k]:
                raise UserError(f"{path}:{k + 1}: malformed cue timing {lines[k].strip()!r}")
            k += 1
            continue
        g = m.groups()
        start, end = _vtt_seconds(*g[:4]), _vtt_seconds(*g[4:])
        if end < start:
            raise UserError(f"{path}:{k + 1}: cue ends before it starts")
        check_times(f"{path}:{k + 1}", start, end)
        text, line_no = [], k + 1
        k += 1
        while k < len(lines) and lines[k].strip():
            text.append(lines[k])
            k += 1
        cues.append((start, end, text, line_no))
    timestamped = any(_VTT_INLINE.search(t) for _, _, text, _ in cues for t in text)
    out: list[WordTiming] = []
    for start, end, text, _ in cues:
        if timestamped:
            for line in text:
                if _VTT_INLINE.search(line):
                    out += _timestamped_words(line, start, end)
        else:
            tokens = html.unescape(_TAG.sub(" ", " ".join(text))).split()
            out += _spread(tokens, start, end)
    return _finish(out)


def _timestamped_words(line: str, cue_start: float, cue_end: float) -> list[WordTiming]:
    pieces = _VTT_INLINE.split(line)  # text, stamp, text, stamp, ...
    items: list[tuple[float, str]] = []
    t = cue_start
    for idx, piece in enumerate(pieces):
        if idx % 2 == 1:
            t = _parse_inline_time(piece)
            continue
        for token in html.unescape(_TAG.sub(" ", piece)).split():
            items.append((t, token))
    out = []
    for j, (t0, token) in enumerate(items):
        t1 = items[j + 1][0] if j + 1 < len(items) else max(cue_end, t0)
        if t1 <= t0:  # several tokens under one stamp: share until the next stamp
            later = [t for t, _ in items[j + 1 :] if t > t0]
            t1 = later[0] if later else max(cue_end, t0)
        out.append(WordTiming(t0, t1, token))
    return out


# ----------------------------------------------------------------------------- dispatch


def read_word_timings(path: str | Path) -> list[WordTiming]:
    """Read word timings from any supported file, chosen by extension, else by content.

    ``.TextGrid`` -> Praat (tier ``words``), ``.json`` -> Gentle, ``.vtt`` -> WebVTT,
    ``.tsv``/``.txt``/``.csv`` -> ``start end word`` lines (or Gentle/VTT if the content says so).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".textgrid":
        return read_textgrid(path)
    if suffix == ".vtt":
        return read_webvtt(path)
    if suffix == ".json":
        return read_gentle_json(path)
    head = _read_text(path).lstrip()[:200]
    if head.startswith("{"):
        return read_gentle_json(path)
    if head.startswith("WEBVTT"):
        return read_webvtt(path)
    if head.startswith('File type = "ooTextFile"'):
        return read_textgrid(path)
    return read_tsv(path)


# ----------------------------------------------------------------------------- text + audio


def voiced_intervals(
    audio: np.ndarray,
    sr: int,
    frame_s: float = 0.025,
    hop_s: float = 0.010,
    range_db: float = 35.0,
    min_gap_s: float = 0.15,
    min_voiced_s: float = 0.05,
) -> list[tuple[float, float]]:
    """Energy-based voice activity: the ``[start, end)`` spans (seconds) above a threshold.

    The threshold is ``max(p95 - range_db, p10 + 6 dB)`` of the frame RMS level, so both
    digital silence and a steady noise floor are rejected. Gaps shorter than ``min_gap_s`` are
    bridged and spans shorter than ``min_voiced_s`` dropped.

    Args:
        audio: ``(S,)`` mono samples (a ``(S, C)`` array is averaged over channels).
        sr: sample rate in Hz.
    """
    audio = np.asarray(audio, np.float64)
    if audio.ndim == 2:
        audio = audio.mean(axis=1)
    frame, hop = max(int(frame_s * sr), 1), max(int(hop_s * sr), 1)
    if len(audio) < frame:
        return []
    n = 1 + (len(audio) - frame) // hop
    csum = np.concatenate([[0.0], np.cumsum(audio**2)])
    starts = np.arange(n) * hop
    rms = np.sqrt((csum[starts + frame] - csum[starts]) / frame)
    db = 20 * np.log10(rms + 1e-10)
    thr = max(np.percentile(db, 95) - range_db, np.percentile(db, 10) + 6.0)
    active = db > thr
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(np.int8), [0]])))
    spans = [(on * hop / sr, (off - 1) * hop / sr + frame / sr) for on, off in edges.reshape(-1, 2)]
    merged: list[list[float]] = []
    for s, e in spans:
        if merged and s - merged[-1][1] < min_gap_s:
            merged[-1][1] = e
        else:
            merged.append([s, e])
    duration = len(audio) / sr
    return [(float(s), float(min(e, duration))) for s, e in merged if e - s >= min_voiced_s]


def spread_text(
    text: str,
    duration: float,
    voiced: Sequence[tuple[float, float]] | None = None,
) -> list[WordTiming]:
    """Distribute the words of ``text`` over the voiced time in proportion to letter counts.

    The voiced spans (default: the whole ``[0, duration]``) are laid end to end; each word gets
    a share of that voiced time proportional to its letter count and is mapped back to clock
    time. A word that would straddle a pause is moved entirely into the span that holds its
    midpoint, so no word covers a silence.

    Args:
        text: the transcript (words separated by whitespace).
        duration: audio length in seconds.
        voiced: ``[(start, end), ...]`` seconds, e.g. from :func:`voiced_intervals`.
    """
    tokens = text.split()
    spans = [(max(0.0, s), min(duration, e)) for s, e in (voiced or []) if e > s]
    spans = [(s, e) for s, e in spans if e > s] or [(0.0, float(duration))]
    if not tokens or duration <= 0:
        return []
    lengths = np.array([e - s for s, e in spans])
    offsets = np.concatenate([[0.0], np.cumsum(lengths)])  # voiced-time start of each span
    total = offsets[-1]
    words = _spread(tokens, 0.0, float(total))
    out = []
    for w in words:
        mid = 0.5 * (w.start + w.end)
        k = int(np.clip(np.searchsorted(offsets, mid, side="right") - 1, 0, len(spans) - 1))
        a = np.clip(w.start, offsets[k], offsets[k + 1]) - offsets[k] + spans[k][0]
        b = np.clip(w.end, offsets[k], offsets[k + 1]) - offsets[k] + spans[k][0]
        out.append(WordTiming(float(a), float(b), w.word))
    return _finish(out)


# ----------------------------------------------------------------------------- writers
#
# Each writer goes through a temporary name and a rename (gesturegen.runtime), and what it
# writes reads back through read_word_timings with the same words and times (to the
# millisecond).


def _one_line(word: str) -> str:
    return " ".join(str(word).split())


def _atomic_write(path: Path, text: str) -> Path:
    from gesturegen.runtime import atomic_write_text

    try:
        atomic_write_text(path, text)
    except OSError as exc:
        raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from None
    return path


def write_tsv(path: str | Path, words: Sequence[WordTiming]) -> Path:
    """Write ``start<TAB>end<TAB>word`` lines (seconds, 3 decimals), as ``read_tsv`` reads them.

    Returns:
        The written path.
    """
    lines = [f"{w.start:.3f}\t{w.end:.3f}\t{_one_line(w.word)}\n" for w in words]
    return _atomic_write(Path(path), "".join(lines))


def _textgrid_intervals(words: Sequence[WordTiming], xmax: float) -> list[tuple[float, float, str]]:
    """Contiguous, non-overlapping ``(xmin, xmax, text)`` covering ``[0, xmax]``.

    Gaps become empty intervals; a word that starts before the previous one ends starts at
    that end instead (an interval tier cannot overlap); zero-length words are dropped.
    """
    out: list[tuple[float, float, str]] = []
    t = 0.0
    for w in sorted(words, key=lambda w: (w.start, w.end)):
        start = round(max(float(w.start), t), 3)
        end = round(min(max(float(w.end), start), xmax), 3)
        if end <= start:
            continue
        if start > t:
            out.append((t, start, ""))
        out.append((start, end, _one_line(w.word)))
        t = end
    if xmax > t or not out:
        out.append((t, xmax, ""))
    return out


def write_textgrid(
    path: str | Path, words: Sequence[WordTiming], duration: float | None = None
) -> Path:
    """Write a Praat TextGrid (long text format) with one interval tier ``words``.

    Args:
        path: the ``.TextGrid`` file.
        words: the words (seconds).
        duration: the audio length (the tier's end); default: the last word's end.

    Returns:
        The written path.
    """
    last = max((float(w.end) for w in words), default=0.0)
    xmax = round(max(float(duration or 0.0), last), 3) or 0.001
    intervals = _textgrid_intervals(words, xmax)
    lines = [
        'File type = "ooTextFile"',
        'Object class = "TextGrid"',
        "",
        "xmin = 0",
        f"xmax = {xmax:.3f}",
        "tiers? <exists>",
        "size = 1",
        "item []:",
        "    item [1]:",
        '        class = "IntervalTier"',
        '        name = "words"',
        "        xmin = 0",
        f"        xmax = {xmax:.3f}",
        f"        intervals: size = {len(intervals)}",
    ]
    for k, (a, b, text) in enumerate(intervals, 1):
        quoted = text.replace('"', '""')
        lines += [
            f"        intervals [{k}]:",
            f"            xmin = {a:.3f}",
            f"            xmax = {b:.3f}",
            f'            text = "{quoted}"',
        ]
    return _atomic_write(Path(path), "\n".join(lines) + "\n")


def write_gentle_json(path: str | Path, words: Sequence[WordTiming]) -> Path:
    """Write a Gentle-style alignment JSON (``transcript`` + ``words`` with character offsets).

    Every word has ``case: "success"``, ``word``, ``alignedWord``, ``start``, ``end``,
    ``startOffset`` and ``endOffset`` (into ``transcript``, the words joined by spaces).

    Returns:
        The written path.
    """
    items, offset, texts = [], 0, []
    for w in words:
        text = _one_line(w.word)
        items.append(
            {
                "alignedWord": text,
                "case": "success",
                "end": round(float(w.end), 3),
                "endOffset": offset + len(text),
                "start": round(float(w.start), 3),
                "startOffset": offset,
                "word": text,
            }
        )
        texts.append(text)
        offset += len(text) + 1
    data = {"transcript": " ".join(texts), "words": items}
    return _atomic_write(Path(path), json.dumps(data, indent=1, ensure_ascii=False) + "\n")


WORD_FILE_SUFFIXES = (".tsv", ".textgrid", ".json")


def write_word_timings(
    path: str | Path, words: Sequence[WordTiming], duration: float | None = None
) -> Path:
    """Write words in the format the suffix names: ``.tsv``, ``.TextGrid`` or ``.json`` (Gentle).

    Args:
        path: the output file.
        words: the words (seconds).
        duration: the audio length (used by the TextGrid's tier end).

    Raises:
        UserError: another suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".tsv":
        return write_tsv(path, words)
    if suffix == ".textgrid":
        return write_textgrid(path, words, duration)
    if suffix == ".json":
        return write_gentle_json(path, words)
    raise UserError(
        f"{path}: unknown word file type {path.suffix!r} (use .tsv, .TextGrid or .json)"
    )
