"""Which edited requests does a model fail to obey? Counterfactual control per requested class.

Generates every annotated clip of a split under the counterfactual edits of ``gesturegen
evaluate`` (same edits, same seed: :func:`gesturegen.evaluation.counterfactual.
counterfactual_cases`), recognises the results with the run's recogniser (the judge) and
prints, per named group, the frames each edit changed as a confusion matrix: rows the
requested class, columns the recognised one, with the share obeyed per requested class
(:func:`~gesturegen.evaluation.counterfactual.edited_confusion`) and, beside it, the judge's
recall of that class on the ground truth of the same clips (a class the judge never sees in
real motion cannot be scored as obeyed). Also the edited accuracy per group and edit kind.

Usage::

    python benchmarks/counterfactual_confusion.py demo_out/run demo_out/data \\
        [--groups phase_right,phrase_right] [--split test] [--draws 1] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from gesturegen.checkpoint import RunDir
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import annotated_eval_clips, model_space, recognise
from gesturegen.evaluation.counterfactual import (
    EDIT_KINDS,
    counterfactual_cases,
    edited_confusion,
    retime_frames,
    score_counterfactual,
)
from gesturegen.evaluation.evaluate import generation_request
from gesturegen.models.loaders import load_recognizer
from gesturegen.pipeline import GesturePipeline


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("data", type=Path)
    p.add_argument("--groups", default="phase_left,phase_right,phrase_left,phrase_right")
    p.add_argument("--split", default="test")
    p.add_argument("--draws", type=int, default=1, help="set_class edits per group and clip")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    try:
        pipe = GesturePipeline.from_checkpoint(args.run)
        schema, space = pipe.schema, pipe.motion_space
        recognizer = load_recognizer(RunDir(args.run), pipe.cfg, space.n_joints)
        if recognizer is None:
            raise UserError(f"{args.run}: no recogniser")
        clips = annotated_eval_clips(args.data, args.split, pipe.cfg, space, schema)
        groups = [schema.group(g).name for g in filter(None, args.groups.split(","))]
    except (UserError, FileNotFoundError, KeyError) as exc:
        print(exc)
        return 2
    if not clips:
        print(f"{args.data}: no annotated clips in the {args.split} split")
        return 2
    requests = [
        dataclasses.replace(generation_request(pipe, c, args.seed), timeline=None) for c in clips
    ]

    def generate_tables(i: int, tables: np.ndarray) -> np.ndarray:
        return pipe.generate_variants(requests[i], tables)

    def recognise_positions(positions: np.ndarray) -> np.ndarray:
        return recognise(recognizer, model_space(positions, space)[1], schema)

    labels = [c.labels for c in clips]
    shift = retime_frames(pipe.cfg.data.fps)
    cases = counterfactual_cases(
        generate_tables, recognise_positions, labels, schema, args.seed, args.draws, shift
    )
    every = [c for kind in EDIT_KINDS for c in cases[kind]]
    truth = [recognise(recognizer, c.gt_directions, schema) for c in clips]
    print(f"{len(clips)} {args.split} clips, {len(every)} edited generations")
    for name in groups:
        g = schema.group(name)
        classes = ["none"] + [c.name for c in g.classes]
        matrix = edited_confusion(every, schema, name)
        gt_req = np.concatenate(
            [np.rint(lab[g.index, : len(t[g.index])]) for lab, t in zip(labels, truth)]
        )
        gt_got = np.concatenate(
            [np.rint(t[g.index, : lab.shape[1]]) for lab, t in zip(labels, truth)]
        )
        kinds = {
            kind: score_counterfactual(cases[kind], schema, [name]).get(name, {})
            for kind in EDIT_KINDS
        }
        print(
            f"\n{name}: edited accuracy by kind "
            + ", ".join(
                f"{k} {v['edited_accuracy']:.2f}" for k, v in kinds.items() if v.get("n_edited")
            )
        )
        used = [k for k in range(len(classes)) if matrix[k].sum() or matrix[:, k].sum()]
        print(
            "  requested        n  obeyed  GT recall | recognised: "
            + " ".join(classes[k] for k in used)
        )
        for k in used:
            n = int(matrix[k].sum())
            on_gt = gt_req == k
            recall = f"{(gt_got[on_gt] == k).mean():.2f}" if on_gt.any() else "  - "
            obeyed = f"{matrix[k, k] / n:.2f}" if n else "  - "
            row = " ".join(f"{v:4d}" for v in matrix[k, used])
            print(f"  {classes[k]:>12s} {n:5d}  {obeyed}    {recall}    | {row}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
