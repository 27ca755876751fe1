"""The generator's control term: edited label tables and the guide recogniser's cross-entropy."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from gesturegen.config import ConfigError, RecognizerConfig, TrainConfig
from gesturegen.data.batch import GestureBatch
from gesturegen.labels import load_schema
from gesturegen.models.apn import categorical_class_counts
from gesturegen.models.label_recognizer import LabelRecognizer
from gesturegen.training.control_term import ControlTerm
from gesturegen.training.label_edits import LabelEditor
from helpers_batch import random_batch

SCHEMA = load_schema()
EDITOR = LabelEditor.from_schema(SCHEMA)


def _labels(b: int, t: int, seed: int) -> torch.Tensor:
    """``(B, G, T)`` random class runs in every categorical row, with "nothing" and "not
    given" frames; the occurrence row in [0, 1]."""
    g = torch.Generator().manual_seed(seed)
    out = torch.zeros(b, SCHEMA.n_groups, t)
    for group in SCHEMA.groups:
        if not group.categorical:
            out[:, group.index] = torch.rand(b, t, generator=g)
            continue
        runs = torch.randint(-1, group.n_classes + 1, (b, t // 4 + 1), generator=g).float()
        out[:, group.index] = runs.repeat_interleave(4, 1)[:, :t]
    return out


def test_label_editor_swaps_hands_or_exchanges_classes():
    labels = _labels(96, 24, seed=0)
    before = labels.clone()
    out = EDITOR.edit(labels, torch.Generator().manual_seed(1))
    assert torch.equal(labels, before)  # the input is not modified
    order = list(EDITOR.mirror_order)
    hand = set(EDITOR.rows)
    swapped, exchanged = 0, 0
    for b in range(len(labels)):
        if torch.equal(out[b], labels[b, order]) and not torch.equal(out[b], labels[b]):
            swapped += 1
            continue
        for g in range(SCHEMA.n_groups):
            if g not in hand:
                assert torch.equal(out[b, g], labels[b, g])  # only hand rows are edited
                continue
            a, e = labels[b, g], out[b, g]
            assert torch.equal(a <= 0, e <= 0) and torch.equal(a[a <= 0], e[a <= 0])
            # a bijection of the classes: equal in, equal out; different in, different out
            pairs = {(float(x), float(y)) for x, y in zip(a[a > 0], e[a > 0])}
            assert len({x for x, _ in pairs}) == len(pairs) == len({y for _, y in pairs})
            exchanged += any(x != y for x, y in pairs)
    assert 0.15 < swapped / len(labels) < 0.55  # SWAP_PROB = 1/3
    assert exchanged > len(labels)  # about half of the 12 hand groups of 2/3 of the samples
    again = EDITOR.edit(labels, torch.Generator().manual_seed(1))
    assert torch.equal(again, out)  # one RNG, one draw


def test_label_editor_never_permutes_phase_and_retimes_whole_hands():
    """Phase keeps its order: under a 15 fps editor a phase row is swapped, moved in time with
    the rest of its hand, or left alone; a retime moves every row of one hand by the same
    1..8 frames (0.5 s), the vacated frames asking for nothing."""
    editor = LabelEditor.from_schema(SCHEMA, fps=15)
    assert editor.max_shift == 8 and EDITOR.max_shift == 0
    t = 40
    labels = torch.zeros(400, SCHEMA.n_groups, t)
    for g in SCHEMA.categorical_groups:  # one gesture per hand: phases 1, 2, 3 in 12..27
        if g.hand is not None:
            labels[:, g.index, 12:17] = 1
            labels[:, g.index, 17:22] = 2 if g.n_classes >= 2 else 1
            labels[:, g.index, 22:27] = 3 if g.n_classes >= 3 else 1
    out = editor.edit(labels, torch.Generator().manual_seed(0))
    order = list(editor.mirror_order)
    shifts = []
    for b in range(len(labels)):
        if torch.equal(out[b], labels[b, order]) and not torch.equal(out[b], labels[b]):
            continue  # swapped
        for rows in editor.hands:
            phase = [r for r in rows if SCHEMA.groups[r].sequential][0]
            row, before = out[b, phase], labels[b, phase]
            moved = [k for k in range(-8, 9) if torch.equal(row, torch.roll(before, k))]
            assert moved, "a phase row is only ever moved in time, never given other phases"
            k = moved[0]
            shifts.append(k)
            for r in rows:  # the whole hand moved by the same frames
                assert torch.equal(out[b, r] > 0, torch.roll(labels[b, r] > 0, k))
    assert {k for k in shifts if k} >= {-8, -1, 1, 8}  # both ways, up to 0.5 s
    assert 0.3 < sum(k != 0 for k in shifts) / len(shifts) < 0.7  # RETIME_PROB = 0.5


def _guide(seed: int) -> LabelRecognizer:
    torch.manual_seed(seed)
    cfg = RecognizerConfig(channels=16, res_channels=16, n_blocks=2)
    return LabelRecognizer(cfg, 53, categorical_class_counts(SCHEMA))


def _batch(annotated: list[bool], t: int = 16) -> GestureBatch:
    return random_batch(list(range(len(annotated))), annotated, t, _labels(len(annotated), t, 2))


class _Generator(torch.nn.Module):
    """Motion that depends on the requested labels through one weight; counts its calls."""

    def __init__(self) -> None:
        super().__init__()
        self.weight = torch.nn.Parameter(torch.full((SCHEMA.n_groups, 53 * 3), 0.1))
        self.calls: list[torch.Tensor] = []

    def forward(self, inputs) -> SimpleNamespace:
        self.calls.append(inputs.labels)
        b, _, t = inputs.labels.shape
        motion = (inputs.labels.transpose(1, 2) @ self.weight).view(b, t, 53, 3)
        return SimpleNamespace(motion=motion, labels=None)


def test_control_term_scores_edited_copies_of_the_annotated_samples():
    batch = _batch([True, False, True, True])
    gen = _Generator()
    term = ControlTerm(_guide(0), SCHEMA, seed_frames=4, edit_prob=1.0)
    value = term(gen, batch)
    assert value.ndim == 0 and torch.isfinite(value) and value > 0
    assert len(gen.calls) == 1 and gen.calls[0].shape[0] == 3  # the annotated samples
    edited = gen.calls[0]
    assert not torch.equal(edited, batch.labels[batch.annotated])  # under edited tables
    assert torch.isclose(value, term.score(gen(SimpleNamespace(labels=edited)).motion, edited))
    value.backward()
    assert gen.weight.grad is not None and gen.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in term.guides[0].parameters())  # the guide stays fixed


@pytest.mark.parametrize("annotated, edit_prob", [([False, False], 1.0), ([True, True], 0.0)])
def test_control_term_is_zero_without_an_edited_sample(annotated, edit_prob):
    gen = _Generator()
    term = ControlTerm(_guide(0), SCHEMA, seed_frames=4, edit_prob=edit_prob)
    assert float(term(gen, _batch(annotated))) == 0.0 and not gen.calls


def test_control_term_is_lower_for_motion_the_guide_reads_as_requested():
    """The guide's cross-entropy is what the term is: a motion it reads as the request scores
    lower than one it does not (here: the guide's own argmax vs a shuffled request)."""
    guide = _guide(3)
    term = ControlTerm(guide, SCHEMA, seed_frames=0, edit_prob=0.0)
    motion = torch.randn(6, 16, 53, 3)
    with torch.no_grad():
        logits = guide(motion)
    read = torch.full((6, SCHEMA.n_groups, 16), -1.0)
    categorical = [g.index for g in SCHEMA.categorical_groups]
    for head, row in enumerate(categorical):
        read[:, row] = logits[head].argmax(-1).float()
    shuffled = read[torch.randperm(6, generator=torch.Generator().manual_seed(0))]
    shuffled = torch.roll(shuffled, 5, dims=2)
    assert term.score(motion, read) < term.score(motion, shuffled)


def test_control_edit_prob_is_checked():
    with pytest.raises(ConfigError, match="control_edit_prob"):
        TrainConfig(control_edit_prob=1.5)


def test_control_scope_changed_scores_only_the_rows_the_edit_changed():
    """``changed``: the guide judges only the groups whose row the edit changed; the others are
    "not given" (-1) in the scored table. ``all`` judges every hand group of the edited table."""
    batch = _batch([True, True, True, True])
    torch.manual_seed(5)
    scores = {}
    tables = {}
    for scope in ("all", "changed"):
        gen = _Generator()
        term = ControlTerm(_guide(0), SCHEMA, seed_frames=4, edit_prob=1.0, scope=scope)
        torch.manual_seed(5)  # the same edits for both scopes
        scores[scope] = term(gen, batch)
        tables[scope] = gen.calls[0]
    assert torch.equal(tables["all"], tables["changed"])
    edited = tables["all"]
    changed = (edited != batch.labels).any(-1, keepdim=True)
    assert changed.any() and not changed.all()  # some rows edited, some not
    expect = torch.where(changed, edited, torch.full_like(edited, -1.0))
    term = ControlTerm(_guide(0), SCHEMA, seed_frames=4, edit_prob=1.0)
    motion = _Generator()(SimpleNamespace(labels=edited)).motion
    assert torch.isclose(scores["changed"], term.score(motion, expect))
    assert torch.isclose(scores["all"], term.score(motion, edited))
    assert not torch.isclose(scores["changed"], scores["all"])


def test_control_noise_perturbs_what_the_guide_reads():
    """``train.control_noise``: the guide reads the generated motion plus Gaussian noise, so the
    term differs from the clean one for the same edits; it is checked to be >= 0."""
    batch = _batch([True, True, True])
    values = {}
    for noise in (0.0, 0.5):
        term = ControlTerm(_guide(0), SCHEMA, seed_frames=4, edit_prob=1.0, noise=noise)
        torch.manual_seed(7)  # the same edits
        values[noise] = term(_Generator(), batch)
    assert torch.isfinite(values[0.5]) and not torch.isclose(values[0.0], values[0.5])
    with pytest.raises(ConfigError, match="control_noise"):
        TrainConfig(control_noise=-0.1)


def test_control_scope_is_checked():
    with pytest.raises(ConfigError, match="control_scope"):
        TrainConfig(control_scope="some")


def test_adversarial_guide_batches_stay_in_the_ball_and_raise_the_loss():
    """``train.control_adversarial``: the guide's attacked copy of a batch lies within the
    radius of the clean motion, raises the guide's loss, leaves its parameters without
    gradient; the key is checked to be >= 0."""
    from gesturegen.losses.recognizer import recognizer_loss
    from gesturegen.training.embedder_stage import attacked

    guide = _guide(0).train(False)
    rows = [g.index for g in SCHEMA.categorical_groups]
    batch = _batch([True, True, True])
    torch.manual_seed(3)
    moved = attacked(guide, batch.motion, batch.labels, rows, eps=0.2)
    assert float((moved - batch.motion).abs().max()) <= 0.2 + 1e-6
    assert float((moved - batch.motion).abs().max()) > 0.1
    assert all(p.grad is None for p in guide.parameters())
    with torch.no_grad():
        clean = recognizer_loss(guide(batch.motion), batch.labels, rows)
        worse = recognizer_loss(guide(moved), batch.labels, rows)
    assert float(worse) > float(clean)
    with pytest.raises(ConfigError, match="control_adversarial"):
        TrainConfig(control_adversarial=-0.1)


def test_several_guides_score_the_mean_of_their_cross_entropies():
    """``recognizer.guides > 1``: the term is the mean of each guide's own term, and every
    guide's gradient reaches the motion."""
    first, second = _guide(1), _guide(2)
    motion = torch.randn(3, 16, 53, 3, requires_grad=True)
    labels = _labels(3, 16, 2)
    one = [
        ControlTerm(g, SCHEMA, seed_frames=4, edit_prob=1.0).score(motion, labels)
        for g in (first, second)
    ]
    both = ControlTerm([first, second], SCHEMA, seed_frames=4, edit_prob=1.0)
    value = both.score(motion, labels)
    assert len(both.guides) == 2 and not torch.isclose(one[0], one[1])
    assert torch.isclose(value, (one[0] + one[1]) / 2)
    (grad,) = torch.autograd.grad(value, motion)
    (grad_first,) = torch.autograd.grad(one[0], motion)
    assert not torch.allclose(grad, grad_first)


def test_recognizer_guides_is_checked():
    with pytest.raises(ConfigError, match="recognizer.guides"):
        RecognizerConfig(guides=0)


def test_rotated_guides_read_one_guide_per_step_in_turn():
    """``train.control_rotate_guides``: with a step, the term is guide ``step mod n``'s alone;
    without one (or without rotation), the mean of all."""
    first, second = _guide(1), _guide(2)
    motion = torch.randn(3, 16, 53, 3)
    labels = _labels(3, 16, 2)
    alone = [
        ControlTerm(g, SCHEMA, seed_frames=4, edit_prob=1.0).score(motion, labels)
        for g in (first, second)
    ]
    rotated = ControlTerm([first, second], SCHEMA, seed_frames=4, edit_prob=1.0, rotate=True)
    assert torch.isclose(rotated.score(motion, labels, step=4), alone[0])
    assert torch.isclose(rotated.score(motion, labels, step=7), alone[1])
    assert torch.isclose(rotated.score(motion, labels), (alone[0] + alone[1]) / 2)
    mean = ControlTerm([first, second], SCHEMA, seed_frames=4, edit_prob=1.0)
    assert torch.isclose(mean.score(motion, labels, step=7), (alone[0] + alone[1]) / 2)
