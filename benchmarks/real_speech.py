"""Does a trained model follow a real voice? The three figures of the real-speech issue.

Runs ``GesturePipeline.generate`` of a trained run (default: ``demo_out/run``) on the shared
real-speech fixture (``../shared/fixtures/speech/2_scott_0_2_2.wav``, BEAT2 speaker 2, with its
Praat TextGrid words) and prints, by :func:`gesturegen.metrics.speech_following.speech_following`:

* wrist speed while speaking over that in pauses (>= 0.5 s from any word); target >= 1.3
  (the real mocap of such a take: 1.63);
* the slower arm's mean wrist speed over the faster arm's; target >= 0.5 (real: 0.94);
* the mean wrist speed, over the real 0.0118 units per frame (measured on a BEAT2 take in our
  skeleton units; the fixture has no mocap); target >= 0.5.

``--words none`` generates without words (as a user with only an audio file and no ASR), and
``--words asr`` transcribes the audio first (extra ``asr``). ``--plan`` is ``generate``'s: by
default (``speech``) the gestures are planned from the words, as ``gesturegen generate`` does
without ``--labels``; ``--plan none`` leaves every label group to the model (the label-free
network alone); ``--plan both`` prints both rows. ``--seeds`` repeats generation with several
sampling seeds at ``--temperature``. Writes ``OUT`` (JSON) when given.

Usage::

    python benchmarks/real_speech.py --run demo_out/run [RUN ...] [--words textgrid|asr|none]
        [--plan speech|none|both] [--speaker S] [--audio WAV --textgrid TEXTGRID]
        [--out real_speech.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gesturegen.data.features.audio import load_audio
from gesturegen.experiments.real_speech import PLANS, REAL, TARGET, real_speech_figures
from gesturegen.io.word_timings import read_word_timings
from gesturegen.metrics.speech_following import REAL_WRIST_SPEED
from gesturegen.pipeline import GesturePipeline

FIXTURE = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "speech"
KEYS = ("speaking_over_pause", "slower_over_faster_arm", "speed_over_real")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--run",
        nargs="+",
        default=["demo_out/run"],
        help="trained run directories (several: e.g. one per training seed; the summary is "
        "the median and range over runs)",
    )
    p.add_argument("--audio", default=str(FIXTURE / "2_scott_0_2_2.wav"))
    p.add_argument("--textgrid", default=str(FIXTURE / "2_scott_0_2_2.TextGrid"))
    p.add_argument("--words", choices=("textgrid", "asr", "none"), default="textgrid")
    p.add_argument("--plan", choices=(*PLANS, "both"), default="speech")
    p.add_argument("--plan-seed", type=int, default=0)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--temperature", type=float, default=0.0)
    p.add_argument("--speaker", help="a training speaker of the run (default: the unknown one)")
    p.add_argument("--out", help="write the figures as JSON here")
    args = p.parse_args(argv)
    if not Path(args.audio).is_file():
        print(f"{args.audio}: no such audio file (the shared fixtures are missing?)")
        return 2
    reference = read_word_timings(args.textgrid)
    plans = PLANS if args.plan == "both" else (args.plan,)
    rows: dict[str, list[dict]] = {plan: [] for plan in plans}
    words = None
    for run in args.run:
        pipe = GesturePipeline.from_checkpoint(run)
        audio = load_audio(args.audio, pipe.cfg.data)
        if words is None:  # the same words for every run
            if args.words == "textgrid":
                words = reference
            elif args.words == "asr":
                from gesturegen.data.transcription import transcribe

                words = transcribe(audio, pipe.sample_rate).words
            else:
                words = []
        for plan in plans:
            # speaking and pauses always come from the reference words (what was really said)
            for seed in args.seeds:
                fig = real_speech_figures(
                    pipe,
                    audio,
                    words,
                    reference,
                    plan,
                    args.plan_seed,
                    seed,
                    args.temperature,
                    args.speaker,
                )
                rows[plan].append({"run": run, "seed": seed, **fig})
    print(
        f"runs {' '.join(args.run)}, words: {args.words} ({len(words)}), audio "
        f"{len(audio) / pipe.sample_rate:.1f} s, seeds {args.seeds}, temperature "
        f"{args.temperature}, speaker {args.speaker or 'unknown'}"
    )
    out: dict[str, dict] = {}
    for plan in plans:
        per_run = [
            {k: float(np.median([r[k] for r in rows[plan] if r["run"] == run])) for k in KEYS}
            for run in args.run
        ]
        summary = {k: float(np.median([r[k] for r in per_run])) for k in KEYS}
        spread = {k: (min(r[k] for r in per_run), max(r[k] for r in per_run)) for k in KEYS}
        strokes = int(rows[plan][0]["planned_strokes"])
        print(f"plan {plan}" + (f" ({strokes} planned strokes)" if plan == "speech" else ""))
        print(f"{'figure':<28}{'model':>9}{'min - max over runs':>22}{'real':>8}{'target':>8}  met")
        for k in KEYS:
            ok = summary[k] >= TARGET[k]
            lo, hi = spread[k]
            print(
                f"{k:<28}{summary[k]:>9.3f}{f'{lo:.3f} - {hi:.3f}':>22}{REAL[k]:>8.2f}"
                f"{TARGET[k]:>8.2f}  {'yes' if ok else 'no'}"
            )
        first = rows[plan][0]
        print(
            f"mean wrist speed {np.median([r['mean_wrist_speed'] for r in rows[plan]]):.4f} "
            f"units/frame (real {REAL_WRIST_SPEED}); first run: right {first['right_speed']:.4f}, "
            f"left {first['left_speed']:.4f}, {first['real_time_factor']:.1f}x real time "
            "(the first generation of a run encodes the speech, later ones reuse it)"
        )
        out[plan] = {"summary": summary, "spread": spread, "per_run": per_run, "rows": rows[plan]}
    if args.out:
        Path(args.out).write_text(json.dumps({**out, "args": vars(args)}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
