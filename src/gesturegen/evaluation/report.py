"""Markdown and CSV tables of evaluation reports (the paper's layout: methods as rows, metrics
as columns, one block of columns per corpus).

Cells: FGD of a model row with its bootstrap interval ``[lo, hi]`` (``fgd_ci``), FGD of the GT
row with the split-half ground-truth FGD (``fgd_split_half``, the noise floor); Diversity is the
mean over the diversity repeats (``diversity_repeats.mean``), not the single draw
``diversity``; the join columns (``joins``) are measured on the unblended chunk outputs, the GT
row at the same frames of the ground truth; control accuracy of a model row with the
recogniser's ceiling on ground truth.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence

# (column title, key path inside a report row, digits)
METRIC_COLUMNS: tuple[tuple[str, tuple[str, ...], int], ...] = (
    ("FGD ↓", ("fgd",), 3),
    ("Diversity ↑", ("diversity_repeats", "mean"), 3),
    ("MAJE ↓", ("maje",), 4),
    ("BC ↑", ("bc",), 3),
    ("Control acc. ↑", ("control", "accuracy"), 3),
    ("Counterf. acc. ↑", ("counterfactual_control", "hand_groups", "accuracy"), 3),
    ("Moved ↑", ("counterfactual_control", "hand_groups", "changed_to_requested"), 3),
    ("Join vel.", ("joins", "velocity"), 3),
    ("Join jerk", ("joins", "jerk"), 1),
    ("Rest rev.", ("joins", "rest_reversion"), 3),
)
CSV_FIELDS = (
    "variant",
    "corpus",
    "annotated",
    "n_clips",
    "n_windows",
    "fgd",
    "fgd_ci_lo",
    "fgd_ci_hi",
    "gt_fgd_split_half",
    "diversity_mean",
    "diversity_std",
    "diversity_single_draw",
    "maje",
    "mpjpe",
    "bc_emage",
    "bc_ha2g",
    "bc_beat2022",
    "control_accuracy",
    "control_macro_f1",
    "control_majority_rate",
    "control_ceiling_accuracy",
    "counterfactual_accuracy",
    "counterfactual_edited_accuracy",
    "counterfactual_changed_to_requested",
    "join_velocity",
    "join_velocity_inside",
    "join_jerk",
    "join_jerk_inside",
    "rest_reversion",
    "join_velocity_blended",
    "join_jerk_blended",
    "rest_reversion_blended",
    "gt_join_velocity",
    "gt_join_jerk",
    "gt_rest_reversion",
)


def lookup(row: dict | None, path: Sequence[str]):
    """``row[path[0]][path[1]]...`` or ``None`` where any level is missing."""
    x = row
    for key in path:
        if not isinstance(x, dict) or key not in x:
            return None
        x = x[key]
    return x


def fmt(value, digits: int = 3) -> str:
    """A number for a table cell (``-`` for missing or non-finite values)."""
    if value is None or isinstance(value, bool):
        return "-"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(v):
        return "-"
    if v != 0 and abs(v) < 10 ** (-digits):
        return f"{v:.2e}"
    return f"{v:.{digits}f}"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _cells(row: dict | None, ceiling: dict | None = None) -> list[str]:
    """Cells of a model row (``ceiling``: the ground-truth row of its report) or, without
    ``ceiling``, of the GT row."""
    out = []
    for _title, path, digits in METRIC_COLUMNS:
        cell = fmt(lookup(row, path), digits)
        if path == ("fgd",) and cell != "-":
            ci = lookup(row, ("fgd_ci",))
            half = lookup(row, ("fgd_split_half",))
            if ceiling is not None and isinstance(ci, list) and len(ci) == 2:
                cell += f" [{fmt(ci[0], digits)}, {fmt(ci[1], digits)}]"
            elif ceiling is None and half is not None:
                cell += f" (split-half {fmt(half, digits)})"
        if path == ("control", "accuracy") and ceiling is not None and cell != "-":
            cell += f" (ceil. {fmt(lookup(ceiling, path), digits)})"
        out.append(cell)
    return out


def comparison_table(
    methods: Sequence[tuple[str, dict]], corpora: Sequence[str], gt_report: dict | None = None
) -> str:
    """Rows ``GT`` (from ``gt_report``, if given) and one per ``(name, report)``.

    Args:
        methods: ``(row title, evaluation report)`` pairs.
        corpora: corpus names, one block of columns each.
        gt_report: the report whose ground-truth rows form the ``GT`` line.
    """
    header = ["Method"]
    for c in corpora:
        header += [f"{c} {title}" for title, _, _ in METRIC_COLUMNS]
    rows = []
    if gt_report is not None:
        line = ["GT"]
        for c in corpora:
            line += _cells(lookup(gt_report, ("corpora", c, "rows", "ground_truth")))
        rows.append(line)
    for name, rep in methods:
        line = [name]
        for c in corpora:
            line += _cells(
                lookup(rep, ("corpora", c, "rows", "model")),
                lookup(rep, ("corpora", c, "rows", "ground_truth")),
            )
        rows.append(line)
    return markdown_table(header, rows)


def evaluation_table(report: dict, name: str = "model") -> str:
    """The Markdown table of one report: rows GT and ``name``, columns per corpus."""
    corpora = list(report.get("corpora", {}))
    card = report.get("config_card", {})
    table = comparison_table([(name, report)], corpora, gt_report=report)
    note = (
        f"\n\nsplit {card.get('split')}, seed {card.get('seed')}, {card.get('n_clips')} "
        f"clips, {card.get('n_windows')} windows; {column_legend(card)}"
    )
    return table + note


def column_legend(card: dict) -> str:
    """What the table columns hold, from a report's config card (one paragraph)."""
    level = card.get("fgd_ci_level")
    level = "-" if level is None else f"{round(100 * float(level))}%"
    return (
        f"FGD [{level} bootstrap interval over windows], GT row: split-half FGD of the ground "
        f"truth (noise floor); Diversity: mean of {card.get('diversity_repeats')} draws of "
        f"{card.get('diversity_pairs')} pairs; BC = {card.get('beat_default')} variant; "
        "control accuracy over categorical groups (ceil. = recogniser on ground truth); "
        "join velocity (units/s) and jerk (units/s^3) on the unblended chunk outputs, GT row: "
        "the ground truth at the same frames; rest rev. = distance to the mean pose over the "
        f"{card.get('join_frames')} frames before a chunk join / after it (1: none, > 1: "
        "chunks start nearer the rest pose)"
    )


_CF = ("counterfactual_control", "hand_groups")


def counterfactual_table(report: dict, digits: int = 3) -> str:
    """Per-group counterfactual control of every annotated corpus of ``report`` (Markdown;
    empty when the report has none): the recogniser's ceiling and the edited requests'
    majority rate beside the counterfactual and the original-label accuracy."""
    blocks = []
    for corpus, sec in report.get("corpora", {}).items():
        cf = lookup(sec, ("rows", "model", "counterfactual_control"))
        if not cf:
            continue
        original = lookup(sec, ("rows", "model", "control", "per_group")) or {}
        rows = []
        for group, sc in cf["per_group"].items():
            ceiling = sc.get("ceiling")
            ratio = sc["accuracy"] / ceiling if ceiling else None
            rows.append(
                [
                    group,
                    fmt(ceiling, digits),
                    fmt(sc["majority_rate"], digits),
                    fmt(lookup(original, (group, "accuracy")), digits),
                    fmt(sc["accuracy"], digits),
                    fmt(ratio, 2),
                    fmt(sc["edited_accuracy"], digits),
                    fmt(sc["changed_to_requested"], digits),
                    str(sc["n_edits"]),
                ]
            )
        header = [
            "group",
            "ceiling",
            "majority",
            "original acc.",
            "counterf. acc.",
            "/ ceiling",
            "edited frames acc.",
            "moved to requested",
            "edits",
        ]
        blocks.append(
            f"Counterfactual control, {corpus} ({cf['n_clips']} clips, {cf['draws']} draw(s) "
            f"per group):\n\n" + markdown_table(header, rows)
        )
    return "\n\n".join(blocks)


def counterfactual_comparison(
    methods: Sequence[tuple[str, dict]], corpus: str, digits: int = 3
) -> str:
    """Per-group counterfactual accuracy / moved-to-requested of several reports side by side
    (rows: the groups of the first report that has them; empty when none has any)."""
    per = {
        name: lookup(rep, ("corpora", corpus, "rows", "model", "counterfactual_control"))
        for name, rep in methods
    }
    first = next((cf for cf in per.values() if cf), None)
    if first is None:
        return ""
    header = ["group", "ceiling"] + [f"{name} acc. / moved" for name, _ in methods]
    rows = []
    for group, sc in first["per_group"].items():
        line = [group, fmt(sc.get("ceiling"), digits)]
        for name, _ in methods:
            g = lookup(per[name], ("per_group", group))
            line.append(
                "-"
                if g is None
                else f"{fmt(g['accuracy'], digits)} / {fmt(g['changed_to_requested'], digits)}"
            )
        rows.append(line)
    return markdown_table(header, rows)


def csv_rows(variant: str, report: dict) -> list[dict]:
    """One flat row per corpus of ``report`` (fields :data:`CSV_FIELDS`)."""
    out = []
    for corpus, sec in report.get("corpora", {}).items():
        model = sec["rows"]["model"]
        gt = sec["rows"]["ground_truth"]
        out.append(
            {
                "variant": variant,
                "corpus": corpus,
                "annotated": sec.get("annotated"),
                "n_clips": sec.get("n_clips"),
                "n_windows": sec.get("n_windows"),
                "fgd": model.get("fgd"),
                "fgd_ci_lo": (model.get("fgd_ci") or [None, None])[0],
                "fgd_ci_hi": (model.get("fgd_ci") or [None, None])[1],
                "gt_fgd_split_half": gt.get("fgd_split_half"),
                "diversity_mean": lookup(model, ("diversity_repeats", "mean")),
                "diversity_std": lookup(model, ("diversity_repeats", "std")),
                "diversity_single_draw": model.get("diversity"),
                "maje": model.get("maje"),
                "mpjpe": model.get("mpjpe"),
                "bc_emage": lookup(model, ("beat_consistency", "emage")),
                "bc_ha2g": lookup(model, ("beat_consistency", "ha2g")),
                "bc_beat2022": lookup(model, ("beat_consistency", "beat2022")),
                "control_accuracy": lookup(model, ("control", "accuracy")),
                "control_macro_f1": lookup(model, ("control", "macro_f1")),
                "control_majority_rate": lookup(model, ("control", "majority_rate")),
                "control_ceiling_accuracy": lookup(gt, ("control", "accuracy")),
                "counterfactual_accuracy": lookup(model, (*_CF, "accuracy")),
                "counterfactual_edited_accuracy": lookup(model, (*_CF, "edited_accuracy")),
                "counterfactual_changed_to_requested": lookup(
                    model, (*_CF, "changed_to_requested")
                ),
                "join_velocity": lookup(model, ("joins", "velocity")),
                "join_velocity_inside": lookup(model, ("joins", "velocity_inside")),
                "join_jerk": lookup(model, ("joins", "jerk")),
                "join_jerk_inside": lookup(model, ("joins", "jerk_inside")),
                "rest_reversion": lookup(model, ("joins", "rest_reversion")),
                "join_velocity_blended": lookup(model, ("joins", "blended", "velocity")),
                "join_jerk_blended": lookup(model, ("joins", "blended", "jerk")),
                "rest_reversion_blended": lookup(model, ("joins", "blended", "rest_reversion")),
                "gt_join_velocity": lookup(gt, ("joins", "velocity")),
                "gt_join_jerk": lookup(gt, ("joins", "jerk")),
                "gt_rest_reversion": lookup(gt, ("joins", "rest_reversion")),
            }
        )
    return out


def to_csv(rows: Sequence[dict], fields: Sequence[str] = CSV_FIELDS) -> str:
    """CSV text of ``rows`` (missing values as empty cells)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})
    return buf.getvalue()
