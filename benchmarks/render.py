"""Rendering speed: stick-figure frames per second at 640x480 (single and side by side).

Usage: ``python benchmarks/render.py [--frames 300] [--encode] [--png FRAME.png]``. Prints one
line per figure, e.g. ``render 640x480 single: 512.3 frames/s``. ``--encode`` also times the
whole path into an H.264 file (drawing + ffmpeg).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from gesturegen.labels import load_schema
from gesturegen.records import WordTiming
from gesturegen.render import RenderStyle, frame_captions, render_frames, write_video
from gesturegen.skeleton import UPPER_BODY, template_pose


def demo_motion(n_frames: int, fps: float = 15.0, phase: float = 0.0) -> np.ndarray:
    """Rest pose with both forearms and hands swinging: ``(T, 53, 3)``."""
    pos = np.repeat(template_pose()[None].astype(np.float64), n_frames, 0)
    t = np.arange(n_frames) / fps
    for side, sign in (("left", 1.0), ("right", -1.0)):
        elbow = UPPER_BODY.index(f"{side}_elbow")
        part = UPPER_BODY.parts[f"{side}_hand"]
        below = [UPPER_BODY.index(f"{side}_wrist"), *range(part.start, part.stop)]
        lift = 0.06 * (1 + np.sin(2 * np.pi * 0.7 * t + phase + (sign > 0)))
        pos[:, below, 1] += lift[:, None]
        pos[:, below, 0] += sign * 0.03 * np.sin(2 * np.pi * 0.4 * t + phase)[:, None]
        pos[:, elbow, 1] += 0.4 * lift
    return pos.astype(np.float32)


def _captions(n: int, fps: float) -> list[str]:
    schema = load_schema()
    labels = np.full((schema.n_groups, n), -1, np.float32)
    labels[schema.group("phase_right").index] = 0
    labels[schema.group("phase_right").index, n // 4 : n // 2] = schema.encode(
        "phase_right", "stroke"
    )
    words = [WordTiming(k * 0.4, k * 0.4 + 0.35, f"word{k}") for k in range(int(n / fps / 0.4))]
    return frame_captions(n, fps, words, labels)


def _rate(make_frames) -> float:  # noqa: ANN001
    start = time.perf_counter()
    count = sum(1 for _ in make_frames())
    return count / (time.perf_counter() - start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--encode", action="store_true", help="also time drawing + H.264 encoding")
    p.add_argument("--png", type=Path, help="save one side-by-side frame as PNG")
    args = p.parse_args()
    fps, n = 15.0, args.frames
    a, b = demo_motion(n), demo_motion(n, phase=1.0)
    caps = _captions(n, fps)
    style = RenderStyle(width=640, height=480)
    single = _rate(lambda: render_frames(a, fps, caps, "generated", style=style))
    print(f"render 640x480 single: {single:.1f} frames/s")
    both = _rate(lambda: render_frames(a, fps, caps, "generated", b, caps, "reference", style))
    print(f"render 2x640x480 side by side: {both:.1f} frames/s")
    if args.encode:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            write_video(Path(tmp) / "b.mp4", render_frames(a, fps, caps, "g", style=style), fps)
            print(f"render+encode 640x480 single: {n / (time.perf_counter() - start):.1f} frames/s")
    if args.png:
        from PIL import Image

        frame = list(render_frames(a[:40], fps, caps, "generated", b[:40], caps, "reference"))[-1]
        Image.fromarray(frame).save(args.png)
        print(f"saved {args.png}")


if __name__ == "__main__":
    main()
