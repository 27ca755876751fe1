"""Simulated raters (gesturegen.study.simulate): the model, the database rows, the errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gesturegen.errors import UserError
from gesturegen.study.design import build_design
from gesturegen.study.layout import (
    KEY_FILE,
    STUDY_FILE,
    open_db,
    read_design,
    read_responses,
    write_json_atomic,
)
from gesturegen.study.simulate import parse_strengths, simulate_raters, simulate_study


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def make_study(tmp_path: Path, study_type: str, conds, clips, **kwargs) -> Path:
    design, key = build_design(study_type, conds, clips, **kwargs)
    write_json_atomic(tmp_path / STUDY_FILE, design.to_json())
    write_json_atomic(tmp_path / KEY_FILE, key.to_json())
    return tmp_path


def test_parse_strengths():
    assert parse_strengths("a=1.0, b=-0.5,c=0") == {"a": 1.0, "b": -0.5, "c": 0.0}
    bad_inputs = [
        ("", "empty"), ("a", "NAME=VALUE"), ("a=x", "not a number"), ("a=1,a=2", "twice"),
        ("=1", "NAME=VALUE"), ("a=nan", "finite"),
    ]  # fmt: skip
    for bad, needle in bad_inputs:
        with pytest.raises(UserError, match=needle):
            parse_strengths(bad)


def test_simulate_study_fills_the_database(tmp_path):
    study = make_study(tmp_path, "pairwise", ["a", "b", "c"], ["x", "y"], seed=1)
    summary = simulate_study(str(study), 7, 42, {"a": 1.0, "b": 0.0, "c": -1.0})
    assert summary.raters == 7 and summary.rater_ids[0] == "sim-42-0"
    line = summary.summary()
    assert "\n" not in line and "7 raters" in line
    conn = open_db(study)
    rows = conn.execute("SELECT rater_id, sequence, source, finished FROM raters").fetchall()
    conn.close()
    assert len(rows) == 7 and all(r[2] == "simulated" and r[3] is not None for r in rows)
    assert [r[1] for r in rows] == [k % 4 for k in range(7)]  # round robin, 4 sequences
    responses = read_responses(study)
    design = read_design(study)
    assert len(responses) == summary.responses
    for rid, seq, _, _ in rows:
        mine = [r for r in responses if r.rater_id == rid]
        assert [r.trial_id for r in mine] == design.sequences[seq]  # every trial, in order
        assert all(r.value in (-2, -1, 1, 2) or r.value == 0 for r in mine)
    # a second run appends raters after the existing ones (new ids even with the same seed)
    more = simulate_study(str(study), 2, 42, {"a": 1.0, "b": 0.0, "c": -1.0})
    assert more.rater_ids == ("sim-42-7", "sim-42-8")
    assert len(read_responses(study)) == summary.responses + more.responses


def test_missing_or_unknown_strength_is_named(tmp_path):
    study = make_study(tmp_path, "rating", ["mocap", "ours"], ["x"])
    with pytest.raises(UserError, match="'ours'"):
        simulate_study(str(study), 1, 0, {"mocap": 1.0})
    with pytest.raises(UserError, match="'zzz'"):
        simulate_study(str(study), 1, 0, {"mocap": 1.0, "ours": 0.0, "zzz": 1.0})


def test_pairwise_answers_follow_bradley_terry():
    design, key = build_design("pairwise", ["a", "b"], ["x", "y", "z", "w"], seed=0)
    raters = simulate_raters(design, key, 500, 1, {"a": 1.0, "b": 0.0}, careless=0.0)
    wins_a = n = 0
    for r in raters:
        for tid, value in r.answers:
            if tid in key.checks:
                continue
            first = key.stimuli[design.trials[tid].stimuli[0]].condition
            a_won = (value < 0) == (first == "a")
            wins_a += a_won
            n += 1
    share = wins_a / n  # 2000 answers: se 0.01
    assert abs(share - sigmoid(1.0)) < 0.04, share


def test_match_and_control_answers_follow_the_model():
    desc = {f"{c}/{x}": ("true", "foil") for c in ("good", "chance") for x in ("x", "y", "z")}
    design, key = build_design("match", ["good", "chance"], ["x", "y", "z"], descriptions=desc)
    raters = simulate_raters(design, key, 400, 2, {"good": 1.5, "chance": 0.0}, careless=0.0)
    matched = {"good": [], "chance": []}
    control = {"good": [], "chance": []}
    for r in raters:
        for tid, value in r.answers:
            trial = design.trials[tid]
            stims = [key.stimuli[s] for s in trial.stimuli]
            if tid in key.checks:
                continue
            if trial.descriptions:
                control[stims[0].condition].append((value > 0) == (key.correct[tid] == 1))
            else:
                matched_second = stims[1].kind == "real"
                matched[stims[0].condition].append((value > 0) == matched_second)
    assert abs(np.mean(matched["good"]) - sigmoid(1.5)) < 0.05
    assert abs(np.mean(matched["chance"]) - 0.5) < 0.05
    assert abs(np.mean(control["good"]) - sigmoid(1.5)) < 0.06
    assert abs(np.mean(control["chance"]) - 0.5) < 0.06


def test_ratings_are_in_range_order_by_strength_and_frozen_is_low():
    design, key = build_design("rating", ["hi", "lo"], ["x", "y"], checks_per_sequence=2)
    raters = simulate_raters(design, key, 200, 3, {"hi": 1.0, "lo": -1.0}, careless=0.0)
    by = {"hi": [], "lo": [], "frozen": []}
    for r in raters:
        for tid, value in r.answers:
            assert 0 <= value <= 100 and value == round(value)
            (s,) = (key.stimuli[x] for x in design.trials[tid].stimuli)
            by["frozen" if s.kind == "frozen" else s.condition].append(value)
    assert np.mean(by["hi"]) - np.mean(by["lo"]) > 20  # 2 units = 30 points before clipping
    assert np.mean(np.array(by["frozen"]) <= 30) > 0.97


def test_careless_raters_answer_uniformly_and_attentive_ones_pass_checks():
    design, key = build_design("pairwise", ["a", "b"], ["x", "y"], checks_per_sequence=4)
    raters = simulate_raters(design, key, 300, 4, {"a": 0.0, "b": 0.0}, careless=0.5)
    careless = [r for r in raters if r.careless]
    assert 0.4 < len(careless) / len(raters) < 0.6
    values = [v for r in careless for _, v in r.answers]
    counts = np.bincount(np.array(values, dtype=int) + 2, minlength=5) / len(values)
    assert np.all(np.abs(counts - 0.2) < 0.04), counts
    passed = [
        value * key.checks[tid]["sign"] > 0
        for r in raters
        if not r.careless
        for tid, value in r.answers
        if tid in key.checks
    ]
    assert np.mean(passed) > 0.99


def test_simulation_is_deterministic():
    design, key = build_design("rating", ["a", "b"], ["x", "y"])
    a = simulate_raters(design, key, 5, 9, {"a": 0.3, "b": 0.0})
    b = simulate_raters(design, key, 5, 9, {"a": 0.3, "b": 0.0})
    c = simulate_raters(design, key, 5, 10, {"a": 0.3, "b": 0.0})
    assert a == b and a != c
