"""Label control over training seeds: the demo's model trained with several seeds.

For every seed: the demo's synthetic corpora (``gesturegen demo`` sizes, corpus seed 0, the
same for every training seed) are prepared once with the tiny config; all stages are trained
with ``train.seed=SEED``; then, on every annotated test clip:

* handedness (:func:`gesturegen.evaluation.steering.handedness`): the asked wrist's speed over
  the other wrist's for a one-hand stroke, per hand;
* hand shape (:func:`gesturegen.evaluation.steering.shape_contrast`): the right and left
  fingertip ratio under a ``G`` and a ``B`` stroke request;
* counterfactual control (``gesturegen evaluate``, ``rows.model.counterfactual_control``):
  accuracy against the edited requests per hand group, with the recogniser's ceiling.

* real speech (``benchmarks/real_speech.py``'s three figures, when the shared fixture is
  there): wrist speed speaking over pauses, slower over faster arm, mean wrist speed over real
  mocap's, on the BEAT2 fixture with its TextGrid words; ``real_plan_*`` with the gestures
  planned from the words (``generate`` without ``--labels``), ``real_*`` label-free
  (``--plan none``).

Prints, per seed, the median over clips; then the median over seeds and the spread (min and
max over seeds) of every figure; writes everything to ``OUT/control_seeds.json``.

With ``--from-demo DIR`` every seed trains the demo's own config and schedule (``DIR/run/
config.yaml``: ``tiny_pretrained`` with the demo schedule when ``make demo`` installed its
extras) on the demo's dataset, and the demo's run is seed 0; without it, the packaged ``tiny``
config on freshly made corpora of the demo's sizes.

With ``--reuse-stages DIR`` (the ``--out`` of an earlier run of this script) every seed copies
the codec, aPN, embedder and recogniser of ``DIR/seed_SEED`` and trains only the generator
under the overrides (they must leave the earlier stages' config alone, e.g. ``generator.*`` and
``loss.hand_shape``): the figures then differ from ``DIR``'s in the generator alone. With
``loss.control > 0`` the guide recognisers ``DIR`` lacks (of ``recognizer.guides``) are trained
first; the judge
(the recogniser the figures are scored with) stays ``DIR``'s.

Usage::

    python benchmarks/control_seeds.py --out /tmp/control_seeds [--seeds 0 1 2] [--quick]
        [--from-demo demo_out] [--set train.generator.epochs=24 ...] [--reuse-stages DIR]

``--quick`` uses the demo's ``--quick`` corpus sizes (a smoke run, not the reported figures).
About 10 minutes per seed on 2 CPU cores at the demo's sizes.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np

from gesturegen.checkpoint import copy_without_generator
from gesturegen.config import load_config, packaged_config_path
from gesturegen.corpora.synthetic import synthesize_corpora
from gesturegen.data.features.audio import load_audio
from gesturegen.data.prepare import prepare_dataset
from gesturegen.evaluation.counterfactual import hand_groups
from gesturegen.evaluation.evaluate import evaluate
from gesturegen.evaluation.steering import handedness, shape_contrast
from gesturegen.experiments.demo import DEMO_SIZES, QUICK_SIZES
from gesturegen.experiments.real_speech import real_speech_figures as speech_figures
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.io.word_timings import read_word_timings
from gesturegen.labels import load_schema
from gesturegen.models.builders import GUIDE
from gesturegen.pipeline import GesturePipeline
from gesturegen.runtime import atomic_write_json
from gesturegen.training.control_term import control_on
from gesturegen.training.run import train, train_guide

SPEECH = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "speech"


def real_speech_figures(pipe: GesturePipeline) -> dict[str, float]:
    """``benchmarks/real_speech.py``'s figures of ``pipe`` on the fixture ({} without it):
    ``real_plan_*`` as ``generate`` makes them without ``--labels`` (gestures planned from the
    words), ``real_*`` with every label group left to the model (``--plan none``, the only
    path before the plan existed, so older JSON files keep their meaning)."""
    wav, grid = SPEECH / "2_scott_0_2_2.wav", SPEECH / "2_scott_0_2_2.TextGrid"
    if not wav.is_file() or not grid.is_file():
        return {}
    words = read_word_timings(grid)
    audio = load_audio(wav, pipe.cfg.data)
    out = {}
    for plan, prefix in (("speech", "real_plan_"), ("none", "real_")):
        fig = speech_figures(pipe, audio, words, plan=plan)
        for key in ("speaking_over_pause", "slower_over_faster_arm", "speed_over_real"):
            out[prefix + key] = fig[key]
    return out


def seed_figures(run: Path, data: Path, saga: Path) -> dict[str, float]:
    """The figures of one trained run (medians over the annotated test clips)."""
    pipe = GesturePipeline.from_checkpoint(run)
    clips = [read_clip(saga / c) for c, s in sorted(read_splits(saga).items()) if s == "test"]
    out: dict[str, list[float]] = {}
    for clip in clips:
        h = handedness(pipe, clip)
        for hand in ("right", "left"):
            out.setdefault(f"handedness_{hand}", []).append(h.ratio(hand))
            for shape, ratio in shape_contrast(pipe, clip, hand).items():
                out.setdefault(f"fingertip_{hand}_{shape}", []).append(ratio)
    figures = {k: float(np.median(v)) for k, v in out.items()}
    report = evaluate(run, data, split="test", diversity_repeats=5, progress=False)
    cf = report["corpora"]["saga"]["rows"]["model"]["counterfactual_control"]
    for group in hand_groups(load_schema()):
        sc = cf["per_group"].get(group)
        if sc is None:
            continue
        figures[f"counterfactual_{group}"] = sc["accuracy"]
        figures[f"ceiling_{group}"] = sc["ceiling"]
        if sc["ceiling"]:
            figures[f"counterfactual_over_ceiling_{group}"] = sc["accuracy"] / sc["ceiling"]
        if sc["changed_to_requested"] is not None:
            figures[f"moved_{group}"] = sc["changed_to_requested"]
    figures["counterfactual_hand_groups"] = cf["hand_groups"]["accuracy"]
    figures["moved_hand_groups"] = cf["hand_groups"]["changed_to_requested"]
    figures.update(real_speech_figures(pipe))
    return figures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="working folder")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--quick", action="store_true", help="the demo's --quick corpus sizes")
    ap.add_argument(
        "--from-demo",
        type=Path,
        metavar="DIR",
        help="a finished `gesturegen demo --out DIR` (not --quick): its corpus, data and run "
        "serve as seed 0",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override for every seed (repeat), e.g. train.generator.epochs=24; with "
        "--from-demo the demo's run is then not reused as seed 0, and a data.* override "
        "prepares the demo's corpus anew",
    )
    ap.add_argument(
        "--reuse-stages",
        type=Path,
        metavar="DIR",
        help="an earlier --out: each seed keeps DIR/seed_SEED's codec, aPN, embedder and "
        "recogniser and trains only the generator",
    )
    ap.add_argument(
        "--retrain-guide",
        action="store_true",
        help="with --reuse-stages: train the guide anew instead of keeping DIR's (for a "
        "train.control_noise override, which changes how the guide trains)",
    )
    args = ap.parse_args()
    out: Path = args.out
    base = packaged_config_path("tiny")
    if args.from_demo is not None:  # the demo's own config and schedule
        base = args.from_demo / "run" / "config.yaml"
    cfg = load_config(base, args.set)
    sizes = QUICK_SIZES if args.quick else DEMO_SIZES
    if args.from_demo is not None:  # seed 0 is the demo's own run (train.seed 0)
        out.mkdir(parents=True, exist_ok=True)
        links = [("corpus", "corpus")]
        if not any(o.startswith("data.") for o in args.set):  # else prepared anew below
            links.append(("data", "data"))
        if not args.set:  # the demo's own run is seed 0 only when it is what would be trained
            links.append(("seed_0", "run"))
        for name, target in links:
            if not (out / name).exists():
                (out / name).symlink_to((args.from_demo / target).resolve())
    if not (out / "data" / "manifest.json").is_file():
        if not (out / "corpus").exists():
            synthesize_corpora(out / "corpus", seed=0, progress=False, **sizes)
        corpora = [("saga", out / "corpus" / "saga"), ("bige", out / "corpus" / "bige")]
        prepare_dataset(out / "data", corpora, cfg, progress=False)
    per_seed: dict[int, dict[str, float]] = {}
    for seed in args.seeds:
        t = time.perf_counter()
        run = out / f"seed_{seed}"
        seeded = load_config(base, [*args.set, f"train.seed={seed}"])
        if not (run / "generator.safetensors").is_file():
            if args.reuse_stages is not None:
                shutil.rmtree(run, ignore_errors=True)
                copy_without_generator(args.reuse_stages / f"seed_{seed}", run)
                if args.retrain_guide:
                    for path in run.glob(f"{GUIDE}*.safetensors"):
                        path.unlink()
                if control_on(seeded):  # the control term's recognisers DIR lacks
                    train_guide(run, out / "data", seeded, only_missing=True)
                train(run, out / "data", seeded, "generator")
            else:
                train(run, out / "data", seeded, "all")
        per_seed[seed] = seed_figures(run, out / "data", out / "corpus" / "saga")
        print(f"seed {seed} ({time.perf_counter() - t:.0f} s):", flush=True)
        for k, v in per_seed[seed].items():
            print(f"  {k}: {v:.3f}", flush=True)
    keys = list(next(iter(per_seed.values())))
    summary = {}
    print(f"median over seeds {args.seeds} [min, max]:")
    for k in keys:
        vals = np.array([per_seed[s][k] for s in args.seeds if k in per_seed[s]])
        summary[k] = {
            "median": float(np.median(vals)),
            "min": float(vals.min()),
            "max": float(vals.max()),
            "n": int(len(vals)),
        }
        print(f"  {k}: {np.median(vals):.3f} [{vals.min():.3f}, {vals.max():.3f}]")
    atomic_write_json(
        out / "control_seeds.json",
        {
            "seeds": args.seeds,
            "quick": args.quick,
            "overrides": args.set,
            "per_seed": per_seed,
            "summary": summary,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
