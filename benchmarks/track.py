"""Benchmark ``gesturegen track``: frames per second of MediaPipe Holistic tracking.

Builds a video from a real photo of a person (scikit-image's ``astronaut``, else matplotlib's
``grace_hopper``) panned left and right, then runs the tracking stage of ``gesturegen track``
on it (decoding, scene cuts, MediaPipe Holistic with ``model_complexity=1``) and the rest
(mapping to 53 joints, smoothing, quality control) and prints::

    track 512x512, 150 frames, 2 cores: holistic 19.3 frames/s, decode+cuts+holistic 18.1
    frames/s, mapping+QC 25000 frames/s (0.77x real time at 25 fps)

Needs the tracking extra (``pip install "gesturegen[tracking]"``). The reference machine has
2 CPU cores; ``--cores N`` pins the process to the first N cores (Linux).

Usage: ``python benchmarks/track.py [--frames 150] [--fps 25] [--scale 1.0] [--cores 2]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def person_photo() -> tuple[np.ndarray, str]:
    """A real photo of a person ``(H, W, 3)`` uint8 and its name."""
    try:
        from skimage import data

        return np.asarray(data.astronaut()), "astronaut"
    except ImportError:
        import matplotlib.cbook as cbook
        import matplotlib.image as mimage

        img = mimage.imread(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))
        return np.asarray(img)[:592, :512], "grace_hopper"


def make_video(path: Path, photo: np.ndarray, n: int, fps: float, scale: float) -> tuple[int, int]:
    """Write ``n`` frames of the photo panned by up to 10 % of its width; returns (w, h)."""
    import imageio_ffmpeg

    if scale != 1.0:
        from PIL import Image

        h, w = photo.shape[:2]
        size = (int(w * scale) // 16 * 16, int(h * scale) // 16 * 16)
        photo = np.asarray(Image.fromarray(photo).resize(size, Image.BILINEAR))
    h, w = photo.shape[:2]
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, ffmpeg_log_level="error")
    writer.send(None)
    for i in range(n):
        shift = int(round(0.1 * w * np.sin(2 * np.pi * i / max(n, 1))))
        writer.send(np.ascontiguousarray(np.roll(photo, shift, axis=1)))
    writer.close()
    return w, h


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150, help="frames to track (default 150)")
    ap.add_argument("--fps", type=float, default=25.0, help="video frame rate (default 25)")
    ap.add_argument("--scale", type=float, default=1.0, help="resize the photo (PIL) first")
    ap.add_argument("--cores", type=int, default=2, help="pin to this many cores (0: no pin)")
    args = ap.parse_args()
    if args.cores and hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))[: args.cores]
        os.sched_setaffinity(0, cores)
    n_cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()

    from gesturegen.config import TrackingConfig
    from gesturegen.corpora.tracking.holistic import HolisticTracker
    from gesturegen.corpora.tracking.mapping import map_landmarks
    from gesturegen.corpora.tracking.quality import quality_report
    from gesturegen.corpora.tracking.track import track_video
    from gesturegen.errors import UserError

    cfg = TrackingConfig()
    try:
        tracker = HolisticTracker(cfg)
    except UserError as exc:
        print(f"benchmarks/track.py: {exc}", file=sys.stderr)
        return 2
    photo, name = person_photo()
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / f"{name}.mp4"
        w, h = make_video(video, photo, args.frames, args.fps, args.scale)
        with tracker:
            tracker.process(photo[:h, :w])  # warm-up: graph start and model load
            tracker.reset()
            tracked = track_video(video, cfg, tracker, progress=False)
    n = len(tracked.landmarks)
    start = time.perf_counter()
    motion = map_landmarks(tracked.landmarks, cfg.smooth_window)
    quality_report(motion.positions, motion.confidence, tracked.info.fps, cfg)
    post = time.perf_counter() - start
    holistic_fps = n / tracked.tracking_seconds
    wall_fps = n / tracked.wall_seconds
    print(
        f"track {w}x{h} ({name}), {n} frames, {n_cores} cores: holistic {holistic_fps:.1f} "
        f"frames/s, decode+cuts+holistic {wall_fps:.1f} frames/s, mapping+QC "
        f"{n / max(post, 1e-9):.0f} frames/s ({wall_fps / tracked.info.fps:.2f}x real time "
        f"at {tracked.info.fps:g} fps)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
