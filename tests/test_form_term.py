"""The form terms (``loss.form``, ``loss.form_velocity``, ``loss.form_place``,
training/form_term.py): per-class targets of the wrist's path size, distance from the body,
velocity per axis and place, fitted on ground truth, and the term that compares them."""

from __future__ import annotations

import pytest
import torch

from gesturegen.config import ConfigError, load_config
from gesturegen.corpora.synthetic import synthesize_corpora
from gesturegen.data import dataset as ds
from gesturegen.data.prepare import prepare_dataset
from gesturegen.labels import load_schema
from gesturegen.training.embedder_stage import annotated_training_windows
from gesturegen.training.form_term import PLACE_GROUPS, VELOCITY_GROUPS, FormTargets

SCHEMA = load_schema()


@pytest.fixture(scope="module")
def windows(tmp_path_factory):
    """``(targets, motion, labels)`` of a small synthetic corpus's annotated training windows."""
    root = tmp_path_factory.mktemp("form")
    synthesize_corpora(
        root / "raw", annotated_clips=8, unannotated_clips=0, speakers=2, seconds=12.0,
        seed=0, progress=False,
    )  # fmt: skip
    cfg = load_config("tiny")
    prepare_dataset(root / "data", [("saga", root / "raw" / "saga")], cfg, progress=False)
    motion, labels = annotated_training_windows(root / "data")
    norm = ds.load_normalizer(root / "data")
    return FormTargets.fit(norm.mean, norm.std, motion, labels, SCHEMA), motion, labels


def _class_targets(form: FormTargets, group: str, side: str) -> dict[str, float]:
    g = SCHEMA.group(f"{group}_{side}")
    t = form.targets[(group, side)]
    return {c.name: float(t[c.id]) for c in g.classes if torch.isfinite(t[c.id])}


def test_targets_follow_the_corpus_sizes_and_zones(windows):
    """On the synthetic corpus, where extent sets the path size and the zone its distance from
    the body, the fitted targets are ordered as the classes; "none" has no target."""
    form, _, _ = windows
    for side in ("left", "right"):
        ext = _class_targets(form, "extent", side)
        present = [c for c in ("SMALL", "MEDIUM", "LARGE") if c in ext]
        assert len(present) >= 2
        assert all(ext[a] < ext[b] for a, b in zip(present, present[1:]))
        zone = _class_targets(form, "wrist_distance", side)
        order = [c for c in ("D-KO", "D-CE", "D-C", "D-EK", "D-O") if c in zone]
        assert len(order) >= 3
        assert all(zone[a] < zone[b] for a, b in zip(order, order[1:]))
        assert not torch.isfinite(form.targets[("extent", side)][0])


def test_the_term_measures_a_mismatch_and_reaches_the_motion(windows):
    """Ground truth under its own labels scores lower than under labels whose extent and
    wrist distance are exchanged for other classes; the term has a gradient on the motion;
    labels with no form class give a zero."""
    form, motion, labels = windows
    own = form.loss(motion, labels)
    wrong = labels.clone()
    for group, n in (("extent", 4), ("wrist_distance", 6)):
        for side in ("left", "right"):
            row = SCHEMA.group(f"{group}_{side}").index
            held = wrong[:, row] > 0
            wrong[:, row] = torch.where(held, (wrong[:, row] % n) + 1, wrong[:, row])
    assert float(form.loss(motion, wrong)) > 1.3 * float(own)
    x = motion[:8].clone().requires_grad_(True)
    form.loss(x, labels[:8]).backward()
    assert x.grad is not None and float(x.grad.abs().sum()) > 0
    none = torch.zeros_like(labels[:4])
    assert float(form.loss(motion[:4], none)) == 0.0


def test_form_is_checked_and_rides_on_the_control_term():
    """``loss.form`` must be >= 0; without the control term it is accepted, so a config that
    turns the control term off (``--set loss.control=0``) keeps working."""
    with pytest.raises(ConfigError, match="loss.form"):
        load_config("tiny", ["loss.form=-1.0", "loss.control=1.0"])
    assert load_config("tiny", ["loss.form=1.0", "loss.control=1.0"]).loss.form == 1.0
    assert load_config("tiny", ["loss.form=1.0", "loss.control=0"]).loss.form == 1.0


def _velocity_targets(windows) -> FormTargets:
    form, motion, labels = windows
    f = form.features
    return FormTargets.fit(
        f.direction_mean.numpy(), f.direction_std.numpy(), motion, labels, SCHEMA,
        groups=VELOCITY_GROUPS, fps=25.0,
    )  # fmt: skip


def test_velocity_targets_follow_the_corpus_movements(windows):
    """On the synthetic corpus sizing moves the hands apart, an action pushes forward and a
    hold stays still: the fitted velocity of ``sizing`` is mostly across the body, that of the
    right hand's ``action`` mostly forward, a post-stroke hold's wrist is slower than a
    stroke's on every axis; targets are (C + 1, 3) and "none" has none."""
    targets = _velocity_targets(windows)
    for side in ("left", "right"):
        phase = targets.targets[("phase", side)]
        g = SCHEMA.group(f"phase_{side}")
        ids = {c.name: c.id for c in g.classes}
        assert phase.shape == (g.n_classes + 1, 3)
        assert not torch.isfinite(phase[0]).any()
        assert bool((phase[ids["post.hold"]] < phase[ids["stroke"]]).all())
    ids = {c.name: c.id for c in SCHEMA.group("practice_right").classes}  # same on both hands
    for side in ("left", "right"):
        sizing = targets.targets[("practice", side)][ids["sizing"]]  # (across, up, forward)
        assert bool(torch.isfinite(sizing).all())  # sizing occurs in these 8 clips
        assert float(sizing[0]) > 2 * float(sizing[1:].max())
    action = targets.targets[("practice", "right")][ids["action"]]
    assert bool(torch.isfinite(action).all())
    assert float(action[2]) > 2 * float(action[:2].max())


def test_the_velocity_term_measures_a_mismatch_and_reaches_the_motion(windows):
    """Ground truth under its own phase labels scores lower than with strokes and holds
    exchanged; the term has a gradient on the motion."""
    _, motion, labels = windows
    targets = _velocity_targets(windows)
    own = targets.loss(motion, labels)
    wrong = labels.clone()
    for side in ("left", "right"):
        g = SCHEMA.group(f"phase_{side}")
        ids = {c.name: c.id for c in g.classes}
        row = wrong[:, g.index]
        stroke, hold = row == ids["stroke"], row == ids["post.hold"]
        row[stroke], row[hold] = float(ids["post.hold"]), float(ids["stroke"])
    assert float(targets.loss(motion, wrong)) > 1.1 * float(own)
    x = motion[:8].clone().requires_grad_(True)
    targets.loss(x, labels[:8]).backward()
    assert x.grad is not None and float(x.grad.abs().sum()) > 0


def test_form_velocity_is_checked():
    """``loss.form_velocity`` must be >= 0."""
    with pytest.raises(ConfigError, match="loss.form_velocity"):
        load_config("tiny", ["loss.form_velocity=-1.0", "loss.control=1.0"])
    assert load_config("tiny", ["loss.form_velocity=2.0"]).loss.form_velocity == 2.0


def _place_targets(windows) -> FormTargets:
    form, motion, labels = windows
    f = form.features
    return FormTargets.fit(
        f.direction_mean.numpy(), f.direction_std.numpy(), motion, labels, SCHEMA,
        groups=PLACE_GROUPS,
    )  # fmt: skip


def test_place_targets_follow_where_the_corpus_puts_its_gestures(windows):
    """On the synthetic corpus a position places the gesture: the fitted mean wrist offset
    of every position class is (C + 1, 3), "none" has none, each hand works on its own side
    (x: the left hand's offsets are further left than the right hand's), a gesture "below"
    is made lower than one "towards" the listener, and the classes' places differ."""
    targets = _place_targets(windows)
    g = SCHEMA.group("gesture_position_right")
    for side in ("left", "right"):
        t = targets.targets[("gesture_position", side)]
        assert t.shape == (g.n_classes + 1, 3)
        assert not torch.isfinite(t[0]).any()
    left = targets.targets[("gesture_position", "left")]
    right = targets.targets[("gesture_position", "right")]
    seen_l, seen_r = (t[torch.isfinite(t[:, 0])] for t in (left, right))
    assert len(seen_l) >= 1 and len(seen_r) >= 3  # the classes these 8 clips place
    assert float(seen_l[:, 0].min()) > float(seen_r[:, 0].max())  # +x is the speaker's left
    ids = {c.gloss: c.id for c in g.classes}
    assert float(right[ids["below"], 1]) < float(right[ids["towards"], 1]) - 0.3  # lower
    spread = (seen_r[:, None] - seen_r[None]).norm(dim=-1).max()
    assert float(spread) > 0.3  # arm units: the classes are not one place


def test_the_place_term_measures_a_mismatch_and_reaches_the_motion(windows):
    """Ground truth under its own positions scores lower than with every position run moved
    to another class; the term has a gradient on the motion."""
    _, motion, labels = windows
    targets = _place_targets(windows)
    own = targets.loss(motion, labels)
    wrong = labels.clone()
    n = SCHEMA.group("gesture_position_right").n_classes
    for side in ("left", "right"):
        row = SCHEMA.group(f"gesture_position_{side}").index
        held = wrong[:, row] > 0
        wrong[:, row] = torch.where(held, (wrong[:, row] + 3) % n + 1, wrong[:, row])
    assert float(targets.loss(motion, wrong)) > 1.1 * float(own)
    x = motion[:8].clone().requires_grad_(True)
    targets.loss(x, labels[:8]).backward()
    assert x.grad is not None and float(x.grad.abs().sum()) > 0


def test_form_place_is_checked():
    """``loss.form_place`` must be >= 0."""
    with pytest.raises(ConfigError, match="loss.form_place"):
        load_config("tiny", ["loss.form_place=-1.0", "loss.control=1.0"])
    assert load_config("tiny", ["loss.form_place=2.0"]).loss.form_place == 2.0
