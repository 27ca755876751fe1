"""``study analyze``: exclusions, summaries, tests, GLMM and Dunn -> report.json, report.md, plots.

:func:`analyze_responses` is the pure part (design, key, responses -> report dict; ``fast``
leaves out the GLMM and Dunn, for simulations); :func:`analyze_study` reads a study folder and
writes ``report.json`` (atomic), ``report.md`` and ``ranking.png`` / ``ranking.svg``.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gesturegen.errors import UserError, one_line
from gesturegen.runtime import atomic_write_text
from gesturegen.study.analysis.dunn import dunn_test, kruskal_wallis
from gesturegen.study.analysis.exclusions import RULE, exclude_raters
from gesturegen.study.analysis.glmm import (
    MixedModelResult,
    match_glmm,
    pairwise_glmm,
    rating_lmm,
)
from gesturegen.study.analysis.markdown import report_markdown
from gesturegen.study.analysis.summaries import (
    Summary,
    json_float,
    summarize_control,
    summarize_match,
    summarize_pairwise,
    summarize_rating,
)
from gesturegen.study.analysis.tables import StudyData, study_tables
from gesturegen.study.layout import (
    Response,
    StudyDesign,
    StudyKey,
    read_design,
    read_key,
    read_responses,
    write_json_atomic,
)

log = logging.getLogger(__name__)

MEASURES = {
    "pairwise": "Bradley-Terry strength (log-odds, sum to zero), 95 % Wald interval",
    "rating": "mean human-likeness rating (0..100), 95 % interval",
    "match": "mean appropriateness score (MAS, -2..2), 95 % interval",
}
AXIS_LABELS = {
    "pairwise": "Bradley-Terry strength (log-odds)",
    "rating": "mean human-likeness rating (0-100)",
    "match": "mean appropriateness score (-2..2)",
}


def analyze_responses(
    design: StudyDesign,
    key: StudyKey,
    responses: list[Response],
    *,
    n_boot: int = 1000,
    seed: int = 0,
    fast: bool = False,
    max_failed: int = 0,
    progress: bool = False,
) -> dict:
    """The report of a study as a JSON-ready dict (no files).

    Args:
        design: the public design.
        key: the private key.
        responses: every stored response.
        n_boot: rater-bootstrap resamples (0: closed-form intervals only).
        seed: the bootstrap's seed.
        fast: leave out the GLMM and Dunn's test.
        max_failed: failed attention checks a rater may have and still be kept.
        progress: show progress bars.

    Returns:
        The report (fields: see docs/study_analysis.md).

    Raises:
        UserError: no responses, or none left after the exclusions.
    """
    if n_boot < 0:
        raise UserError(f"n_boot: must be >= 0, got {n_boot}")
    if not responses:
        raise UserError("study: no responses yet (nothing to analyse)")
    checks = exclude_raters(key, responses, max_failed=max_failed)
    excluded = {c.rater_id for c in checks if c.excluded}
    data = study_tables(design, key, responses, excluded=excluded)
    conditions = data.conditions
    n_raters = len(data.raters)
    if n_raters == 0:
        raise UserError(
            f"study: no analysable responses ({len(checks)} raters, {len(excluded)} excluded by "
            f"the attention checks)"
        )
    summary = _summarize(data, n_boot, seed, progress)
    report: dict = {
        "version": 1,
        "study_type": design.type,
        "conditions": conditions,
        "n_raters": n_raters,
        "n_raters_total": len(checks),
        "n_responses": _n_analysed(data),
        "sources": _count({c.source for c in checks}, [c.source for c in checks]),
        "exclusion_rule": RULE.format(max_failed=max_failed),
        "excluded": [
            {
                "rater_id": c.rater_id,
                "source": c.source,
                "checks": c.checks,
                "failed": c.failed,
            }
            for c in checks
            if c.excluded
        ],
        "raters_without_checks": sum(1 for c in checks if c.checks == 0),
        "ranking_measure": MEASURES[design.type],
        "ranking": summary.ranking,
        design.type: summary.section,
        "tests": {"primary": summary.primary, **summary.extra_tests},
        "n_boot": int(n_boot),
        "seed": int(seed),
        "warnings": list(summary.warnings),
    }
    if data.control is not None:
        report["control"] = summarize_control(
            data.control, conditions, n_raters, n_boot=n_boot, seed=seed
        )
    if data.skipped:
        report["warnings"].append(
            "responses left out: "
            + ", ".join(f"{n} ({why})" for why, n in sorted(data.skipped.items()))
        )
    if not fast:
        stages = tqdm(total=2, desc="mixed model and Dunn", disable=not progress, leave=False)
        report["tests"]["glmm"] = _glmm(data)
        stages.update()
        report["tests"].update(_dunn(data))
        stages.update()
        stages.close()
    return report


def _count(keys: set[str], values: list[str]) -> dict[str, int]:
    return {k: values.count(k) for k in sorted(keys)}


def _n_analysed(data: StudyData) -> int:
    parts = (data.pairwise, data.rating, data.match, data.control)
    return int(sum(len(p.value) for p in parts if p is not None))


def _summarize(data: StudyData, n_boot: int, seed: int, progress: bool) -> Summary:
    n, conds = len(data.raters), data.conditions
    if data.study_type == "pairwise":
        if data.pairwise is None or len(data.pairwise.value) == 0:
            raise UserError("study: no pairwise responses left after the exclusions")
        return summarize_pairwise(
            data.pairwise, conds, n, n_boot=n_boot, seed=seed, progress=progress
        )
    if data.study_type == "rating":
        if data.rating is None or len(data.rating.value) == 0:
            raise UserError("study: no rating responses left after the exclusions")
        return summarize_rating(data.rating, conds, n, n_boot=n_boot, seed=seed, progress=progress)
    if data.match is None or len(data.match.value) == 0:
        raise UserError("study: no match responses left after the exclusions")
    return summarize_match(data.match, conds, n, n_boot=n_boot, seed=seed, progress=progress)


def _model_dict(result: MixedModelResult) -> dict:
    return {
        "model": result.model,
        "coefficients": [
            {
                "name": c.name,
                "estimate": json_float(c.estimate),
                "se": json_float(c.se),
                "low": json_float(c.low),
                "high": json_float(c.high),
                "p": json_float(c.p),
            }
            for c in result.coefficients
        ],  # fmt: skip
        "random_sd": {k: json_float(v) for k, v in result.random_sd.items()},
        "n_obs": result.n_obs,
        "converged": result.converged,
        "note": result.note,
    }


def _glmm(data: StudyData) -> dict:
    """The mixed model of the study type, or ``{"skipped": reason}`` when it cannot be fitted."""
    if len(data.raters) < 3:
        return {"skipped": "fewer than 3 raters"}
    try:
        if data.pairwise is not None:
            if (data.pairwise.value != 0).sum() < 5:
                return {"skipped": "fewer than 5 non-tie answers"}
            return _model_dict(pairwise_glmm(data.pairwise, data.conditions))
        if data.rating is not None:
            return _model_dict(rating_lmm(data.rating, data.conditions))
        if data.match is not None:
            if (data.match.value != 0).sum() < 5:
                return {"skipped": "fewer than 5 non-tie answers"}
            return _model_dict(match_glmm(data.match, data.conditions))
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        log.warning("mixed model failed: %s", exc)
        return {"skipped": f"the fit failed: {one_line(exc)}"}
    return {"skipped": "no data"}


def _dunn_groups(data: StudyData) -> tuple[list[np.ndarray], str]:
    k = len(data.conditions)
    if data.pairwise is not None:
        p = data.pairwise
        win_second = np.where(p.value > 0, 1.0, np.where(p.value < 0, 0.0, 0.5))
        wins = np.zeros((len(data.raters), k))
        n = np.zeros((len(data.raters), k))
        np.add.at(wins, (p.rater, p.second), win_second)
        np.add.at(wins, (p.rater, p.first), 1.0 - win_second)
        np.add.at(n, (p.rater, p.second), 1.0)
        np.add.at(n, (p.rater, p.first), 1.0)
        groups = [wins[n[:, c] > 0, c] / n[n[:, c] > 0, c] for c in range(k)]
        return groups, "per-rater win rates of each condition"
    d = data.rating if data.rating is not None else data.match
    what = "ratings" if data.rating is not None else "answers towards the matched stimulus"
    return [d.value[d.condition == c] for c in range(k)], what


def _dunn(data: StudyData) -> dict:
    groups, what = _dunn_groups(data)
    if sum(len(g) > 0 for g in groups) < 2:
        return {"dunn": {"skipped": "fewer than 2 conditions with answers"}}
    try:
        kw = kruskal_wallis(groups)
        comps = dunn_test(groups, adjust="holm")
    except UserError as exc:
        return {"dunn": {"skipped": str(exc)}}

    names = data.conditions
    return {
        "kruskal": {
            "statistic": json_float(kw.statistic),
            "df": kw.df,
            "p": json_float(kw.p),
            "data": what,
        },
        "dunn": {
            "adjust": "holm",
            "data": what,
            "comparisons": [
                {
                    "a": names[c.a],
                    "b": names[c.b],
                    "mean_rank_a": json_float(c.mean_rank_a),
                    "mean_rank_b": json_float(c.mean_rank_b),
                    "z": json_float(c.z),
                    "p": json_float(c.p),
                    "p_adjusted": json_float(c.p_adjusted),
                }
                for c in comps
            ],  # fmt: skip
        },
    }


def analyze_study(
    study_dir: str | Path,
    out_dir: str | Path,
    *,
    n_boot: int = 1000,
    seed: int = 0,
    progress: bool = False,
) -> dict:
    """Analyse a study folder and write the report.

    Args:
        study_dir: a folder with ``study.json``, ``private/key.json`` and ``responses.sqlite``.
        out_dir: where ``report.json``, ``report.md``, ``ranking.png`` and ``ranking.svg`` go
            (created if missing).
        n_boot: rater-bootstrap resamples.
        seed: the bootstrap's seed.
        progress: show progress bars.

    Returns:
        The report dict (also in ``report.json``), with ``files``: the paths written.

    Raises:
        UserError: an unreadable study folder, or no analysable responses.
    """
    design, key = read_design(study_dir), read_key(study_dir)
    responses = read_responses(study_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)  # NaN means of empty groups
        report = analyze_responses(
            design, key, responses, n_boot=n_boot, seed=seed, progress=progress
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from gesturegen.study.analysis.plots import plot_ranking

    title = f"{design.type} study, {report['n_raters']} raters"
    figures = plot_ranking(report["ranking"], AXIS_LABELS[design.type], title, out)
    md = out / "report.md"
    report["files"] = [str(out / "report.json"), str(md), *map(str, figures)]
    atomic_write_text(md, report_markdown(report))
    write_json_atomic(out / "report.json", report)
    return report
