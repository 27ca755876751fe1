"""``gesturegen study`` (being written: replaced by its real module)."""

from __future__ import annotations

import argparse

from gesturegen.errors import UserError

NAME = "study"
HELP = "human evaluation studies"


def add_arguments(p: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    raise UserError("gesturegen study is not built yet")
