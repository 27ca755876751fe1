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
    for clip in clips:
        request = dataclasses.replace(generation_request(pipe, clip, 0), timeline=None)
        labels = clip.labels.astype(np.float32)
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
    print(f"{'group':22s} {'asked':>14s} {'generated ratio':>16s} {'renderer':>9s} {'runs':>5s}")
    for name, values in ratios.items():
        if values:
            low, high, rendered = EDITS[name.rsplit("_", 1)[0]]
            print(
                f"{name:22s} {high + ' / ' + low:>14s} {np.median(values):16.3f} "
                f"{rendered:9.3f} {len(values):5d}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
