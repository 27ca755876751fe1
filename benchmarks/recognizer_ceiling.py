"""The label recogniser's ceiling: its accuracy on the ground truth of annotated clips.

Scores the recogniser of a run (``RUN/recognizer.safetensors``; the generator is not needed)
on every annotated clip of one split of a prepared dataset, the way ``gesturegen evaluate``
computes its ``ceiling`` (whole clips, every annotated frame, class 0 "none" included), and
prints the accuracy per hand group. With ``--confusion`` it also prints, per named group, how
the errors split (a gesture called "none", "none" called a gesture, one class called another,
errors within two frames of a label change) and the confusion matrix. With ``--codec`` it
also scores the run's motion codec: the same ground truth encoded, quantised and decoded by
``RUN/codec.safetensors`` (:func:`codec_reconstruction`), which bounds what a generator that
decodes through this codec can show the recogniser.

To measure a corpus or recogniser change without training a generator, train the embedder
stage alone (it trains the recogniser; ``loss.control=0`` skips the guide)::

    gesturegen train RUN --data DATA --config CONFIG --stage embedder --set loss.control=0 \\
        --set train.seed=0
    python benchmarks/recognizer_ceiling.py RUN DATA [--split test] \\
        [--confusion wrist_distance_left,extent_left] [--clips ID,ID] [--codec]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gesturegen.checkpoint import RunDir
from gesturegen.data.motion_space import MotionSpace
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import annotated_eval_clips, recognise
from gesturegen.evaluation.counterfactual import hand_groups
from gesturegen.labels import load_schema
from gesturegen.metrics.control import confusion_matrix, per_group_control
from gesturegen.models.loaders import load_codec, load_recognizer


def error_split(requested: np.ndarray, recognised: np.ndarray) -> dict[str, int]:
    """How the errors of one group's ``(T,)`` rows split (unannotated ``-1`` frames left out)."""
    r, p = np.rint(requested).astype(int), np.rint(recognised).astype(int)
    keep = r >= 0
    r, p = r[keep], p[keep]
    wrong = r != p
    near = np.zeros(len(r), bool)
    for k in np.flatnonzero(np.diff(r) != 0):
        near[max(k - 1, 0) : k + 3] = True
    return {
        "frames": len(r),
        "errors": int(wrong.sum()),
        "gesture_called_none": int(((r > 0) & (p == 0)).sum()),
        "none_called_gesture": int(((r == 0) & (p > 0)).sum()),
        "class_called_class": int(((r > 0) & (p > 0) & wrong).sum()),
        "near_a_change": int((wrong & near).sum()),
    }


def codec_reconstruction(codec, directions: np.ndarray) -> np.ndarray:
    """``directions (T, J, 3)`` (normalised) through the codec: encoded, quantised to code ids
    and decoded, window by window; the last ``T % codec.window`` frames are dropped."""
    import torch

    n = (len(directions) // codec.window) * codec.window
    x = torch.from_numpy(np.ascontiguousarray(directions[:n], np.float32))[None]
    with torch.no_grad():
        top, bottom = codec.encode(x)
        return codec.decode_ids(top, bottom)[0].numpy()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="trained run with a recogniser")
    p.add_argument("data", type=Path, help="prepared dataset")
    p.add_argument("--split", default="test")
    p.add_argument("--confusion", default="", help="comma-separated groups to break down")
    p.add_argument("--clips", default="", help="comma-separated clip ids: only these clips")
    p.add_argument(
        "--codec", action="store_true", help="also score the codec's reconstruction of each clip"
    )
    args = p.parse_args(argv)
    try:
        run = RunDir(args.run)
        cfg = run.config()
        space = MotionSpace.load(args.run / "normalizer.npz")
        schema = load_schema()
        recognizer = load_recognizer(run, cfg, space.n_joints)
        if recognizer is None:
            raise UserError(f"{args.run}: no recogniser (train the embedder stage first)")
        clips = annotated_eval_clips(args.data, args.split, cfg, space, schema)
        if args.clips:
            wanted = set(args.clips.split(","))
            clips = [c for c in clips if c.clip_id in wanted]
    except (UserError, FileNotFoundError) as exc:
        print(exc)
        return 2
    if not clips:
        print(f"{args.data}: no annotated clips in the {args.split} split")
        return 2
    requested = np.concatenate([c.labels for c in clips], axis=1)
    recognised = np.concatenate(
        [recognise(recognizer, c.gt_directions, schema)[:, : c.labels.shape[1]] for c in clips],
        axis=1,
    )
    per = per_group_control(requested, recognised, schema)
    through = None
    if args.codec:
        codec = load_codec(run, cfg, run.dims()).eval()
        decoded = [codec_reconstruction(codec, c.gt_directions) for c in clips]
        kept = np.concatenate([c.labels[:, : len(d)] for c, d in zip(clips, decoded)], axis=1)
        seen = np.concatenate([recognise(recognizer, d, schema) for d in decoded], axis=1)
        through = per_group_control(kept, seen, schema)
    print(
        f"ceiling on {len(clips)} {args.split} clips ({requested.shape[1]} frames) of {args.data}"
    )
    print("  group                     accuracy  majority" + ("  codec" if through else ""))
    for name in hand_groups(schema):
        if name in per:
            line = f"  {name:24s}  {per[name]['accuracy']:.3f}     {per[name]['majority_rate']:.3f}"
            if through:
                line += f"  {through[name]['accuracy']:.3f}"
            print(line)
    for name in filter(None, args.confusion.split(",")):
        row = schema.group(name).index
        print(f"{name}: {error_split(requested[row], recognised[row])}")
        classes = ["none"] + [c.name for c in schema.group(name).classes]
        r = np.rint(requested[row]).astype(int)
        q = np.rint(recognised[row]).astype(int)
        keep = r >= 0
        matrix = confusion_matrix(r[keep], q[keep], len(classes) - 1)
        used = [k for k in range(len(classes)) if matrix[k].sum() or matrix[:, k].sum()]
        print("  rows: requested, columns: recognised  " + " ".join(classes[k] for k in used))
        for k in used:
            print(f"  {classes[k]:>10s} " + " ".join(f"{v:4d}" for v in matrix[k, used]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
