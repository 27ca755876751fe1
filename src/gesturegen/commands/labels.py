"""``gesturegen labels``: print the label schema."""

from __future__ import annotations

import argparse
import json

from gesturegen.labels import load_schema

NAME = "labels"
HELP = "print the 17-group label schema as a table (or --json)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine-readable JSON")


def run(args: argparse.Namespace) -> int:
    schema = load_schema()
    if args.json:
        print(json.dumps(schema.to_json(), indent=2, ensure_ascii=False))
        return 0
    print(f"{'#':>2}  {'group':<24} {'kind':<11} classes (id name = gloss)")
    for g in schema.groups:
        if not g.categorical:
            desc = "float in [0,1]: ramp around entity/position labels; -1 unannotated"
        else:
            desc = ", ".join(
                f"{c.id} {c.name}" + (f"={c.gloss}" if c.gloss != c.name else "") for c in g.classes
            )
        print(f"{g.index:>2}  {g.name:<24} {g.kind:<11} {desc}")
    print("values per frame: -1 unannotated, 0 annotated/none, 1..C class id")
    return 0
