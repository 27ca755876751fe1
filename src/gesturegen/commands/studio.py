"""``gesturegen studio`` (being written: replaced by its real module)."""

from __future__ import annotations

import argparse

from gesturegen.errors import UserError

NAME = "studio"
HELP = "the score editor in the browser"


def add_arguments(p: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    raise UserError("gesturegen studio is not built yet")
