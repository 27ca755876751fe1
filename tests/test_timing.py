"""The lead of generated motion over its ground truth (metrics/timing.py): closed-form cases."""

from __future__ import annotations

import numpy as np
import pytest

from gesturegen.metrics.timing import lead_frames, speed_lag_profile


def _walk(n: int = 6, t: int = 40, seed: int = 0) -> np.ndarray:
    """``(N, T, 2, 3)`` two points moving in bursts (a speed that varies over time)."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(n, t, 2, 3)) * rng.exponential(size=(n, t, 1, 1)) ** 2
    return np.cumsum(steps, axis=1)


@pytest.mark.parametrize("shift", [0, 1, 2])
def test_motion_shown_early_peaks_at_minus_its_lead(shift):
    truth = _walk(t=40 + shift)
    early = truth[:, shift:]  # frame t shows the truth's frame t + shift
    target = truth[:, : truth.shape[1] - shift]
    profile = speed_lag_profile(early, target)
    assert list(profile) == list(range(-3, 4))
    assert max(profile, key=profile.get) == -shift
    assert profile[-shift] == pytest.approx(1.0)
    assert lead_frames(profile) == shift


def test_late_motion_is_not_a_lead_and_constant_speed_is_nan():
    truth = _walk(t=42)
    late = truth[:, :40]  # frame t shows the truth's frame t - 2
    profile = speed_lag_profile(late, truth[:, 2:])
    assert max(profile, key=profile.get) == 2 and lead_frames(profile) == 0
    still = np.zeros((2, 20, 2, 3))
    flat = speed_lag_profile(still, _walk(n=2, t=20))
    assert all(np.isnan(r) for r in flat.values()) and lead_frames(flat) == 0


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="expected"):
        speed_lag_profile(np.zeros((2, 20, 3)), np.zeros((2, 20, 3)))
    with pytest.raises(ValueError, match="too few"):
        speed_lag_profile(np.zeros((2, 6, 2, 3)), np.zeros((2, 6, 2, 3)))


def test_the_benchmark_refuses_a_missing_run_with_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "motion_lead.py"
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "no_run"), str(tmp_path / "no_data")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "no_run" in done.stderr
