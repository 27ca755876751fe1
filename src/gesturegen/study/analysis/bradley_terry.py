"""Bradley-Terry strengths from pairwise preferences: maximum likelihood, Hessian intervals, tests.

Model: ``P(i preferred over j) = sigmoid(theta_i - theta_j)``. A tie counts as half a win for
each side (the likelihood becomes a quasi-likelihood; its Hessian is the same, so the standard
errors are slightly conservative when there are ties).

Identification: **sum to zero** (``sum_i theta_i = 0``), i.e. each strength is the log-odds
distance of a condition from the average condition. The fit fixes ``theta_0 = 0``, maximises
over the rest by Newton's method, then centres; the covariance is moved with the same linear
map (``C = A C_0 A^T``, ``A = I - 1 1^T / k``). Differences ``theta_i - theta_j`` and their tests
do not depend on the identification.

When one condition won (or lost) every comparison against a group of others the MLE is at
infinity. Then the fit adds ``0.5`` pseudo-wins each way to every compared pair (one tie per
pair, a weak shrinkage towards equal strengths) and says so (``regularized=True``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.stats import norm

from gesturegen.errors import UserError
from gesturegen.study.analysis.multiple import adjust_pvalues

Z95 = float(norm.ppf(0.975))
SEPARATION_PRIOR = 0.5  # pseudo-wins each way per compared pair when the MLE does not exist


@dataclass(frozen=True)
class BTFit:
    """A Bradley-Terry fit (``k`` conditions, sum-to-zero identification).

    Attributes:
        strengths: shape ``(k,)``, log-odds strengths, summing to 0.
        se: shape ``(k,)``, standard errors from the inverse Hessian.
        cov: shape ``(k, k)``, their covariance (rank ``k - 1``).
        low, high: shape ``(k,)``, 95 % Wald intervals ``strength -/+ 1.96 se``.
        log_likelihood: at the estimate (without the pseudo-wins).
        converged: Newton's method met the tolerance.
        regularized: pseudo-wins were added because the MLE does not exist.
        n_comparisons: comparisons used (ties included).
    """

    strengths: np.ndarray
    se: np.ndarray
    cov: np.ndarray
    low: np.ndarray
    high: np.ndarray
    log_likelihood: float
    converged: bool
    regularized: bool
    n_comparisons: float


@dataclass(frozen=True)
class PairTest:
    """The Wald z test of ``theta_a - theta_b = 0`` (indices into the conditions)."""

    a: int
    b: int
    difference: float
    se: float
    z: float
    p: float
    p_adjusted: float


def win_matrix(first: np.ndarray, second: np.ndarray, value: np.ndarray, k: int) -> np.ndarray:
    """Wins of every condition over every other, ties as half wins.

    Args:
        first, second: shape ``(n,)``, condition index of the left / right stimulus.
        value: shape ``(n,)``, the answers in -2..2 (negative: first preferred, 0: tie).
        k: number of conditions.

    Returns:
        Shape ``(k, k)``: ``W[i, j]`` = wins of ``i`` over ``j``.
    """
    first, second = np.asarray(first, int), np.asarray(second, int)
    value = np.asarray(value, float)
    win_second = np.where(value > 0, 1.0, np.where(value < 0, 0.0, 0.5))
    w = np.zeros((k, k))
    np.add.at(w, (second, first), win_second)
    np.add.at(w, (first, second), 1.0 - win_second)
    return w


def _log_likelihood(theta: np.ndarray, w: np.ndarray) -> float:
    d = theta[:, None] - theta[None, :]
    return float(-(w * np.logaddexp(0.0, -d)).sum())


def _newton(w: np.ndarray, max_iter: int, tol: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """Maximise with ``theta_0 = 0``; returns (theta, information of theta_1.., converged)."""
    k = w.shape[0]
    n = w + w.T
    theta = np.zeros(k)
    converged = False
    info = np.eye(k - 1)
    for _ in range(max_iter):
        p = 1.0 / (1.0 + np.exp(-(theta[:, None] - theta[None, :])))  # P(i beats j)
        grad = (w - n * p).sum(axis=1)
        v = n * p * (1.0 - p)
        full_info = np.diag(v.sum(axis=1)) - v
        info = full_info[1:, 1:]
        step = np.zeros(k)
        step[1:] = np.linalg.solve(info, grad[1:])
        ll0, t = _log_likelihood(theta, w), 1.0
        while t > 1e-8 and _log_likelihood(theta + t * step, w) < ll0 - 1e-12:
            t *= 0.5
        theta = theta + t * step
        if np.max(np.abs(t * step)) < tol:
            converged = True
            break
    p = 1.0 / (1.0 + np.exp(-(theta[:, None] - theta[None, :])))
    v = n * p * (1.0 - p)
    info = (np.diag(v.sum(axis=1)) - v)[1:, 1:]
    return theta, info, converged


def is_separated(w: np.ndarray) -> bool:
    """Whether the MLE is at infinity: the directed graph "i won at least once against j" is not
    strongly connected (Ford's condition), for ``w`` of shape ``(k, k)``."""
    n_comp, _ = connected_components(w > 0, directed=True, connection="strong")
    return n_comp > 1


def fit_bradley_terry(w: np.ndarray, *, max_iter: int = 100, tol: float = 1e-10) -> BTFit:
    """Maximum-likelihood Bradley-Terry strengths from a win matrix.

    Args:
        w: shape ``(k, k)``, ``w[i, j]`` = (possibly fractional) wins of ``i`` over ``j``.
        max_iter: Newton iterations at most.
        tol: stop when no strength moves more than this.

    Returns:
        A :class:`BTFit` (sum-to-zero identification).

    Raises:
        UserError: fewer than 2 conditions, or conditions that are never compared with each
            other, directly or through others (no common scale).
    """
    w = np.asarray(w, dtype=float)
    k = w.shape[0]
    if w.ndim != 2 or w.shape != (k, k) or k < 2:
        raise UserError(f"Bradley-Terry: needs a (k, k) win matrix with k >= 2, got {w.shape}")
    n = w + w.T
    n_groups, _ = connected_components(n > 0, directed=False)
    if n_groups > 1:
        raise UserError(
            "Bradley-Terry: some conditions were never compared with the others (no responses "
            "link them); collect more responses"
        )
    regularized = is_separated(w)
    w_fit = w + SEPARATION_PRIOR * (n > 0) if regularized else w
    theta0, info, converged = _newton(w_fit, max_iter, tol)
    cov0 = np.zeros((k, k))
    cov0[1:, 1:] = np.linalg.inv(info)
    a = np.eye(k) - 1.0 / k
    theta = a @ theta0
    cov = a @ cov0 @ a.T
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return BTFit(
        strengths=theta,
        se=se,
        cov=cov,
        low=theta - Z95 * se,
        high=theta + Z95 * se,
        log_likelihood=_log_likelihood(theta, w),
        converged=converged,
        regularized=regularized,
        n_comparisons=float(np.triu(n, 1).sum()),
    )


def strengths_only(w: np.ndarray, *, max_iter: int = 50, tol: float = 1e-8) -> np.ndarray:
    """The centred strengths of :func:`fit_bradley_terry` without intervals (for bootstraps).

    Args:
        w: shape ``(k, k)``, a win matrix.

    Returns:
        Shape ``(k,)``; NaN when some conditions are not linked by any comparison.
    """
    n = w + w.T
    if connected_components(n > 0, directed=False)[0] > 1:
        return np.full(w.shape[0], np.nan)
    if is_separated(w):
        w = w + SEPARATION_PRIOR * (n > 0)
    theta, _, _ = _newton(w, max_iter, tol)
    return theta - theta.mean()


def pairwise_tests(fit: BTFit, *, adjust: str = "holm") -> list[PairTest]:
    """Wald z tests of every difference ``theta_a - theta_b`` (``a < b``), adjusted together.

    Returns:
        ``k (k - 1) / 2`` tests in the order (0,1), (0,2), ..., (k-2, k-1).
    """
    k = len(fit.strengths)
    rows = []
    for a in range(k):
        for b in range(a + 1, k):
            diff = float(fit.strengths[a] - fit.strengths[b])
            var = fit.cov[a, a] + fit.cov[b, b] - 2.0 * fit.cov[a, b]
            se = float(np.sqrt(max(var, 0.0)))
            z = diff / se if se > 0 else float("nan")
            rows.append((a, b, diff, se, z, float(2.0 * norm.sf(abs(z)))))
    adjusted = adjust_pvalues([r[5] for r in rows], adjust)
    return [PairTest(*r, float(q)) for r, q in zip(rows, adjusted, strict=True)]


def win_rates(w: np.ndarray) -> np.ndarray:
    """Share of its comparisons each condition won (ties as half), shape ``(k,)`` (NaN if none)."""
    total = (w + w.T).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, w.sum(axis=1) / total, np.nan)
