"""Multiple-comparison adjustments of p-values (Holm, Bonferroni)."""

from __future__ import annotations

import numpy as np

from gesturegen.errors import UserError

ADJUSTMENTS = ("holm", "bonferroni", "none")


def adjust_pvalues(p: np.ndarray | list[float], method: str = "holm") -> np.ndarray:
    """Family-wise adjusted p-values.

    Holm: sort the ``m`` p-values ascending, multiply the ``i``-th (0-based) by ``m - i``, take
    the running maximum and cap at 1. Bonferroni: ``min(1, m p)``.

    Args:
        p: shape ``(m,)``, raw p-values (NaN stays NaN and does not count towards ``m``).
        method: ``holm``, ``bonferroni`` or ``none``.

    Returns:
        Shape ``(m,)``, the adjusted p-values in the input order.

    Raises:
        UserError: an unknown method.
    """
    if method not in ADJUSTMENTS:
        raise UserError(f"p-value adjustment {method!r}: unknown (use {', '.join(ADJUSTMENTS)})")
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(~np.isnan(p))
    m = len(ok)
    if m == 0:
        return out
    if method == "none":
        out[ok] = p[ok]
    elif method == "bonferroni":
        out[ok] = np.minimum(1.0, m * p[ok])
    else:
        order = ok[np.argsort(p[ok], kind="stable")]
        scaled = p[order] * (m - np.arange(m))
        out[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return out
