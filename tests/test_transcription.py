"""Offline transcription (extra ``asr``): the word match, the writers, the CLI, generate, import.

The real-speech fixture (62 s of BEAT2 speaker 2 with its Praat TextGrid) is transcribed once
per module with the bundled Whisper tiny.en while every socket connection raises, so the test
also shows that nothing touches the network. The CLI, ``generate`` and ``import`` tests use the
first 24.6 s.
"""

from __future__ import annotations

import json
import os
import socket

import numpy as np
import pytest
import soundfile as sf

from conftest import fixture_path
from gesturegen.cli import main
from gesturegen.data import transcription
from gesturegen.data.transcription import (
    ASR_SAMPLE_RATE,
    INSTALL_HINT,
    asr_available,
    clean_words,
    transcribe,
)
from gesturegen.errors import UserError
from gesturegen.io.word_timings import read_textgrid, read_word_timings, write_word_timings
from gesturegen.metrics.word_match import match_words, word_match_rate
from gesturegen.records import WordTiming

os.environ["HF_HUB_OFFLINE"] = "1"  # read when faster-whisper first imports huggingface_hub

needs_asr = pytest.mark.skipif(not asr_available(), reason=f"asr extra absent ({INSTALL_HINT})")
CUT_S = 24.6  # in a pause of the take (24.46-24.83 s in its TextGrid)


def _w(start: float, end: float, word: str) -> WordTiming:
    return WordTiming(start, end, word)


# ----------------------------------------------------------------------------- pure parts


def test_match_words_pairs_in_order_by_text_and_start():
    ref = [_w(0.0, 0.2, "so"), _w(0.3, 0.5, "when"), _w(0.6, 0.7, "I"), _w(1.0, 1.4, "kill")]
    hyp = [_w(0.1, 0.2, "So,"), _w(0.9, 1.0, "when"), _w(0.65, 0.7, "i"), _w(1.2, 1.5, "kill.")]
    # "when" starts 0.6 s late: no pair; "i" and "kill" pair (normalised, within 0.3 s)
    assert match_words(ref, hyp) == [(0, 0), (2, 2), (3, 3)]
    assert word_match_rate(ref, hyp) == pytest.approx(0.75)
    assert word_match_rate(ref, hyp, tolerance_s=1.0) == 1.0  # now "when" is close enough
    assert match_words(ref, hyp, tolerance_s=0.06) == [(2, 2)]
    # crossing pairs are not allowed: a swapped pair matches only once
    swapped = [_w(0.0, 0.1, "b"), _w(0.1, 0.2, "a")]
    assert len(match_words([_w(0.0, 0.1, "a"), _w(0.1, 0.2, "b")], swapped, 1.0)) == 1
    assert word_match_rate(ref, []) == 0.0 and word_match_rate([], hyp) == 0.0
    assert word_match_rate(ref, ref) == 1.0
    with pytest.raises(ValueError):
        match_words(ref, hyp, -0.1)


def test_clean_words_strips_punctuation_and_clips_times():
    raw = [(-0.05, 0.3, " So,"), (0.3, 0.5, " I'm"), (0.5, 0.6, " ..."), (1.9, 2.4, " Week.")]
    words = clean_words(raw, duration=2.0)
    assert [w.word for w in words] == ["so", "i'm", "week"]
    assert words[0].start == 0.0 and words[-1].end == 2.0
    assert all(0 <= w.start <= w.end <= 2.0 for w in words)


def test_short_words_get_time_from_a_pause_or_their_neighbour():
    widen = transcription.widen_short_words
    # after a pause: the word was spoken at its end
    out = widen([_w(2.82, 3.16, "kill"), _w(3.4, 3.4, "i"), _w(3.4, 3.66, "like")], 5.0)
    assert out[1] == _w(3.3, 3.4, "i") and out[2] == _w(3.4, 3.66, "like")
    # no pause before, one after
    out = widen([_w(3.4, 3.66, "like"), _w(3.66, 3.66, "a"), _w(4.0, 4.3, "so")], 5.0)
    assert out[1] == _w(3.66, 3.76, "a")
    # no pause at all: shares the next word's span by letter count (2 of 6 letters)
    out = widen([_w(3.4, 3.66, "like"), _w(3.66, 3.66, "so"), _w(3.66, 3.96, "week")], 5.0)
    assert out[1] == _w(3.66, 3.76, "so") and out[2] == _w(3.76, 3.96, "week")
    assert all(w.end - w.start >= transcription.MIN_WORD_S - 1e-9 for w in out)
    stuck = [_w(4.0, 5.0, "that"), _w(5.0, 5.0, "i")]  # nothing to borrow at the very end
    assert widen(stuck, 5.0) == stuck


WORDS = [
    _w(0.12, 0.5, "so"),
    _w(0.5, 0.81, "i'm"),
    _w(1.25, 1.25, "a"),  # zero length
    _w(1.3, 2.0041, "café"),
    _w(2.5, 3.1, "week"),
]


@pytest.mark.parametrize("suffix", [".tsv", ".TextGrid", ".json"])
def test_writers_round_trip_through_read_word_timings(tmp_path, suffix):
    path = write_word_timings(tmp_path / f"w{suffix}", WORDS, duration=4.0)
    back = read_word_timings(path)
    expected = [w for w in WORDS if suffix != ".TextGrid" or w.end > w.start]  # no empty interval
    assert [w.word for w in back] == [("cafe" if w.word == "café" else w.word) for w in expected]
    for a, b in zip(back, expected, strict=True):
        assert abs(a.start - b.start) < 6e-4 and abs(a.end - b.end) < 6e-4
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp file left


def test_textgrid_writer_keeps_a_valid_interval_tier(tmp_path):
    overlapping = [_w(0.0, 1.0, "one"), _w(0.8, 1.5, "two"), _w(1.5, 1.7, 'say "hi"')]
    path = write_word_timings(tmp_path / "w.TextGrid", overlapping, duration=2.0)
    back = read_textgrid(path)
    assert [w.word for w in back] == ["one", "two", "sayhi"]
    assert all(a.end <= b.start for a, b in zip(back, back[1:]))  # no overlap
    text = path.read_text("utf-8")
    assert "xmax = 2.000" in text and '"say ""hi"""' in text
    with pytest.raises(UserError, match="unknown word file type"):
        write_word_timings(tmp_path / "w.srt", WORDS)


def test_without_the_extra_one_line_names_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(transcription, "_installed", lambda name: False)
    assert not transcription.asr_available()
    with pytest.raises(UserError, match=r'pip install "gesturegen\[asr\]"'):
        transcribe(np.zeros(16000, np.float32), 16000)
    wav = tmp_path / "a.wav"
    sf.write(wav, np.zeros(16000, np.float32), 16000)
    out = tmp_path / "w.tsv"
    assert main(["transcribe", str(wav), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and INSTALL_HINT in err[0] and not out.exists()


@needs_asr
def test_bad_input_is_one_clear_error(tmp_path, capsys):
    with pytest.raises(UserError, match="empty audio"):
        transcribe(np.zeros(0, np.float32), 16000)
    with pytest.raises(UserError, match="NaN"):
        transcribe(np.full(1600, np.nan, np.float32), 16000)
    model = tmp_path / "model"
    model.mkdir()
    (model / "model.bin").write_bytes(b"")
    with pytest.raises(UserError, match="missing config.json, tokenizer.json"):
        transcribe(np.zeros(1600, np.float32), 16000, model)
    wav = tmp_path / "a.wav"
    sf.write(wav, np.zeros(1600, np.float32), 16000)
    for argv in (
        ["transcribe", str(wav), "--out", str(tmp_path / "w.srt")],
        ["transcribe", str(tmp_path / "missing.wav"), "--out", str(tmp_path / "w.tsv")],
        ["transcribe", str(wav), "--out", str(tmp_path / "w.tsv"), "--asr-model", str(model)],
    ):
        assert main(argv) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "w.tsv").exists()


# ----------------------------------------------------------------------------- the real fixture


@pytest.fixture(scope="module")
def speech():
    """``(audio (S,) at 16 kHz, TextGrid words, transcript of all 62 s)``; sockets blocked."""
    if not asr_available():
        pytest.skip(f"asr extra absent ({INSTALL_HINT})")
    wav = fixture_path("speech", "2_scott_0_2_2.wav")
    grid = fixture_path("speech", "2_scott_0_2_2.TextGrid")
    audio, sr = sf.read(wav, dtype="float32")
    assert sr == ASR_SAMPLE_RATE

    def no_network(*args, **kwargs):
        raise AssertionError("transcription tried to open a network connection")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(socket.socket, "connect", no_network)
        mp.setattr(socket, "create_connection", no_network)
        transcription._load_model.cache_clear()  # the model is loaded under the block, too
        transcript = transcribe(audio, sr)
    return audio, read_textgrid(grid), transcript


@pytest.fixture(scope="module")
def cut(speech, tmp_path_factory):
    """The first 24.6 s as a wav file, with the TextGrid words and the transcript of that file."""
    audio, reference, _ = speech
    path = tmp_path_factory.mktemp("cut") / "cut.wav"
    piece = audio[: int(CUT_S * ASR_SAMPLE_RATE)]
    sf.write(path, piece, ASR_SAMPLE_RATE, subtype="FLOAT")
    return path, [w for w in reference if w.end <= CUT_S], transcribe(piece, ASR_SAMPLE_RATE)


def test_fixture_words_match_the_textgrid(speech):
    _, reference, transcript = speech
    assert word_match_rate(reference, transcript.words) >= 0.8
    assert transcript.language == "en" and transcript.model_name == "Whisper tiny.en (bundled)"
    assert transcript.seconds > 0 and "transcribed" in transcript.summary()
    words = transcript.words
    assert all(0 <= w.start <= w.end <= 62.0 for w in words)
    assert all(a.start <= b.start for a, b in zip(words, words[1:]))
    assert all(w.word == w.word.lower() and "," not in w.word and "." not in w.word for w in words)


def test_any_sample_rate_is_resampled(speech):
    audio, _, _ = speech
    piece = audio[: 8 * ASR_SAMPLE_RATE]
    from gesturegen.data.features.audio import resample_audio

    at_16k = transcribe(piece, ASR_SAMPLE_RATE).words
    stereo_44k = np.stack([resample_audio(piece, ASR_SAMPLE_RATE, 44100)] * 2, axis=1)
    at_44k = transcribe(stereo_44k, 44100).words
    assert len(at_16k) > 10 and word_match_rate(at_16k, at_44k, 0.1) >= 0.9


def test_cli_writes_tsv_textgrid_and_json_that_read_back(cut, tmp_path, capsys):
    wav, reference, transcript = cut
    assert word_match_rate(reference, transcript.words) >= 0.8
    for suffix in (".tsv", ".TextGrid", ".json"):
        out = tmp_path / f"words{suffix}"
        assert main(["transcribe", str(wav), "--out", str(out), "--no-progress"]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert lines[0].startswith(f"transcribed {len(transcript.words)} words with Whisper")
        back = read_word_timings(out)
        heard = [w for w in transcript.words if suffix != ".TextGrid" or w.end > w.start]
        assert len(heard) >= len(transcript.words) - 2  # hardly any word without time
        assert [w.word for w in back] == [w.word for w in heard]
        assert np.allclose([w.start for w in back], [w.start for w in heard])
    doc = json.loads((tmp_path / "words.json").read_text("utf-8"))
    assert doc["transcript"].split() == [w.word for w in transcript.words]


@pytest.mark.xdist_group("tiny_run")
def test_generate_without_words_transcribes_and_keeps_them(cut, tiny_run, tmp_path, capsys):
    wav, _, transcript = cut
    out = tmp_path / "talk.npz"
    argv = ["generate", "--checkpoint", str(tiny_run[2]), "--audio", str(wav), "--out", str(out)]
    assert main(argv) == 0
    said = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("transcribed")]
    assert len(said) == 1 and f"transcribed {len(transcript.words)} words" in said[0]
    with np.load(out) as z:
        assert list(z["word_text"]) == [w.word for w in transcript.words]
        assert np.allclose(z["word_start"], [w.start for w in transcript.words])
        meta = json.loads(str(z["meta_json"]))
    assert meta["words_from"] == "transcribed (Whisper tiny.en (bundled))"


@pytest.mark.xdist_group("tiny_run")
def test_generate_without_the_extra_goes_on_without_words(
    cut, tiny_run, tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(transcription, "_installed", lambda name: False)
    out = tmp_path / "talk.npz"
    argv = ["generate", "--checkpoint", str(tiny_run[2]), "--audio", str(cut[0]), "--out", str(out)]
    assert main(argv) == 0
    said = [ln for ln in capsys.readouterr().out.splitlines() if "asr extra" in ln]
    assert len(said) == 1 and INSTALL_HINT in said[0]
    with np.load(out) as z:
        assert len(z["word_text"]) == 0 and len(z["positions"]) == round(CUT_S * 15)


def _clip_folder(root, cut_wav, with_words: bool):
    from gesturegen.skeleton import template_pose

    root.mkdir()
    n = int(CUT_S * 15) + 1
    np.savez(root / "talk.npz", positions=np.repeat(template_pose()[None], n, 0), fps=15.0)
    (root / "talk.wav").write_bytes(cut_wav.read_bytes())
    if with_words:
        (root / "talk.tsv").write_text("0.5\t1.0\thello\n", "utf-8")


def test_import_folder_transcribes_clips_without_words(cut, tmp_path, capsys, monkeypatch):
    from gesturegen.io.corpus_folder import read_clip

    wav, _, transcript = cut
    _clip_folder(tmp_path / "raw", wav, with_words=False)
    _clip_folder(tmp_path / "raw2", wav, with_words=True)
    rc = main(["import", "folder", str(tmp_path / "raw"), str(tmp_path / "c"), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "transcribed 1 clip(s) without a words file" in text
    clip = read_clip(tmp_path / "c" / "talk")
    assert [w.word for w in clip.words] == [w.word for w in transcript.words]
    assert clip.extra_meta["words_from"] == "transcribed (Whisper tiny.en (bundled))"
    # a words file wins; without the extra one note says so and the clip has no words
    main(["import", "folder", str(tmp_path / "raw2"), str(tmp_path / "c2"), "--no-progress"])
    assert [w.word for w in read_clip(tmp_path / "c2" / "talk").words] == ["hello"]
    monkeypatch.setattr(transcription, "_installed", lambda name: False)
    rc = main(["import", "folder", str(tmp_path / "raw"), str(tmp_path / "c3"), "--no-progress"])
    notes = [ln for ln in capsys.readouterr().out.splitlines() if "asr extra" in ln]
    assert rc == 0 and len(notes) == 1 and INSTALL_HINT in notes[0]
    assert read_clip(tmp_path / "c3" / "talk").words == []
