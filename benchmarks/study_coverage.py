"""Coverage of the study analysis's 95 % intervals, and how often it recovers the true order.

For ``R`` repeats: build a design (seed = repeat), simulate raters with known strengths
(:mod:`gesturegen.study.simulate`), analyse them as ``study analyze`` does (exclusions included;
the fast path: no GLMM, no Dunn), and check

* coverage: the share of the ``R x k`` ranking intervals that contain the true value of their
  condition, under the same identification as the estimate:

  - pairwise: the true strengths centred to sum to zero (Bradley-Terry, Wald intervals);
  - match: the true MAS, ``(2 sigmoid(s) - 1) (1 + Phi((|s| - 1) / noise))``;
  - rating: the true mean rating given the simulated clip offsets (a clipped normal, rater
    offsets and noise integrated out);

* recovered order: the share of repeats whose ranking lists the conditions in the true order;
* separated: the share of repeats in which the strongest and the weakest condition differ
  significantly (primary test, Holm, alpha 0.05).

Usage::

    python benchmarks/study_coverage.py [--type pairwise] [--strengths 1.0,0.5,0,-0.5]
        [--raters 40] [--clips 4] [--careless 0.1] [--noise 1.0] [--repeats 200] [--n-boot 0]

``--n-boot N`` uses rater-bootstrap intervals (rating, match: the ranking's intervals; pairwise:
the bootstrap columns are checked as well). Prints one line per figure.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from scipy.stats import norm

from gesturegen.study.analysis import analyze_responses
from gesturegen.study.design import build_design
from gesturegen.study.simulate import (
    RATER_SD,
    RATING_MID,
    RATING_NOISE_SD,
    RATING_SCALE,
    as_responses,
    clip_offsets,
    parse_strengths,
    simulate_raters,
)


def true_mas(s: float, noise: float) -> float:
    """Expected preference for the matched stimulus of an attentive simulated rater."""
    p = 1.0 / (1.0 + math.exp(-s))
    q = norm.cdf((abs(s) - 1.0) / noise) if noise > 0 else float(abs(s) > 1.0)
    return (2.0 * p - 1.0) * (1.0 + q)


def clipped_normal_mean(mu: float, sd: float, lo: float = 0.0, hi: float = 100.0) -> float:
    """E[min(max(X, lo), hi)] for X ~ N(mu, sd^2)."""
    a, b = (lo - mu) / sd, (hi - mu) / sd
    inside = mu * (norm.cdf(b) - norm.cdf(a)) + sd * (norm.pdf(a) - norm.pdf(b))
    return float(lo * norm.cdf(a) + inside + hi * norm.sf(b))


def true_mean_ratings(
    strengths: list[float], clip_offsets: np.ndarray, noise: float
) -> list[float]:
    sd = math.sqrt(RATER_SD**2 + (RATING_NOISE_SD * noise) ** 2)
    return [
        float(
            np.mean(
                [clipped_normal_mean(RATING_MID + RATING_SCALE * s + c, sd) for c in clip_offsets]
            )
        )
        for s in strengths
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--type", default="pairwise", choices=("pairwise", "rating", "match"))
    p.add_argument(
        "--strengths", default="1.0,0.5,0,-0.5", help="comma-separated, one per condition"
    )
    p.add_argument("--raters", type=int, default=40)
    p.add_argument("--clips", type=int, default=4)
    p.add_argument("--careless", type=float, default=0.1)
    p.add_argument("--noise", type=float, default=1.0)
    p.add_argument("--repeats", type=int, default=200)
    p.add_argument("--n-boot", type=int, default=0)
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    values = [float(v) for v in args.strengths.split(",")]
    names = [f"c{i}" for i in range(len(values))]
    strengths = parse_strengths(",".join(f"{n}={v}" for n, v in zip(names, values, strict=True)))
    clips = [f"clip{i}" for i in range(args.clips)]
    true_order = [names[i] for i in np.argsort(-np.array(values), kind="stable")]
    covered = np.zeros(len(names))
    boot_covered = np.zeros(len(names))
    widths, ordered, separated = [], 0, 0
    start = time.time()
    for rep in range(args.repeats):
        design, key = build_design(args.type, names, clips, seed=rep)
        sim = simulate_raters(
            design, key, args.raters, rep, strengths, careless=args.careless, noise=args.noise
        )
        report = analyze_responses(
            design, key, as_responses(sim), n_boot=args.n_boot, seed=rep, fast=True
        )
        if args.type == "pairwise":
            truth = dict(zip(names, np.array(values) - np.mean(values), strict=True))
        elif args.type == "match":
            truth = {n: true_mas(v, args.noise) for n, v in zip(names, values, strict=True)}
        else:
            offsets = np.array(list(clip_offsets(key, rep).values()))
            truth = dict(zip(names, true_mean_ratings(values, offsets, args.noise), strict=True))
        for r in report["ranking"]:
            i = names.index(r["condition"])
            if r["low"] is not None and r["low"] <= truth[r["condition"]] <= r["high"]:
                covered[i] += 1
            widths.append((r["high"] or np.nan) - (r["low"] or np.nan))
        if args.type == "pairwise" and args.n_boot > 0:
            for c in report["pairwise"]["conditions"]:
                lo, hi = c["bootstrap_low"], c["bootstrap_high"]
                if lo is not None and lo <= truth[c["condition"]] <= hi:
                    boot_covered[names.index(c["condition"])] += 1
        ordered += [r["condition"] for r in report["ranking"]] == true_order
        top, bottom = true_order[0], true_order[-1]
        for c in report["tests"]["primary"]["comparisons"]:
            if {c["a"], c["b"]} == {top, bottom}:
                right_way = (c["difference"] > 0) == (c["a"] == top)
                separated += bool(c["significant"] and right_way)
    n = args.repeats
    total = covered.sum() / (n * len(names))
    print(
        f"setting: {args.type}, strengths {args.strengths}, {args.raters} raters, {args.clips} "
        f"clips, careless {args.careless}, noise {args.noise}, {n} repeats, n_boot {args.n_boot}"
    )
    n_intervals = n * len(names)
    print(
        f"coverage of the 95 % ranking intervals: {total:.3f} ({int(covered.sum())}/{n_intervals})"
    )
    print(
        "coverage per condition: "
        + ", ".join(f"{c}={v / n:.3f}" for c, v in zip(names, covered, strict=True))
    )
    if args.type == "pairwise" and args.n_boot > 0:
        print(f"coverage of the rater-bootstrap intervals: {boot_covered.sum() / n_intervals:.3f}")
    print(f"mean interval width: {np.nanmean(widths):.3f}")
    print(f"recovered order: {ordered / n:.3f} ({ordered}/{n})")
    print(f"strongest vs weakest separated (alpha 0.05, Holm): {separated / n:.3f}")
    print(f"time: {time.time() - start:.1f} s")


if __name__ == "__main__":
    main()
