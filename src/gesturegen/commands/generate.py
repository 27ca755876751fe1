"""``gesturegen generate``: speech (+ words, + label timeline) -> motion files and video."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING

from gesturegen.errors import UserError

if TYPE_CHECKING:
    import numpy as np

    from gesturegen.records import WordTiming

NAME = "generate"
# corpora.speech_plan.PLANS, written out: importing the planner here would slow every command
PLANS = ("speech", "none")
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
    p.add_argument(
        "--asr-model",
        metavar="DIR",
        help="without --words and --text the audio is transcribed offline (extra asr); this "
        "names a local faster-whisper (CTranslate2) model folder instead of the bundled Whisper "
        "tiny.en",
    )
    p.add_argument("--labels", metavar="FILE", help="label timeline (JSON/YAML) or ELAN .eaf")
    p.add_argument(
        "--plan",
        choices=PLANS,
        default="speech",
        help="without --labels: 'speech' (default) plans gestures from the words and their "
        "accents, the way the training corpus places them; 'none' leaves every label group "
        "unannotated (the label-free model)",
    )
    p.add_argument(
        "--plan-seed", type=int, default=0, metavar="N", help="seed of the planner's choices"
    )
    p.add_argument(
        "--plan-out",
        metavar="FILE",
        help="also write the planned timeline (.json, .yaml or .eaf) to edit and pass back "
        "with --labels",
    )
    p.add_argument("--speaker", help="speaker name or id (default: the unknown speaker, id 0)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the sampled latents (same seed, same output)"
    )
    p.add_argument(
        "--temperature",
        type=float,
        default=0.0,
        metavar="T",
        help="sample the label and speaker latents with noise scaled by T (default 0: their "
        "means, deterministic whatever the seed)",
    )
    p.add_argument("--out", required=True, metavar="OUT.npz", help="motion file to write")
    p.add_argument("--json", dest="json_out", metavar="OUT.json", help="also write engine JSON")
    p.add_argument("--bvh", metavar="OUT.bvh", help="also write a BVH with joint rotations")
    p.add_argument("--video", metavar="OUT.mp4", help="also render a video with the audio")
    p.add_argument("--compare", metavar="OTHER.npz", help="render OTHER beside the result")
    p.add_argument(
        "--explain", action="store_true", help="print the per-frame label table the model received"
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")


def load_words(
    args: argparse.Namespace, audio: np.ndarray, sr: int
) -> tuple[list[WordTiming], str]:
    """Word timings from ``--words`` (a file), ``--text`` (aligned, else spread), speech
    recognition (neither given, extra ``asr``) or none, with where they came from.

    Without ``--words``/``--text`` the audio is transcribed and one line says so; when the
    ``asr`` extra is missing (and no ``--asr-model`` is named) one line says that and the
    motion is generated without words.

    Args:
        args: the parsed command line.
        audio: ``(S,)`` mono waveform at ``sr``.
        sr: its sample rate.

    Returns:
        ``(words, source)``; ``source`` is ``"file"``, ``"text (<method>)"``,
        ``"transcribed (<model>)"`` or ``"none"``.
    """
    if args.words:
        from gesturegen.io.word_timings import read_word_timings

        return read_word_timings(args.words), "file"
    if args.text:
        from gesturegen.data.alignment import align_or_spread

        words, method = align_or_spread(audio, sr, args.text)
        log.info("words of --text placed by %s", method)
        return words, f"text ({method})"
    from gesturegen.data.transcription import INSTALL_HINT, asr_available, transcribe

    if args.asr_model is None and not asr_available():
        print(
            "no --words or --text, and speech recognition needs the asr extra "
            f"({INSTALL_HINT}): generating without words"
        )
        return [], "none"
    transcript = transcribe(audio, sr, args.asr_model, device=args.device, progress=True)
    print(transcript.summary())
    return transcript.words, f"transcribed ({transcript.model_name})"


def plan_from_speech(
    args: argparse.Namespace, words: list[WordTiming], audio: np.ndarray, sr: int
) -> tuple[dict | None, str]:
    """The timeline of ``--plan speech``: gestures planned from the words and their accents
    (:func:`gesturegen.corpora.speech_plan.plan_timeline`) as a timeline object, with one
    line saying so; None (label-free) when there are no words to plan on.

    Returns:
        ``(timeline object or None, labels_from)``; ``labels_from`` goes into the motion file.
    """
    from gesturegen.corpora.speech_plan import plan_summary, planned_timeline_json

    plan = planned_timeline_json(words, len(audio) / sr, audio, sr, seed=args.plan_seed)
    if plan is None:
        print("labels: no words to plan gestures on, so every label group is left to the model")
        return None, "none"
    print(
        f"labels: planned from the words ({plan_summary(plan)}, plan seed "
        f"{args.plan_seed}); --labels FILE steers instead, --plan none leaves them to the model"
    )
    return plan, f"plan (speech, seed {args.plan_seed})"


def run(args: argparse.Namespace) -> int:
    from gesturegen.data.features.audio import load_audio
    from gesturegen.io.motion_file import save_motion_json, save_motion_npz
    from gesturegen.io.timeline import explain_table, load_timeline, parse_timeline
    from gesturegen.pipeline import GenerationRequest, GesturePipeline, check_temperature
    from gesturegen.runtime import portable_path

    check_temperature(args.temperature)  # before the checkpoint is loaded
    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"{out}: --out must end in .npz")
    pipe = GesturePipeline.from_checkpoint(args.checkpoint, device=args.device)
    audio = load_audio(args.audio, pipe.cfg.data)
    sr = pipe.sample_rate
    timeline = load_timeline(args.labels) if args.labels else None  # checked before transcribing
    if args.plan_out and (args.labels or args.plan == "none"):
        raise UserError(
            "--plan-out writes the planned timeline: leave out --labels and --plan none"
        )
    if args.plan_out:
        from gesturegen.io.timeline_export import export_format

        export_format(args.plan_out)  # an unknown suffix fails before any work
    words, words_from = load_words(args, audio, sr)
    labels_from = "file" if args.labels else "none"
    plan = None
    if timeline is None and args.plan == "speech":
        plan, labels_from = plan_from_speech(args, words, audio, sr)
        if plan is None and args.plan_out:
            raise UserError(
                f"--plan-out {args.plan_out}: no words to plan gestures on (give --words or --text, or "
                "install the asr extra)"
            )
        if plan is not None:
            timeline = parse_timeline(plan, "planned timeline", pipe.schema)
    request = GenerationRequest(
        audio, sr, words, timeline, args.speaker, args.seed, args.temperature
    )
    duration = len(audio) / sr
    t0 = time.perf_counter()
    result = pipe.generate(request)
    seconds = time.perf_counter() - t0
    if args.explain:
        print(explain_table(result.labels, result.fps, pipe.schema, result.words))
    written = []
    extra = {
        "speaker": result.speaker,
        "seed": args.seed,
        "temperature": args.temperature,
        "checkpoint": portable_path(args.checkpoint, out.parent),
        "audio": portable_path(args.audio, out.parent),
        "words_from": words_from,
        "labels_from": labels_from,
    }
    try:
        written.append(
            save_motion_npz(out, result.positions, result.fps, result.labels, result.words, extra)
        )
        if args.plan_out and plan is not None:
            from gesturegen.io.timeline_export import write_timeline

            written.append(write_timeline(args.plan_out, plan, words=words, duration=duration))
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
            from gesturegen.render import render_motion_file

            video = render_motion_file(
                out,
                args.video,
                audio=args.audio,
                compare=args.compare,
                title="generated",
                progress=True,
            )
            print(video.summary())
            written.append(args.video)
    except BaseException:
        for p in written:  # all or nothing
            Path(p).unlink(missing_ok=True)
        raise
    print(
        f"generated {len(result.positions)} frames ({duration:.1f} s) for speaker "
        f"{result.speaker} in {seconds:.2f} s ({duration / max(seconds, 1e-9):.1f}x real time)"
    )
    for p in written:
        print(f"wrote {p}")
    return 0
