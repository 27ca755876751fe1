"""The ``gesturegen`` command line: argparse dispatch to one module per subcommand.

No logic lives here. Bad input (:class:`UserError`, config errors, label errors, missing files)
ends with one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from gesturegen import __version__
from gesturegen.config import ConfigError
from gesturegen.errors import UserError
from gesturegen.labels import LabelError

COMMANDS = (
    "labels",
    "synth",
    "prepare",
    "train",
    "generate",
    "evaluate",
    "ablate",
    "analyze_features",
    "render",
    "demo",
    "import_data",
    "track",
    "transcribe",
    "serve",
    "studio",
    "study",
    "config",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gesturegen",
        description="Controllable co-speech gesture synthesis: speech + labels -> 3D motion.",
    )
    parser.add_argument("--version", action="version", version=f"gesturegen {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = importlib.import_module(f"gesturegen.commands.{name}")
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(message)s" if args.verbose else "%(message)s",
    )
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except (UserError, ConfigError, LabelError) as exc:
        print(f"gesturegen {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(
            f"gesturegen {args.command}: error: {exc.filename or exc}: file not found",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"gesturegen {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
