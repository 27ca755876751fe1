"""Power by simulation (gesturegen.study.power)."""

from __future__ import annotations

import pytest

from gesturegen.errors import UserError
from gesturegen.study.power import PowerPoint, power_curve, raters_needed


def test_power_grows_with_raters_and_is_near_alpha_without_a_difference():
    curve = power_curve(1.0, raters=(4, 32), repeats=60, seed=1)
    assert [p.raters for p in curve] == [4, 32] and all(isinstance(p, PowerPoint) for p in curve)
    assert curve[0].power < curve[1].power and curve[1].power > 0.9
    assert all(p.low <= p.power <= p.high and p.repeats == 60 for p in curve)
    (null,) = power_curve(0.0, raters=(16,), repeats=100, seed=2)
    # one test at alpha 0.05 (two-sided, so both directions: only the true one counts here)
    assert null.power <= 0.10, null


@pytest.mark.parametrize("study_type", ["rating", "match"])
def test_power_for_rating_and_match_studies(study_type):
    weak, strong = power_curve(1.5, raters=(4, 32), study_type=study_type, repeats=30, seed=3)
    assert weak.power <= strong.power and strong.power > 0.7, (weak, strong)


def test_more_conditions_cost_power_through_holm():
    (two,) = power_curve(0.6, raters=(16,), n_conditions=2, repeats=80, seed=4)
    (four,) = power_curve(0.6, raters=(16,), n_conditions=4, repeats=80, seed=4)
    # four conditions: six Holm-adjusted tests, and each pair is compared less often per rater
    assert four.power < two.power, (two, four)


def test_raters_needed_finds_the_smallest_grid_point_or_says_none():
    result = raters_needed(1.5, power=0.8, raters=(32, 4, 8, 16), repeats=40, seed=5)
    assert result.raters is not None
    powers = {p.raters: p.power for p in result.curve}
    assert powers[result.raters] >= 0.8
    assert all(powers[n] < 0.8 for n in powers if n < result.raters)
    assert [p.raters for p in result.curve] == [4, 8, 16, 32]
    assert f"{result.raters} raters" in result.summary() and "\n" not in result.summary()
    none = raters_needed(0.05, power=0.9, raters=(4, 8), repeats=20, seed=6)
    assert none.raters is None and "no rater count" in none.summary()


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"raters": ()}, "raters"),
        ({"raters": (0,)}, "raters"),
        ({"repeats": 0}, "repeats"),
        ({"n_conditions": 1}, "conditions"),
        ({"study_type": "survey"}, "unknown"),
    ],
)
def test_bad_power_input(kwargs, needle):
    with pytest.raises(UserError, match=needle):
        power_curve(1.0, **kwargs)
    with pytest.raises(UserError, match="target"):
        raters_needed(1.0, power=1.5)
