"""``gesturegen transcribe AUDIO --out WORDS``: offline speech recognition -> word timings file."""

from __future__ import annotations

import argparse
from pathlib import Path

from gesturegen.errors import UserError

NAME = "transcribe"
HELP = (
    "transcribe speech offline with word times (TSV, Praat TextGrid or Gentle JSON; "
    'extra asr: pip install "gesturegen[asr]")'
)

_SUFFIXES = (".tsv", ".textgrid", ".json")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("audio", metavar="AUDIO", help="speech audio (any rate/format)")
    p.add_argument(
        "--out",
        required=True,
        metavar="WORDS",
        help="word timings to write: .tsv (start end word), .TextGrid (tier 'words') or .json "
        "(Gentle)",
    )
    p.add_argument(
        "--asr-model",
        metavar="DIR",
        help="a local faster-whisper (CTranslate2) model folder (default: the bundled Whisper "
        "tiny.en)",
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from gesturegen.corpora.readers.common import load_audio_file
    from gesturegen.data.transcription import ASR_SAMPLE_RATE, transcribe
    from gesturegen.io.word_timings import write_word_timings

    out = Path(args.out)
    if out.suffix.lower() not in _SUFFIXES:
        raise UserError(f"{out}: --out must end in .tsv, .TextGrid or .json")
    audio = load_audio_file(args.audio, ASR_SAMPLE_RATE)
    transcript = transcribe(
        audio, ASR_SAMPLE_RATE, args.asr_model, device=args.device, progress=not args.no_progress
    )
    write_word_timings(out, transcript.words, duration=len(audio) / ASR_SAMPLE_RATE)
    print(transcript.summary())
    print(f"wrote {out}")
    return 0
