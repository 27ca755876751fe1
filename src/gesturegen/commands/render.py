"""``gesturegen render``: draw a motion ``.npz`` (optionally beside another) as an MP4."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "render"
HELP = "render a motion .npz as a front-view stick-figure video (audio, captions, comparison)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("motion", type=Path, help="motion .npz (from generate, or a corpus clip)")
    p.add_argument("--out", type=Path, required=True, help="output video, e.g. OUT.mp4")
    p.add_argument("--audio", type=Path, help="audio to mux in (wav, mp3, ...)")
    p.add_argument("--compare", type=Path, help="second motion .npz shown on the right")
    p.add_argument("--title", default=None, help="title of the first panel (default: file name)")
    p.add_argument("--compare-title", default=None, help="title of the second panel")
    p.add_argument("--width", type=int, default=640, help="panel width in pixels (default 640)")
    p.add_argument("--height", type=int, default=480, help="panel height in pixels (default 480)")
    p.add_argument("--no-captions", action="store_true", help="do not show words and labels")


def run(args: argparse.Namespace) -> int:
    from gesturegen.render import render_motion_file

    video = render_motion_file(
        args.motion,
        args.out,
        audio=args.audio,
        compare=args.compare,
        title=args.title,
        compare_title=args.compare_title,
        width=args.width,
        height=args.height,
        captions=not args.no_captions,
        progress=True,
    )
    print(video.summary())
    return 0
