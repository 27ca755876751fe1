"""``gesturegen analyze-features``: the paper's per-label variance analysis with a GEE test."""

from __future__ import annotations

import argparse
import logging

NAME = "analyze-features"
HELP = (
    "vary each label group over test intervals, measure the L1 distance to the original-"
    "label baseline, test per group (GEE, log link), plot"
)
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, metavar="RUN", help="trained run directory")
    p.add_argument("--data", required=True, metavar="DATA", help="prepared dataset")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--split",
        default="test",
        choices=("train", "val", "test"),
        help="split whose annotated clips are used (default: test)",
    )
    p.add_argument("--max-clips", type=int, metavar="N", help="at most N clips per corpus")
    p.add_argument(
        "--interval-s",
        type=float,
        default=20.0,
        metavar="S",
        help="interval length in seconds (default 20)",
    )
    p.add_argument(
        "--max-values",
        type=int,
        metavar="K",
        help="at most K altered values per group (default: all)",
    )
    p.add_argument("--seed", type=int, default=0, help="generation seed (default 0)")
    p.add_argument("--device", default="cpu", help="cpu or cuda (default: cpu)")
    p.add_argument("--batch-size", type=int, default=32, help="variants generated at once")


def run(args: argparse.Namespace) -> int:
    from gesturegen.evaluation.feature_analysis import analyze_features, stats_markdown

    result = analyze_features(
        args.checkpoint,
        args.data,
        args.out,
        split=args.split,
        max_clips=args.max_clips,
        interval_s=args.interval_s,
        max_values=args.max_values,
        seed=args.seed,
        device=args.device,
        batch_size=args.batch_size,
    )
    print(stats_markdown(result))
    for kind, path in result["files"].items():
        log.info("%s: %s", kind, path)
    return 0
