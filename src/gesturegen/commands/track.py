"""``gesturegen track VIDEO... --out CORPUS``: videos -> tracked corpus clips (extra tracking)."""

from __future__ import annotations

import argparse

from gesturegen.config import load_config
from gesturegen.errors import UserError

NAME = "track"
HELP = "track people in videos (MediaPipe Holistic) into corpus clips, with quality control"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("videos", nargs="+", metavar="VIDEO", help="video files to track")
    p.add_argument(
        "--out",
        required=True,
        metavar="CORPUS_DIR",
        help="corpus folder to write (created; splits.json there is kept)",
    )
    p.add_argument(
        "--config", metavar="CFG", help="experiment config YAML or packaged name (tracking section)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override, e.g. tracking.max_static=0.95 (repeatable)",
    )
    p.add_argument(
        "--no-quality-filter",
        action="store_true",
        help="also write clips failing quality control (logged)",
    )
    p.add_argument("--speaker", default=None, help="speaker id of every clip (default: video stem)")
    p.add_argument("--corpus-name", default=None, help="'corpus' field of meta.json")
    p.add_argument("--language", default="en", help="'language' field of meta.json (default en)")
    p.add_argument("--split-seed", type=int, default=0, help="seed of the split by video")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from gesturegen.corpora.tracking.holistic import load_mediapipe

    load_mediapipe()  # without the extra: one line with the install command, exit 2
    from gesturegen.corpora.tracking.track import track_videos

    cfg = load_config(args.config, args.set)
    report = track_videos(
        args.videos,
        args.out,
        cfg.tracking,
        quality_filter=not args.no_quality_filter,
        speaker=args.speaker,
        corpus=args.corpus_name,
        language=args.language,
        split_seed=args.split_seed,
        progress=not args.no_progress,
    )
    if len(report.failed_videos) == len(args.videos):
        raise UserError("; ".join(reason for _, reason in report.failed_videos))
    for line in report.lines():
        print(line)
    if not report.written:
        raise UserError(
            f"no clip written to {args.out} (all scenes too short or failing quality "
            "control; see above, or use --no-quality-filter)"
        )
    return 1 if report.failed_videos else 0
