"""Forced alignment with pocketsphinx (extra 'align') and its fallback."""

from __future__ import annotations

import difflib
import logging
import sys

import numpy as np
import pytest
import soundfile as sf

from conftest import fixture_path
from gesturegen.data import alignment as align
from gesturegen.data.alignment import (
    INSTALL_HINT,
    AlignerUnavailable,
    align_or_spread,
    align_sentences,
    align_transcript,
    letter_to_sound,
    number_words,
    pronunciation,
)
from gesturegen.errors import UserError
from gesturegen.io.word_timings import read_gentle_json, read_tsv


def test_number_words_and_letter_rules():
    assert number_words(2023) == ["twenty", "twenty", "three"]
    assert number_words(1999) == ["nineteen", "ninety", "nine"]
    assert number_words(2005) == ["two", "thousand", "five"]
    assert number_words(342) == ["three", "hundred", "forty", "two"]
    assert letter_to_sound("genea").split()[0] == "JH"
    assert letter_to_sound("chat") == "CH AE T"
    known = {"diffuse": "D IH F Y UW S", "style": "S T AY L", "gesture": "JH EH S CH ER"}
    assert pronunciation("diffusestylegesture", "DiffuseStyleGesture", known.get) == (
        "D IH F Y UW S S T AY L JH EH S CH ER"
    )
    assert pronunciation("tts", "TTS", known.get) == "T IY T IY EH S"


def test_without_pocketsphinx_one_line_error_and_fallback(monkeypatch, caplog):
    monkeypatch.setitem(sys.modules, "pocketsphinx", None)
    align._decoder.cache_clear()
    try:
        with pytest.raises(AlignerUnavailable) as info:
            align_transcript(np.zeros(16000, np.float32), 16000, "hello world")
        assert str(info.value) == INSTALL_HINT and "\n" not in str(info.value)
        assert isinstance(info.value, UserError) and isinstance(info.value, ImportError)
        assert not align.pocketsphinx_available()
        audio = np.zeros(32000, np.float32)
        audio[8000:24000] = 0.3 * np.sin(np.arange(16000) * 0.05)
        with caplog.at_level(logging.WARNING):
            words, method = align_or_spread(audio, 16000, "hello big world")
        assert method == "spread" and [w.word for w in words] == ["hello", "big", "world"]
        assert words[0].start >= 0.45 and words[-1].end <= 1.55  # inside the voiced part
        assert "pip install gesturegen[align]" in caplog.text and "letter count" in caplog.text
    finally:
        align._decoder.cache_clear()


def _start_errors(words, ref) -> np.ndarray:
    sm = difflib.SequenceMatcher(a=[w.word for w in words], b=[w.word for w in ref], autojunk=False)
    return np.array(
        [
            abs(words[b.a + k].start - ref[b.b + k].start)
            for b in sm.get_matching_blocks()
            for k in range(b.size)
        ]
    )


def test_align_fixture_against_reference_alignments():
    pytest.importorskip("pocketsphinx", reason="the 'align' extra is not installed")
    wav = fixture_path("alignment", "tts.wav")
    audio, sr = sf.read(wav, dtype="float32")
    text = fixture_path("alignment", "tts.txt").read_text("utf-8")
    words = align_transcript(audio, sr, text)
    assert len(words) == len(text.split())  # every transcript word placed, incl. OOV words
    assert all(b.start >= a.start for a, b in zip(words, words[1:]))
    # tts_align_process.tsv pairs words with Gentle's times one word late from "TTS" on
    # (Gentle did not place "TTS"), so only a loose median bound holds against it
    tsv = _start_errors(words, read_tsv(fixture_path("alignment", "tts_align_process.tsv")))
    assert len(tsv) >= 18 and np.median(tsv) < 0.3
    gentle = _start_errors(words, read_gentle_json(fixture_path("alignment", "tts_align.txt")))
    assert len(gentle) >= 18 and (gentle <= 0.1).mean() >= 0.9
    # the same sentence aligned inside its own time span of the audio
    placed, fallbacks = align_sentences(audio, sr, [(0.0, len(audio) / sr, text)])
    assert fallbacks == 0 and [w.word for w in placed] == [w.word for w in words]
    got, method = align_or_spread(audio, sr, text)
    assert method == "pocketsphinx" and len(got) == len(words)
