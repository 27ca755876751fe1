"""Does the generated motion run ahead of the truth? The lag of the wrists' speed.

Generates the prepared windows of a split under their own inputs (the training path: seed,
speech, words and labels of each window) with a run's generator and prints the correlation of
the generated wrist speed at frame ``t + lag`` with the true one at ``t``, for lags -3..3
(:mod:`gesturegen.metrics.timing`). A peak at a negative lag: the motion shows ``d`` frames
early what the truth does, and ``lead`` is that ``d``. The generator stage records the same
figure on the validation split after training (``stages.generator.lead_frames`` and
``speed_lag_profile`` in ``meta.json``).

With ``--judge`` it also lets the run's judge (its label recogniser) read the annotated clips of
the split, generated under their own labels, and prints per hand group the accuracy of the
class recognised at ``t + lag`` against the request at ``t``, for the generation and for the
ground truth: a generation read best at a negative lag shows its labels early.

Usage::

    python benchmarks/motion_lead.py demo_out/run demo_out/data [--split train]
        [--judge] [--judge-split test] [--max-clips 8]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stroke_paths import open_clips, own_label_motion  # noqa: E402

from gesturegen.checkpoint import RunDir  # noqa: E402
from gesturegen.config import ConfigError
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import model_space, recognise  # noqa: E402
from gesturegen.evaluation.counterfactual import hand_groups  # noqa: E402
from gesturegen.metrics.timing import MAX_LAG  # noqa: E402
from gesturegen.models.loaders import load_recognizer  # noqa: E402
from gesturegen.pipeline import GesturePipeline
from gesturegen.training.data import TrainingData
from gesturegen.training.generator_stage import measure_lead


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a trained run directory")
    ap.add_argument("data", type=Path, help="its prepared dataset")
    ap.add_argument("--split", default="val", help="the windows to generate (default val)")
    ap.add_argument("--judge", action="store_true", help="also the judge's lag per hand group")
    ap.add_argument("--judge-split", default="test", help="the clips the judge reads")
    ap.add_argument("--max-clips", type=int, default=8)
    args = ap.parse_args()
    try:
        pipe = GesturePipeline.from_checkpoint(args.run)
        data = TrainingData.open(args.data, pipe.cfg)
        loaders = data.val_batches(pipe.cfg.train.generator, args.split).values()
        space = pipe.motion_space.as_module()
        result = measure_lead(pipe.generator, space, loaders, pipe.cfg.data.seed_frames)
    except (UserError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not result:
        print(f"error: no {args.split} windows long enough in {args.data}", file=sys.stderr)
        return 2
    profile = result["speed_lag_profile"]
    print(f"{args.run}, {args.split} windows of {args.data} under their own inputs")
    print("lag (frames)  " + " ".join(f"{lag:+6d}" for lag in profile))
    print("speed r       " + " ".join(f"{r:6.3f}" for r in profile.values()))
    print(f"lead: {result['lead_frames']} frames")
    if args.judge:
        return judge_lags(args)
    return 0


def _accuracy_at(request: np.ndarray, read: np.ndarray, lag: int) -> tuple[int, int]:
    """(hits, frames) of ``read[t + lag]`` against ``request[t]`` where the request is set."""
    n = min(len(request), len(read))
    a = request[max(0, -lag) : n - max(0, lag)]
    b = read[max(0, lag) : n - max(0, -lag)]
    ok = a >= 0
    return int((a[ok] == b[ok]).sum()), int(ok.sum())


def judge_lags(args: argparse.Namespace) -> int:
    """Print the judge's accuracy per hand group and lag, generation | ground truth."""
    opened = open_clips(args.run, args.data, args.judge_split, args.max_clips)
    if isinstance(opened, str):
        print(f"error: {opened}", file=sys.stderr)
        return 2
    pipe, clips = opened
    schema, space = pipe.schema, pipe.motion_space
    judge = load_recognizer(RunDir(args.run), pipe.cfg, space.n_joints)
    if judge is None:
        print(f"error: {args.run} has no recogniser (the judge)", file=sys.stderr)
        return 2
    groups = [schema.group(name) for name in hand_groups(schema)]
    lags = range(-MAX_LAG, MAX_LAG + 1)
    counts = {(g.name, kind, lag): [0, 0] for g in groups for kind in (0, 1) for lag in lags}
    for clip in clips:
        generated = recognise(judge, model_space(own_label_motion(pipe, clip), space)[1], schema)
        truth = recognise(judge, clip.gt_directions.astype(np.float32), schema)
        for g in groups:
            request = np.rint(clip.labels[g.index]).astype(np.int64)
            for kind, read in enumerate((generated, truth)):
                for lag in lags:
                    hits, n = _accuracy_at(request, read[g.index], lag)
                    counts[(g.name, kind, lag)][0] += hits
                    counts[(g.name, kind, lag)][1] += n
    print(f"\njudge of {args.run} on {len(clips)} {args.judge_split} clips under their own labels:")
    print("accuracy of the class read at t + lag against the request at t (generated | truth)")
    print("group".ljust(28) + " ".join(f"{lag:+6d}" for lag in lags))
    for g in groups:
        for kind, name in ((0, g.name), (1, "  truth")):
            cells = [counts[(g.name, kind, lag)] for lag in lags]
            print(name.ljust(28) + " ".join(f"{h / max(n, 1):6.3f}" for h, n in cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
