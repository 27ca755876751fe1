"""Control accuracy and macro-F1 of recognised vs requested labels."""

from __future__ import annotations

import numpy as np
import pytest

from gesturegen.labels import OCCURRENCE, load_schema
from gesturegen.metrics import control_scores, per_group_control


def _manual_macro_f1(req: np.ndarray, rec: np.ndarray) -> float:
    f1s = []
    for c in sorted(set(req.tolist()) | set(rec.tolist())):
        tp = int(np.sum((req == c) & (rec == c)))
        fp = int(np.sum((req != c) & (rec == c)))
        fn = int(np.sum((req == c) & (rec != c)))
        precision = tp / (tp + fp) if tp + fp else 0.0
        recall = tp / (tp + fn) if tp + fn else 0.0
        f1s.append(2 * precision * recall / (precision + recall) if precision + recall else 0.0)
    return float(np.mean(f1s))


def test_perfect_recognition_scores_one() -> None:
    req = np.array([0, 1, 2, 2, 3, 0, 1])
    scores = control_scores(req, req.copy(), n_classes=3)
    assert scores["accuracy"] == 1.0 and scores["macro_f1"] == 1.0
    assert scores["support"] == 7 and scores["n_classes_scored"] == 4


def test_hand_computed_confusion() -> None:
    req = np.array([1, 1, 1, 2, 2, 0])
    rec = np.array([1, 1, 2, 2, 0, 0])
    s = control_scores(req, rec, n_classes=2)
    # class 0: tp1 fp1 fn0 -> 2/3; class 1: tp2 fp0 fn1 -> 4/5; class 2: tp1 fp1 fn1 -> 1/2
    assert s["accuracy"] == pytest.approx(4 / 6)
    assert s["macro_f1"] == pytest.approx((2 / 3 + 4 / 5 + 1 / 2) / 3)
    assert s["majority_rate"] == pytest.approx(3 / 6)


def test_unannotated_frames_are_ignored() -> None:
    req = np.array([-1, -1, 1, 2, -1, 0])
    rec = np.array([2, 0, 1, 2, 1, 0])  # wrong only where nothing was requested
    s = control_scores(req, rec, n_classes=2)
    assert s["accuracy"] == 1.0 and s["macro_f1"] == 1.0 and s["support"] == 3
    with pytest.raises(ValueError, match="0..2"):
        control_scores(req, rec, n_classes=2, ignore_unannotated=False)
    with pytest.raises(ValueError, match="no annotated"):
        control_scores(np.full(4, -1), np.zeros(4), n_classes=2)


def test_class_only_recognised_counts_as_zero_f1() -> None:
    req = np.array([1, 1, 1, 1])
    rec = np.array([1, 1, 1, 3])  # class 3 never requested: F1 0 pulls the mean down
    s = control_scores(req, rec, n_classes=3)
    assert s["macro_f1"] == pytest.approx((2 * 3 / (2 * 3 + 1)) / 2)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_macro_f1_matches_manual_computation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_classes = 6
    req = rng.integers(-1, n_classes + 1, size=300)
    rec = np.where(rng.random(300) < 0.6, np.maximum(req, 0), rng.integers(0, n_classes + 1, 300))
    s = control_scores(req.astype(np.float32), rec, n_classes=n_classes)
    keep = req != -1
    assert s["macro_f1"] == pytest.approx(_manual_macro_f1(req[keep], rec[keep]), rel=1e-12)
    assert s["accuracy"] == pytest.approx(np.mean(req[keep] == rec[keep]))


def test_input_validation() -> None:
    with pytest.raises(ValueError, match="integers"):
        control_scores(np.array([0.5, 1.0]), np.array([0, 1]), n_classes=2)
    with pytest.raises(ValueError, match="differ"):
        control_scores(np.array([0, 1]), np.array([0, 1, 1]), n_classes=2)


def test_per_group_control_with_mock_recogniser() -> None:
    schema = load_schema()
    rng = np.random.default_rng(0)
    n = 40
    requested = np.full((schema.n_groups, n), -1.0, dtype=np.float32)
    phase = schema.group("phase_right")
    shape = schema.group("hand_shape_left")
    requested[phase.index] = rng.integers(0, phase.n_classes + 1, n)
    requested[shape.index, :20] = rng.integers(0, shape.n_classes + 1, 20)
    requested[schema.group(OCCURRENCE).index] = rng.random(n)  # continuous: ignored
    perfect = np.where(requested < 0, 0, requested)  # a perfect mock recogniser
    out = per_group_control(requested, perfect, schema)
    assert set(out) == {"phase_right", "hand_shape_left"}  # unannotated groups left out
    assert all(s["accuracy"] == 1.0 and s["macro_f1"] == 1.0 for s in out.values())
    assert out["hand_shape_left"]["support"] == 20
    wrong = perfect.copy()
    wrong[phase.index] = (wrong[phase.index] + 1) % (phase.n_classes + 1)
    assert per_group_control(requested, wrong, schema)["phase_right"]["accuracy"] == 0.0
    with pytest.raises(ValueError, match="shape"):
        per_group_control(requested[:3], perfect[:3], schema)


def test_confusion_matrix_closed_form():
    from gesturegen.metrics.control import confusion_matrix

    m = confusion_matrix(np.array([0, 1, 1, 2, 2, 2]), np.array([0, 1, 2, 2, 0, 2]), 2)
    assert m.tolist() == [[1, 0, 0], [0, 1, 1], [1, 0, 2]]
    assert confusion_matrix(np.array([], np.int64), np.array([], np.int64), 3).shape == (4, 4)
