"""Benchmark of ``gesturegen synth``: seconds of corpus generated per second of CPU time.

Usage: ``python benchmarks/synth.py [--annotated-clips N] [--unannotated-clips N]
[--seconds S]`` (defaults: the demo corpus, 16 + 48 clips of 20 s). Target: >= 20 s of corpus
per CPU second. Prints one line ``synth: X s of corpus per CPU second`` plus the details.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from gesturegen.corpora.synthetic import synthesize_corpora

TARGET = 20.0  # seconds of corpus per CPU second (issue 2)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--annotated-clips", type=int, default=16)
    p.add_argument("--unannotated-clips", type=int, default=48)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--speakers", type=int, default=4)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        summary = synthesize_corpora(
            tmp,
            annotated_clips=args.annotated_clips,
            unannotated_clips=args.unannotated_clips,
            speakers=args.speakers,
            seconds=args.seconds,
            progress=False,
        )
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    rate = summary["seconds"] / cpu
    print(
        f"synth: {rate:.1f} s of corpus per CPU second "
        f"({summary['seconds']:.0f} s of corpus, {summary['clips']} clips, {cpu:.2f} CPU s, "
        f"{wall:.2f} s wall; target >= {TARGET:.0f})"
    )
    return 0 if rate >= TARGET else 1


if __name__ == "__main__":
    raise SystemExit(main())
