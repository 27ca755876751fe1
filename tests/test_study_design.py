"""Balanced, randomised study designs (gesturegen.study.design)."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from gesturegen.errors import UserError
from gesturegen.study.design import build_design
from gesturegen.study.layout import StudyDesign, StudyKey

CONDS = ["mocap", "ours", "baseline"]
CLIPS = ["c1", "c2", "c3", "c4", "c5"]


def _keys(design: StudyDesign, key: StudyKey, tid: str):
    return [key.stimuli[s] for s in design.trials[tid].stimuli]


def _real_trials(design: StudyDesign, key: StudyKey, seq: list[str]) -> list[str]:
    return [t for t in seq if t not in key.checks and not design.trials[t].descriptions]


def test_pairwise_is_balanced_over_a_full_set():
    design, key = build_design("pairwise", CONDS, CLIPS, seed=3)
    assert len(design.sequences) == 2 * len(CLIPS)
    pair_clip, ordered = Counter(), Counter()
    for seq in design.sequences:
        per_seq = Counter()
        for tid in _real_trials(design, key, seq):
            a, b = _keys(design, key, tid)
            assert a.clip == b.clip and a.condition != b.condition, (a, b)
            assert a.kind == b.kind == "real"
            pair_clip[(frozenset((a.condition, b.condition)), a.clip)] += 1
            ordered[(a.condition, b.condition)] += 1
            per_seq.update([a.condition, b.condition])
        assert set(per_seq) == set(CONDS) and len(set(per_seq.values())) == 1, per_seq
    pairs = list(itertools.combinations(CONDS, 2))
    assert len(pair_clip) == len(pairs) * len(CLIPS)
    assert len(set(pair_clip.values())) == 1, pair_clip  # every (pair, clip) equally often
    for a, b in pairs:  # each ordered pair as often left as right
        assert ordered[(a, b)] == ordered[(b, a)] > 0


def test_rating_is_balanced_and_every_sequence_sees_every_condition():
    design, key = build_design("rating", CONDS, CLIPS, seed=1)
    assert len(design.sequences) == len(CLIPS)
    cells = Counter()
    for seq in design.sequences:
        per_seq = Counter()
        for tid in _real_trials(design, key, seq):
            (s,) = _keys(design, key, tid)
            cells[(s.condition, s.clip)] += 1
            per_seq[s.condition] += 1
        assert set(per_seq) == set(CONDS) and len(set(per_seq.values())) == 1, per_seq
    assert len(cells) == len(CONDS) * len(CLIPS) and len(set(cells.values())) == 1, cells


def test_match_pairs_share_the_motion_and_counterbalance_the_matched_side():
    desc = {"ours/c1": ("raises the right hand", "points left"), "mocap/c2": ("beats", "waves")}
    design, key = build_design("match", CONDS, CLIPS, seed=2, descriptions=desc)
    sides, cells = Counter(), Counter()
    controls = []
    for seq in design.sequences:
        for tid in seq:
            trial = design.trials[tid]
            if trial.descriptions:
                controls.append(tid)
                continue
            if tid in key.checks:
                continue
            a, b = _keys(design, key, tid)
            assert (a.condition, a.clip) == (b.condition, b.clip), (a, b)
            assert a.audio_clip != b.audio_clip
            matched = [s.audio_clip == s.clip for s in (a, b)]
            assert matched.count(True) == 1
            assert {a.kind, b.kind} == {"real", "mismatched"}
            sides[matched.index(True)] += 1
            cells[(a.condition, a.clip)] += 1
    assert sides[0] == sides[1] > 0
    assert len(set(cells.values())) == 1 and len(cells) == len(CONDS) * len(CLIPS)
    assert controls and set(controls) == set(key.correct)
    positions = Counter()
    for tid in controls:
        trial = design.trials[tid]
        (s,) = _keys(design, key, tid)
        true, foil = desc[f"{s.condition}/{s.clip}"]
        assert trial.descriptions[key.correct[tid]] == true
        assert trial.descriptions[1 - key.correct[tid]] == foil
        positions[key.correct[tid]] += 1
    assert positions[0] == positions[1]  # the true description is not always first


@pytest.mark.parametrize("study_type", ["pairwise", "rating", "match"])
def test_attention_checks_expect_what_an_attentive_rater_answers(study_type):
    design, key = build_design(study_type, CONDS, CLIPS, seed=0, checks_per_sequence=3)
    for seq in design.sequences:
        checks = [t for t in seq if t in key.checks]
        assert len(checks) == 3
        for tid in checks:
            stims = _keys(design, key, tid)
            kinds = [s.kind for s in stims]
            assert "frozen" in kinds
            if study_type == "rating":
                assert key.checks[tid] == {"max": 30} and kinds == ["frozen"]
            else:
                real = 1 - kinds.index("frozen")
                assert key.checks[tid] == {"sign": -1 if real == 0 else 1}
                assert stims[0].clip == stims[1].clip
                assert all(s.audio_clip == s.clip for s in stims)  # the same speech in both
    signs = Counter(v.get("sign") for v in key.checks.values())
    if study_type != "rating":
        assert signs[1] > 0 and signs[-1] > 0


def test_check_trials_look_like_real_trials_in_the_public_design():
    design, key = build_design("pairwise", CONDS, CLIPS, seed=5)
    public = design.to_json()
    assert "checks" not in str(public) and "frozen" not in str(public)
    real_ids = [t for t in design.trials if t not in key.checks]
    check_ids = list(key.checks)
    assert all(len(design.trials[t].stimuli) == 2 for t in design.trials)
    # ids are numbered in a random order: checks are neither all first nor all last
    assert min(check_ids) < max(real_ids) and max(check_ids) > min(real_ids)
    frozen = sorted(s for s, k in key.stimuli.items() if k.kind == "frozen")
    real = sorted(s for s, k in key.stimuli.items() if k.kind != "frozen")
    assert min(frozen) < max(real) and max(frozen) > min(real)
    # a check's position in its sequence varies
    positions = {seq.index(t) for seq in design.sequences for t in seq if t in key.checks}
    assert len(positions) > 2


def test_ids_files_and_stimulus_reuse():
    design, key = build_design("pairwise", CONDS, CLIPS, seed=0)
    n_trials = sum(len(s) for s in design.sequences)
    assert sorted(design.trials) == [f"T{i:04d}" for i in range(1, n_trials + 1)]
    assert sorted(design.stimuli) == [f"S{i:04d}" for i in range(1, len(key.stimuli) + 1)]
    assert all(design.stimuli[s] == f"stimuli/{s}.mp4" for s in design.stimuli)
    assert set(design.stimuli) == set(key.stimuli)
    idents = [(k.condition, k.clip, k.audio_clip, k.kind) for k in key.stimuli.values()]
    assert len(idents) == len(set(idents))  # one stimulus per (condition, clip, audio, kind)
    used = Counter(s for t in design.trials.values() for s in t.stimuli)
    assert set(used) == set(key.stimuli) and max(used.values()) > 1
    flat = [t for seq in design.sequences for t in seq]
    assert len(flat) == len(set(flat))  # every trial belongs to one sequence
    assert key.conditions == CONDS and key.seed == 0


def test_same_seed_same_design_other_seed_other_order():
    a = build_design("rating", CONDS, CLIPS, seed=7)
    b = build_design("rating", CONDS, CLIPS, seed=7)
    c = build_design("rating", CONDS, CLIPS, seed=8)
    assert a[0].to_json() == b[0].to_json() and a[1].to_json() == b[1].to_json()
    assert a[0].to_json() != c[0].to_json()
    orders = {tuple(_keys(a[0], a[1], t)[0].condition for t in seq) for seq in a[0].sequences}
    assert len(orders) > 1  # trial order is shuffled per sequence


def test_design_round_trips_through_json_and_respects_options():
    design, key = build_design(
        "pairwise", ["a", "b"], ["x"], n_sequences=3, checks_per_sequence=0, question="Q?"
    )
    assert StudyDesign.from_json(design.to_json()) == design
    assert StudyKey.from_json(key.to_json()) == key
    assert len(design.sequences) == 3 and not key.checks and design.question == "Q?"
    assert design.instructions


@pytest.mark.parametrize(
    ("args", "kwargs", "needle"),
    [
        (("pairwise", ["a"], ["x"]), {}, "at least 2 conditions"),
        (("rating", ["a"], []), {}, "no clips"),
        (("match", ["a", "b"], ["x"]), {}, "at least 2 clips"),
        (("survey", ["a", "b"], ["x"]), {}, "unknown"),
        (("rating", ["a", "a"], ["x"]), {}, "unique"),
        (("rating", ["a"], ["x", "x"]), {}, "unique"),
        (("rating", ["a/b"], ["x"]), {}, "'/'"),
        (("rating", [], ["x"]), {}, "no conditions"),
        (("rating", ["a"], ["x"]), {"n_sequences": 0}, "n_sequences"),
        (("rating", ["a"], ["x"]), {"checks_per_sequence": -1}, "checks_per_sequence"),
        (("match", ["a"], ["x", "y"]), {"descriptions": {"b/x": ("t", "f")}}, "descriptions"),
        (("match", ["a"], ["x", "y"]), {"descriptions": {"a/x": ("t", "t")}}, "two different"),
        (("rating", ["a"], ["x"]), {"descriptions": {"a/x": ("t", "f")}}, "match"),
    ],
)
def test_bad_input_is_one_line_user_error(args, kwargs, needle):
    with pytest.raises(UserError) as info:
        build_design(*args, **kwargs)
    msg = str(info.value)
    assert needle in msg and "\n" not in msg, msg
