"""Benchmark ``gesturegen prepare``: corpus seconds per wall second and peak memory, at two sizes.

Builds a demo-size corpus pair and one 10x larger in a temporary folder (with the synthetic
generator when it is importable, else the small corpus helper of the tests), runs ``prepare``
in a subprocess for each and prints::

    prepare demo: 400.0 s corpus / 2.10 s wall (190x real time), peak RSS 310 MB
    prepare 10x:  4000.0 s corpus / 15.3 s wall (261x real time), peak RSS 320 MB
    peak memory ratio 10x / demo: 1.03

Targets: >= 50x real time on 2 cores; peak memory within 20% between the sizes.

Usage: ``python benchmarks/prepare.py [--scale 10] [--clips 40] [--seconds 10] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _with_synthetic(out: Path, annotated: int, unannotated: int, seconds: float) -> bool:
    """Try ``gesturegen.corpora.synthetic.synthesize_corpora``; False when it is unavailable."""
    try:
        from gesturegen.corpora.synthetic import synthesize_corpora
    except ImportError:
        return False
    wanted = {
        "annotated_clips": annotated,
        "unannotated_clips": unannotated,
        "seconds": seconds,
        "seed": 0,
    }
    params = inspect.signature(synthesize_corpora).parameters
    kwargs = {k: v for k, v in wanted.items() if k in params}
    try:
        synthesize_corpora(out, **kwargs)
    except TypeError as exc:
        print(f"synthesize_corpora({kwargs}) failed ({exc}); using the test corpus helper")
        shutil.rmtree(out, ignore_errors=True)
        return False
    return True


def build_corpora(out: Path, annotated: int, unannotated: int, seconds: float) -> list[str]:
    """Write an annotated and an unannotated corpus under ``out``; ``NAME=DIR`` arguments."""
    out.mkdir(parents=True, exist_ok=True)
    source = "synthetic generator"
    if not _with_synthetic(out, annotated, unannotated, seconds):
        sys.path.insert(0, str(ROOT / "tests"))
        from helpers_corpus import make_corpus

        make_corpus(out, "saga", n_clips=annotated, seconds=seconds, annotated=True, seed=1)
        make_corpus(
            out,
            "bige",
            n_clips=unannotated,
            seconds=seconds,
            annotated=False,
            seed=2,
            fps=25.0,
            sample_rate=22050,
            speakers=("ted_1", "ted_2", "ted_3"),
        )
        source = "tests/helpers_corpus.py"
    dirs = sorted(p.parent for p in out.glob("*/splits.json"))
    print(f"built {len(dirs)} corpora in {out} with the {source}")
    return [f"{d.name}={d}" for d in dirs]


def run_prepare(out: Path, corpora: list[str]) -> tuple[float, float, float]:
    """Run ``gesturegen prepare`` in a subprocess: (corpus seconds, wall seconds, peak MB)."""
    cmd = [sys.executable, "-m", "gesturegen", "prepare", str(out), "--no-progress"]
    for c in corpora:
        cmd += ["--corpus", c]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    output = proc.stdout.read().decode() if proc.stdout else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"prepare failed ({proc.returncode}):\n{output}")
    seconds = json.loads((out / "manifest.json").read_text())["corpus_seconds"]
    peak_mb = usage.ru_maxrss / 1024  # Linux: kilobytes
    return float(seconds), wall, peak_mb


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=40, help="demo clips (1/5 annotated)")
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds per clip")
    ap.add_argument("--scale", type=int, default=10, help="size factor of the large run")
    ap.add_argument("--keep", type=Path, help="work here and keep the files")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="gesturegen-bench-"))
    peaks = {}
    try:
        for label, factor in (("demo", 1), (f"{args.scale}x", args.scale)):
            n = args.clips * factor
            corpora = build_corpora(work / f"corpus-{label}", n // 5, n - n // 5, args.seconds)
            seconds, wall, peak = run_prepare(work / f"prepared-{label}", corpora)
            peaks[label] = peak
            print(
                f"prepare {label}: {seconds:.1f} s corpus / {wall:.2f} s wall "
                f"({seconds / wall:.0f}x real time), peak RSS {peak:.0f} MB",
                flush=True,
            )
        demo, big = peaks["demo"], peaks[f"{args.scale}x"]
        print(f"peak memory ratio {args.scale}x / demo: {big / demo:.2f}")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
