"""Does the generated stroke take its practice's path? The wrist's path per practice class.

Generates annotated clips of a split under their *own* labels and, for every stroke run of
one hand (``phase_HAND == stroke``, at least 4 frames), measures the wrist's path in the
ground truth and in the generation over the same frames:

* ``path``: its length (m); ``size``: its bounding-box diagonal (m);
* ``straight``: the distance from its first to its last point over its length (1: a straight
  push, near 0: a tap or a wobble that comes back);
* ``dir``: the unit vector from its first to its last point (x toward the speaker's left, y
  up, z forward).

Printed per practice class of the run's first frame (ground truth | generated), then the mean
cosine between the generated and the true direction over all runs and the nearest-centroid
accuracy: the share of runs whose generated direction is closer to the true mean direction of
its own class than to any other class's (chance is about one over the number of classes). A
model whose practice label steers the arm draws each class's own path; one that draws a
single generic stroke has the same ``dir`` in every row.

Usage::

    python benchmarks/stroke_paths.py demo_out/run demo_out/data [--split train]
        [--hand right] [--max-clips 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from gesturegen.config import ConfigError
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import annotated_eval_clips
from gesturegen.evaluation.evaluate import generation_request
from gesturegen.pipeline import GesturePipeline
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST

MIN_FRAMES = 4


def path_figures(wrist: np.ndarray) -> np.ndarray:
    """``wrist (n, 3)`` -> ``[path, straight, size, dir_x, dir_y, dir_z]``."""
    length = float(np.linalg.norm(np.diff(wrist, axis=0), axis=1).sum())
    net = wrist[-1] - wrist[0]
    span = float(np.linalg.norm(net))
    size = float(np.linalg.norm(wrist.max(0) - wrist.min(0)))
    return np.array([length, span / max(length, 1e-9), size, *(net / max(span, 1e-9))])


def stroke_runs(stroke: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of every run of True frames at least :data:`MIN_FRAMES` long."""
    runs, t, n = [], 0, len(stroke)
    while t < n:
        if not stroke[t]:
            t += 1
            continue
        s = t
        while t < n and stroke[t]:
            t += 1
        if t - s >= MIN_FRAMES:
            runs.append((s, t))
    return runs


def class_centroids(rows: list[tuple[str, np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
    """Per class, the unit mean of its runs' true directions."""
    centroids = {}
    for c in sorted({c for c, _, _ in rows}):
        mean = np.mean([t[3:] for k, t, _ in rows if k == c], axis=0)
        centroids[c] = mean / max(float(np.linalg.norm(mean)), 1e-9)
    return centroids


def nearest_centroid(rows: list[tuple[str, np.ndarray, np.ndarray]], truth: bool = False) -> float:
    """Share of runs whose generated direction (``truth``: the true one, the ceiling the class
    means allow) is nearest (cosine) to the true mean direction of its own class."""
    centroids = class_centroids(rows)
    pick = 1 if truth else 2
    hits = [max(centroids, key=lambda k: float(centroids[k] @ r[pick][3:])) == r[0] for r in rows]
    return float(np.mean(hits))


def centroid_cosine(rows: list[tuple[str, np.ndarray, np.ndarray]], truth: bool = False) -> float:
    """Mean cosine of each run's generated (``truth``: true) direction with its own class's
    true mean direction: how far the class means explain a run's path."""
    centroids = class_centroids(rows)
    pick = 1 if truth else 2
    return float(np.mean([float(centroids[r[0]] @ r[pick][3:]) for r in rows]))


def open_clips(
    run: Path, data: Path, split: str, max_clips: int
) -> tuple[GesturePipeline, list] | str:
    """The run's pipeline and the first ``max_clips`` annotated clips of ``split``, or the one
    line to print before exiting with 2 (bad run or data, no annotated clips)."""
    try:
        pipe = GesturePipeline.from_checkpoint(run)
        clips = annotated_eval_clips(data, split, pipe.cfg, pipe.motion_space, pipe.schema)
    except (UserError, ConfigError, FileNotFoundError) as exc:
        return str(exc)
    clips = clips[: max(max_clips, 1)]
    if not clips:
        return f"{data}: no annotated clips in the {split} split"
    return pipe, clips


def own_label_motion(pipe: GesturePipeline, clip) -> np.ndarray:
    """``(T, J, 3)`` positions generated for ``clip`` under its own labels (no timeline)."""
    request = dataclasses.replace(generation_request(pipe, clip, 0), timeline=None)
    return pipe.generate_variants(request, clip.labels[None].astype(np.float32))[0]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("data", type=Path)
    p.add_argument("--split", default="train")
    p.add_argument("--hand", choices=("right", "left"), default="right")
    p.add_argument("--max-clips", type=int, default=10)
    args = p.parse_args(argv)
    opened = open_clips(args.run, args.data, args.split, args.max_clips)
    if isinstance(opened, str):
        print(opened)
        return 2
    pipe, clips = opened
    schema = pipe.schema
    practice = schema.group(f"practice_{args.hand}")
    phase = schema.group(f"phase_{args.hand}")
    stroke_id = [c.name for c in phase.classes].index("stroke") + 1
    names = ["none"] + [c.name for c in practice.classes]
    joint = RIGHT_WRIST if args.hand == "right" else LEFT_WRIST
    rows: list[tuple[str, np.ndarray, np.ndarray]] = []
    for clip in clips:
        generated = own_label_motion(pipe, clip)
        n = min(len(generated), len(clip.gt_positions), clip.labels.shape[1])
        stroke = np.rint(clip.labels[phase.index, :n]) == stroke_id
        classes = np.rint(clip.labels[practice.index, :n]).astype(int)
        for s, t in stroke_runs(stroke):
            if classes[s] < 0:
                continue
            truth = path_figures(clip.gt_positions[s:t, joint])
            made = path_figures(generated[s:t, joint])
            rows.append((names[classes[s]], truth, made))
    if not rows:
        print(f"no {args.hand}-hand stroke runs in {len(clips)} clips")
        return 2
    print(
        f"{len(rows)} {args.hand}-hand stroke runs in {len(clips)} {args.split} clips of "
        f"{args.data}, generated under their own labels by {args.run}"
    )

    def fmt(v: np.ndarray) -> str:
        return f"{v[0]:.3f} {v[1]:.2f} {v[2]:.3f} ({v[3]:+.2f},{v[4]:+.2f},{v[5]:+.2f})"

    print(f"{'practice':>18s}   n | truth: path straight size dir | generated: the same")
    for c in sorted({c for c, _, _ in rows}, key=lambda k: -sum(r[0] == k for r in rows)):
        mine = [r for r in rows if r[0] == c]
        truth = np.mean([r[1] for r in mine], axis=0)
        made = np.mean([r[2] for r in mine], axis=0)
        print(f"{c:>18s} {len(mine):3d} | {fmt(truth)} | {fmt(made)}")
    cos = np.mean([float(t[3:] @ g[3:]) for _, t, g in rows])
    print(f"mean cosine, generated vs true direction of the same run: {cos:.3f}")
    print(
        f"mean cosine with the own class's true mean direction: generated "
        f"{centroid_cosine(rows):.3f}, truth {centroid_cosine(rows, truth=True):.3f}"
    )
    n_classes = len({c for c, _, _ in rows})
    print(
        f"nearest-centroid accuracy of the generated direction: {nearest_centroid(rows):.3f} "
        f"(the true direction's: {nearest_centroid(rows, truth=True):.3f}; chance about "
        f"{1 / n_classes:.3f}, {n_classes} classes)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
