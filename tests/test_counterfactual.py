"""Counterfactual control: edits, stratified class draws and the scores (closed form)."""

import numpy as np
import pytest

from gesturegen.evaluation.counterfactual import (
    OTHER_CLIP,
    RETIME,
    SET_CLASS,
    SWAP_HANDS,
    ClassCycle,
    class_runs,
    counterfactual_cases,
    counterfactual_control,
    counterfactual_edits,
    edited_confusion,
    fit_length,
    hand_groups,
    retime_hand,
    score_counterfactual,
    set_other_class,
    settable_groups,
    swap_hands,
)
from gesturegen.labels import load_schema


def _labels(schema, n=40, seed=0):
    """A table with one right-hand gesture in frames 10..20 and a left one in 25..35."""
    rng = np.random.default_rng(seed)
    t = np.zeros((schema.n_groups, n), np.float32)
    for name in hand_groups(schema):
        g = schema.group(name)
        span = slice(10, 20) if g.hand == "right" else slice(25, 35)
        t[g.index, span] = rng.integers(1, g.n_classes + 1)
    t[schema.group("entity_occurrence").index] = -1
    return t


def test_swap_hands_exchanges_rows_and_is_an_involution():
    schema = load_schema()
    t = _labels(schema)
    s = swap_hands(t, schema)
    for name in hand_groups(schema):
        twin = (
            name.replace("_left", "_RIGHT").replace("_right", "_left").replace("_RIGHT", "_right")
        )
        assert np.array_equal(s[schema.group(name).index], t[schema.group(twin).index])
    assert np.array_equal(swap_hands(s, schema), t)
    spoken = schema.group("spoken_entity").index
    assert np.array_equal(s[spoken], t[spoken])


def test_class_runs_closed_form():
    assert class_runs(np.array([0, 2, 2, 0, 3, 1, 1, -1])) == [(1, 3, 2), (4, 5, 3), (5, 7, 1)]
    assert class_runs(np.zeros(5)) == []


def test_class_cycle_is_stratified_and_never_repeats_the_own_class():
    cycle = ClassCycle(4, np.random.default_rng(0))
    drawn = [cycle.draw(own=1) for _ in range(300)]
    assert 1 not in drawn
    counts = np.bincount(drawn, minlength=5)[2:]
    assert counts.max() - counts.min() <= 2  # classes 2..4 about equally often
    with pytest.raises(ValueError):
        ClassCycle(1, np.random.default_rng(0))


def test_set_other_class_changes_only_the_runs():
    schema = load_schema()
    t = _labels(schema)
    row = schema.group("hand_shape_right").index
    out = set_other_class(
        t, row, ClassCycle(schema.group("hand_shape_right").n_classes, np.random.default_rng(1))
    )
    assert (out[row, 10:20] != t[row, 10:20]).all() and (out[row, 10:20] > 0).all()
    assert np.array_equal(np.delete(out, row, 0), np.delete(t, row, 0))
    assert np.array_equal(out[row, :10], t[row, :10])
    empty = np.zeros_like(t)
    assert set_other_class(empty, row, ClassCycle(3, np.random.default_rng(0))) is None


def test_phase_is_never_set_to_another_class():
    """Gesture phase is a sequence (prep -> stroke -> retr): it is edited by retiming, not by
    giving one run another phase; every other hand group is settable."""
    schema = load_schema()
    settable = settable_groups(schema)
    assert "phase_left" not in settable and "phase_right" not in settable
    assert set(hand_groups(schema)) - set(settable) == {"phase_left", "phase_right"}
    assert schema.group("phase_right").sequential and not schema.group("phrase_right").sequential


def test_retime_moves_one_hands_rows_and_asks_nothing_where_it_left():
    schema = load_schema()
    t = _labels(schema)  # right hand in frames 10..20, left in 25..35
    later = retime_hand(t, schema, "right", 4)
    for name in hand_groups(schema):
        r = schema.group(name).index
        if schema.group(name).hand == "right":
            assert np.array_equal(later[r, 14:24], t[r, 10:20])
            assert (later[r, :14] == 0).all() and (later[r, 24:] == 0).all()
        else:
            assert np.array_equal(later[r], t[r])  # the other hand stays
    earlier = retime_hand(t, schema, "left", -30)  # moved past the start: 25..35 -> gone but 5
    r = schema.group("phase_left").index
    assert np.array_equal(earlier[r, :5], t[r, 30:35]) and (earlier[r, 5:] == 0).all()
    spoken = schema.group("spoken_entity").index
    assert np.array_equal(later[spoken], t[spoken])  # not a hand group
    given = t.copy()
    given[schema.group("extent_right").index] = -1  # a row not given stays not given
    assert (retime_hand(given, schema, "right", 3)[schema.group("extent_right").index] == -1).all()


def test_edits_cover_every_kind_and_differ_from_the_original():
    schema = load_schema()
    t, other = _labels(schema, seed=0), _labels(schema, n=30, seed=1)
    cycles = {
        n: ClassCycle(schema.group(n).n_classes, np.random.default_rng(0))
        for n in settable_groups(schema)
    }
    edits = counterfactual_edits(t, other, schema, cycles, draws=2, shifts=[-3, 5])
    kinds = [e.kind for e in edits]
    assert kinds.count(SWAP_HANDS) == 1 and kinds.count(OTHER_CLIP) == 1
    assert kinds.count(RETIME) == 2  # one per hand
    assert kinds.count(SET_CLASS) == 2 * len(settable_groups(schema))
    assert all(not np.array_equal(e.labels, t) for e in edits)
    assert fit_length(other, 40).shape == t.shape and (fit_length(other, 40)[:, 30:] == 0).all()


def test_scores_closed_form():
    schema = load_schema()
    r = schema.group("extent_right").index
    original = np.zeros((schema.n_groups, 10), np.float32)
    original[r, :4] = 1
    edited = original.copy()
    edited[r, :4] = 2  # 4 changed frames
    rec_orig = np.zeros_like(original, dtype=np.int64)
    rec_orig[r, :4] = 1  # the original generation showed class 1 (missed the request 2)
    rec_edit = rec_orig.copy()
    rec_edit[r, :3] = 2  # the edit moved 3 of the 4 frames to the requested class
    scores = score_counterfactual([(original, edited, rec_orig, rec_edit)], schema)
    assert set(scores) == {"extent_right"}
    s = scores["extent_right"]
    assert s["n"] == 10 and s["n_edited"] == 4 and s["n_edits"] == 1
    assert s["accuracy"] == pytest.approx(9 / 10)  # 6 "none" frames + 3 of 4 edited
    assert s["edited_accuracy"] == pytest.approx(3 / 4)
    assert s["changed_to_requested"] == pytest.approx(3 / 4)


def _oracle(tables_by_clip):
    """generate/recognise pair of a model that shows exactly what it is asked."""

    def generate(i, tables):
        return tables.copy()

    def recognise(table):
        return np.clip(np.rint(table), 0, None).astype(np.int64)

    return generate, recognise


def test_an_obedient_model_scores_one_and_a_deaf_one_never_moves():
    schema = load_schema()
    clips = [_labels(schema, seed=s) for s in range(3)]
    generate, recognise = _oracle(clips)
    obey = counterfactual_control(generate, recognise, clips, schema, seed=0, shift=4)
    for name in hand_groups(schema):
        s = obey["per_group"][name]
        assert s["accuracy"] == 1.0 and s["edited_accuracy"] == 1.0
        assert s["changed_to_requested"] == 1.0
    assert set(obey["per_kind"]) == {SWAP_HANDS, SET_CLASS, RETIME, OTHER_CLIP}
    assert obey["shift_frames"] == 4 and obey["per_kind"][RETIME]["n_edits"] == 2 * len(clips)
    unshifted = counterfactual_control(generate, recognise, clips, schema, seed=0)
    assert RETIME not in unshifted["per_kind"]  # shift 0: no retime edits

    def deaf(i, tables):  # always the clip's own motion
        return np.repeat(tables[:1], len(tables), axis=0)

    ignore = counterfactual_control(deaf, recognise, clips, schema, seed=0, shift=4)
    for name in hand_groups(schema):
        s = ignore["per_group"][name]
        assert s["edited_accuracy"] == 0.0 and s["changed_to_requested"] == 0.0
    for kind in (SWAP_HANDS, SET_CLASS, RETIME, OTHER_CLIP):
        per = obey["per_kind"][kind]["per_group"]
        assert per and all(v["edited_accuracy"] == 1.0 for v in per.values())
        assert all(
            v["edited_accuracy"] == 0.0 for v in ignore["per_kind"][kind]["per_group"].values()
        )
    # a one-group edit changes one group per edit: every hand group has its own set_class edits
    per = obey["per_kind"][SET_CLASS]["per_group"]
    assert set(per) == set(settable_groups(schema)) and all(v["n_edits"] == 3 for v in per.values())
    assert ignore["hand_groups"]["changed_to_requested"] == 0.0


def test_edited_confusion_counts_changed_frames_by_requested_and_recognised_class():
    schema = load_schema()
    clips = [_labels(schema, seed=s) for s in range(3)]
    generate, recognise = _oracle(clips)
    cases = counterfactual_cases(generate, recognise, clips, schema, seed=0)
    every = [c for kind in cases.values() for c in kind]
    g = "phase_right"
    obey = edited_confusion(every, schema, g)
    assert obey.shape == (schema.group(g).n_classes + 1,) * 2
    assert obey.sum() > 0 and np.count_nonzero(obey - np.diag(np.diag(obey))) == 0

    def deaf(i, tables):  # always the clip's own motion
        return np.repeat(tables[:1], len(tables), axis=0)

    ignored = counterfactual_cases(deaf, recognise, clips, schema, seed=0)
    never = edited_confusion([c for kind in ignored.values() for c in kind], schema, g)
    assert never.sum() == obey.sum() and np.trace(never) == 0  # same frames, none obeyed
    # the per-class view agrees with the pooled score of the same cases
    edited = score_counterfactual(every, schema)[g]["edited_accuracy"]
    assert np.trace(obey) / obey.sum() == pytest.approx(edited)
