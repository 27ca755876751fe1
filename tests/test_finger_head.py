"""The finger head: distal finger bones in the hand's own frame, rotated by the palm."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gesturegen.labels import load_schema
from gesturegen.models.finger_head import DISTAL, PALM, FingerHead, _palm_frame, head_bones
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
    idx = head.joints["right"]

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


@pytest.mark.parametrize("palm", [False, True])
def test_the_config_key_builds_the_head_and_it_changes_only_its_bones(palm):
    """``generator.finger_head``: off, the codec gives every joint; on, the same weights
    elsewhere give the same arms (and, without ``generator.finger_head_palm``, the same palm)
    and other finger bones."""
    from gesturegen.config import load_config
    from gesturegen.data.features.audio import feature_dim
    from gesturegen.dims import ModelDims
    from gesturegen.models import builders
    from gesturegen.models.generator import GeneratorInputs

    made = {}
    for on in (False, True):
        cfg = load_config(
            "tiny",
            (
                f"generator.finger_head={str(on).lower()}",
                f"generator.finger_head_palm={str(palm and on).lower()}",
            ),
        )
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
    assert head.palm is palm
    bones = [S.index(f"{side}_{n}") for side in ("left", "right") for n in head_bones(palm)]
    rest = [j for j in range(S.n_joints) if j not in bones]
    np.testing.assert_allclose(on[..., rest, :], off[..., rest, :], atol=1e-5)
    assert (on[..., bones, :] - off[..., bones, :]).abs().max() > 1e-2
    if palm:  # the palm bones themselves change too
        palm_bones = [S.index(f"{side}_{n}") for side in ("left", "right") for n in PALM]
        assert (on[..., palm_bones, :] - off[..., palm_bones, :]).abs().max() > 1e-2


@torch.no_grad()
def test_with_the_palm_key_a_requested_shape_also_sets_the_palm_in_the_codec_palm_frame():
    """``palm=True``: the thumb's and ring finger's first bones (which do not define the palm
    frame) follow the library entry of the requested class, in the frame of the palm the
    input has, wherever it points; ``palm=False`` leaves them as the codec gave them."""
    raw = _template(1, 1)[0, 0]  # (J, 3), mean 0 / std 1: model space = raw vectors
    spread = raw.clone()
    for name, turn in (("thumb_1", 0.8), ("ring_1", -0.4)):
        j = S.index(f"right_{name}")
        c, s = np.cos(turn), np.sin(turn)
        rot = torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=raw.dtype)
        spread[j] = rot @ raw[j]
    t, row = 12, ROWS[1]
    labels = torch.full((1, SCHEMA.n_groups, t), -1.0)
    labels[0, row] = 1
    motion = spread[None, None].repeat(1, t, 1, 1)
    heads = {}
    for palm in (False, True):
        head = FingerHead(2, 4, ROWS, CLASSES, palm=palm)
        head.fit(np.zeros((S.n_joints, 3)), np.ones((S.n_joints, 3)), motion, labels)
        heads[palm] = head
    assert heads[True].bones == DISTAL + PALM and heads[False].bones == head_bones(False)
    template = _template(1, t)
    turned = _rotate_hand(template, "right", 0.9)
    thumb, ring = S.index("right_thumb_1"), S.index("right_ring_1")
    for codec_hand in (template, turned):
        on = heads[True](codec_hand, torch.zeros(1, t, 2), labels)
        off = heads[False](codec_hand, torch.zeros(1, t, 2), labels)
        np.testing.assert_allclose(off[..., [thumb, ring], :], codec_hand[..., [thumb, ring], :])
        # the requested class's palm, expressed in the input's palm frame
        frame_in = _palm_frame(codec_hand[0, 3], heads[True].ids["right"])
        frame_fit = _palm_frame(spread, heads[True].ids["right"])
        expect = (spread[[thumb, ring]] @ frame_fit) @ frame_in.T
        np.testing.assert_allclose(on[0, 3, [thumb, ring]], expect, atol=1e-5)
        assert (on[0, 3, thumb] - codec_hand[0, 3, thumb]).abs().max() > 1e-3  # bones ~0.01
        # the bones that span the frame keep it: the output's palm frame is the input's
        frame_out = _palm_frame(on[0, 3], heads[True].ids["right"])
        np.testing.assert_allclose(frame_out, frame_in, atol=1e-5)
    # where no shape is requested: with free_palm the codec's palm, else the template's
    unspecified = torch.full_like(labels, -1.0)
    kept = FingerHead(2, 4, ROWS, CLASSES, palm=True, free_palm=True)
    free = kept(motion, torch.zeros(1, t, 2), unspecified)
    np.testing.assert_allclose(
        free[..., [thumb, ring], :], motion[..., [thumb, ring], :], atol=1e-6
    )
    plain = heads[True](motion, torch.zeros(1, t, 2), unspecified)
    np.testing.assert_allclose(
        plain[..., [thumb, ring], :], template[..., [thumb, ring], :], atol=1e-6
    )
    with pytest.raises(ValueError, match="free_palm"):
        FingerHead(2, 4, ROWS, CLASSES, palm=False, free_palm=True)


@torch.no_grad()
def test_the_hand_turn_starts_at_none_turns_the_hand_rigidly_and_follows_the_request():
    """``turn_groups``: an untrained turn changes nothing; a trained one turns the whole hand
    about its wrist (its shape in its own frame is kept) by an amount that depends on the
    requested practice; a turn without the palm is refused."""
    practice = SCHEMA.group("practice_right")
    turn_groups = ((practice.index, practice.n_classes),)
    torch.manual_seed(3)
    plain = FingerHead(2, 8, ROWS, CLASSES, palm=True)
    turned = FingerHead(2, 8, ROWS, CLASSES, palm=True, turn_groups=turn_groups)
    turned.net.load_state_dict(plain.net.state_dict())
    t = 6
    labels = torch.full((1, SCHEMA.n_groups, t), -1.0)
    labels[0, practice.index, :3], labels[0, practice.index, 3:] = 1, 2
    motion, features = _template(1, t), torch.zeros(1, t, 2)
    np.testing.assert_allclose(turned(motion, features, labels), plain(motion, features, labels))
    turned.turn[-1].weight.normal_(std=0.5)
    turned.turn[-1].bias.normal_(std=0.3)
    out = turned(motion, features, labels)
    ref = plain(motion, features, labels)
    assert (out - ref).abs().max() > 1e-3  # the hand points elsewhere
    np.testing.assert_allclose(_shape(out, "right"), _shape(ref, "right"), atol=1e-5)
    arm = [S.index(n) for n in ("right_elbow", "right_wrist", "left_wrist")]
    np.testing.assert_allclose(out[..., arm, :], motion[..., arm, :])
    # two practice classes, two turns (the features are the same on every frame)
    assert (out[0, 1] - out[0, 4]).abs().max() > 1e-4
    np.testing.assert_allclose(out[0, 0], out[0, 1], atol=1e-6)
    with pytest.raises(ValueError, match="palm"):
        FingerHead(2, 8, ROWS, CLASSES, palm=False, turn_groups=turn_groups)


def test_the_turn_and_palm_keys_need_their_head():
    from gesturegen.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="finger_head_palm needs"):
        load_config("tiny", ("generator.finger_head_palm=true",))
    with pytest.raises(ConfigError, match="hand_turn needs"):
        load_config("tiny", ("generator.finger_head=true", "generator.hand_turn=true"))
    with pytest.raises(ConfigError, match="finger_ramp needs"):
        load_config("tiny", ("generator.finger_ramp=true",))
    with pytest.raises(ConfigError, match="free_palm_from_codec needs"):
        load_config("tiny", ("generator.finger_head=true", "generator.free_palm_from_codec=true"))


@pytest.mark.parametrize(
    "key", ["finger_head_palm", "hand_turn", "finger_ramp", "free_palm_from_codec"]
)
def test_each_head_key_builds_its_part(key):
    """``generator.finger_head_palm`` / ``hand_turn`` / ``finger_ramp`` /
    ``free_palm_from_codec`` reach the head the builder makes (what each part does is tested
    above)."""
    from gesturegen.config import load_config
    from gesturegen.data.features.audio import feature_dim
    from gesturegen.dims import ModelDims
    from gesturegen.models import builders

    heads = {}
    for on in (False, True):
        sets = ["generator.finger_head=true"]
        if key in ("hand_turn", "free_palm_from_codec"):
            sets.append("generator.finger_head_palm=true")
        sets.append(f"generator.{key}={str(on).lower()}")
        cfg = load_config("tiny", tuple(sets))
        dims = ModelDims.from_config(
            cfg, audio_feature_dim=feature_dim(cfg.data), vocab_size=10, n_speakers=2
        )
        heads[on] = builders.build_fresh_generator(cfg, dims).finger_head
    part = {
        "finger_head_palm": "palm",
        "hand_turn": "turn",
        "finger_ramp": "phases",
        "free_palm_from_codec": "free_palm",
    }[key]
    assert not getattr(heads[False], part) and getattr(heads[True], part)
    if key == "hand_turn":
        practice = SCHEMA.group("practice_right")
        assert (practice.index, practice.n_classes) in heads[True].turn_groups
    if key == "finger_ramp":
        phase = SCHEMA.group("phase_right")
        prep = 1 + [c.name for c in phase.classes].index("prep")
        assert heads[True].phases.rows[1] == phase.index and prep in heads[True].phases.approach


def test_the_ramp_forms_a_shape_over_the_preparation_and_dissolves_it_over_the_retraction():
    """``_ramped``: the requested shape's weight rises linearly over the prep frames before
    its run and falls over the retraction after it; elsewhere the request is one-hot."""
    import torch.nn.functional as F

    from gesturegen.models.finger_head import PhaseRows, _ramped

    # phase ids: 0 none, 1 prep, 2 stroke, 3 retr, 4 post-stroke hold
    ids = torch.tensor([[0, 0, 0, 0, 5, 5, 5, 0, 0, 0, 0]])
    phase = torch.tensor([[0, 1, 1, 1, 2, 2, 4, 3, 3, 0, 0]])
    hot = F.one_hot(ids + 1, 8).float()
    out = _ramped(hot, ids, phase, PhaseRows((0, 0), (1,), (3,)))
    shape = out[0, :, 6]
    np.testing.assert_allclose(shape, [0, 0.25, 0.5, 0.75, 1, 1, 1, 2 / 3, 1 / 3, 0, 0], atol=1e-6)
    np.testing.assert_allclose(out.sum(-1), torch.ones(1, 11))
    np.testing.assert_allclose(out[0, :, 1], 1 - shape, atol=1e-6)  # the rest: "no shape"
    # no ramp where the hand is not preparing or retracting, or toward an unspecified shape
    still = _ramped(hot, ids, torch.zeros_like(phase), PhaseRows((0, 0), (1,), (3,)))
    np.testing.assert_allclose(still, hot)
    blank = torch.full_like(ids, -1)
    np.testing.assert_allclose(
        _ramped(F.one_hot(blank + 1, 8).float(), blank, phase, PhaseRows((0, 0), (1,), (3,))),
        F.one_hot(blank + 1, 8).float(),
    )


@torch.no_grad()
def test_with_the_ramp_the_fingers_form_the_shape_during_the_preparation():
    """A head with ``phases``: the fingers are between rest and the requested shape during
    the labelled preparation; without it they are still at rest there."""
    from gesturegen.models.finger_head import PhaseRows

    phase_rows = tuple(SCHEMA.group(f"phase_{side}").index for side in ("left", "right"))
    plain = FingerHead(2, 4, ROWS, CLASSES)
    ramped = FingerHead(2, 4, ROWS, CLASSES, phases=PhaseRows(phase_rows, (1,), (3,)))
    with torch.no_grad():
        pattern = torch.nn.functional.normalize(torch.randn(15, 3), dim=-1)
        for head in (plain, ramped):
            head.library[1, 1] = pattern
    t = 16
    labels = torch.full((1, SCHEMA.n_groups, t), -1.0)
    labels[0, ROWS[1]] = 0
    labels[0, ROWS[1], 8:] = 1
    labels[0, phase_rows[1]] = 0
    labels[0, phase_rows[1], 2:8] = 1  # prep
    labels[0, phase_rows[1], 8:] = 2  # stroke
    motion, features = _template(1, t), torch.zeros(1, t, 2)
    a = plain._local(plain(motion, features, labels), "right")[0]
    b = ramped._local(ramped(motion, features, labels), "right")[0]
    rest, goal = plain.library[1, 0], pattern
    # in the middle of the preparation: the plain head is at rest, the ramped one on its way
    np.testing.assert_allclose(a[4], rest, atol=1e-5)
    d_rest, d_goal = (b[4] - rest).norm(), (b[4] - goal).norm()
    assert d_rest > 1e-2 and d_goal > 1e-2
    np.testing.assert_allclose(b[-2], goal, atol=1e-5)  # inside the stroke: the shape itself
