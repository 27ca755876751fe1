"""The arm head: a learnt turn of each arm from the request, and requested holds held still."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gesturegen.config import ConfigError, load_config
from gesturegen.labels import load_schema
from gesturegen.models.arm_head import ARM_GROUPS, HOLD_PHASES, ArmHead, arm_chain
from gesturegen.modules.kinematics import directions_to_positions_torch
from gesturegen.modules.runs import equal_runs, run_bounds, run_progress
from gesturegen.skeleton import UPPER_BODY, positions_to_directions, template_pose

S = UPPER_BODY
SCHEMA = load_schema()
PHASE = [SCHEMA.group(f"phase_{side}") for side in ("left", "right")]
PHASE_ROWS = (PHASE[0].index, PHASE[1].index)
PHASE_IDS = {c.name: c.id for c in PHASE[0].classes}
HOLD_IDS = tuple(PHASE_IDS[n] for n in HOLD_PHASES)
GROUPS = tuple(
    (SCHEMA.group(f"{g}_{side}").index, SCHEMA.group(f"{g}_{side}").n_classes)
    for g in ARM_GROUPS
    for side in ("left", "right")
)
ARM = {side: [arm_chain(side)[0], *arm_chain(side)[1]] for side in ("left", "right")}


def _moving(b: int, t: int, seed: int = 0) -> torch.Tensor:
    """Template directions with every bone wobbling a little over time."""
    g = torch.Generator().manual_seed(seed)
    d = torch.as_tensor(positions_to_directions(template_pose(S)), dtype=torch.float32)
    wobble = 0.1 * torch.randn(b, t, S.n_joints, 3, generator=g).cumsum(1)
    return d[None, None] + wobble


def _labels(t: int, phase_right: list[int]) -> torch.Tensor:
    labels = torch.full((1, SCHEMA.n_groups, t), -1.0)
    labels[0, PHASE_ROWS[1]] = torch.tensor(phase_right, dtype=torch.float32)
    return labels


def test_runs_closed_form():
    ids = torch.tensor([[-1, -1, 2, 2, 2, 3, 3, 0]])
    start, end = equal_runs(ids)
    assert start.tolist() == [[0, 0, 2, 2, 2, 5, 5, 7]]
    assert end.tolist() == [[1, 1, 4, 4, 4, 6, 6, 7]]
    np.testing.assert_allclose(run_progress(ids)[0], [0, 0, 0, 0.5, 1, 0, 1, 0])
    mask = ids == 2
    s, e = run_bounds(mask)
    assert s[0, 2:5].tolist() == [2, 2, 2] and e[0, 2:5].tolist() == [4, 4, 4]


def test_arm_chain_is_the_upper_arm_then_the_forearm_and_the_whole_hand():
    elbow, below = arm_chain("right")
    assert elbow == S.index("right_elbow") and below[0] == S.index("right_wrist")
    hand = list(range(S.n_joints)[S.parts["right_hand"]])
    assert sorted(below[1:]) == sorted(hand)


@torch.no_grad()
def test_an_untrained_turn_changes_nothing_and_a_trained_one_turns_only_the_arms_rigidly():
    torch.manual_seed(0)
    head = ArmHead(5, 8, PHASE_ROWS, GROUPS)
    t = 8
    motion, features = _moving(2, t), torch.randn(2, t, 5)
    labels = _labels(t, [0, 1, 1, 2, 2, 2, 3, 0]).repeat(2, 1, 1)
    np.testing.assert_allclose(head(motion, features, labels), motion, atol=1e-6)
    head.turn[-1].weight.normal_(std=0.3)
    head.turn[-1].bias.normal_(std=0.3)
    out = head(motion, features, labels)
    arms = ARM["left"] + ARM["right"]
    rest = [j for j in range(S.n_joints) if j not in arms]
    assert torch.equal(out[..., rest, :], motion[..., rest, :])
    assert (out[..., arms, :] - motion[..., arms, :]).abs().max() > 1e-2
    # every bone keeps its length; the hand below the elbow turns as one body
    np.testing.assert_allclose(out.norm(dim=-1), motion.norm(dim=-1), rtol=1e-5)
    fore = ARM["right"][1:]
    gram = lambda x: torch.einsum("btic,btjc->btij", x[..., fore, :], x[..., fore, :])  # noqa: E731
    np.testing.assert_allclose(gram(out), gram(motion), atol=1e-4)
    # the request is an input: another practice turns the arm another way
    practice = SCHEMA.group("practice_right")
    other = labels.clone()
    other[:, practice.index] = 3
    assert (head(motion, features, other) - out).abs().max() > 1e-3
    # the phase run's progress is an input: the same features and labels at another point of
    # the run give another turn
    flat = features[:, :1].repeat(1, t, 1)
    steady = _labels(t, [2] * t).repeat(2, 1, 1)
    still = _moving(2, 1).repeat(1, t, 1, 1)
    turned = head(still, flat, steady)
    assert (turned[:, 0] - turned[:, -1]).abs().max() > 1e-3


@torch.no_grad()
def test_a_requested_hold_holds_the_arm_still_and_keeps_its_bones():
    t = 12
    hold, stroke = PHASE_IDS["post.hold"], PHASE_IDS["stroke"]
    phase = [stroke] * 3 + [hold] * 7 + [stroke] * 2
    labels = _labels(t, phase)
    motion = _moving(1, t)
    motion = motion / motion.norm(dim=-1, keepdim=True)  # unit bones, as lengths are fixed
    off = ArmHead(4, 8, PHASE_ROWS, (), HOLD_IDS, hold_still=1.0)
    out = off(motion, torch.zeros(1, t, 4), labels)
    right, left = ARM["right"], ARM["left"]
    assert torch.equal(out[..., left, :], motion[..., left, :])  # no hold asked of the left
    assert torch.equal(out[:, :3], motion[:, :3]) and torch.equal(out[:, 10:], motion[:, 10:])
    np.testing.assert_allclose(out.norm(dim=-1), motion.norm(dim=-1), rtol=1e-5)
    # inside the ramp the bones point one way all through: the hold's mean direction
    inner = torch.nn.functional.normalize(out[0, 4:9][:, right], dim=-1)
    np.testing.assert_allclose(inner - inner[:1], 0 * inner, atol=1e-6)
    mean = torch.nn.functional.normalize(motion[0, 3:10][:, right].mean(0), dim=-1)
    np.testing.assert_allclose(inner[0], mean, atol=1e-5)
    # half strength halves the motion inside the hold, the wrist moves less than before
    half = ArmHead(4, 8, PHASE_ROWS, (), HOLD_IDS, hold_still=0.5)
    part = half(motion, torch.zeros(1, t, 4), labels)
    pos = {
        k: directions_to_positions_torch(v, S.parents)
        for k, v in {"raw": motion, "half": part, "full": out}.items()
    }
    wrist, shoulder = S.index("right_wrist"), S.index("right_shoulder")
    arm = {k: p[0, 4:9, wrist] - p[0, 4:9, shoulder] for k, p in pos.items()}  # the torso moves
    speed = {k: a.diff(dim=0).norm(dim=-1).mean() for k, a in arm.items()}
    assert speed["full"] < 1e-6 < speed["half"] < 0.8 * speed["raw"]
    # without labels there is nothing to hold
    assert torch.equal(off(motion, torch.zeros(1, t, 4), None), motion)


def test_the_keys_build_their_parts_and_misuse_is_refused():
    from gesturegen.data.features.audio import feature_dim
    from gesturegen.dims import ModelDims
    from gesturegen.models import builders

    def head(*sets):
        cfg = load_config("tiny", sets)
        dims = ModelDims.from_config(
            cfg, audio_feature_dim=feature_dim(cfg.data), vocab_size=10, n_speakers=2
        )
        return builders.build_fresh_generator(cfg, dims).arm_head

    assert head() is None
    turn = head("generator.arm_head=true")
    assert turn.turn is not None and turn.hold_still == 0.0
    assert (SCHEMA.group("practice_left").index, SCHEMA.group("practice_left").n_classes) in (
        turn.groups
    )
    held = head("generator.hold_still=0.7")
    assert held.turn is None and held.hold_still == 0.7 and set(held.hold_ids) == set(HOLD_IDS)
    with pytest.raises(ConfigError, match="hold_still must be"):
        load_config("tiny", ("generator.hold_still=1.5",))
    with pytest.raises(ConfigError, match="use_labels"):
        load_config("tiny", ("generator.arm_head=true", "generator.use_labels=false"))
    with pytest.raises(ValueError, match="needs a turn"):
        ArmHead(4, 8, PHASE_ROWS)
