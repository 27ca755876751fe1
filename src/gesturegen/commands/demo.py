"""``gesturegen demo``: the whole pipeline on the embedded synthetic corpora."""

from __future__ import annotations

import argparse
import logging
import time

NAME = "demo"
HELP = "synth -> prepare -> train -> generate (original + edited labels) -> render, in DIR"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="demo_out", metavar="DIR", help="output folder (demo_out)")
    p.add_argument("--config", help="experiment YAML or packaged name (default: tiny)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a config value"
    )
    p.add_argument("--quick", action="store_true", help="a smaller corpus (a smoke run)")


def run(args: argparse.Namespace) -> int:
    from gesturegen.experiments.demo import run_demo

    t = time.perf_counter()
    rep = run_demo(args.out, args.config, tuple(args.set), quick=args.quick)
    print(
        f"demo finished in {time.perf_counter() - t:.0f} s; results in {rep.out}/ "
        f"(see {rep.out / 'README.md'})"
    )
    for path, desc in rep.files:
        print(f"  {path}: {desc}")
    return 0
