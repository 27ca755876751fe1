"""Stream a WAV file to a running gesture server and write the motion as .npz.

Start the server on a trained run (extra ``serve``)::

    gesturegen serve --checkpoint runs/tiny

then, in another shell::

    python examples/stream_wav.py speech.wav motion.npz --words words.tsv --labels timeline.json

The audio is sent at real time in 0.1 s pieces of int16 PCM (``--fast``: as fast as the
server takes it), the ``frames`` messages are collected until ``done``, and the motion
(``positions (T, 53, 3)``, ``fps``) is written to the ``.npz``, which ``gesturegen render``
plays. The script needs only numpy and websockets besides ``gesturegen.client``, which is one
file you can copy into your own engine integration.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from gesturegen.client import StreamError, stream_wav


def read_words(path: str) -> list[tuple[float, float, str]]:
    """``start<TAB>end<TAB>word`` lines (seconds), as in a corpus ``words.tsv``."""
    words = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            parts = line.rstrip("\n").split("\t")
            if len(parts) == 3:
                try:
                    words.append((float(parts[0]), float(parts[1]), parts[2]))
                except ValueError:  # a header line
                    continue
    return words


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("wav", help="PCM WAV file (any rate, mono or stereo)")
    p.add_argument("out", help="motion file to write (.npz)")
    p.add_argument("--url", default="ws://127.0.0.1:8765/stream", help="the server's stream URL")
    p.add_argument("--words", help="word timings: start<TAB>end<TAB>word lines")
    p.add_argument("--labels", help="label timeline (JSON, the --labels format)")
    p.add_argument("--speaker", help="speaker name or id")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rotations", action="store_true", help="also receive joint rotations")
    p.add_argument("--fast", action="store_true", help="do not pace the audio at real time")
    args = p.parse_args()
    try:
        motion = stream_wav(
            args.url,
            args.wav,
            words=read_words(args.words) if args.words else None,
            labels=args.labels,
            out=args.out,
            speaker=args.speaker,
            seed=args.seed,
            rotations=args.rotations,
            realtime=not args.fast,
        )
    except (StreamError, OSError, ValueError) as exc:
        print(f"stream_wav: error: {exc}", file=sys.stderr)
        return 2
    lat = np.asarray(motion.latencies)
    print(
        f"{len(motion.positions)} frames at {motion.fps:g} fps in {motion.seconds:.1f} s; "
        f"frame latency p50 {np.median(lat) * 1000:.0f} ms, max {lat.max() * 1000:.0f} ms"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
