"""``gesturegen prepare``: corpus folders -> windows, features, normaliser, vocabulary."""

from __future__ import annotations

import argparse

from gesturegen.config import load_config
from gesturegen.data.prepare import parse_corpus_arg, prepare_dataset

NAME = "prepare"
HELP = "cut corpora into 15 fps training windows with audio features, words and labels"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", metavar="OUT", help="prepared dataset folder to write")
    p.add_argument(
        "--corpus",
        action="append",
        required=True,
        metavar="NAME=DIR",
        help="a corpus folder (with splits.json); repeat for several corpora",
    )
    p.add_argument("--config", metavar="CFG", help="experiment config YAML (data section)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override, e.g. data.stride=4 (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.set)
    corpora = [parse_corpus_arg(c) for c in args.corpus]
    result = prepare_dataset(args.out, corpora, cfg, progress=not args.no_progress)
    windows = ", ".join(f"{s} {n}" for s, n in result.windows.items())
    print(
        f"prepared {result.out}: {windows} windows from {result.n_clips} clips "
        f"({result.corpus_seconds:.1f} s of corpus)"
    )
    if result.skipped:
        print(f"skipped {len(result.skipped)} of {result.n_seen} clips (see warnings above)")
    if result.too_short:
        print(f"{len(result.too_short)} clips shorter than one window were not used")
    return 0
