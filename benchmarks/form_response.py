"""Do extent and wrist distance reach the motion? Size and place of edited strokes.

For every annotated test clip of a prepared dataset and each hand, every run of frames where
the hand's ``extent`` holds a class (at least 4 frames) is asked once as ``SMALL`` and once as
``LARGE``, every other group kept, and the two generations are compared on those runs: the
size of the wrist's path (the diagonal of its bounding box, the wrist taken relative to the
neck). The same for ``wrist_distance`` asked as ``D-KO`` (closest) and ``D-O`` (farthest): the
wrist's mean distance from the body centre. Prints, per hand, the median over runs of the
LARGE / SMALL and D-O / D-KO ratios beside the synthetic renderer's own ratios
(``EXTENT_SPAN`` and ``ZONE_RADIUS`` of :mod:`gesturegen.corpora.synthetic.paths`), which a
model that follows these groups would approach.

Then, with each clip's own labels (nothing edited), the same figures per class for the
generated motion beside the ground truth, and the mean wrist speed per phase class, generated
over ground truth: a model that moves the wrist during a stroke as the data does has a stroke
speed ratio near 1, whatever it makes of extent and wrist distance.

Usage::

    python benchmarks/form_response.py --run demo_out/run --data demo_out/data
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from gesturegen.corpora.synthetic.paths import BODY_CENTRE, EXTENT_SPAN, ZONE_RADIUS
from gesturegen.evaluation.clips import annotated_eval_clips
from gesturegen.evaluation.counterfactual import class_runs
from gesturegen.evaluation.evaluate import generation_request
from gesturegen.labels import LabelSchema
from gesturegen.pipeline import GesturePipeline
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, UPPER_BODY

NECK = UPPER_BODY.index("neck")
EDITS = {
    "extent": ("SMALL", "LARGE", EXTENT_SPAN["LARGE"] / EXTENT_SPAN["SMALL"]),
    "wrist_distance": ("D-KO", "D-O", ZONE_RADIUS["D-O"] / ZONE_RADIUS["D-KO"]),
}


def run_figure(group: str, wrist: np.ndarray) -> float:
    """Path size (extent) or mean distance from the body centre (wrist distance) of
    ``wrist (T, 3)``, relative to the neck."""
    if group == "extent":
        return float(np.linalg.norm(wrist.max(0) - wrist.min(0)))
    return float(np.linalg.norm(wrist - BODY_CENTRE, axis=1).mean())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default="demo_out/run")
    ap.add_argument("--data", default="demo_out/data")
    ap.add_argument("--split", default="test")
    args = ap.parse_args()
    pipe = GesturePipeline.from_checkpoint(args.run)
    cfg, schema, space = pipe.cfg, pipe.schema, pipe.motion_space
    clips = annotated_eval_clips(args.data, args.split, cfg, space, schema)
    sides = (("right", RIGHT_WRIST), ("left", LEFT_WRIST))
    ratios: dict[str, list[float]] = {f"{b}_{s}": [] for s, _ in sides for b in EDITS}
    own: dict[tuple[str, str, str], list[float]] = {}  # (group, class, "gen"/"gt") -> figures
    speed: dict[tuple[str, str], list[float]] = {}  # (side, phase) -> [gen, gt, frames]
    for clip in clips:
        request = dataclasses.replace(generation_request(pipe, clip, 0), timeline=None)
        labels = clip.labels.astype(np.float32)
        generated = pipe.generate_variants(request, labels[None])[0]
        truth = clip.gt_positions[: len(generated)]
        collect_own(schema, labels, generated, truth, sides, own, speed)
        for side, joint in sides:
            for base, (low, high, _) in EDITS.items():
                group = schema.group(f"{base}_{side}")
                names = [c.name for c in group.classes]
                runs = [r for r in class_runs(labels[group.index]) if r[1] - r[0] >= 4]
                if not runs:
                    continue
                tables = []
                for name in (low, high):
                    table = labels.copy()
                    for s, e, _ in runs:
                        table[group.index, s:e] = 1 + names.index(name)
                    tables.append(table)
                small, large = pipe.generate_variants(request, np.stack(tables))
                for s, e, _ in runs:
                    a = run_figure(base, small[s:e, joint] - small[s:e, NECK])
                    b = run_figure(base, large[s:e, joint] - large[s:e, NECK])
                    ratios[group.name].append(b / max(a, 1e-9))
    print("edited requests (every other group kept):")
    print(f"{'group':22s} {'asked':>14s} {'generated ratio':>16s} {'renderer':>9s} {'runs':>5s}")
    for name, values in ratios.items():
        if values:
            low, high, rendered = EDITS[name.rsplit("_", 1)[0]]
            print(
                f"{name:22s} {high + ' / ' + low:>14s} {np.median(values):16.3f} "
                f"{rendered:9.3f} {len(values):5d}"
            )
    print_own(own, speed)
    return 0


def collect_own(
    schema: LabelSchema,
    labels: np.ndarray,
    generated: np.ndarray,
    truth: np.ndarray,
    sides: tuple[tuple[str, int], ...],
    own: dict[tuple[str, str, str], list[float]],
    speed: dict[tuple[str, str], list[float]],
) -> None:
    """Add one clip's own-label figures: per run of an extent / wrist-distance class the
    figure of the generated and the true wrist, and per phase class the summed wrist speed."""
    for side, joint in sides:
        for base in EDITS:
            group = schema.group(f"{base}_{side}")
            for s, e, c in class_runs(labels[group.index]):
                if e - s < 4:
                    continue
                name = group.classes[c - 1].name
                for source, motion in (("gen", generated), ("gt", truth)):
                    figure = run_figure(base, motion[s:e, joint] - motion[s:e, NECK])
                    own.setdefault((group.name, name, source), []).append(figure)
        phase = schema.group(f"phase_{side}")
        ids = np.rint(labels[phase.index, 1:]).astype(int)
        gen_step, gt_step = (
            np.linalg.norm(np.diff(m[:, joint] - m[:, NECK], axis=0), axis=1)
            for m in (generated, truth)
        )
        for c, cls in enumerate(phase.classes, start=1):
            frames = ids == c
            if frames.any():
                sums = speed.setdefault((side, cls.name), [0.0, 0.0, 0.0])
                sums[0] += float(gen_step[frames].sum())
                sums[1] += float(gt_step[frames].sum())
                sums[2] += float(frames.sum())


def print_own(
    own: dict[tuple[str, str, str], list[float]], speed: dict[tuple[str, str], list[float]]
) -> None:
    """Print the own-label tables collected by :func:`collect_own`."""
    print("\nown labels, per class (median over runs; generated / ground truth):")
    print(f"{'group':22s} {'class':>8s} {'generated':>10s} {'truth':>8s} {'runs':>5s}")
    for group, name, source in sorted(own):
        if source == "gen":
            gen, gt = own[(group, name, "gen")], own[(group, name, "gt")]
            print(
                f"{group:22s} {name:>8s} {np.median(gen):10.4f} {np.median(gt):8.4f} {len(gen):5d}"
            )
    print("\nwrist speed per phase class, own labels (generated / ground truth):")
    print(f"{'hand':6s} {'phase':>10s} {'ratio':>7s} {'frames':>7s}")
    for (side, name), (gen, gt, n) in sorted(speed.items()):
        if gt > 0:
            print(f"{side:6s} {name:>10s} {gen / gt:7.3f} {int(n):7d}")


if __name__ == "__main__":
    raise SystemExit(main())
