"""Statistics of the feature-variance analysis: per-group means with 95% CIs and a clustered
GEE test (Gaussian family, log link), as the paper's "Guidance by Target Features" figure.

Model. Let ``y_i > 0`` be the L1 distance of observation ``i`` (one altered value of one group
in one interval) and ``g(i)`` its group. The mean model is ``log E[y_i] = beta_{g(i)}`` (one
coefficient per group, no intercept: ``exp(beta_g)`` is the group's mean distance), fitted by
generalised estimating equations with a Gaussian family, log link and an **exchangeable**
working correlation within each interval (all variants of one interval share a baseline, so they
are correlated; this plays the role of the paper's random interval effect in its GLMM).

Test. For every group the Wald test of ``H0: beta_g = mean_k beta_k``, i.e. whether the group's
mean distance differs from the geometric mean of all groups' mean distances (the average
effect of altering a feature). ``ratio = exp(beta_g - mean_k beta_k)`` is that factor; ``p`` is
two-sided from the normal distribution. Standard errors are the robust (sandwich) ones when
there are at least :data:`MIN_CLUSTERS_ROBUST` intervals and the model-based ("naive") GEE ones
otherwise (the sandwich is unreliable with few clusters); the result says which. Stars:
``*`` p < 0.05, ``**`` p < 0.005. Groups whose distances are all 0 (the model ignores them) cannot
enter a log-link model; they get no p-value and are named in the notes.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats

log = logging.getLogger(__name__)

MIN_CLUSTERS_ROBUST = 10
STAR_LEVELS = ((0.005, "**"), (0.05, "*"))
TEST_DESCRIPTION = (
    "GEE, Gaussian family, log link, exchangeable correlation within intervals; per group a "
    "Wald test of H0: the group's log mean distance equals the mean over groups of the log "
    "mean distances (ratio = group mean / geometric mean of group means); two-sided p."
)


def stars(p: float | None) -> str:
    """``**`` for p < 0.005, ``*`` for p < 0.05, else ``""`` (also for a missing p)."""
    if p is None or not np.isfinite(p):
        return ""
    for level, mark in STAR_LEVELS:
        if p < level:
            return mark
    return ""


def mean_ci(values: np.ndarray, level: float = 0.95) -> dict[str, float]:
    """Mean, standard deviation and the t-based confidence interval of the mean.

    Args:
        values: ``(n,)`` observations.
        level: confidence level.

    Returns:
        ``{"n", "mean", "std", "ci_low", "ci_high"}`` (CI = the mean when ``n < 2``).
    """
    x = np.asarray(values, np.float64).reshape(-1)
    if x.size == 0:
        raise ValueError("no values")
    mean = float(x.mean())
    if x.size < 2:
        return {"n": 1, "mean": mean, "std": 0.0, "ci_low": mean, "ci_high": mean}
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * std / np.sqrt(x.size))
    return {
        "n": int(x.size),
        "mean": mean,
        "std": std,
        "ci_low": mean - half,
        "ci_high": mean + half,
    }


def fit_group_effects(
    distances: np.ndarray, groups: Sequence[str], clusters: Sequence, order: Sequence[str]
) -> dict:
    """The clustered GEE test of the module docstring.

    Args:
        distances: ``(n,)`` L1 distances (>= 0).
        groups: ``(n,)`` group name of each observation.
        clusters: ``(n,)`` interval id of each observation (the grouping).
        order: group names in output order.

    Returns:
        ``{"groups": {name: {"coef", "se", "ratio", "z", "p_value", "stars"}}, "model": {...},
        "notes": [...]}``; groups without a test have ``None`` entries.
    """
    import statsmodels.api as sm

    y = np.asarray(distances, np.float64).reshape(-1)
    groups = np.asarray(groups, dtype=object)
    clusters = np.asarray(clusters, dtype=object)
    if not (len(y) == len(groups) == len(clusters)):
        raise ValueError("distances, groups and clusters must have the same length")
    if (y < 0).any() or not np.isfinite(y).all():
        raise ValueError("distances must be finite and >= 0")
    notes: list[str] = []
    empty = {"coef": None, "se": None, "ratio": None, "z": None, "p_value": None, "stars": ""}
    out = {name: dict(empty) for name in order}
    usable = [g for g in order if (groups == g).any() and y[groups == g].mean() > 0]
    dropped = [g for g in order if g not in usable and (groups == g).any()]
    if dropped:
        notes.append("no test for groups whose distances are all 0: " + ", ".join(dropped))
    _, cluster_codes = np.unique(clusters.astype(str), return_inverse=True)
    n_clusters = int(cluster_codes.max() + 1) if len(cluster_codes) else 0
    cov_type = "robust" if n_clusters >= MIN_CLUSTERS_ROBUST else "naive"
    model_info = {
        "method": "GEE",
        "family": "Gaussian",
        "link": "log",
        "cov_struct": "exchangeable",
        "cov_type": cov_type,
        "n_clusters": n_clusters,
        "n_obs": int(len(y)),
        "test": TEST_DESCRIPTION,
        "converged": None,
    }
    if len(usable) < 2:
        notes.append("fewer than 2 groups with non-zero distances: nothing to compare")
        return {"groups": out, "model": model_info, "notes": notes}
    keep = np.isin(groups, usable)
    yk, gk, ck = y[keep], groups[keep], cluster_codes[keep]
    x = np.stack([(gk == g).astype(np.float64) for g in usable], axis=1)  # (n, K) one-hot
    start = np.log([yk[gk == g].mean() for g in usable])
    family = sm.families.Gaussian(link=sm.families.links.Log())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = sm.GEE(
                yk, x, groups=ck, family=family, cov_struct=sm.cov_struct.Exchangeable()
            ).fit(start_params=start, cov_type=cov_type, maxiter=200)
        params = np.asarray(res.params, np.float64)
        cov = np.asarray(res.cov_params(), np.float64)
        model_info["converged"] = bool(getattr(res, "converged", True))
        if not (np.isfinite(params).all() and np.isfinite(cov).all()):
            raise ValueError("non-finite GEE estimates")
    except (ValueError, np.linalg.LinAlgError) as exc:
        notes.append(
            f"GEE failed ({exc}); fell back to a GLM (Gaussian, log link) with "
            "model-based standard errors"
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = sm.GLM(yk, x, family=family).fit(start_params=start, maxiter=200)
        params = np.asarray(res.params, np.float64)
        cov = np.asarray(res.cov_params(), np.float64)
        model_info.update(method="GLM", cov_struct="independence", cov_type="nonrobust")
    k = len(usable)
    for i, name in enumerate(usable):
        contrast = -np.full(k, 1.0 / k)
        contrast[i] += 1.0
        est = float(contrast @ params)
        var = float(contrast @ cov @ contrast)
        se = float(np.sqrt(var)) if var > 0 else float("nan")
        z = est / se if se > 0 else float("nan")
        p = float(2 * stats.norm.sf(abs(z))) if np.isfinite(z) else None
        out[name] = {
            "coef": float(params[i]),
            "se": se if np.isfinite(se) else None,
            "ratio": float(np.exp(est)),
            "z": z if np.isfinite(z) else None,
            "p_value": p,
            "stars": stars(p),
        }
    return {"groups": out, "model": model_info, "notes": notes}
