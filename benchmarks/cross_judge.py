"""Counterfactual control with every run's generator scored by every run's judge.

The seeds of one configuration differ in their generators and in their judges (each run's
``recognizer.safetensors``, the evaluation recogniser). To tell the two apart, each run's
generator is evaluated once with each run's judge (a copy of the generator's run with the other
judge's weights; the ceiling is recomputed with that judge), and the counterfactual accuracy
on the hand groups and the hand groups at >= 0.8 x the ceiling are printed as a matrix: a row
that is low under every judge is a weaker generator, a column low for every generator a
stricter judge. The runs must share one prepared dataset (e.g. the seeds of
``benchmarks/control_seeds.py --from-demo``).

Usage::

    python benchmarks/cross_judge.py DATA RUN0 RUN1 [RUN2 ...] [--split test] [--work DIR]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from gesturegen.evaluation.counterfactual import hand_groups
from gesturegen.evaluation.evaluate import evaluate
from gesturegen.labels import load_schema
from gesturegen.models.builders import RECOGNIZER

BAR = 0.8  # issue 11: counterfactual accuracy >= 0.8 x the ceiling


def judged(run: Path, judge: Path, data: Path, split: str, work: Path) -> tuple[float, int, int]:
    """(counterfactual accuracy on the hand groups, groups >= BAR x ceiling, groups scored) of
    ``run``'s generator under ``judge``'s recogniser."""
    copy = work / f"{run.name}_{judge.name}"
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("state", "tb", "logs"))
    weights = f"{RECOGNIZER}.safetensors"
    shutil.copyfile(judge / weights, copy / weights)
    report = evaluate(copy, data, split=split, diversity_repeats=1, progress=False)
    shutil.rmtree(copy, ignore_errors=True)
    passed = scored = 0
    accuracy = []
    for corpus in report["corpora"].values():
        cf = corpus["rows"]["model"].get("counterfactual_control")
        if not cf:
            continue
        accuracy.append(cf["hand_groups"]["accuracy"])
        for group in hand_groups(load_schema()):
            sc = cf["per_group"].get(group)
            if sc and sc["ceiling"] and not group.startswith("gesture_position"):
                scored += 1
                passed += sc["accuracy"] >= BAR * sc["ceiling"]
    if not accuracy:
        raise SystemExit(f"{run}: no annotated {split} clips to score")
    return sum(accuracy) / len(accuracy), passed, scored


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path, help="the prepared dataset the runs were trained on")
    ap.add_argument("runs", type=Path, nargs="+", help="trained runs (two or more)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--work", type=Path, default=None, help="folder for the copies (temporary)")
    args = ap.parse_args(argv)
    if len(args.runs) < 2:
        print("cross_judge: give two or more runs", file=sys.stderr)
        return 2
    for run in args.runs:
        for name in ("generator", RECOGNIZER):
            if not (run / f"{name}.safetensors").is_file():
                print(f"cross_judge: {run}: no {name}.safetensors", file=sys.stderr)
                return 2
    with tempfile.TemporaryDirectory(dir=args.work) as tmp:
        work = Path(tmp)
        print("counterfactual accuracy, hand groups (groups >= 0.8 x ceiling, position aside)")
        print("generator \\ judge | " + " | ".join(r.name for r in args.runs))
        for run in args.runs:
            cells = []
            for judge in args.runs:
                acc, passed, scored = judged(run, judge, args.data, args.split, work)
                cells.append(f"{acc:.3f} ({passed}/{scored})")
            print(f"{run.name} | " + " | ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
