"""How much does the input level move a trained model's motion? (issue 12, review L7)

Generates with a trained run on the first ``--seconds`` of the shared real-speech fixture at
its level and ``--db`` dB quieter, and prints the max and mean |position difference| between
the two, under the run's own loudness rule (``audio_stats.npz``; a run prepared before it has
none) and under every rule switched on at inference (``clip``, ``window``, ``none``, with the
run's feature statistics). For scale it prints the difference to the next ``--seconds`` of the
take (other words at the same level). It also prints the active level of the fixture and how
far the ``window`` gain strays from the ``clip`` gain once the first window has passed.

A rule other than the run's own is not what the run was trained with; those rows show what the
rule does to the inputs, not the quality of the motion.

Usage::

    python benchmarks/loudness.py --run demo_out/run [--db 12] [--seconds 20]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from gesturegen.data.features.audio import feature_dim, load_audio
from gesturegen.data.features.loudness import (
    LoudnessSettings,
    active_level_db,
    clip_gain_db,
    window_gain,
)
from gesturegen.data.normalization import AudioStats
from gesturegen.pipeline import GenerationRequest, GesturePipeline

FIXTURE = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "speech"


def _positions(pipe: GesturePipeline, audio: np.ndarray) -> np.ndarray:
    return pipe.generate(GenerationRequest(audio, pipe.sample_rate)).positions


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", default="demo_out/run", help="trained run directory")
    p.add_argument("--audio", default=str(FIXTURE / "2_scott_0_2_2.wav"))
    p.add_argument("--db", type=float, default=12.0, help="how much quieter")
    p.add_argument("--seconds", type=float, default=20.0)
    args = p.parse_args(argv)
    if not Path(args.audio).is_file():
        print(f"{args.audio}: no such audio file (the shared fixtures are missing?)")
        return 2
    pipe = GesturePipeline.from_checkpoint(args.run)
    sr = pipe.sample_rate
    full = load_audio(args.audio, pipe.cfg.data)
    n = int(args.seconds * sr)
    speech, other = full[:n], full[n : 2 * n]
    quiet = (speech * 10 ** (-args.db / 20)).astype(np.float32)

    own = pipe.audio_stats
    settings = own.loudness if own is not None else LoudnessSettings.from_config(pipe.cfg.data)
    level = active_level_db(full, sr)
    print(f"fixture: {len(full) / sr:.1f} s, active level {level:.1f} dB re full scale")
    gain_db = 20 * np.log10(window_gain(full, sr, dataclasses.replace(settings, mode="window")))
    settled = gain_db[int((settings.window_s + 0.4) * sr) :]
    stray = np.abs(settled - clip_gain_db(full, sr, settings))
    print(
        f"window gain - clip gain after the first window: max {stray.max():.2f} dB, "
        f"median {np.median(stray):.2f} dB"
    )

    base = _positions(pipe, speech)
    scale = np.abs(_positions(pipe, other) - base)
    print(f"run {args.run}: own rule {own.loudness.mode if own else 'none (no audio_stats.npz)'}")
    print(f"  next {args.seconds:g} s of the take: max {scale.max():.3g}, mean {scale.mean():.3g}")
    if own is not None:
        mean, std = own.mean, own.std
    else:
        mean, std = np.zeros(feature_dim(pipe.cfg.data)), np.ones(feature_dim(pipe.cfg.data))
    rows = [("own", own)] + [
        (mode, AudioStats(dataclasses.replace(settings, mode=mode), mean, std))
        for mode in ("clip", "window", "none")
    ]
    for name, stats in rows:
        pipe.audio_stats = stats
        d = np.abs(_positions(pipe, quiet) - _positions(pipe, speech))
        print(f"  {args.db:g} dB quieter, rule {name:6s}: max {d.max():.3g}, mean {d.mean():.3g}")
    pipe.audio_stats = own
    return 0


if __name__ == "__main__":
    sys.exit(main())
