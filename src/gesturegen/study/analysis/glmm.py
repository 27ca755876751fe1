"""Mixed models of the responses (the paper's GLMM): condition effects with random intercepts for
rater and clip (crossed).

* ratings: a linear mixed model (statsmodels ``MixedLM``, REML), ``rating ~ condition`` with
  treatment coding (intercept = the first condition's mean, the others as differences from it);
  crossed random intercepts are variance components over one all-covering group. Wald z
  intervals and p-values.
* binary preferences: a logistic GLMM fitted by variational Bayes (statsmodels
  ``BinomialBayesMixedGLM.fit_vb``, default priors: fixed effects ``N(0, 2^2)``, log-sd of each
  variance component ``N(0, 1)``). Reported "intervals" are posterior mean -/+ 1.96 posterior
  sd and "p-values" are ``2 Phi(-|mean / sd|)``: a documented approximation to Wald tests, not
  exact frequentist p-values. Ties (value 0) are left out.

  - pairwise: ``P(right preferred) = sigmoid(side + theta_right - theta_left + u_rater +
    v_clip)``; ``theta_first condition = 0`` (reference), ``side`` the right-side bias.
  - match: ``P(matched preferred) = sigmoid(theta_c + u_rater + v_clip)``; ``theta_c = 0`` is
    chance (the motion does not fit its own speech better than another's).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from gesturegen.study.analysis.tables import ConditionData, PairwiseData

Z95 = float(norm.ppf(0.975))


@dataclass(frozen=True)
class Coefficient:
    """One fixed effect: estimate, standard error (or posterior sd), 95 % interval, p-value."""

    name: str
    estimate: float
    se: float
    low: float
    high: float
    p: float


@dataclass(frozen=True)
class MixedModelResult:
    """A fitted mixed model.

    Attributes:
        model: what was fitted (one line).
        coefficients: the fixed effects.
        random_sd: standard deviation of each random intercept (``rater``, ``clip``).
        n_obs: observations used.
        converged: the optimiser's own verdict.
        note: caveats (one line, may be empty).
    """

    model: str
    coefficients: list[Coefficient]
    random_sd: dict[str, float] = field(default_factory=dict)
    n_obs: int = 0
    converged: bool = True
    note: str = ""


def _dummies(index: np.ndarray) -> tuple[np.ndarray, int]:
    levels, inv = np.unique(index, return_inverse=True)
    out = np.zeros((len(index), len(levels)))
    out[np.arange(len(index)), inv] = 1.0
    return out, len(levels)


def rating_lmm(data: ConditionData, conditions: list[str]) -> MixedModelResult:
    """Linear mixed model of ratings: ``rating ~ condition + (1 | rater) + (1 | clip)``.

    Args:
        data: rating answers (``value`` 0..100), shape ``(n,)`` each.
        conditions: names, the first is the reference level.

    Returns:
        A :class:`MixedModelResult` with ``Intercept`` (mean of the first condition) and one
        ``<condition> - <first>`` difference per other condition.
    """
    from statsmodels.regression.mixed_linear_model import MixedLM

    present = sorted(set(data.condition.tolist()))
    names = [conditions[i] for i in present]
    k = len(present)
    cond_col = {c: j for j, c in enumerate(present)}
    exog = np.zeros((len(data.value), k))
    exog[:, 0] = 1.0
    for row, c in enumerate(data.condition):
        if cond_col[int(c)] > 0:
            exog[row, cond_col[int(c)]] = 1.0
    fe_names = ["Intercept"] + [f"{n} - {names[0]}" for n in names[1:]]
    factors = {"rater": data.rater}
    if len(np.unique(data.clip)) > 1:
        factors["clip"] = data.clip
    n = len(data.value)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = MixedLM(
            np.asarray(data.value, float), exog, groups=np.ones(n),
            exog_re=np.zeros((n, 0)), exog_vc=_vc_spec(factors),
        )  # fmt: skip
        fit = model.fit(reml=True, method=["lbfgs", "powell"])
    fe = np.asarray(fit.fe_params)
    se = np.asarray(fit.bse_fe)
    coefs = [_coef(n, e, s) for n, e, s in zip(fe_names, fe, se, strict=True)]
    vcomp = np.sqrt(np.clip(np.asarray(fit.vcomp), 0.0, None))
    random_sd = dict(zip(factors, map(float, vcomp), strict=True))
    random_sd["residual"] = float(np.sqrt(fit.scale))
    note = "; ".join(sorted({str(w.message).splitlines()[0] for w in caught}))[:300]
    return MixedModelResult(
        "linear mixed model (REML): rating ~ condition + (1|rater) + (1|clip)",
        coefs,
        random_sd,
        int(len(data.value)),
        bool(getattr(fit, "converged", True)),
        note,
    )


def _vc_spec(columns: dict[str, np.ndarray]):  # noqa: ANN202
    """statsmodels' variance-component spec for crossed intercepts inside one all-covering group:
    one block of dummy columns per factor (``columns``: factor name -> level index, ``(n,)``)."""
    from statsmodels.regression.mixed_linear_model import VCSpec

    names, colnames, mats = [], [], []
    for name, index in columns.items():
        dummies, levels = _dummies(index)
        names.append(name)
        colnames.append([[f"{name}[{j}]" for j in range(levels)]])
        mats.append([dummies])
    return VCSpec(names, colnames, mats)


def _coef(name: str, estimate: float, se: float) -> Coefficient:
    est, se = float(estimate), float(se)
    if not (np.isfinite(se) and se > 0):
        return Coefficient(name, est, se, float("nan"), float("nan"), float("nan"))
    return Coefficient(
        name, est, se, est - Z95 * se, est + Z95 * se, float(2.0 * norm.sf(abs(est / se)))
    )


def _binomial_vb(
    y: np.ndarray,
    exog: np.ndarray,
    fe_names: list[str],
    rater: np.ndarray,
    clip: np.ndarray,
    model: str,
) -> MixedModelResult:
    from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM

    blocks, ident, vc_names = [], [], []
    for name, index in (("rater", rater), ("clip", clip)):
        dummies, levels = _dummies(index)
        if levels > 1:
            blocks.append(dummies)
            ident += [len(vc_names)] * levels
            vc_names.append(name)
    exog_vc = np.hstack(blocks) if blocks else np.zeros((len(y), 0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        glmm = BinomialBayesMixedGLM(
            y.astype(float), exog, exog_vc, np.asarray(ident, dtype=int),
            fep_names=fe_names, vcp_names=vc_names,
        )  # fmt: skip
        fit = glmm.fit_vb()
    coefs = [_coef(n, fit.fe_mean[i], fit.fe_sd[i]) for i, n in enumerate(fe_names)]
    # fit.vcp_mean: posterior mean of log sd of each variance component
    random_sd = {n: float(np.exp(fit.vcp_mean[i])) for i, n in enumerate(vc_names)}
    note = "variational Bayes: intervals = posterior mean +/- 1.96 sd, p from mean/sd"
    msgs = sorted({str(w.message).splitlines()[0] for w in caught})
    if msgs:
        note += "; " + "; ".join(msgs)
    return MixedModelResult(model, coefs, random_sd, int(len(y)), True, note[:300])


def pairwise_glmm(data: PairwiseData, conditions: list[str]) -> MixedModelResult:
    """Logistic GLMM of pairwise preferences (ties left out); see the module docstring.

    Returns:
        Coefficients ``right-side bias`` and ``<condition> - <first>`` (log-odds) per other
        condition.
    """
    keep = data.value != 0
    y = (data.value[keep] > 0).astype(float)
    first, second = data.first[keep], data.second[keep]
    k = len(conditions)
    exog = np.zeros((len(y), k))
    exog[:, 0] = 1.0
    rows = np.arange(len(y))
    for c in range(1, k):
        exog[rows, c] += (second == c).astype(float) - (first == c).astype(float)
    used = [0] + [c for c in range(1, k) if np.any(exog[:, c] != 0)]
    names = ["right-side bias"] + [f"{conditions[c]} - {conditions[0]}" for c in used[1:]]
    return _binomial_vb(
        y, exog[:, used], names, data.rater[keep], data.clip[keep],
        "logistic GLMM (variational Bayes): P(right) ~ side + strength difference "
        "+ (1|rater) + (1|clip)",
    )  # fmt: skip


def match_glmm(data: ConditionData, conditions: list[str]) -> MixedModelResult:
    """Logistic GLMM of matched-vs-mismatched preferences (ties left out).

    Returns:
        One coefficient per condition: log-odds of preferring the matched stimulus (0 = chance).
    """
    keep = data.value != 0
    y = (data.value[keep] > 0).astype(float)
    cond = data.condition[keep]
    present = sorted(set(cond.tolist()))
    exog = np.stack([(cond == c).astype(float) for c in present], axis=1)
    names = [conditions[c] for c in present]
    return _binomial_vb(
        y, exog, names, data.rater[keep], data.clip[keep],
        "logistic GLMM (variational Bayes): P(matched preferred) ~ 0 + condition "
        "+ (1|rater) + (1|clip)",
    )  # fmt: skip
