"""Single-group edits: does one label group, set to another class, move the motion?

For every annotated test clip of a prepared dataset and every categorical hand group with at
least two classes, the group is set to another class on each run of frames where it holds
one (as the ``set_class`` edit of :mod:`gesturegen.evaluation.counterfactual`, classes drawn
from a seeded cycle) and generated twice: with every other group kept as the clip has it, and
with the other groups *of the same hand* cleared (unannotated) on the edited frames. Prints per
group the share of edited frames, missed by the original generation, that the recogniser reads
as the requested class in each case (``changed_to_requested``), and the pooled share.

If clearing the companions moves the motion much more, the model follows the coherent label
combinations it was trained on rather than the one edited group.

    python benchmarks/single_group_edits.py --run demo_out/run --data demo_out/data
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from gesturegen.checkpoint import RunDir
from gesturegen.evaluation.clips import annotated_eval_clips, model_space, recognise
from gesturegen.evaluation.counterfactual import ClassCycle, class_runs, hand_groups
from gesturegen.evaluation.evaluate import generation_request
from gesturegen.labels import UNANNOTATED
from gesturegen.models.loaders import load_recognizer
from gesturegen.pipeline import GesturePipeline


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", default="demo_out/run")
    parser.add_argument("--data", default="demo_out/data")
    parser.add_argument("--split", default="test")
    args = parser.parse_args()
    run_dir, data_dir = args.run, args.data
    pipe = GesturePipeline.from_checkpoint(run_dir)
    cfg, schema, space = pipe.cfg, pipe.schema, pipe.motion_space
    rec = load_recognizer(RunDir(run_dir), cfg, space.n_joints)
    clips = annotated_eval_clips(data_dir, args.split, cfg, space, schema)
    hands = hand_groups(schema)
    rng = np.random.default_rng(0)
    res = {}
    for clip in clips:
        req = dataclasses.replace(generation_request(pipe, clip, 0), timeline=None)
        labels = clip.labels.astype(np.float32)
        for name in hands:
            g = schema.group(name)
            if g.n_classes < 2:
                continue
            side = name.rsplit("_", 1)[1]
            row = g.index
            runs = class_runs(labels[row])
            if not runs:
                continue
            cyc = ClassCycle(g.n_classes, rng)
            kept = labels.copy()
            cleared = labels.copy()
            mask = np.zeros(labels.shape[1], bool)
            for s, e, c in runs:
                new = cyc.draw(c)
                kept[row, s:e] = new
                cleared[row, s:e] = new
                mask[s:e] = True
            for other in hands:
                og = schema.group(other)
                if other != name and other.endswith(side):
                    cleared[og.index, mask] = UNANNOTATED
            tables = np.stack([labels, kept, cleared])
            pos = pipe.generate_variants(req, tables)
            recs = [recognise(rec, model_space(p, space)[1], schema) for p in pos]
            want = np.rint(kept[row]).astype(int)
            changed = mask & (np.rint(labels[row]).astype(int) != want)
            missed = changed & (recs[0][row] != want)
            for tag, r in (("kept", recs[1]), ("cleared", recs[2])):
                d = res.setdefault(name, {}).setdefault(tag, [0, 0])
                d[0] += int((r[row][missed] == want[missed]).sum())
                d[1] += int(missed.sum())
    print(f"{'group':24s} {'moved, others kept':>20s} {'moved, hand cleared':>20s}")
    tot = {"kept": [0, 0], "cleared": [0, 0]}
    for name, d in res.items():
        for k in d:
            tot[k][0] += d[k][0]
            tot[k][1] += d[k][1]
        print(
            f"{name:24s} {d['kept'][0] / max(1, d['kept'][1]):20.3f} {d['cleared'][0] / max(1, d['cleared'][1]):20.3f}  (n {d['kept'][1]})"
        )
    print(
        "all",
        tot["kept"][0] / max(1, tot["kept"][1]),
        tot["cleared"][0] / max(1, tot["cleared"][1]),
    )


if __name__ == "__main__":
    main()
