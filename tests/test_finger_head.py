"""The finger head: distal finger bones in the hand's own frame, rotated by the palm."""

from __future__ import annotations

import numpy as np
import torch

from gesturegen.labels import load_schema
from gesturegen.models.finger_head import DISTAL, FingerHead, _palm_frame
from gesturegen.modules.kinematics import directions_to_positions_torch, hand_frame_keypoints
from gesturegen.skeleton import UPPER_BODY, positions_to_directions, template_pose

S = UPPER_BODY
SCHEMA = load_schema()
SHAPES = [SCHEMA.group(f"hand_shape_{side}") for side in ("left", "right")]
ROWS = tuple(g.index for g in SHAPES)
CLASSES = tuple(g.n_classes for g in SHAPES)


def _template(b: int = 2, t: int = 3) -> torch.Tensor:
    d = torch.as_tensor(positions_to_directions(template_pose(S)), dtype=torch.float32)
    return d[None, None].repeat(b, t, 1, 1)


def _rotate_hand(dirs: torch.Tensor, side: str, angle: float) -> torch.Tensor:
    """Every bone of one hand (and its wrist link) turned about the y axis."""
    c, s = np.cos(angle), np.sin(angle)
    rot = torch.tensor([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=dirs.dtype)
    out = dirs.clone()
    idx = list(range(S.n_joints)[S.parts[f"{side}_hand"]])
    out[..., idx, :] = dirs[..., idx, :] @ rot.T
    return out


def _shape(dirs: torch.Tensor, side: str) -> torch.Tensor:
    pos = directions_to_positions_torch(dirs, S.parents)
    return hand_frame_keypoints(pos, S, side)


@torch.no_grad()
def test_an_untrained_head_keeps_the_template_hand_and_only_touches_distal_bones():
    head = FingerHead(6, 8, ROWS, CLASSES)
    motion = _template() + 0.01 * torch.randn(2, 3, S.n_joints, 3)
    out = head(motion, torch.randn(2, 3, 6))
    distal = [S.index(f"{side}_{n}") for side in ("left", "right") for n in DISTAL]
    rest = [j for j in range(S.n_joints) if j not in distal]
    assert torch.equal(out[..., rest, :], motion[..., rest, :])
    assert len(distal) == 30
    template = _template()
    np.testing.assert_allclose(head(template, torch.zeros(2, 3, 6)), template, atol=1e-6)


@torch.no_grad()
def test_the_predicted_shape_follows_the_palm_wherever_it_points():
    torch.manual_seed(0)
    head = FingerHead(4, 8, ROWS, CLASSES)
    head.net[-1].weight.normal_(std=0.3)  # some non-template shape
    features = torch.randn(1, 2, 4).repeat(2, 1, 1)
    motion = _template(1, 2)
    turned = _rotate_hand(motion, "right", 0.9)
    a, b = head(torch.cat([motion, turned]), features).split(1)
    assert (_shape(a, "right") - _shape(motion, "right")).abs().max() > 1e-3  # a new shape
    # the same features give the same shape in the hand's own frame, whatever the palm does
    np.testing.assert_allclose(_shape(a, "right"), _shape(b, "right"), atol=1e-5)
    assert (a[..., 32:, :] - b[..., 32:, :]).abs().max() > 1e-3  # in the body frame it turned


@torch.no_grad()
def test_fit_takes_the_normaliser_into_the_buffers():
    head = FingerHead(3, 4, ROWS, CLASSES)
    mean, std = np.full((S.n_joints, 3), 0.1), np.full((S.n_joints, 3), 2.0)
    head.fit(mean, std)
    state = head.state_dict()
    assert torch.allclose(state["direction_std"], torch.full((S.n_joints, 3), 2.0))
    assert "template_local" not in state  # derived from the skeleton, not saved
    template = _template()
    norm = (template - 0.1) / 2.0
    np.testing.assert_allclose(head(norm, torch.zeros(2, 3, 3)), norm, atol=1e-6)


@torch.no_grad()
def test_the_shape_library_is_fitted_per_class_and_a_request_selects_it():
    """Fit on windows whose right-hand fingers follow two known local patterns by class; an
    untrained head then gives each requested class its pattern (the template where the
    shape is unspecified) and blends at a change."""
    torch.manual_seed(1)
    head = FingerHead(2, 4, ROWS, CLASSES)
    raw = _template(1, 1)[0, 0]  # (J, 3), mean 0 / std 1: model space = raw vectors
    row = ROWS[1]
    patterns = {1: torch.randn(15, 3), 2: torch.randn(15, 3)}
    frame = _palm_frame(raw, head.ids["right"])
    idx = head.distal["right"]

    def with_pattern(k: int) -> torch.Tensor:
        d = raw.clone()
        local = torch.nn.functional.normalize(patterns[k], dim=-1)
        d[idx] = (local @ frame.T) * head.lengths[1][:, None]
        return d

    t = 20
    motion = torch.stack([with_pattern(1 + (f >= t // 2)) for f in range(t)])[None]  # (1, T, J, 3)
    labels = torch.full((1, SCHEMA.n_groups, t), -1.0)
    labels[0, row, : t // 2], labels[0, row, t // 2 :] = 1, 2
    head.fit(np.zeros((S.n_joints, 3)), np.ones((S.n_joints, 3)), motion, labels)
    for k in (1, 2):
        expect = torch.nn.functional.normalize(patterns[k], dim=-1)
        np.testing.assert_allclose(head.library[1, k], expect, atol=1e-5)
    template = _template(1, t)
    out = head(template, torch.zeros(1, t, 2), labels)
    local = head._local(out, "right")  # (1, T, 15, 3)
    np.testing.assert_allclose(local[0, 1], head.library[1, 1], atol=1e-5)  # inside class 1
    np.testing.assert_allclose(local[0, -2], head.library[1, 2], atol=1e-5)  # inside class 2
    mid = local[0, t // 2]  # at the change: between the two
    assert not torch.allclose(mid, head.library[1, 1], atol=1e-3)
    assert not torch.allclose(mid, head.library[1, 2], atol=1e-3)
    unspecified = head(template, torch.zeros(1, t, 2), torch.full_like(labels, -1.0))
    np.testing.assert_allclose(unspecified, template, atol=1e-6)  # the template hand
    # a trained correction shapes unspecified hands only: a requested shape holds
    head.net[-1].bias.normal_(std=0.5)
    held = head._local(head(template, torch.zeros(1, t, 2), labels), "right")
    np.testing.assert_allclose(held[0, 1], head.library[1, 1], atol=1e-5)
    free = head(template, torch.zeros(1, t, 2), torch.full_like(labels, -1.0))
    assert (free - template).abs().max() > 1e-3


def test_the_config_key_builds_the_head_and_it_changes_only_the_distal_bones():
    """``generator.finger_head``: off, the codec gives every joint; on, the same weights
    elsewhere give the same palm and arms and other distal fingers."""
    from gesturegen.config import load_config
    from gesturegen.data.features.audio import feature_dim
    from gesturegen.dims import ModelDims
    from gesturegen.models import builders
    from gesturegen.models.generator import GeneratorInputs

    made = {}
    for on in (False, True):
        cfg = load_config("tiny", (f"generator.finger_head={str(on).lower()}",))
        dims = ModelDims.from_config(
            cfg, audio_feature_dim=feature_dim(cfg.data), vocab_size=10, n_speakers=2
        )
        torch.manual_seed(0)
        made[on] = (builders.build_fresh_generator(cfg, dims).eval(), cfg, dims)
    assert made[False][0].finger_head is None and made[True][0].finger_head is not None
    gen_on, cfg, dims = made[True]
    head = gen_on.finger_head
    with torch.no_grad():
        head.net[-1].weight.normal_(std=0.5)
    missing, unexpected = gen_on.load_state_dict(made[False][0].state_dict(), strict=False)
    assert not unexpected and all(k.startswith("finger_head.") for k in missing)
    g = torch.Generator().manual_seed(2)
    t, r = 34, cfg.data.audio_frames_per_motion_frame
    inputs = GeneratorInputs(
        seed=torch.randn(1, 4, dims.n_joints, 3, generator=g),
        audio_features=torch.randn(1, t * r, dims.audio_feature_dim, generator=g),
        words=torch.zeros(1, t, dtype=torch.long),
        labels=torch.full((1, len(dims.label_groups), t), -1.0),
        speaker=torch.zeros(1, dtype=torch.long),
        audio=0.1 * torch.randn(1, 34 * 16000 // 15, generator=g),
    )
    off, on = made[False][0].infer(inputs), gen_on.infer(inputs)
    distal = [S.index(f"{side}_{n}") for side in ("left", "right") for n in DISTAL]
    rest = [j for j in range(S.n_joints) if j not in distal]
    np.testing.assert_allclose(on[..., rest, :], off[..., rest, :], atol=1e-5)
    assert (on[..., distal, :] - off[..., distal, :]).abs().max() > 1e-2
