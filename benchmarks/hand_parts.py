"""Which part of the generated hand does the judge misread? Hands swapped with the truth.

Generates annotated clips of a split under their *own* labels and lets the run's judge (its
label recogniser) read six versions of each, scored against those labels per hand group:

* ``gen``: the generation as it is;
* ``gt hands``: the generation with every hand bone (hand-wrist link, the five first bones and
  the distal finger bones of both hands) taken from the ground truth;
* ``gt distal``: only the distal finger bones from the ground truth (the finger head's bones
  without ``generator.finger_head_palm``);
* ``gt orient``: the generated hand turned into the ground truth's palm frame (its shape in its
  own frame kept: the way the hand points from the truth);
* ``gt shape``: the ground truth's hand in its own frame, turned into the generated palm frame
  (the shape from the truth, the way it points from the generation);
* ``gt``: the ground truth (the judge's ceiling on these clips).

A column well above ``gen`` names the part that loses the group: the hand's shape, the way it
points, or neither (then the arm is what the judge misreads). Also printed: the mean angle
between the generated and the true palm frame's axes (finger, lateral, normal; degrees).

Usage::

    python benchmarks/hand_parts.py demo_out/run demo_out/data [--split test] [--max-clips 8]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stroke_paths import open_clips, own_label_motion  # noqa: E402

from gesturegen.checkpoint import RunDir  # noqa: E402
from gesturegen.config import ConfigError
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import recognise
from gesturegen.evaluation.counterfactual import hand_groups
from gesturegen.models.finger_head import DISTAL, PALM, SIDES, _palm_frame
from gesturegen.models.loaders import load_recognizer
from gesturegen.skeleton import UPPER_BODY

VARIANTS = ("gen", "gt hands", "gt distal", "gt orient", "gt shape", "gt")


def hand_bones(side: str) -> list[int]:
    """Every bone of one hand: the palm's and the distal ones."""
    return [UPPER_BODY.index(f"{side}_{n}") for n in PALM + DISTAL]


def palm_ids(side: str) -> dict[str, int]:
    return {
        n: UPPER_BODY.index(f"{side}_{n}") for n in ("hand_wrist", "index_1", "middle_1", "pinky_1")
    }


def variants(gen: torch.Tensor, gt: torch.Tensor) -> tuple[dict[str, torch.Tensor], np.ndarray]:
    """The six versions of raw direction vectors ``(T, J, 3)`` and ``(2, 3)`` the mean palm
    axis angles per hand (degrees)."""
    out = {"gen": gen, "gt": gt}
    hands, distal = gen.clone(), gen.clone()
    orient, shape = gen.clone(), gen.clone()
    angles = []
    for side in SIDES:
        bones = hand_bones(side)
        hands[:, bones] = gt[:, bones]
        tips = [UPPER_BODY.index(f"{side}_{n}") for n in DISTAL]
        distal[:, tips] = gt[:, tips]
        frame_gen, frame_gt = _palm_frame(gen, palm_ids(side)), _palm_frame(gt, palm_ids(side))
        cos = (frame_gen * frame_gt).sum(-2).clamp(-1, 1)  # (T, 3) per axis
        angles.append(torch.rad2deg(torch.acos(cos)).mean(0).numpy())
        local_gen = torch.einsum("tkc,tcf->tkf", gen[:, bones], frame_gen)
        orient[:, bones] = torch.einsum("tkf,tcf->tkc", local_gen, frame_gt)
        local_gt = torch.einsum("tkc,tcf->tkf", gt[:, bones], frame_gt)
        shape[:, bones] = torch.einsum("tkf,tcf->tkc", local_gt, frame_gen)
    out.update({"gt hands": hands, "gt distal": distal, "gt orient": orient, "gt shape": shape})
    return out, np.stack(angles)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("data", type=Path)
    p.add_argument("--split", default="test")
    p.add_argument("--max-clips", type=int, default=8)
    args = p.parse_args(argv)
    opened = open_clips(args.run, args.data, args.split, args.max_clips)
    if isinstance(opened, str):
        print(opened)
        return 2
    pipe, clips = opened
    schema, space = pipe.schema, pipe.motion_space
    try:
        judge = load_recognizer(RunDir(args.run), pipe.cfg, space.n_joints)
    except (UserError, ConfigError, FileNotFoundError) as exc:
        print(exc)
        return 2
    if judge is None:
        print(f"{args.run}: no label recogniser (the judge) in this run")
        return 2
    groups = [g for g in hand_groups(schema) if not g.startswith("gesture_position")]
    hits = {v: {g: [0, 0] for g in groups} for v in VARIANTS}
    angles = []
    for clip in clips:
        generated = own_label_motion(pipe, clip)
        n = min(len(generated), len(clip.gt_positions), clip.labels.shape[1])
        gen = torch.as_tensor(space.directions(generated[:n]), dtype=torch.float32)
        gt = torch.as_tensor(space.directions(clip.gt_positions[:n]), dtype=torch.float32)
        made, angle = variants(gen, gt)
        angles.append(angle)
        for name, raw in made.items():
            read = recognise(judge, space.normalize(raw.numpy()), schema)
            for group in groups:
                g = schema.group(group)
                want = np.rint(clip.labels[g.index, :n]).astype(int)
                m = min(n, read.shape[1])
                ok = want[:m] >= 0
                hits[name][group][0] += int((read[g.index, :m][ok] == want[:m][ok]).sum())
                hits[name][group][1] += int(ok.sum())
    print(
        f"judge accuracy on {len(clips)} {args.split} clips of {args.data}, generated under "
        f"their own labels by {args.run}"
    )
    print("group".ljust(22) + "".join(v.rjust(11) for v in VARIANTS))
    for group in groups:
        row = "".join(f"{hits[v][group][0] / max(hits[v][group][1], 1):11.3f}" for v in VARIANTS)
        print(group.ljust(22) + row)
    mean = np.mean(angles, axis=0)
    for s, side in enumerate(SIDES):
        axes = ", ".join(f"{a:.1f}" for a in mean[s])
        print(f"palm frame, generated vs truth ({side}): finger, lateral, normal axis {axes} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
