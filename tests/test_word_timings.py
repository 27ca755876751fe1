"""Word-timing readers on the real fixtures and on small hand-made files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf

from conftest import fixture_path
from gesturegen.errors import UserError
from gesturegen.io.word_timings import (
    normalize,
    read_gentle_json,
    read_textgrid,
    read_tsv,
    read_webvtt,
    read_word_timings,
    spread_text,
    voiced_intervals,
)

LONG_TG = """File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0
xmax = 2.5
tiers? <exists>
size = 2
item []:
    item [1]:
        class = "IntervalTier"
        name = "phones"
        xmin = 0
        xmax = 2.5
        intervals: size = 1
        intervals [1]:
            xmin = 0
            xmax = 2.5
            text = "aa"
    item [2]:
        class = "IntervalTier"
        name = "words"
        xmin = 0
        xmax = 2.5
        intervals: size = 3
        intervals [1]:
            xmin = 0
            xmax = 0.5
            text = ""
        intervals [2]:
            xmin = 0.5
            xmax = 1.25
            text = "say ""hi"" now"
        intervals [3]:
            xmin = 1.25
            xmax = 2.5
            text = "there"
"""

SHORT_TG = """File type = "ooTextFile"
Object class = "TextGrid"

0
2.5
<exists>
1
"IntervalTier"
"words"
0
2.5
3
0
0.5
""
0.5
1.25
"hello"
1.25
2.5
"world"
"""


def _write(tmp_path, name, text, encoding="utf-8"):
    p = tmp_path / name
    p.write_text(text, encoding)
    return p


def test_textgrid_long_and_short_formats_agree(tmp_path):
    long = read_textgrid(_write(tmp_path, "a.TextGrid", LONG_TG))
    short = read_textgrid(_write(tmp_path, "b.TextGrid", SHORT_TG))
    assert [(w.start, w.end) for w in long] == [(0.5, 1.25), (1.25, 2.5)]
    assert [(w.start, w.end) for w in short] == [(0.5, 1.25), (1.25, 2.5)]
    assert long[0].word == normalize('say "hi" now')  # "" is an escaped quote; silence dropped
    assert [w.word for w in short] == [normalize("hello"), normalize("world")]
    phones = read_textgrid(tmp_path / "a.TextGrid", tier="PHONES")
    assert len(phones) == 1 and phones[0].end == 2.5


def test_textgrid_utf16_and_errors(tmp_path):
    p = _write(tmp_path, "u.TextGrid", SHORT_TG.replace("hello", "héllo"), "utf-16")
    assert len(read_textgrid(p)) == 2
    with pytest.raises(UserError, match="no tier named 'words'"):
        read_textgrid(_write(tmp_path, "c.TextGrid", SHORT_TG.replace('"words"', '"x"')))
    broken = "\n".join(SHORT_TG.splitlines()[:16])
    with pytest.raises(UserError, match=r"d\.TextGrid:\d+: TextGrid ends early"):
        read_textgrid(_write(tmp_path, "d.TextGrid", broken))
    with pytest.raises(UserError, match="e.TextGrid:1"):
        read_textgrid(_write(tmp_path, "e.TextGrid", "hello"))


def test_textgrid_beat2_fixture():
    words = read_textgrid(fixture_path("speech", "2_scott_0_2_2.TextGrid"))
    assert len(words) > 150
    assert words[0].start == pytest.approx(1.45) and words[0].end == pytest.approx(1.87)
    assert all(w.end >= w.start for w in words)
    assert all(a.start <= b.start for a, b in zip(words, words[1:]))
    assert words[-1].end <= 62.0
    assert read_word_timings(fixture_path("speech", "2_scott_0_2_2.TextGrid")) == words


def test_gentle_fixture_skips_unaligned_words():
    path = fixture_path("alignment", "tts_align.txt")
    words = read_gentle_json(path)
    raw = json.loads(path.read_text())["words"]
    aligned = [w for w in raw if w["case"] == "success"]
    assert len(words) == len(aligned) == len(raw) - 1  # "TTS" is not-found-in-audio
    assert words[0].start == pytest.approx(0.13) and words[0].end == pytest.approx(0.43)
    assert [w.word for w in words] == [normalize(w["word"]) for w in aligned]
    assert read_word_timings(path) == words  # .txt content sniffed as JSON


def test_gentle_errors(tmp_path):
    with pytest.raises(UserError, match=r"g.json:1: not valid JSON"):
        read_gentle_json(_write(tmp_path, "g.json", "{"))
    with pytest.raises(UserError, match="no 'words' list"):
        read_gentle_json(_write(tmp_path, "h.json", "{}"))


def test_tsv_fixture_matches_transcript():
    tsv = read_tsv(fixture_path("alignment", "tts_align_process.tsv"))
    transcript = fixture_path("alignment", "tts.txt").read_text().split()
    gentle = read_gentle_json(fixture_path("alignment", "tts_align.txt"))
    assert [w.word for w in tsv] == [normalize(t) for t in transcript[: len(tsv)]]
    assert len(tsv) >= 20 and all(a.start <= b.start for a, b in zip(tsv, tsv[1:]))
    assert [w.start for w in tsv[:8]] == pytest.approx([w.start for w in gentle[:8]])


def test_tsv_separators_header_and_errors(tmp_path):
    p = _write(tmp_path, "w.tsv", "start\tend\tword\n0.1\t0.4\tnew york\n\n# c\n0.5 0.9 city\n")
    words = read_tsv(p)
    assert [(w.start, w.end) for w in words] == [(0.1, 0.4), (0.5, 0.9)]
    assert words[0].word == normalize("new york")
    with pytest.raises(UserError, match=r"bad.tsv:2: expected 'start end word'"):
        read_tsv(_write(tmp_path, "bad.tsv", "0 1 a\n0.5 x b\n"))
    with pytest.raises(UserError, match=r"rev.tsv:1: word ends before it starts"):
        read_tsv(_write(tmp_path, "rev.tsv", "1 0.5 a\n"))
    with pytest.raises(UserError, match="file not found"):
        read_word_timings(tmp_path / "missing.tsv")


def test_webvtt_cues_spread_by_letters(tmp_path):
    vtt = (
        "WEBVTT\n\n1\n00:00:01.000 --> 00:00:02.000\nab <b>abcd</b>\n\nNOTE x\n\n"
        "00:00:03.000 --> 00:00:04.000 align:start\nz\n"
    )
    words = read_webvtt(_write(tmp_path, "a.vtt", vtt))
    assert len(words) == 3
    assert words[0].start == pytest.approx(1.0) and words[0].end == pytest.approx(1 + 2 / 6)
    assert words[1].end == pytest.approx(2.0)
    assert (words[2].start, words[2].end) == (3.0, 4.0)


def test_webvtt_inline_word_timestamps(tmp_path):
    vtt = (
        "WEBVTT\nKind: captions\n\n"
        "00:00:00.500 --> 00:00:03.000\n"
        "so<00:00:01.000><c> this</c><00:00:02.000><c> works</c>\n\n"
        "00:00:03.000 --> 00:00:03.010\nso this works\n\n"
        "00:00:03.010 --> 00:00:05.000\nso this works\nnow<00:00:04.000><c> yes</c>\n"
    )
    words = read_webvtt(_write(tmp_path, "b.vtt", vtt))
    assert [(w.start, w.end) for w in words] == [
        (0.5, 1.0),
        (1.0, 2.0),
        (2.0, 3.0),
        (3.01, 4.0),
        (4.0, 5.0),
    ]
    assert read_word_timings(tmp_path / "b.vtt") == words
    with pytest.raises(UserError, match=r"c.vtt:1: not a WebVTT"):
        read_webvtt(_write(tmp_path, "c.vtt", "hello\n"))


def _tone_with_pauses(sr=16000):
    t = np.arange(int(3.0 * sr)) / sr
    audio = 0.001 * np.random.default_rng(0).normal(size=t.size)  # noise floor
    for s, e in ((0.5, 1.2), (1.8, 2.6)):
        m = (t >= s) & (t < e)
        audio[m] += 0.3 * np.sin(2 * np.pi * 220 * t[m])
    return audio.astype(np.float32), sr


def test_voiced_intervals_find_the_tones():
    audio, sr = _tone_with_pauses()
    spans = voiced_intervals(audio, sr)
    assert len(spans) == 2
    for (s, e), (s0, e0) in zip(spans, ((0.5, 1.2), (1.8, 2.6))):
        assert abs(s - s0) < 0.04 and abs(e - e0) < 0.04
    assert voiced_intervals(np.zeros(10), sr) == []


def test_spread_text_over_voiced_parts():
    audio, sr = _tone_with_pauses()
    spans = voiced_intervals(audio, sr)
    words = spread_text("one two three four", 3.0, spans)
    assert len(words) == 4
    for w in words:  # no word covers a pause
        assert any(s - 1e-9 <= w.start and w.end <= e + 1e-9 for s, e in spans)
    assert all(a.end <= b.start + 1e-9 for a, b in zip(words, words[1:]))
    plain = spread_text("a bbb", 4.0)  # letter counts 1:3 over the whole audio
    assert plain[0].end == pytest.approx(1.0) and plain[1].end == pytest.approx(4.0)
    assert spread_text("", 3.0) == []


def test_spread_text_on_the_alignment_fixture():
    audio, sr = sf.read(fixture_path("alignment", "tts.wav"), dtype="float32")
    text = fixture_path("alignment", "tts.txt").read_text()
    words = spread_text(text, len(audio) / sr, voiced_intervals(audio, sr))
    gentle = read_gentle_json(fixture_path("alignment", "tts_align.txt"))
    assert len(words) == len(text.split())
    assert words[0].start == pytest.approx(gentle[0].start, abs=0.1)  # speech onset found
    assert words[-1].end == pytest.approx(gentle[-1].end, abs=0.3)
