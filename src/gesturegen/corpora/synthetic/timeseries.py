"""Small time-series helpers shared by the synthetic speech and motion generators."""

from __future__ import annotations

import numpy as np


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    """The minimum-jerk time profile ``10u^3 - 15u^4 + 6u^5`` of ``u`` clipped to [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def gaussian_bumps(
    t: np.ndarray, centres: np.ndarray, heights: np.ndarray, width: float
) -> np.ndarray:
    """``sum_k heights[k] * exp(-0.5 ((t - centres[k]) / width)^2)`` over sorted times ``(T,)``.

    Each bump is evaluated within 4 widths of its centre only, so the cost grows with the
    number of bumps, not with their product with ``T`` (long clips stay cheap).
    """
    out = np.zeros(len(t))
    lo = np.searchsorted(t, np.asarray(centres) - 4.0 * width)
    hi = np.searchsorted(t, np.asarray(centres) + 4.0 * width)
    for c, h, a, b in zip(centres, heights, lo, hi):
        out[a:b] += h * np.exp(-0.5 * ((t[a:b] - c) / width) ** 2)
    return out


def smooth_noise(
    t: np.ndarray, amplitude: float, rng: np.random.Generator, dims: int
) -> np.ndarray:
    """Slow random wobble ``(T, dims)``: three sinusoids of 0.1-0.5 Hz per dimension whose
    amplitudes add up to at most ``amplitude``."""
    freq = rng.uniform(0.1, 0.5, (3, dims))
    phase = rng.uniform(0.0, 2 * np.pi, (3, dims))
    amp = amplitude * rng.uniform(0.3, 1.0, (3, dims)) / 3.0
    return (amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)).sum(1)
