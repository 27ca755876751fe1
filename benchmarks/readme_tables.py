"""Regenerate the measured tables of README.md from the JSON the runs wrote (never copied).

Every block between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` in the README is
replaced by the table made from its source:

* ``demo-training``, ``demo-handedness``, ``demo-features``: ``DEMO/demo_numbers.json``;
* ``demo-evaluation``, ``demo-counterfactual``: ``DEMO/evaluation/report.json``;
* ``control-seeds`` (or the block ``--seeds-block`` names, e.g. ``demo-seeds``,
  ``finger-head-seeds``): ``SEEDS/control_seeds.json`` (``benchmarks/control_seeds.py``;
  several folders are merged seed by seed, e.g. one seed retrained beside two others);
* ``ablation``: ``ABLATION/ablation.md`` (``gesturegen ablate``), its tables as written.

A block whose source is not given (or missing) is left as it is. Usage::

    python benchmarks/readme_tables.py --demo demo_out [--seeds DIR [DIR ...]] [--seeds-block NAME]
        [--ablation DIR] [--readme README.md] [--check]

``--check`` only reports which blocks would change (exit 1 if any).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

from gesturegen.evaluation.report import (
    counterfactual_table,
    evaluation_table,
    fmt,
    markdown_table,
)
from gesturegen.runtime import atomic_write_text

_BLOCK = re.compile(r"(<!-- table:([\w-]+) -->\n)(.*?)(<!-- /table:\2 -->)", re.S)

SEED_KEYS = (
    ("real_plan_speaking_over_pause", "real speech, planned: speaking / pauses (target >= 1.3)"),
    (
        "real_plan_slower_over_faster_arm",
        "real speech, planned: slower / faster arm (target >= 0.5)",
    ),
    (
        "real_plan_speed_over_real",
        "real speech, planned: wrist speed / real mocap's (target >= 0.5)",
    ),
    ("real_speaking_over_pause", "real speech, label-free: wrist speed speaking / pauses"),
    ("real_slower_over_faster_arm", "real speech, label-free: slower / faster arm"),
    ("real_speed_over_real", "real speech, label-free: wrist speed / real mocap's"),
    ("handedness_right", "right hand asked: right/left wrist speed"),
    ("handedness_left", "left hand asked: left/right wrist speed"),
    ("fingertip_right_G", "right fingertip ratio, G asked"),
    ("fingertip_right_B", "right fingertip ratio, B asked"),
    ("fingertip_left_G", "left fingertip ratio, G asked"),
    ("fingertip_left_B", "left fingertip ratio, B asked"),
    ("counterfactual_hand_groups", "counterfactual accuracy, hand groups"),
    ("moved_hand_groups", "edited frames moved to the requested class"),
)


def training_table(numbers: dict) -> str:
    rows = [
        [
            k,
            str(v["steps"]),
            str(v["best_epoch"]),
            fmt(v["first_val_loss"], 4),
            fmt(v["best_val_loss"], 4),
        ]
        for k, v in numbers["training"].items()
    ]
    header = ["stage", "steps", "best epoch", "val loss after epoch 1", "best val loss"]
    return markdown_table(header, rows)


def handedness_table(numbers: dict) -> str:
    hand = numbers["handedness"]
    keys = [
        ("right", "right asked: right/left"),
        ("left", "left asked: left/right"),
        ("right_G", "right G"),
        ("right_B", "right B"),
        ("left_G", "left G"),
        ("left_B", "left B"),
    ]
    rows = [[cid] + [str(r.get(k, "-")) for k, _ in keys] for cid, r in hand["clips"].items()]
    rows.append(["median"] + [str(hand["median"].get(k, "-")) for k, _ in keys])
    return markdown_table(["clip"] + [t for _, t in keys], rows)


def seeds_table(result: dict) -> str:
    summary = result["summary"]
    rows = []
    for key, title in SEED_KEYS:
        s = summary.get(key)
        if s:
            rows.append([title, fmt(s["median"], 3), f"{fmt(s['min'], 3)} - {fmt(s['max'], 3)}"])
    groups = sorted(
        k[len("counterfactual_over_ceiling_") :]
        for k in summary
        if k.startswith("counterfactual_over_ceiling_")
    )
    for g in groups:
        c, r = summary.get(f"ceiling_{g}"), summary[f"counterfactual_over_ceiling_{g}"]
        rows.append(
            [
                f"{g}: counterfactual / ceiling (ceiling {fmt(c['median'], 3)})",
                fmt(r["median"], 2),
                f"{fmt(r['min'], 2)} - {fmt(r['max'], 2)}",
            ]
        )
    seeds = ", ".join(str(s) for s in result["seeds"])
    return markdown_table(
        [f"figure (median over clips; seeds {seeds})", "median", "min - max"], rows
    )


def without_headings(md: str) -> str:
    """A Markdown text without its top-level heading lines."""
    keep = [ln for ln in md.splitlines() if not ln.startswith("# ")]
    return "\n".join(keep).strip()


def merged_seeds(folders: list[Path]) -> dict | None:
    """The ``control_seeds.json`` of ``folders`` as one result: their per-seed figures (a seed
    in a later folder replaces an earlier one's) and the median, min and max over all seeds;
    None when no folder has one."""
    per_seed: dict[str, dict[str, float]] = {}
    for folder in folders:
        path = folder / "control_seeds.json"
        if path.is_file():
            per_seed.update(json.loads(path.read_text())["per_seed"])
    if not per_seed:
        return None
    keys = dict.fromkeys(k for figures in per_seed.values() for k in figures)
    summary = {}
    for k in keys:
        vals = np.array([f[k] for f in per_seed.values() if k in f], float)
        summary[k] = {"median": float(np.median(vals)), "min": vals.min(), "max": vals.max()}
    return {"seeds": sorted(per_seed, key=int), "per_seed": per_seed, "summary": summary}


def tables(
    demo: Path | None,
    seeds: list[Path] | None,
    ablation: Path | None,
    seeds_block: str = "control-seeds",
) -> dict[str, str]:
    out: dict[str, str] = {}
    if demo is not None and (demo / "demo_numbers.json").is_file():
        numbers = json.loads((demo / "demo_numbers.json").read_text())
        out["demo-training"] = training_table(numbers)
        if numbers.get("handedness", {}).get("clips"):
            out["demo-handedness"] = handedness_table(numbers)
        if numbers.get("feature_table"):
            out["demo-features"] = without_headings(numbers["feature_table"])  # no heading
    if demo is not None and (demo / "evaluation" / "report.json").is_file():
        report = json.loads((demo / "evaluation" / "report.json").read_text())
        out["demo-evaluation"] = evaluation_table(report, "tiny demo model")
        out["demo-counterfactual"] = counterfactual_table(report)
    result = merged_seeds(seeds) if seeds else None
    if result is not None:
        out[seeds_block] = seeds_table(result)
    if ablation is not None and (ablation / "ablation.md").is_file():
        out["ablation"] = without_headings((ablation / "ablation.md").read_text())
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path)
    ap.add_argument(
        "--seeds",
        type=Path,
        nargs="+",
        help="control_seeds.py --out folder(s); several are merged seed by seed",
    )
    ap.add_argument("--ablation", type=Path)
    ap.add_argument(
        "--seeds-block",
        default="control-seeds",
        help="README block the --seeds table fills (e.g. control-seeds, demo-seeds, aligner-seeds)",
    )
    ap.add_argument(
        "--readme", type=Path, default=Path(__file__).resolve().parents[1] / "README.md"
    )
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    made = tables(args.demo, args.seeds, args.ablation, args.seeds_block)
    text = args.readme.read_text()
    changed = []

    def fill(m: re.Match) -> str:
        name = m.group(2)
        if name not in made:
            return m.group(0)
        body = made[name].rstrip() + "\n"
        if body != m.group(3):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    new = _BLOCK.sub(fill, text)
    for name in changed:
        print(f"{'would change' if args.check else 'updated'}: {name}")
    if args.check:
        return 1 if changed else 0
    if changed:
        atomic_write_text(args.readme, new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
