"""``gesturegen generate``: speech (+ words, + label timeline) -> motion files and video."""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

from gesturegen.errors import UserError

NAME = "generate"
HELP = "generate motion for an audio file (npz, plus optional json, bvh and mp4)"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, metavar="RUN", help="trained run directory")
    p.add_argument("--audio", required=True, metavar="WAV", help="speech audio (any rate/format)")
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--words",
        metavar="FILE",
        help="word timings: Praat TextGrid, Gentle JSON, TSV (start end word), VTT",
    )
    src.add_argument("--text", help="plain transcript (spread over the voiced parts of the audio)")
    p.add_argument("--labels", metavar="FILE", help="label timeline (JSON/YAML) or ELAN .eaf")
    p.add_argument("--speaker", help="speaker name or id (default: the first training speaker)")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same output)")
    p.add_argument("--out", required=True, metavar="OUT.npz", help="motion file to write")
    p.add_argument("--json", dest="json_out", metavar="OUT.json", help="also write engine JSON")
    p.add_argument("--bvh", metavar="OUT.bvh", help="also write a BVH with joint rotations")
    p.add_argument("--video", metavar="OUT.mp4", help="also render a video with the audio")
    p.add_argument("--compare", metavar="OTHER.npz", help="render OTHER beside the result")
    p.add_argument(
        "--explain", action="store_true", help="print the per-frame label table the model received"
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")


def load_words(args, audio, sr):
    from gesturegen.io.word_timings import read_word_timings, spread_text, voiced_intervals

    if args.words:
        return read_word_timings(args.words)
    if args.text:
        try:
            from gesturegen.data.alignment import align_transcript

            return align_transcript(audio, sr, args.text)
        except (ImportError, UserError) as exc:
            log.info(
                "forced alignment unavailable (%s); spreading the text over voiced audio",
                str(exc).splitlines()[0],
            )
        return spread_text(args.text, len(audio) / sr, voiced_intervals(audio, sr))
    return []


def run(args: argparse.Namespace) -> int:
    from gesturegen.data.features.audio import load_audio
    from gesturegen.io.motion_file import save_motion_json, save_motion_npz
    from gesturegen.io.timeline import explain_table, load_timeline
    from gesturegen.pipeline import GesturePipeline

    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"{out}: --out must end in .npz")
    pipe = GesturePipeline.from_checkpoint(args.checkpoint, device=args.device)
    audio = load_audio(args.audio, pipe.cfg.data)
    sr = pipe.cfg.data.sample_rate
    words = load_words(args, audio, sr)
    timeline = load_timeline(args.labels) if args.labels else None
    t0 = time.perf_counter()
    result = pipe.generate(audio, sr, words, timeline, args.speaker, args.seed)
    seconds = time.perf_counter() - t0
    if args.explain:
        print(explain_table(result.labels, result.fps, pipe.schema, result.words))
    written = []
    extra = {
        "speaker": result.speaker,
        "seed": args.seed,
        "checkpoint": str(args.checkpoint),
        "audio": os.path.abspath(args.audio),
    }
    try:
        written.append(
            save_motion_npz(out, result.positions, result.fps, result.labels, result.words, extra)
        )
        if args.json_out:
            written.append(
                save_motion_json(
                    args.json_out, result.positions, result.fps, result.labels, result.words
                )
            )
        if args.bvh:
            from gesturegen.io.bvh import write_bvh

            written.append(write_bvh(args.bvh, result.positions, result.fps))
        if args.video:
            from gesturegen.commands import render

            parser = argparse.ArgumentParser()
            render.add_arguments(parser)
            argv = [str(out), "--audio", args.audio, "--out", args.video, "--title", "generated"]
            if args.compare:
                argv += ["--compare", args.compare]
            render.run(parser.parse_args(argv))
            written.append(args.video)
    except BaseException:
        for p in written:  # all or nothing
            Path(p).unlink(missing_ok=True)
        raise
    duration = len(audio) / sr
    print(
        f"generated {len(result.positions)} frames ({duration:.1f} s) for speaker "
        f"{result.speaker} in {seconds:.2f} s ({duration / max(seconds, 1e-9):.1f}x real time)"
    )
    for p in written:
        print(f"wrote {p}")
    return 0
