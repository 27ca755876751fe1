"""``gesturegen evaluate``: FGD, Diversity, MAJE, beat consistency and control accuracy."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from gesturegen.errors import UserError

NAME = "evaluate"
HELP = "evaluate a trained run on a split: metrics per corpus into REPORT.json + a table"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, metavar="RUN", help="trained run directory")
    p.add_argument("--data", required=True, metavar="DATA", help="prepared dataset")
    p.add_argument(
        "--split",
        default="test",
        choices=("train", "val", "test"),
        help="split to evaluate (default: test)",
    )
    p.add_argument("--out", required=True, metavar="REPORT.json", help="report to write")
    p.add_argument("--max-clips", type=int, metavar="N", help="at most N clips per corpus")
    p.add_argument("--seed", type=int, default=0, help="generation and pairing seed (default 0)")
    p.add_argument("--device", default="cpu", help="cpu or cuda (default: cpu)")
    p.add_argument(
        "--temperature",
        type=float,
        default=0.0,
        metavar="T",
        help="sample the label and speaker latents at T (default 0: their means)",
    )
    p.add_argument(
        "--takes",
        type=int,
        default=1,
        metavar="K",
        help="generate every clip K times (seeds SEED..SEED+K-1) and report the diversity "
        "across seeds (default 1: off)",
    )
    p.add_argument(
        "--counterfactual-draws",
        type=int,
        default=1,
        metavar="D",
        help="counterfactual control: edits that set each hand group to another class, per "
        "annotated clip (default 1; 0: off)",
    )
    p.add_argument(
        "--diversity-repeats",
        type=int,
        default=100,
        metavar="R",
        help="diversity draws of 1000 pairs for the spread (default 100)",
    )


def run(args: argparse.Namespace) -> int:
    from gesturegen.evaluation.evaluate import evaluate, write_report
    from gesturegen.evaluation.report import counterfactual_table, evaluation_table

    out = Path(args.out)
    if out.suffix != ".json":
        raise UserError(f"{out}: --out must end in .json")
    if out.is_dir():
        raise UserError(f"{out}: is a directory")
    report = evaluate(
        args.checkpoint,
        args.data,
        split=args.split,
        seed=args.seed,
        max_clips=args.max_clips,
        device=args.device,
        diversity_repeats=args.diversity_repeats,
        temperature=args.temperature,
        takes=args.takes,
        counterfactual_draws=args.counterfactual_draws,
    )
    write_report(out, report)
    print(evaluation_table(report, name=Path(args.checkpoint).name or "model"))
    table = counterfactual_table(report)
    if table:
        print(table)
    log.info("report: %s", out)
    return 0
