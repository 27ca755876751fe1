"""``gesturegen config show|write NAME``: print or copy a packaged experiment config."""

from __future__ import annotations

import argparse
from pathlib import Path

from gesturegen.config import PACKAGED_CONFIGS, packaged_config_text
from gesturegen.errors import UserError
from gesturegen.runtime import atomic_write_text

NAME = "config"
HELP = (
    f"print a packaged experiment config ({', '.join(PACKAGED_CONFIGS)}) or write a copy of "
    "it to edit"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="config_action", metavar="ACTION", required=True)
    show = sub.add_parser("show", help="print the packaged config NAME (YAML)")
    show.add_argument(
        "name", choices=PACKAGED_CONFIGS, metavar="NAME", help=" | ".join(PACKAGED_CONFIGS)
    )
    write = sub.add_parser("write", help="write the packaged config NAME to OUT.yaml")
    write.add_argument(
        "name", choices=PACKAGED_CONFIGS, metavar="NAME", help=" | ".join(PACKAGED_CONFIGS)
    )
    write.add_argument("out", type=Path, metavar="OUT.yaml", help="file to write")
    write.add_argument("--force", action="store_true", help="overwrite OUT.yaml if it exists")


def run(args: argparse.Namespace) -> int:
    text = packaged_config_text(args.name)
    if args.config_action == "show":
        print(text, end="")
        return 0
    out: Path = args.out
    if out.is_dir():
        raise UserError(f"{out}: is a directory")
    if out.exists() and not args.force:
        raise UserError(f"{out}: exists (use --force to overwrite)")
    if not out.parent.is_dir():
        raise UserError(f"{out.parent}: folder not found")
    atomic_write_text(out, text)
    print(f"wrote {out} (packaged config {args.name})")
    return 0
