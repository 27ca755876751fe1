"""How far generated motion runs ahead of its ground truth: the lag of the wrists' speed.

Shapes: N windows, T frames, K tracked points (the two wrists), 3 coordinates.

The generator stage measures this on the validation windows under their own inputs after
training (``stages.generator.lead_frames`` and ``speed_lag_profile`` in ``meta.json``;
``benchmarks/motion_lead.py`` prints it for any run and split). The control term pulls the
motion ahead of its request (docs/decisions.md, "The motion runs ahead of its request").
"""

from __future__ import annotations

import numpy as np

MAX_LAG = 3  # frames either way the profile looks


def speed_lag_profile(
    generated: np.ndarray, target: np.ndarray, max_lag: int = MAX_LAG
) -> dict[int, float]:
    """``{lag: r}``: the Pearson correlation of the generated speed at frame ``t + lag`` with
    the target speed at frame ``t``, pooled over windows, points and frames.

    Args:
        generated: ``(N, T, K, 3)`` positions of the generated motion.
        target: ``(N, T, K, 3)`` the ground truth's positions at the same frames.
        max_lag: lags ``-max_lag .. max_lag`` (``T`` must exceed ``2 max_lag + 2``).

    Returns:
        The correlation per lag (NaN where a speed is constant). A peak at a negative lag
        means the generated motion runs ahead: it shows at ``t - d`` what the truth does at
        ``t``.
    """
    if generated.shape != target.shape or generated.ndim != 4:
        raise ValueError(f"shapes {generated.shape} and {target.shape}: expected (N, T, K, 3)")
    t = generated.shape[1]
    if t <= 2 * max_lag + 2:
        raise ValueError(f"{t} frames are too few for lags up to {max_lag}")
    gen = np.linalg.norm(np.diff(generated, axis=1), axis=-1)  # (N, T - 1, K)
    ref = np.linalg.norm(np.diff(target, axis=1), axis=-1)
    n = gen.shape[1]
    core = slice(max_lag, n - max_lag)
    a = ref[:, core].ravel()
    out = {}
    for lag in range(-max_lag, max_lag + 1):
        b = gen[:, max_lag + lag : n - max_lag + lag].ravel()
        if a.std() == 0 or b.std() == 0:
            out[lag] = float("nan")
        else:
            out[lag] = float(np.corrcoef(a, b)[0, 1])
    return out


def lead_frames(profile: dict[int, float]) -> int:
    """Frames the generated motion runs ahead (>= 0): minus the lag of the profile's peak
    when that lag is negative, else 0 (motion that trails is not advanced)."""
    finite = {lag: r for lag, r in profile.items() if np.isfinite(r)}
    if not finite:
        return 0
    peak = max(finite, key=lambda lag: (finite[lag], -abs(lag)))
    return max(0, -peak)
