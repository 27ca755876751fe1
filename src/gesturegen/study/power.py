"""Statistical power of a study design, by simulation: how many raters separate two conditions.

For each number of raters ``N`` in the grid, :func:`power_curve` repeats: simulate ``N`` raters
(a share ``careless`` of them answering at random, see :mod:`gesturegen.study.simulate`) on a
design with ``n_conditions`` conditions and ``clips`` clips, analyse them the way ``study
analyze`` does (exclusions included; the fast path: no GLMM, no Dunn, no bootstrap), and count
how often the primary test separates the two conditions at ``alpha`` (Holm-adjusted over all
pairs, in the true direction).

The conditions are ``A`` with strength ``difference`` and ``B``, ``C``, ... with strength 0;
power is about ``A`` vs ``B``. What ``difference`` means depends on the study type:

* ``pairwise``: the Bradley-Terry log-odds difference (``1.0``: A preferred in 73 % of pairs);
  the test is the Wald z test of the difference.
* ``rating``: the strength difference; one unit is 15 rating points on 0..100 (rater sd 10,
  residual sd 15); the test is the paired t test of per-rater means.
* ``match``: A's matched stimulus is preferred with ``P = sigmoid(difference)``, B is at chance;
  the test is the paired t test of per-rater appropriateness scores.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from scipy.stats import beta
from tqdm import tqdm

from gesturegen.errors import UserError
from gesturegen.study.analysis.report import analyze_responses
from gesturegen.study.design import build_design
from gesturegen.study.layout import KEY_FILE, STUDY_FILE, read_design, read_key, write_json_atomic
from gesturegen.study.simulate import as_responses, simulate_raters

ALPHA = 0.05
DEFAULT_GRID = (4, 8, 16, 32)


@dataclass(frozen=True)
class PowerPoint:
    """Power at one number of raters.

    Attributes:
        raters: raters recruited (careless ones included).
        power: share of repeats in which the two conditions were separated.
        low, high: 95 % Clopper-Pearson interval of ``power`` (simulation error).
        repeats: simulated studies.
    """

    raters: int
    power: float
    low: float
    high: float
    repeats: int


@dataclass(frozen=True)
class PowerResult:
    """The smallest number of raters in the grid that reaches the target power.

    Attributes:
        difference: the simulated difference.
        target: the power asked for.
        raters: the smallest ``N`` in the grid with power >= target, or None.
        curve: the power at every ``N``.
        study_type: the design simulated.
        message: one line (what :meth:`summary` prints).
    """

    difference: float
    target: float
    raters: int | None
    curve: list[PowerPoint] = field(default_factory=list)
    study_type: str = "pairwise"
    message: str = ""

    def summary(self) -> str:
        """One line for the command to print."""
        return self.message


def _clopper_pearson(k: int, n: int) -> tuple[float, float]:
    low = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return low, high


def _condition_names(n: int) -> list[str]:
    return [chr(ord("A") + i) if n <= 26 else f"C{i + 1}" for i in range(n)]


def _separated(report: dict, a: str, b: str, alpha: float) -> bool:
    for c in report["tests"]["primary"]["comparisons"]:
        if {c["a"], c["b"]} == {a, b}:
            diff = c["difference"]
            if c["p_adjusted"] is None or diff is None:
                return False
            towards_a = diff > 0 if c["a"] == a else diff < 0
            return bool(c["p_adjusted"] < alpha and towards_a)
    return False


def power_curve(
    difference: float,
    raters: tuple[int, ...] | list[int] = DEFAULT_GRID,
    *,
    study_type: str = "pairwise",
    n_conditions: int = 2,
    clips: int = 4,
    repeats: int = 100,
    seed: int = 0,
    careless: float = 0.1,
    alpha: float = ALPHA,
    progress: bool = False,
) -> list[PowerPoint]:
    """Power to separate condition A (strength ``difference``) from B (0) per number of raters.

    Args:
        difference: the true strength difference (see the module docstring for its unit).
        raters: the numbers of raters to try.
        study_type: ``pairwise``, ``rating`` or ``match``.
        n_conditions: conditions in the design (A, B and further ones at strength 0).
        clips: clips per condition.
        repeats: simulated studies per number of raters.
        seed: the seed (design and simulations).
        careless: share of raters answering at random.
        alpha: the significance level.
        progress: show a progress bar.

    Returns:
        One :class:`PowerPoint` per entry of ``raters``, in the given order.

    Raises:
        UserError: a bad grid, counts or type.
    """
    grid = [int(n) for n in raters]
    if not grid or any(n < 1 for n in grid):
        raise UserError(f"power: raters must be positive integers, got {list(raters)}")
    if repeats < 1:
        raise UserError(f"power: repeats must be >= 1, got {repeats}")
    if n_conditions < 2:
        raise UserError(f"power: needs at least 2 conditions, got {n_conditions}")
    if clips < 1:
        raise UserError(f"power: needs at least 1 clip, got {clips}")
    if not math.isfinite(difference):
        raise UserError(f"power: difference must be a finite number, got {difference}")
    names = _condition_names(n_conditions)
    strengths = {c: 0.0 for c in names}
    strengths[names[0]] = float(difference)
    design, key = build_design(study_type, names, [f"clip{i + 1}" for i in range(clips)], seed=seed)
    with tempfile.TemporaryDirectory(prefix="gesturegen-power-") as tmp:
        write_json_atomic(Path(tmp) / STUDY_FILE, design.to_json())
        write_json_atomic(Path(tmp) / KEY_FILE, key.to_json())
        design, key = read_design(tmp), read_key(tmp)  # exactly what `study analyze` reads
    bar = tqdm(total=len(grid) * repeats, desc="power", disable=not progress, leave=False)
    points = []
    for g, n in enumerate(grid):
        hits = 0
        for rep in range(repeats):
            sim_seed = (int(seed) * 1_000_003 + g * 10_007 + rep) & 0x7FFFFFFF
            sim = simulate_raters(design, key, n, sim_seed, strengths, careless=careless)
            try:
                report = analyze_responses(design, key, as_responses(sim), n_boot=0, fast=True)
            except UserError:  # e.g. every rater excluded: the study failed to separate
                report = None
            hits += report is not None and _separated(report, names[0], names[1], alpha)
            bar.update()
        low, high = _clopper_pearson(hits, repeats)
        points.append(PowerPoint(n, hits / repeats, low, high, repeats))
    bar.close()
    return points


def raters_needed(
    difference: float,
    power: float = 0.8,
    raters: tuple[int, ...] | list[int] = DEFAULT_GRID,
    **kwargs,
) -> PowerResult:
    """The smallest number of raters in ``raters`` whose simulated power reaches ``power``.

    Args:
        difference: the true strength difference.
        power: the target power (0..1).
        raters: the grid of rater counts (sorted ascending before use).
        **kwargs: passed to :func:`power_curve` (``study_type``, ``n_conditions``, ``clips``,
            ``repeats``, ``seed``, ``careless``, ``alpha``, ``progress``).

    Returns:
        A :class:`PowerResult`; ``raters`` is None (with a message saying so) when no grid point
        reaches the target.

    Raises:
        UserError: a target power outside (0, 1), or the errors of :func:`power_curve`.
    """
    if not 0.0 < power < 1.0:
        raise UserError(f"power: the target must be between 0 and 1, got {power}")
    grid = sorted({int(n) for n in raters})
    curve = power_curve(difference, tuple(grid), **kwargs)
    study_type = kwargs.get("study_type", "pairwise")
    found = next((p for p in curve if p.power >= power), None)
    shown = ", ".join(f"{p.raters}: {p.power:.2f}" for p in curve)
    if found is None:
        message = (
            f"no rater count in the grid reaches power {power:.2f} for difference {difference:g} "
            f"({study_type}; power by raters {shown}); try more raters (e.g. {grid[-1] * 2} and "
            f"{grid[-1] * 4}) or more clips"
        )
        return PowerResult(difference, power, None, curve, study_type, message)
    message = (
        f"{found.raters} raters reach power {found.power:.2f} (95 % {found.low:.2f}.."
        f"{found.high:.2f}, target {power:.2f}) for difference {difference:g} ({study_type}; "
        f"power by raters {shown})"
    )
    return PowerResult(difference, power, found.raters, curve, study_type, message)
