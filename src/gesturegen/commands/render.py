"""``gesturegen render``: draw a motion ``.npz`` (optionally beside another) as an MP4."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError
from gesturegen.io.motion_file import MotionFile, load_motion_npz
from gesturegen.render import RenderStyle, frame_captions, render_frames, write_video
from gesturegen.skeleton import UPPER_BODY, resample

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


def _captions(motion: MotionFile, enabled: bool) -> list[str] | None:
    if not enabled:
        return None
    return frame_captions(
        motion.n_frames, motion.fps, motion.words, motion.labels, motion.label_groups or None
    )


def _positions(motion: MotionFile, path: Path) -> np.ndarray:
    if motion.positions.shape[1] != UPPER_BODY.n_joints:
        raise UserError(
            f"{path}: has {motion.positions.shape[1]} joints, the renderer draws the "
            f"{UPPER_BODY.n_joints}-joint skeleton"
        )
    return motion.positions


def run(args: argparse.Namespace) -> int:
    if args.width < 64 or args.height < 64:
        raise UserError(
            f"--width/--height must be at least 64 pixels, got {args.width}x{args.height}"
        )
    motion = load_motion_npz(args.motion)
    positions = _positions(motion, args.motion)
    compare = compare_caps = None
    if args.compare is not None:
        other = load_motion_npz(args.compare)
        compare = _positions(other, args.compare)
        compare_caps = _captions(other, not args.no_captions)
        if abs(other.fps - motion.fps) > 1e-6:  # show both on the first motion's clock
            compare = resample(compare, other.fps, motion.fps)
            if compare_caps is not None:
                idx = np.minimum(
                    np.round(np.arange(len(compare)) * other.fps / motion.fps),
                    len(compare_caps) - 1,
                ).astype(int)
                compare_caps = [compare_caps[i] for i in idx]
    if args.audio is not None and not args.audio.is_file():
        raise UserError(f"{args.audio}: audio file not found")
    style = RenderStyle(width=args.width - args.width % 2, height=args.height - args.height % 2)
    n_frames = max(len(positions), 0 if compare is None else len(compare))
    frames = render_frames(
        positions,
        motion.fps,
        _captions(motion, not args.no_captions),
        title=args.title if args.title is not None else args.motion.stem,
        compare=compare,
        compare_captions=compare_caps,
        compare_title=(
            args.compare_title
            if args.compare_title is not None
            else args.compare.stem
            if args.compare
            else ""
        ),
        style=style,
    )
    write_video(args.out, frames, motion.fps, args.audio, n_frames=n_frames, progress=True)
    print(
        f"wrote {args.out} ({n_frames} frames, {n_frames / motion.fps:.2f} s at "
        f"{motion.fps:g} fps{', with audio' if args.audio else ''})"
    )
    return 0
