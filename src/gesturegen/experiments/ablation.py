"""The ``ablate`` job: the paper's ablation (§6) with one seed and one budget for all variants.

Variants (:data:`VARIANTS`): ``full``; ``without_features`` (``generator.use_labels=false``: the
generator gets no form-and-meaning labels); ``without_apn`` (``generator.use_apn=false``:
no aPN over the seed frames); ``without_both``.

Sharing: the codec (VQ_G + VQ_A), the aPN and the evaluation networks (embedder + recogniser)
do not depend on the two ablation flags, so they are trained **once** into ``DIR/shared`` with
the base config, and their weights (and stage summaries) are copied into every variant's run
folder ``DIR/<variant>``. Only the generator is trained per variant, with the same
``train.seed`` and the same ``train.generator`` budget, so the whole difference between rows
is the generator's inputs, and every variant is scored in the same FGD feature space (one
embedder). Each variant is then evaluated like ``gesturegen evaluate`` (``report.json`` in its
folder), and ``DIR/ablation.csv`` (one row per variant and corpus) and ``DIR/ablation.md``
(the paper's layout, with the ground-truth row of the full variant's report) are written. Both
carry the chunk-join columns (join velocity and jerk on the unblended chunk outputs, rest
reversion at chunk onsets), which measure what the aPN is for, and FGD with its bootstrap
interval.

Re-running the same command resumes: finished stages are skipped, weights already in a variant
folder are kept.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from gesturegen.checkpoint import RunDir
from gesturegen.config import load_config
from gesturegen.errors import UserError
from gesturegen.evaluation.evaluate import evaluate, write_report
from gesturegen.evaluation.report import (
    column_legend,
    comparison_table,
    counterfactual_comparison,
    csv_rows,
    to_csv,
)
from gesturegen.models.builders import EMBEDDER, GUIDE, RECOGNIZER
from gesturegen.runtime import atomic_write_json, atomic_write_text

log = logging.getLogger(__name__)

VARIANTS: dict[str, tuple[str, ...]] = {
    "full": (),
    "without_features": ("generator.use_labels=false",),
    "without_apn": ("generator.use_apn=false",),
    "without_both": ("generator.use_labels=false", "generator.use_apn=false"),
}
"""Variant name -> config overrides applied after the user's ``--set`` values."""

TITLES = {
    "full": "full",
    "without_features": "w/o features",
    "without_apn": "w/o aPN",
    "without_both": "w/o both",
}
SHARED_DIR = "shared"
SHARED_STAGES = ("codec", "apn", "embedder")
SHARED_WEIGHTS = ("codec", "audio_codec", "apn", EMBEDDER, RECOGNIZER, GUIDE)  # guide: loss.control
_FLAGS = ("generator.use_labels", "generator.use_apn")


def _seed_variant(shared: RunDir, run: RunDir) -> None:
    """Copy the shared stage weights and summaries into a variant folder (missing files only)."""
    run.root.mkdir(parents=True, exist_ok=True)
    more_guides = sorted(p.stem for p in shared.root.glob(f"{GUIDE}_*.safetensors"))
    for name in (*SHARED_WEIGHTS, *more_guides):  # guide_2 ...: recognizer.guides > 1
        src, dst = shared.weights_path(name), run.weights_path(name)
        if src.is_file() and not dst.is_file():
            tmp = dst.with_name(f".{dst.name}.tmp")
            shutil.copyfile(src, tmp)
            tmp.replace(dst)
    meta = run.meta()
    stages = meta.setdefault("stages", {})
    for stage, info in shared.meta().get("stages", {}).items():
        if stage in SHARED_STAGES:
            stages.setdefault(stage, info)
    # relative to the variant folder, so that the ablation folder can be moved as a whole
    meta["shared_stages_from"] = os.path.relpath(shared.root, run.root)
    atomic_write_json(run.root / "meta.json", meta)


def run_ablation(
    data_dir: str | Path,
    out_dir: str | Path,
    config: str | Path | None = None,
    overrides: Sequence[str] = (),
    split: str = "test",
    seed: int = 0,
    max_clips: int | None = None,
    device: str = "cpu",
    diversity_repeats: int = 100,
    variants: Sequence[str] = tuple(VARIANTS),
    progress: bool = True,
) -> dict:
    """Train and evaluate the ablation variants into ``out_dir`` (see the module docstring).

    Args:
        data_dir: prepared dataset with an annotated corpus.
        out_dir: output folder (``shared/``, one folder per variant, ``ablation.csv``/``.md``).
        config: base experiment YAML.
        overrides: ``key=value`` overrides of the base config (budget, sizes, seed).
        split: split to evaluate.
        seed: evaluation seed (generation and diversity pairs).
        max_clips: at most this many evaluation clips per corpus.
        device: device of the evaluation (training uses ``train.accelerator``).
        diversity_repeats: diversity draws for the spread.
        variants: subset of :data:`VARIANTS` to run, in this order.
        progress: show progress bars.

    Returns:
        ``{"rows": [csv rows], "reports": {variant: report}, "csv": path, "markdown": path,
        "table": markdown text}``.

    Raises:
        UserError: unknown variant, no annotated corpus, or any error of training/evaluation.
    """
    from gesturegen.training.data import TrainingData
    from gesturegen.training.run import train

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise UserError(f"unknown ablation variant(s) {unknown} (known: {', '.join(VARIANTS)})")
    for o in overrides:
        if o.partition("=")[0].strip() in _FLAGS:
            log.warning("override %s is replaced by each variant's own setting", o)
    out = Path(out_dir)
    if out.is_file():
        raise UserError(f"{out}: exists and is not a directory")
    base = load_config(config, overrides)
    data = TrainingData.open(data_dir, base)
    if not data.has_annotated("train"):
        raise UserError(
            f"{data_dir}: the ablation needs an annotated corpus in the training "
            "split (the variants differ in how they use its labels)"
        )
    out.mkdir(parents=True, exist_ok=True)
    shared = RunDir(out / SHARED_DIR)
    for stage in SHARED_STAGES:
        log.info("ablation: shared stage %s", stage)
        train(shared.root, data_dir, base, stage, resume=True)
    reports: dict[str, dict] = {}
    rows: list[dict] = []
    for i, name in enumerate(variants):
        log.info("ablation: variant %d/%d %s", i + 1, len(variants), name)
        cfg = load_config(config, [*overrides, *VARIANTS[name]])
        run = RunDir(out / name)
        _seed_variant(shared, run)
        train(run.root, data_dir, cfg, "generator", resume=True)
        report = evaluate(
            run.root,
            data_dir,
            split=split,
            seed=seed,
            max_clips=max_clips,
            device=device,
            diversity_repeats=diversity_repeats,
            progress=progress,
        )
        write_report(run.root / "report.json", report)
        reports[name] = report
        rows += csv_rows(name, report)
    corpora = list(next(iter(reports.values()))["corpora"]) if reports else []
    gt = reports.get("full") or next(iter(reports.values()), None)
    table = comparison_table([(TITLES[n], reports[n]) for n in reports], corpora, gt_report=gt)
    card = (gt or {}).get("config_card", {})
    md = (
        f"# Ablation\n\nsplit {split}, evaluation seed {seed}, training seed "
        f"{base.train.seed}, generator budget: {base.train.generator.epochs} epochs"
        f"{_budget_note(base)}; codec, aPN and embedder shared (`{SHARED_DIR}/`); "
        f"embedder sha1 {card.get('embedder_sha1')}\n\n{table}\n\n{column_legend(card)}\n"
    )
    methods = [(TITLES[n], reports[n]) for n in reports]
    for corpus in corpora:
        cf = counterfactual_comparison(methods, corpus)
        if cf:
            md += (
                f"\n## Counterfactual control, {corpus}\n\nPer group: accuracy against the "
                "edited requests / share of edited frames the edit moved to the requested "
                f"class (`gesturegen evaluate`, counterfactual_control).\n\n{cf}\n"
            )
    csv_path, md_path = out / "ablation.csv", out / "ablation.md"
    atomic_write_text(csv_path, to_csv(rows))
    atomic_write_text(md_path, md)
    return {"rows": rows, "reports": reports, "csv": csv_path, "markdown": md_path, "table": table}


def _budget_note(cfg) -> str:
    g = cfg.train.generator
    parts = []
    if g.steps_per_epoch:
        parts.append(f"at most {g.steps_per_epoch} steps each")
    if g.max_steps:
        parts.append(f"max {g.max_steps} steps")
    return f" ({', '.join(parts)})" if parts else ""
