"""Study analysis (gesturegen.study.analysis): closed-form statistics and simulated studies."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import kruskal

from gesturegen.errors import UserError
from gesturegen.study.analysis import analyze_responses, analyze_study
from gesturegen.study.analysis.bootstrap import (
    bootstrap_means,
    clustered_mean_se,
    weighted_median,
)
from gesturegen.study.analysis.bradley_terry import (
    fit_bradley_terry,
    pairwise_tests,
    win_matrix,
)
from gesturegen.study.analysis.dunn import dunn_test, kruskal_wallis
from gesturegen.study.analysis.exclusions import check_passed, exclude_raters
from gesturegen.study.analysis.multiple import adjust_pvalues
from gesturegen.study.design import build_design
from gesturegen.study.layout import (
    KEY_FILE,
    STUDY_FILE,
    add_rater,
    add_response,
    open_db,
    read_design,
    read_key,
    read_responses,
    write_json_atomic,
)
from gesturegen.study.simulate import as_responses, simulate_raters, simulate_study

FOUR = {"a": 1.0, "b": 0.5, "c": 0.0, "d": -0.5}


def make_study(folder: Path, study_type: str, conds, clips, **kwargs) -> Path:
    """A study folder with design and key only (no videos)."""
    design, key = build_design(study_type, list(conds), clips, **kwargs)
    write_json_atomic(folder / STUDY_FILE, design.to_json())
    write_json_atomic(folder / KEY_FILE, key.to_json())
    return folder


def clips(n: int) -> list[str]:
    return [f"clip{i}" for i in range(n)]


# --- closed-form pieces -------------------------------------------------------------------------


def test_holm_and_bonferroni_by_hand():
    p = [0.01, 0.04, 0.03]
    # Holm: 0.01*3 = 0.03; 0.03*2 = 0.06; 0.04*1 = 0.04 -> running max 0.06
    assert np.allclose(adjust_pvalues(p, "holm"), [0.03, 0.06, 0.06])
    assert np.allclose(adjust_pvalues(p, "bonferroni"), [0.03, 0.12, 0.09])
    assert np.isnan(adjust_pvalues([np.nan, 0.2])[0]) and adjust_pvalues([np.nan, 0.2])[1] == 0.2


def test_dunn_against_a_hand_computed_example():
    # ranks are the values; mean ranks 2, 5, 8; N = 9, N(N+1)/12 = 7.5; 7.5 * (1/3 + 1/3) = 5
    groups = [np.array([1, 2, 3]), np.array([4, 5, 6]), np.array([7, 8, 9])]
    ab, ac, bc = dunn_test(groups, adjust="holm")
    assert (ab.a, ab.b, ac.b) == (0, 1, 2)
    assert ab.mean_rank_a == 2 and ab.mean_rank_b == 5
    assert math.isclose(ab.z, -3 / math.sqrt(5)) and math.isclose(ac.z, -6 / math.sqrt(5))
    assert math.isclose(ab.p, 0.17971249487899976, rel_tol=1e-9)
    assert math.isclose(ac.p, 0.007290358091535638, rel_tol=1e-9)
    # Holm: 0.00729 * 3 = 0.02187; 0.17971 * 2 = 0.35942 for both others
    assert math.isclose(ac.p_adjusted, 3 * 0.007290358091535638, rel_tol=1e-9)
    assert math.isclose(ab.p_adjusted, 2 * 0.17971249487899976, rel_tol=1e-9)
    assert math.isclose(bc.p_adjusted, ab.p_adjusted)
    bonf = dunn_test(groups, adjust="bonferroni")
    assert math.isclose(bonf[0].p_adjusted, min(1.0, 3 * 0.17971249487899976))
    # Kruskal-Wallis: 12/90 * (6^2 + 15^2 + 24^2)/3 - 30 = 7.2, p = exp(-3.6) (chi^2, 2 df)
    kw = kruskal_wallis(groups)
    assert math.isclose(kw.statistic, 7.2) and kw.df == 2
    assert math.isclose(kw.p, math.exp(-3.6), rel_tol=1e-9)


def test_dunn_with_ties_by_hand():
    # values 1,1,2 | 2,3,3 -> ranks 1.5,1.5,3.5 | 3.5,5.5,5.5; mean ranks 13/6, 29/6
    # ties: three pairs, sum(t^3 - t) = 18; 42/12 - 18/60 = 3.2; z = -(16/6)/sqrt(3.2 * 2/3)
    (c,) = dunn_test([np.array([1, 1, 2]), np.array([2, 3, 3])])
    assert math.isclose(c.mean_rank_a, 13 / 6) and math.isclose(c.mean_rank_b, 29 / 6)
    assert math.isclose(c.z, -(16 / 6) / math.sqrt(3.2 * 2 / 3))
    assert math.isclose(c.p, 0.06788915486182899, rel_tol=1e-9)
    g = [np.array([1, 1, 2, 5]), np.array([2, 3, 3]), np.array([0, 7, 7, 7])]
    ours, ref = kruskal_wallis(g), kruskal(*g)
    assert math.isclose(ours.statistic, ref.statistic) and math.isclose(ours.p, ref.pvalue)


def test_bradley_terry_recovers_exact_strengths_and_closed_form_se():
    truth = np.array([1.0, 0.5, 0.0, -0.5])
    p = 1.0 / (1.0 + np.exp(-(truth[:, None] - truth[None, :])))
    w = 200.0 * p
    np.fill_diagonal(w, 0.0)  # expected wins: the score equations hold at the truth
    fit = fit_bradley_terry(w)
    assert fit.converged and not fit.regularized
    assert np.allclose(fit.strengths, truth - truth.mean(), atol=1e-8)
    assert math.isclose(fit.strengths.sum(), 0.0, abs_tol=1e-10)
    # two conditions: var(s1 - s0) = 1 / (n p (1 - p)); each centred strength is half of it
    w2 = np.array([[0.0, 30.0], [70.0, 0.0]])
    fit2 = fit_bradley_terry(w2)
    assert math.isclose(fit2.strengths[1] - fit2.strengths[0], math.log(70 / 30))
    se_diff = 1.0 / math.sqrt(100 * 0.7 * 0.3)
    assert np.allclose(fit2.se, se_diff / 2)
    (t,) = pairwise_tests(fit2)
    assert math.isclose(t.se, se_diff) and math.isclose(t.z, -math.log(70 / 30) / se_diff)


def test_bradley_terry_ties_half_wins_separation_and_disconnection():
    # left wins (0 over 1), a tie, left wins (1 over 0): one win each way plus half a win each
    w = win_matrix(np.array([0, 0, 1]), np.array([1, 1, 0]), np.array([-1.0, 0.0, -2.0]), 2)
    assert np.array_equal(w, [[0.0, 1.5], [1.5, 0.0]]), w
    w = win_matrix(np.array([0]), np.array([1]), np.array([2.0]), 2)  # right wins
    assert np.array_equal(w, [[0.0, 0.0], [1.0, 0.0]]), w
    sep = fit_bradley_terry(np.array([[0.0, 10.0], [0.0, 0.0]]))  # 0 always won
    assert sep.regularized and np.all(np.isfinite(sep.strengths)) and sep.strengths[0] > 1
    with pytest.raises(UserError, match="never compared"):
        fit_bradley_terry(np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0.0]]))


def test_bootstrap_helpers():
    assert weighted_median(np.array([1.0, 2.0, 3.0]), np.array([1.0, 1.0, 1.0])) == 2.0
    assert weighted_median(np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 1.0])) == 2.5
    assert weighted_median(np.array([1.0, 5.0]), np.array([3.0, 1.0])) == 1.0
    # two raters, one group: sums 2 and 6 over counts 1 and 1 -> mean 4, se = sqrt(2*8/4) = 2
    mean, se = clustered_mean_se(np.array([[2.0], [6.0]]), np.array([[1.0], [1.0]]))
    assert mean[0] == 4.0 and math.isclose(se[0], 2.0)
    rng = np.random.default_rng(0)
    sums = rng.normal(10.0, 2.0, (30, 2)) * 3
    counts = np.full((30, 2), 3.0)
    boot = bootstrap_means(sums, counts, 500, 0)
    m = sums.sum(0) / counts.sum(0)
    assert np.all(boot.low < m) and np.all(m < boot.high) and boot.samples.shape == (500, 2)


def test_check_rules():
    assert check_passed({"sign": 1}, 2) and not check_passed({"sign": 1}, 0)
    assert not check_passed({"sign": -1}, 1) and check_passed({"sign": -1}, -1)
    assert check_passed({"max": 30}, 30) and not check_passed({"max": 30}, 31)


# --- simulated studies --------------------------------------------------------------------------


def test_pairwise_study_report_recovers_the_true_order(tmp_path):
    study = make_study(tmp_path / "s", "pairwise", FOUR, clips(8), seed=11)
    simulate_study(str(study), 40, 11, FOUR)
    report = analyze_study(study, tmp_path / "out", n_boot=200, seed=0)
    assert [r["condition"] for r in report["ranking"]] == ["a", "b", "c", "d"], report["ranking"]
    for name in ("report.json", "report.md", "ranking.png", "ranking.svg"):
        assert (tmp_path / "out" / name).stat().st_size > 100, name
    on_disk = json.loads((tmp_path / "out" / "report.json").read_text())
    assert on_disk["ranking"] == report["ranking"]
    assert set(on_disk["ranking"][0]) == {"condition", "strength", "low", "high"}
    assert on_disk["n_raters"] + len(on_disk["excluded"]) == 40
    assert math.isclose(sum(r["strength"] for r in report["ranking"]), 0.0, abs_tol=1e-9)
    rows = {c["condition"]: c for c in report["pairwise"]["conditions"]}
    assert rows["a"]["win_rate"] > 0.5 > rows["d"]["win_rate"]
    assert rows["a"]["bootstrap_low"] < rows["a"]["strength"] < rows["a"]["bootstrap_high"]
    primary = {(c["a"], c["b"]): c for c in report["tests"]["primary"]["comparisons"]}
    assert primary[("a", "d")]["significant"] and primary[("a", "d")]["difference"] > 1.0
    glmm = {c["name"]: c for c in report["tests"]["glmm"]["coefficients"]}
    assert glmm["d - a"]["estimate"] < glmm["c - a"]["estimate"] < 0 and glmm["d - a"]["p"] < 0.05
    dunn = {(c["a"], c["b"]): c for c in report["tests"]["dunn"]["comparisons"]}
    assert dunn[("a", "d")]["z"] > 0 and report["tests"]["kruskal"]["p"] < 0.05
    md = (tmp_path / "out" / "report.md").read_text()
    assert "Bradley-Terry" in md and "| 1 | a |" in md


def test_intervals_cover_the_true_strengths_in_about_95_percent():
    """50 simulated studies x 4 conditions: Wald intervals against the centred truth."""
    truth = np.array(list(FOUR.values())) - np.mean(list(FOUR.values()))
    names = list(FOUR)
    covered, excludes_zero, widths = 0, 0, []
    for rep in range(50):
        design, key = build_design("pairwise", names, clips(4), seed=rep)
        sim = simulate_raters(design, key, 40, 1000 + rep, FOUR, careless=0.1)
        report = analyze_responses(design, key, as_responses(sim), n_boot=0, fast=True)
        for r in report["ranking"]:
            t = truth[names.index(r["condition"])]
            covered += r["low"] <= t <= r["high"]
            widths.append(r["high"] - r["low"])
            if r["condition"] == "a":  # true centred strength 0.75: far from zero
                excludes_zero += r["low"] > 0
    # 200 intervals at 95 %: mean 190, sd 3.1; 0.88 is more than 4 sd below
    assert covered / 200 >= 0.88, covered
    assert covered / 200 <= 0.995, covered  # not trivially wide either
    assert excludes_zero >= 48, excludes_zero
    assert np.mean(widths) < 1.0, np.mean(widths)


def test_attention_checks_exclude_careless_raters_mostly():
    design, key = build_design("pairwise", list(FOUR), clips(4), seed=0)  # 2 checks per sequence
    sim = simulate_raters(design, key, 400, 5, FOUR, careless=0.5)
    checks = {c.rater_id: c for c in exclude_raters(key, as_responses(sim))}
    careless = [checks[r.rater_id].excluded for r in sim if r.careless]
    attentive = [checks[r.rater_id].excluded for r in sim if not r.careless]
    # careless fail a side check with P 3/5, so 1 - 0.4^2 = 0.84 of them fail one of two
    assert np.mean(careless) > 0.75, np.mean(careless)
    assert np.mean(attentive) < 0.03, np.mean(attentive)
    rating_design, rating_key = build_design("rating", list(FOUR), clips(4))
    sim = simulate_raters(rating_design, rating_key, 400, 6, FOUR, careless=0.5)
    checks = {c.rater_id: c for c in exclude_raters(rating_key, as_responses(sim))}
    assert np.mean([checks[r.rater_id].excluded for r in sim if r.careless]) > 0.8  # 1 - 0.3^2
    assert np.mean([checks[r.rater_id].excluded for r in sim if not r.careless]) < 0.03


def test_rating_study_human_likeness_glmm_and_dunn(tmp_path):
    study = make_study(tmp_path / "s", "rating", FOUR, clips(8), seed=2)
    simulate_study(str(study), 40, 2, FOUR)
    report = analyze_study(study, tmp_path / "out", n_boot=200)
    assert [r["condition"] for r in report["ranking"]] == ["a", "b", "c", "d"]
    rows = {c["condition"]: c for c in report["rating"]["conditions"]}
    for c in rows.values():
        assert (
            c["low"] < c["mean"] < c["high"] and c["median_low"] <= c["median"] <= c["median_high"]
        )
    # one unit of strength = 15 rating points: a - d is 22.5 points (a little less with clipping)
    assert 12 < rows["a"]["mean"] - rows["d"]["mean"] < 33
    lmm = {c["name"]: c for c in report["tests"]["glmm"]["coefficients"]}
    assert lmm["Intercept"]["estimate"] == pytest.approx(rows["a"]["mean"], abs=3)
    assert lmm["d - a"]["estimate"] < -10 and lmm["d - a"]["p"] < 0.001
    assert report["tests"]["glmm"]["random_sd"]["rater"] > 3  # simulated rater sd is 10
    primary = {(c["a"], c["b"]): c for c in report["tests"]["primary"]["comparisons"]}
    assert primary[("a", "d")]["significant"]
    assert report["tests"]["dunn"]["comparisons"][2]["z"] > 0  # a vs d
    assert "Human-likeness" in (tmp_path / "out" / "report.md").read_text()


def test_match_study_appropriateness_and_control_accuracy(tmp_path):
    strengths = {"mocap": 2.0, "ours": 1.0, "random": 0.0}
    desc = {f"{c}/{x}": ("true", "foil") for c in strengths for x in clips(6)}
    study = make_study(tmp_path / "s", "match", strengths, clips(6), seed=4, descriptions=desc)
    simulate_study(str(study), 40, 4, strengths)
    report = analyze_study(study, tmp_path / "out", n_boot=200)
    assert [r["condition"] for r in report["ranking"]] == ["mocap", "ours", "random"]
    rows = {c["condition"]: c for c in report["match"]["conditions"]}
    assert rows["mocap"]["low"] > 0 and rows["random"]["low"] < 0 < rows["random"]["high"]
    assert (
        rows["mocap"]["matched_share"] > 0.75 and abs(rows["random"]["matched_share"] - 0.5) < 0.2
    )
    for c in rows.values():
        assert -2 <= c["mas"] <= 2
        total = c["matched_share"] + c["tie_share"] + c["mismatched_share"]
        assert math.isclose(total, 1.0)
    chance = {c["condition"]: c for c in report["tests"]["chance"]["conditions"]}
    assert chance["mocap"]["significant"] and not chance["random"]["significant"]
    control = {c["condition"]: c for c in report["control"]["conditions"]}
    assert control["mocap"]["accuracy"] > 0.75 and abs(control["random"]["accuracy"] - 0.5) < 0.2
    glmm = {c["name"]: c for c in report["tests"]["glmm"]["coefficients"]}
    assert glmm["mocap"]["estimate"] > 1 and glmm["mocap"]["p"] < 0.001
    assert "Appropriateness" in (tmp_path / "out" / "report.md").read_text()


def test_human_answers_ties_and_empty_studies(tmp_path):
    study = make_study(tmp_path / "s", "pairwise", ["a", "b"], clips(2), seed=0)
    with pytest.raises(UserError, match="no responses"):
        analyze_study(study, tmp_path / "out")
    design, key = read_design(study), read_key(study)
    conn = open_db(study)
    for r in range(6):  # human raters: all ties, every check passed
        rid = f"h{r}"
        seq = add_rater(conn, rid, len(design.sequences), "human")
        for pos, tid in enumerate(design.sequences[seq]):
            value = key.checks[tid]["sign"] if tid in key.checks else 0.0
            add_response(conn, rid, tid, pos, value, rt_ms=1000.0)
    conn.close()
    report = analyze_study(study, tmp_path / "out", n_boot=50)
    assert report["sources"] == {"human": 6} and not report["excluded"]
    assert report["pairwise"]["ties"] == report["n_responses"] > 0
    assert all(abs(r["strength"]) < 1e-9 for r in report["ranking"])  # ties = equal strengths
    assert "skipped" in report["tests"]["glmm"]  # no non-tie answers
    # every rater failing a check -> nothing left to analyse
    conn = open_db(study)
    for r in read_responses(study):
        if r.trial_id in key.checks:
            add_response(conn, r.rater_id, r.trial_id, r.position, -key.checks[r.trial_id]["sign"])
    conn.close()
    with pytest.raises(UserError, match="excluded"):
        analyze_study(study, tmp_path / "out")
