"""``gesturegen import saga|bvh|beat|folder SRC OUT``: raw corpora -> corpus folder."""

from __future__ import annotations

import argparse

from gesturegen.corpora.readers import READERS, get_reader
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import iter_corpus

NAME = "import"
HELP = "import a SaGA-style ELAN corpus, BVH or BEAT2/SMPL-X mocap, or clip folders"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", choices=sorted(READERS), help="kind of the source data")
    p.add_argument("src", help="source file or folder")
    p.add_argument("out", help="corpus folder to write (created; splits.json there is kept)")
    p.add_argument(
        "--fps-out",
        type=float,
        default=15.0,
        help="resample motion to this rate (0: keep the source rate; default 15)",
    )
    p.add_argument("--speaker", default=None, help="speaker id for every clip")
    p.add_argument("--split-seed", type=int, default=0, help="seed of the split by recording")
    p.add_argument("--corpus-name", default=None, help="'corpus' field of meta.json")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("saga")
    g.add_argument(
        "--tracking-fps", type=float, default=None, help="frame rate of <rec>.npy tracking arrays"
    )
    g.add_argument(
        "--transcript",
        choices=("auto", "de", "en"),
        default="auto",
        help="language of words.tsv (auto: English when a translation exists)",
    )
    g.add_argument(
        "--window-s",
        type=float,
        default=1.0,
        help="lexicon window around semantic intervals (seconds; default 1)",
    )
    g.add_argument(
        "--sentence-units",
        choices=("auto", "s", "ms"),
        default="auto",
        help="time units of <rec>.en.txt start;end;sentence files",
    )
    g = p.add_argument_group("folder")
    g.add_argument(
        "--asr-model",
        metavar="DIR",
        help="clips with audio but no words file are transcribed offline (extra asr); this names "
        "a local faster-whisper (CTranslate2) model folder instead of the bundled Whisper tiny.en",
    )
    g.add_argument(
        "--no-transcribe",
        action="store_true",
        help="leave clips without a words file without words",
    )
    g = p.add_argument_group("bvh / beat")
    g.add_argument(
        "--facing",
        choices=("clip", "frame", "none"),
        default="clip",
        help="face +z: one turn per clip (default), per frame, or none",
    )


def run(args: argparse.Namespace) -> int:
    reader = get_reader(args.source)
    kwargs = {
        "fps_out": args.fps_out or None,
        "speaker": args.speaker,
        "split_seed": args.split_seed,
        "progress": not args.no_progress,
    }
    if args.corpus_name:
        kwargs["corpus"] = args.corpus_name
    if args.source == "saga":
        kwargs.update(
            tracking_fps=args.tracking_fps,
            transcript=args.transcript,
            window_s=args.window_s,
            sentence_units=args.sentence_units,
        )
    elif args.source in ("bvh", "beat"):
        kwargs["facing"] = args.facing
    elif args.source == "folder":
        kwargs.update(transcribe=not args.no_transcribe, asr_model=args.asr_model)
    report = reader(args.src, args.out, **kwargs)
    for line in report.lines():
        print(line)
    if not report.written:
        first = report.skipped[0][1] if report.skipped else "nothing to import"
        raise UserError(f"{args.src}: no clip imported ({first})")
    errors: list[str] = []
    n_valid = sum(1 for _ in iter_corpus(args.out, errors))
    for e in errors:
        print(f"  invalid: {e}")
    print(f"{args.out}: {n_valid} valid clip(s)" + (f", {len(errors)} invalid" if errors else ""))
    return 1 if errors else 0
