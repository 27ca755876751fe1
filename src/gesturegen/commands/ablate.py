"""``gesturegen ablate``: train and evaluate the paper's four ablation variants."""

from __future__ import annotations

import argparse
import logging

NAME = "ablate"
HELP = (
    "train + evaluate full / without features / without aPN / without both "
    "(same seed and budget) and write ablation.csv + ablation.md"
)
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, metavar="DATA", help="prepared dataset")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (resumable)")
    p.add_argument("--config", help="base experiment YAML, or a packaged name (tiny, paper)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a base config value, e.g. train.generator.epochs=50",
    )
    p.add_argument(
        "--split",
        default="test",
        choices=("train", "val", "test"),
        help="split to evaluate (default: test)",
    )
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    p.add_argument("--max-clips", type=int, metavar="N", help="at most N clips per corpus")
    p.add_argument("--device", default="cpu", help="evaluation device (default: cpu)")


def run(args: argparse.Namespace) -> int:
    from gesturegen.experiments.ablation import run_ablation

    result = run_ablation(
        args.data,
        args.out,
        args.config,
        args.set,
        split=args.split,
        seed=args.seed,
        max_clips=args.max_clips,
        device=args.device,
    )
    print(result["table"])
    log.info("ablation: %s, %s", result["csv"], result["markdown"])
    return 0
