"""Per-condition summaries and the primary tests of each study type (JSON-ready dicts).

* pairwise: Bradley-Terry strengths (sum to zero) with Hessian (Wald) intervals and, with
  ``n_boot > 0``, rater-bootstrap intervals; win rates; Wald z tests of every difference, Holm.
* rating (human-likeness, 0..100): mean and median per condition with rater-bootstrap intervals
  (``n_boot = 0``: t intervals from the rater-clustered standard error of the mean, none for
  the median); paired
  t tests on per-rater condition means, Holm.
* match (appropriateness): the mean appropriateness score (MAS, GENEA 2023: the preference for
  the matched stimulus in -2..2, averaged over answers) with intervals as for ratings; the shares
  preferring matched / no preference / mismatched; a two-sided binomial test of matched vs
  mismatched (ties left out) per condition, Holm over conditions; paired t tests of MAS between
  conditions over raters, Holm.
* control (description trials of match studies): accuracy (true description chosen, no
  preference as half) with intervals, and a binomial test against 1/2 per condition, Holm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import binomtest
from scipy.stats import t as student_t

from gesturegen.study.analysis.bootstrap import (
    bootstrap,
    bootstrap_means,
    clustered_mean_se,
    per_rater_sums,
    weighted_median,
)
from gesturegen.study.analysis.bradley_terry import (
    fit_bradley_terry,
    pairwise_tests,
    strengths_only,
    win_matrix,
    win_rates,
)
from gesturegen.study.analysis.multiple import adjust_pvalues
from gesturegen.study.analysis.paired import paired_tests, rater_means
from gesturegen.study.analysis.tables import ConditionData, PairwiseData

ALPHA = 0.05


@dataclass
class Summary:
    """What one study type contributes to the report.

    Attributes:
        section: the type's own report section.
        ranking: conditions best first, ``{"condition", "strength", "low", "high"}``.
        primary: the primary between-condition tests (``{"method", "comparisons"}``).
        extra_tests: further tests by name (e.g. ``chance``).
        warnings: lines for the report.
    """

    section: dict
    ranking: list[dict]
    primary: dict
    extra_tests: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def json_float(x: float) -> float | None:
    """A JSON-safe float (NaN and infinities become None)."""
    x = float(x)
    return x if np.isfinite(x) else None


def _ranking(conditions: list[str], value, low, high) -> list[dict]:  # noqa: ANN001
    rows = [
        {"condition": c, "strength": json_float(v), "low": json_float(lo), "high": json_float(hi)}
        for c, v, lo, hi in zip(conditions, value, low, high, strict=True)
    ]
    return sorted(rows, key=lambda r: -np.inf if r["strength"] is None else -r["strength"])


def summarize_pairwise(
    data: PairwiseData,
    conditions: list[str],
    n_raters: int,
    *,
    n_boot: int = 0,
    seed: int = 0,
    progress: bool = False,
) -> Summary:
    """Bradley-Terry analysis of pairwise answers.

    Args:
        data: pairwise answers.
        conditions: the ``k`` condition names (index order of ``data``).
        n_raters: number of raters (the rater indices of ``data`` are below it).
        n_boot: rater-bootstrap resamples (0: none).
        seed: the bootstrap's seed.
        progress: show a progress bar for the bootstrap.
    """
    k = len(conditions)
    w = win_matrix(data.first, data.second, data.value, k)
    fit = fit_bradley_terry(w)
    rates = win_rates(w)
    counts = (w + w.T).sum(axis=1)
    boot_low = boot_high = np.full(k, np.nan)
    if n_boot > 0 and n_raters > 1:
        per_rater = np.zeros((n_raters, k, k))
        win_second = np.where(data.value > 0, 1.0, np.where(data.value < 0, 0.0, 0.5))
        np.add.at(per_rater, (data.rater, data.second, data.first), win_second)
        np.add.at(per_rater, (data.rater, data.first, data.second), 1.0 - win_second)
        boot = bootstrap(
            lambda wt: strengths_only(np.tensordot(wt, per_rater, axes=1)),
            n_raters, n_boot, seed, progress=progress, desc="bootstrap (Bradley-Terry)",
        )  # fmt: skip
        boot_low, boot_high = boot.low, boot.high
    tests = pairwise_tests(fit)
    section = {
        "model": "Bradley-Terry, P(i preferred over j) = sigmoid(s_i - s_j), ties as half wins",
        "identification": "sum to zero (a strength is the log-odds distance from the average)",
        "conditions": [
            {
                "condition": c,
                "strength": json_float(fit.strengths[i]),
                "se": json_float(fit.se[i]),
                "low": json_float(fit.low[i]),
                "high": json_float(fit.high[i]),
                "bootstrap_low": json_float(boot_low[i]),
                "bootstrap_high": json_float(boot_high[i]),
                "win_rate": json_float(rates[i]),
                "comparisons": json_float(counts[i]),
            }
            for i, c in enumerate(conditions)
        ],
        "n_comparisons": json_float(fit.n_comparisons),
        "ties": int((data.value == 0).sum()),
        "right_preferred_share": json_float(np.mean(data.value > 0)) if len(data.value) else None,
        "converged": fit.converged,
        "regularized": fit.regularized,
        "intervals": "95 % Wald (inverse Hessian); bootstrap_*: rater bootstrap percentiles",
    }
    primary = {
        "method": "Bradley-Terry Wald z test of each strength difference, Holm-adjusted",
        "comparisons": [
            {
                "a": conditions[t.a],
                "b": conditions[t.b],
                "difference": json_float(t.difference),
                "se": json_float(t.se),
                "statistic": json_float(t.z),
                "p": json_float(t.p),
                "p_adjusted": json_float(t.p_adjusted),
                "significant": bool(t.p_adjusted < ALPHA),
            }
            for t in tests
        ],
    }
    warnings = []
    if fit.regularized:
        warnings.append(
            "Bradley-Terry: some condition won or lost all its comparisons; one pseudo-tie per "
            "compared pair was added so that the strengths are finite"
        )
    return Summary(
        section, _ranking(conditions, fit.strengths, fit.low, fit.high), primary, {}, warnings
    )


def _mean_intervals(
    sums: np.ndarray, counts: np.ndarray, n_boot: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    mean, se = clustered_mean_se(sums, counts)
    if n_boot > 0 and sums.shape[0] > 1:
        boot = bootstrap_means(sums, counts, n_boot, seed)
        return mean, boot.low, boot.high, "95 % rater bootstrap percentile"
    raters = np.maximum((counts > 0).sum(axis=0), 2)
    q = student_t.ppf(0.975, raters - 1)  # t with (raters - 1) df: clusters, not answers
    return mean, mean - q * se, mean + q * se, "95 % t interval, rater-clustered standard error"


def _paired(data: ConditionData, conditions: list[str], n_raters: int, what: str) -> dict:
    sums, counts = per_rater_sums(data.rater, data.condition, data.value, n_raters, len(conditions))
    tests = paired_tests(rater_means(sums, counts))
    return {
        "method": f"paired t test of per-rater mean {what} over raters, Holm-adjusted",
        "comparisons": [
            {
                "a": conditions[t.a],
                "b": conditions[t.b],
                "difference": json_float(t.difference),
                "low": json_float(t.low),
                "high": json_float(t.high),
                "statistic": json_float(t.t),
                "n_raters": t.n,
                "p": json_float(t.p),
                "p_adjusted": json_float(t.p_adjusted),
                "significant": bool(t.p_adjusted < ALPHA),
            }
            for t in tests
        ],
    }


def summarize_rating(
    data: ConditionData,
    conditions: list[str],
    n_raters: int,
    *,
    n_boot: int = 0,
    seed: int = 0,
    progress: bool = False,
) -> Summary:
    """Human-likeness per condition (mean, median, intervals) and paired tests."""
    k = len(conditions)
    sums, counts = per_rater_sums(data.rater, data.condition, data.value, n_raters, k)
    mean, low, high, how = _mean_intervals(sums, counts, n_boot, seed)
    medians = np.array(
        [
            np.median(data.value[data.condition == c]) if counts[:, c].sum() else np.nan
            for c in range(k)
        ]
    )
    med_low = med_high = np.full(k, np.nan)
    if n_boot > 0 and n_raters > 1:
        obs_rater = [data.rater[data.condition == c] for c in range(k)]
        obs_value = [data.value[data.condition == c] for c in range(k)]

        def medians_of(wt: np.ndarray) -> np.ndarray:
            return np.array([weighted_median(obs_value[c], wt[obs_rater[c]]) for c in range(k)])

        boot = bootstrap(
            medians_of, n_raters, n_boot, seed, progress=progress, desc="bootstrap (medians)",
        )  # fmt: skip
        med_low, med_high = boot.low, boot.high
    section = {
        "measure": "human-likeness rating, 0..100",
        "intervals": how,
        "conditions": [
            {
                "condition": c,
                "n": int(counts[:, i].sum()),
                "mean": json_float(mean[i]),
                "low": json_float(low[i]),
                "high": json_float(high[i]),
                "median": json_float(medians[i]),
                "median_low": json_float(med_low[i]),
                "median_high": json_float(med_high[i]),
                "sd": json_float(np.std(data.value[data.condition == i], ddof=1))
                if counts[:, i].sum() > 1
                else None,
            }
            for i, c in enumerate(conditions)
        ],
    }
    primary = _paired(data, conditions, n_raters, "rating")
    return Summary(section, _ranking(conditions, mean, low, high), primary)


def _binomial_rows(
    successes: np.ndarray, failures: np.ndarray, conditions: list[str], what: str
) -> dict:
    ps = []
    for s, f in zip(successes, failures, strict=True):
        n = int(s + f)
        ps.append(binomtest(int(s), n, 0.5).pvalue if n > 0 else np.nan)
    adjusted = adjust_pvalues(ps, "holm")
    return {
        "method": f"two-sided binomial test of {what} against 1/2 (ties left out), Holm over "
        "conditions",
        "conditions": [
            {
                "condition": c,
                "successes": int(s),
                "failures": int(f),
                "p": json_float(p),
                "p_adjusted": json_float(q),
                "significant": bool(q < ALPHA),
            }
            for c, s, f, p, q in zip(conditions, successes, failures, ps, adjusted, strict=True)
        ],
    }


def summarize_match(
    data: ConditionData,
    conditions: list[str],
    n_raters: int,
    *,
    n_boot: int = 0,
    seed: int = 0,
    progress: bool = False,
) -> Summary:
    """Appropriateness per condition: MAS with intervals, preference shares, tests."""
    del progress  # the vectorised bootstrap needs no progress bar
    k = len(conditions)
    sums, counts = per_rater_sums(data.rater, data.condition, data.value, n_raters, k)
    mas, low, high, how = _mean_intervals(sums, counts, n_boot, seed)
    pos, _ = per_rater_sums(data.rater, data.condition, (data.value > 0).astype(float), n_raters, k)
    share, share_low, share_high, _ = _mean_intervals(pos, counts, n_boot, seed + 1)
    matched = np.array([(data.value[data.condition == c] > 0).sum() for c in range(k)])
    mismatched = np.array([(data.value[data.condition == c] < 0).sum() for c in range(k)])
    n = counts.sum(axis=0)
    section = {
        "measure": "mean appropriateness score (MAS): preference for the matched stimulus, -2..2",
        "intervals": how,
        "conditions": [
            {
                "condition": c,
                "n": int(n[i]),
                "mas": json_float(mas[i]),
                "low": json_float(low[i]),
                "high": json_float(high[i]),
                "matched_share": json_float(share[i]),
                "matched_share_low": json_float(share_low[i]),
                "matched_share_high": json_float(share_high[i]),
                "tie_share": json_float((n[i] - matched[i] - mismatched[i]) / n[i])
                if n[i]
                else None,
                "mismatched_share": json_float(mismatched[i] / n[i]) if n[i] else None,
            }
            for i, c in enumerate(conditions)
        ],
    }
    primary = _paired(data, conditions, n_raters, "appropriateness score")
    chance = _binomial_rows(matched, mismatched, conditions, "matched-preferred share")
    return Summary(section, _ranking(conditions, mas, low, high), primary, {"chance": chance})


def summarize_control(
    data: ConditionData, conditions: list[str], n_raters: int, *, n_boot: int = 0, seed: int = 0
) -> dict:
    """Accuracy of the description (control) trials per condition, with a binomial test."""
    k = len(conditions)
    sums, counts = per_rater_sums(data.rater, data.condition, data.value, n_raters, k)
    acc, low, high, how = _mean_intervals(sums, counts, n_boot, seed + 2)
    right = np.array([(data.value[data.condition == c] == 1).sum() for c in range(k)])
    wrong = np.array([(data.value[data.condition == c] == 0).sum() for c in range(k)])
    n = counts.sum(axis=0)
    return {
        "measure": "share of control trials where the true description was chosen (no "
        "preference counts as half)",
        "intervals": how,
        "conditions": [
            {
                "condition": c,
                "n": int(n[i]),
                "accuracy": json_float(acc[i]),
                "low": json_float(low[i]),
                "high": json_float(high[i]),
                "tie_share": json_float((n[i] - right[i] - wrong[i]) / n[i]) if n[i] else None,
            }
            for i, c in enumerate(conditions)
        ],
        "test": _binomial_rows(right, wrong, conditions, "true-description share"),
    }
