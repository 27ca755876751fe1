"""Benchmark of ``gesturegen synth``: seconds of corpus generated per second of CPU time.

Usage: ``python benchmarks/synth.py [--annotated-clips N] [--unannotated-clips N]
[--seconds S] [--voice synthetic|tts|both] [--tts-clips N]``.

The built-in speech (defaults: the demo corpus, 32 + 48 clips of 20 s): target >= 20 s of
corpus per CPU second; prints ``synth: X s of corpus per CPU second`` plus the details.

The neural voice (extra ``tts``; ``--voice both``, the default, runs it when installed): the
first ``--tts-clips`` clips of the same corpus (half annotated, half not), spoken by the voice.
Prints the corpus rate, the voice's own speed (seconds of speech per CPU second, "x real
time") and what the demo corpus costs with it (measured rate, projected to the demo sizes;
``--tts-clips 80`` speaks the whole demo corpus).
"""

from __future__ import annotations

import argparse
import inspect
import tempfile
import time

from gesturegen.corpora.synthetic import synthesize_corpora
from gesturegen.corpora.synthetic.tts import ENGINE, VOICE, load_voice, tts_available
from gesturegen.experiments.demo import DEMO_SIZES

TARGET = 20.0  # seconds of corpus per CPU second (issue 2), built-in speech
_DEFAULTS = inspect.signature(synthesize_corpora).parameters
DEMO = {
    **{k: _DEFAULTS[k].default for k in ("annotated_clips", "unannotated_clips", "seconds")},
    **DEMO_SIZES,
}


def _run(voice: str, annotated: int, unannotated: int, seconds: float, speakers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        summary = synthesize_corpora(
            tmp,
            annotated_clips=annotated,
            unannotated_clips=unannotated,
            speakers=speakers,
            seconds=seconds,
            progress=False,
            voice=voice,
        )
        summary["cpu"] = time.process_time() - cpu0
        summary["wall"] = time.perf_counter() - wall0
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--annotated-clips", type=int, default=DEMO["annotated_clips"])
    p.add_argument("--unannotated-clips", type=int, default=DEMO["unannotated_clips"])
    p.add_argument("--seconds", type=float, default=DEMO["seconds"])
    p.add_argument("--speakers", type=int, default=4)
    p.add_argument("--voice", choices=("synthetic", "tts", "both"), default="both")
    p.add_argument("--tts-clips", type=int, default=16, help="clips spoken by the voice")
    args = p.parse_args(argv)
    ok = True
    if args.voice in ("synthetic", "both"):
        s = _run("synthetic", args.annotated_clips, args.unannotated_clips, args.seconds, 4)
        rate = s["seconds"] / s["cpu"]
        ok = rate >= TARGET
        print(
            f"synth: {rate:.1f} s of corpus per CPU second "
            f"({s['seconds']:.0f} s of corpus, {s['clips']} clips, {s['cpu']:.2f} CPU s, "
            f"{s['wall']:.2f} s wall; target >= {TARGET:.0f})"
        )
    if args.voice == "tts" or (args.voice == "both" and tts_available()):
        cpu0, wall0 = time.process_time(), time.perf_counter()
        voice = load_voice()
        load_cpu, load_wall = time.process_time() - cpu0, time.perf_counter() - wall0
        before = (voice.usage.audio_seconds, voice.usage.cpu_seconds, voice.usage.phrases)
        half = args.tts_clips // 2
        s = _run("tts", half, args.tts_clips - half, args.seconds, args.speakers)
        speech = voice.usage.audio_seconds - before[0]
        speech_cpu = voice.usage.cpu_seconds - before[1]
        rate = s["seconds"] / s["cpu"]
        demo_seconds = (DEMO["annotated_clips"] + DEMO["unannotated_clips"]) * DEMO["seconds"]
        print(
            f"synth (tts, {ENGINE} voice {VOICE}): {rate:.1f} s of corpus per CPU second "
            f"({s['seconds']:.0f} s of corpus, {s['clips']} clips, {s['cpu']:.2f} CPU s, "
            f"{s['wall']:.2f} s wall; voice loaded in {load_wall:.1f} s)"
        )
        print(
            f"tts: the voice speaks at {speech / speech_cpu:.1f}x real time "
            f"({speech:.0f} s of speech in {voice.usage.phrases - before[2]} phrases, "
            f"{speech_cpu:.1f} CPU s)"
        )
        print(
            f"tts: the demo corpus ({demo_seconds:.0f} s) would take about "
            f"{demo_seconds / rate + load_cpu:.0f} CPU s with the voice"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
