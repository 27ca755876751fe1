"""Does the generated motion run ahead of the truth? The lag of the wrists' speed.

Generates the prepared windows of a split under their own inputs (the training path: seed,
speech, words and labels of each window) with a run's generator and prints the correlation of
the generated wrist speed at frame ``t + lag`` with the true one at ``t``, for lags -3..3
(:mod:`gesturegen.metrics.timing`). A peak at a negative lag: the motion shows ``d`` frames
early what the truth does, and ``lead`` is that ``d``. The generator stage records the same
figure on the validation split after training (``stages.generator.lead_frames`` and
``speed_lag_profile`` in ``meta.json``).

Usage::

    python benchmarks/motion_lead.py demo_out/run demo_out/data [--split train]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gesturegen.config import ConfigError
from gesturegen.errors import UserError
from gesturegen.pipeline import GesturePipeline
from gesturegen.training.data import TrainingData
from gesturegen.training.generator_stage import measure_lead


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a trained run directory")
    ap.add_argument("data", type=Path, help="its prepared dataset")
    ap.add_argument("--split", default="val", help="the windows to generate (default val)")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
