"""LabelRecognizer (control accuracy): shapes, velocity input, loss masking, learning."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from conftest import ONE_STEP_EMBEDDER
from gesturegen.config import ConfigError, RecognizerConfig, load_config
from gesturegen.labels import load_schema
from gesturegen.losses.recognizer import recognizer_loss
from gesturegen.models.apn import categorical_class_counts
from gesturegen.models.label_recognizer import GestureFeatures, LabelRecognizer, frame_velocity
from gesturegen.skeleton import RIGHT_WRIST, UPPER_BODY

SCHEMA = load_schema()
COUNTS = categorical_class_counts(SCHEMA)
CAT_INDEX = [g.index for g in SCHEMA.categorical_groups]
G = SCHEMA.n_groups
J = UPPER_BODY.n_joints
T = 34
FPS = 15.0
TINY = RecognizerConfig(channels=32, res_channels=32, n_blocks=2, dropout=0.0)


def make(seed: int = 0, cfg: RecognizerConfig = TINY) -> LabelRecognizer:
    torch.manual_seed(seed)
    return LabelRecognizer(cfg, J, COUNTS)


def wrist_motion(batch: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Random poses whose right forearm swings up and down; label 1 = "points up", 0 = not.

    Returns:
        motion ``(batch, T, J, 3)`` and labels ``(batch, G, T)``: the first categorical group
        holds the up/down label, every other group is unannotated (-1).
    """
    motion = 0.5 * torch.randn(batch, 1, J, 3, generator=gen).expand(batch, T, J, 3).clone()
    motion = motion + 0.1 * torch.randn(batch, T, J, 3, generator=gen)  # jitter everywhere
    t = torch.arange(T, dtype=torch.float32)[None, :] / FPS
    freq = 0.3 + 0.9 * torch.rand(batch, 1, generator=gen)
    phase = 2 * math.pi * torch.rand(batch, 1, generator=gen)
    motion[:, :, RIGHT_WRIST, 1] = torch.sin(2 * math.pi * freq * t + phase)
    labels = torch.full((batch, G, T), -1.0)
    labels[:, CAT_INDEX[0]] = (motion[:, :, RIGHT_WRIST, 1] > 0).float()
    return motion, labels


def test_shapes_and_predict() -> None:
    model = make().eval()
    motion = torch.randn(3, T, J, 3)
    logits = model(motion)
    assert [lg.shape for lg in logits] == [(3, T, c) for c in COUNTS]
    pred = model.predict(motion)
    assert pred.shape == (3, len(COUNTS), T) and pred.dtype == torch.int64
    for g, c in enumerate(COUNTS):
        assert 0 <= pred[:, g].min() and pred[:, g].max() < c
        assert torch.equal(pred[:, g], logits[g].argmax(-1))
    assert model(torch.randn(2, 7, J, 3))[0].shape == (2, 7, COUNTS[0])  # any length
    with pytest.raises(ValueError, match="motion must be"):
        model(torch.randn(2, T, J - 1, 3))


def test_frame_velocity_closed_form() -> None:
    x = torch.arange(5, dtype=torch.float32)[None, :, None, None].pow(2).expand(2, 5, 3, 3)
    v = frame_velocity(x)
    assert v.shape == x.shape
    assert v[0, :, 0, 0].tolist() == [1.0, 1.0, 3.0, 5.0, 7.0]
    assert torch.equal(frame_velocity(x[:, :1]), torch.zeros_like(x[:, :1]))


def test_per_sample_and_no_batchnorm() -> None:
    model = make(cfg=RecognizerConfig()).eval()
    assert not any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in model.modules())
    motion = torch.randn(4, T, J, 3)
    with torch.no_grad():
        batch = model(motion)
        alone = model(motion[2:3])
    for a, b in zip(alone, batch):
        torch.testing.assert_close(a[0], b[2], atol=1e-6, rtol=0)


def test_loss_ignores_unannotated_frames_and_matches_closed_form() -> None:
    gen = torch.Generator().manual_seed(0)
    logits = [torch.randn(2, T, c, generator=gen, requires_grad=True) for c in COUNTS]
    labels = torch.full((2, G, T), -1.0)
    labels[0, CAT_INDEX[0], :10] = 1.0
    labels[1, CAT_INDEX[0], 5:8] = 0.0
    labels[:, CAT_INDEX[2], 20:] = 2.0  # group 1 stays fully unannotated
    loss = recognizer_loss(logits, labels, CAT_INDEX)

    def group_ce(g: int) -> torch.Tensor:
        tgt = labels[:, CAT_INDEX[g]]
        mask = tgt >= 0
        return F.cross_entropy(logits[g][mask], tgt[mask].long())

    expected = 0.5 * (group_ce(0) + group_ce(2))  # mean over the annotated groups only
    torch.testing.assert_close(loss, expected)

    loss.backward()
    grad0 = logits[0].grad
    unannotated = labels[:, CAT_INDEX[0]] < 0
    assert grad0[unannotated].abs().max() == 0 and grad0[~unannotated].abs().sum() > 0
    assert logits[1].grad.abs().max() == 0

    changed = [lg.detach().clone() for lg in logits]
    changed[0][unannotated] += 100.0 * torch.randn(int(unannotated.sum()), COUNTS[0])
    torch.testing.assert_close(recognizer_loss(changed, labels, CAT_INDEX), loss.detach())


def test_loss_is_zero_with_grad_when_nothing_is_annotated() -> None:
    logits = [torch.randn(2, T, c, requires_grad=True) for c in COUNTS]
    loss = recognizer_loss(logits, torch.full((2, G, T), -1.0), CAT_INDEX)
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert all(torch.isfinite(lg.grad).all() and lg.grad.abs().max() == 0 for lg in logits)
    with pytest.raises(ValueError, match="categorical_index"):
        recognizer_loss(logits, torch.full((2, G, T), -1.0), CAT_INDEX[:-1])


def test_learns_wrist_up_mapping() -> None:
    model = make(1)
    gen = torch.Generator().manual_seed(0)
    test_motion, test_labels = wrist_motion(64, gen)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    model.train()
    for _ in range(120):
        motion, labels = wrist_motion(16, gen)
        loss = recognizer_loss(model(motion), labels, CAT_INDEX)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    pred = model.predict(test_motion)[:, 0]
    target = test_labels[:, CAT_INDEX[0]].long()
    accuracy = (pred == target).float().mean().item()
    majority = max(target.float().mean().item(), 1 - target.float().mean().item())
    assert accuracy > 0.9, (accuracy, majority)
    assert accuracy > majority + 0.2


def test_config_section_and_validation() -> None:
    cfg = load_config(overrides=["recognizer.n_blocks=2", "recognizer.channels=16"])
    assert cfg.recognizer.n_blocks == 2 and cfg.recognizer.channels == 16
    with pytest.raises(ConfigError, match="kernel_size"):
        RecognizerConfig(kernel_size=2)


def _recognizer_weights(corpus, data, tmp, overrides):
    from gesturegen.checkpoint import RunDir
    from gesturegen.training.run import train

    base = [
        *ONE_STEP_EMBEDDER,
        "recognizer.channels=8",
        "recognizer.res_channels=8",
        "recognizer.n_blocks=1",
        "train.recognizer.epochs=1",
        "train.recognizer.steps_per_epoch=2",
        "train.recognizer.batch_size=8",
    ]
    cfg = load_config(None, base + overrides)
    train(tmp, data, cfg, "embedder")
    run = RunDir(tmp)
    from safetensors.torch import load_file

    return load_file(run.weights_path("recognizer")), run.meta()["stages"]["embedder"]


@pytest.mark.xdist_group("tiny_run")
def test_recognizer_stage_reads_its_own_schedule_and_the_mirror_switch(tiny_run, tmp_path):
    corpus, data, _ = tiny_run
    ref, meta = _recognizer_weights(corpus, data, tmp_path / "a", [])
    assert meta["recognizer"]["step"] == 2  # train.recognizer, not train.embedder
    same, _ = _recognizer_weights(corpus, data, tmp_path / "b", [])
    longer, meta3 = _recognizer_weights(corpus, data, tmp_path / "c", ["train.recognizer.epochs=2"])
    plain, _ = _recognizer_weights(corpus, data, tmp_path / "d", ["recognizer.mirror=false"])
    assert meta3["recognizer"]["step"] == 4
    key = next(iter(ref))
    assert all(torch.equal(ref[k], same[k]) for k in ref)  # deterministic
    assert not torch.equal(ref[key], longer[key])
    assert any(not torch.equal(ref[k], plain[k]) for k in ref)  # the mirrored half counts


# -- gesture features ------------------------------------------------------------------------


def _template_directions() -> torch.Tensor:
    from gesturegen.skeleton import positions_to_directions, template_pose

    return torch.from_numpy(positions_to_directions(template_pose()[None])[0]).float()


def _yaw(angle: float) -> torch.Tensor:
    c, s = math.cos(angle), math.sin(angle)
    return torch.tensor([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _hand_motion(shape: str, angles: list[float]) -> torch.Tensor:
    """Raw directions ``(1, len(angles), J, 3)``: the template body whose right hand takes the
    synthetic finger configuration ``shape``, the hand pointing along ``angles`` (yaw)."""
    from gesturegen.corpora.synthetic.hands import (
        finger_directions,
        hand_joint_indices,
        hand_shape_params,
    )

    base = _template_directions()
    frames = []
    for a in angles:
        r = _yaw(a).numpy().astype(np.float64)
        hand_dir, palm = r @ np.array([0.0, 0.25, 1.0]), r @ np.array([0.3, -1.0, 0.0])
        hand_dir /= np.linalg.norm(hand_dir)
        palm = palm - (palm @ hand_dir) * hand_dir
        palm /= np.linalg.norm(palm)
        d = finger_directions(hand_shape_params(shape)[None], hand_dir[None], palm[None], "right")
        x = base.clone()
        x[hand_joint_indices("right")] = torch.from_numpy(d[0]).float()
        frames.append(x)
    return torch.stack(frames)[None]


def test_gesture_features_see_the_hand_shape_wherever_the_hand_points() -> None:
    feats = GestureFeatures()  # identity normaliser: the input is taken as raw directions
    hand = slice(feats.per_hand, feats.per_hand + 3 * 21)  # right hand, keypoints in its frame
    g = feats(_hand_motion("G", [0.0, 0.7, -0.5]))[0, :, hand]
    b = feats(_hand_motion("B", [0.0, 0.7, -0.5]))[0, :, hand]
    torch.testing.assert_close(g[1], g[0], atol=1e-5, rtol=0)  # turning the hand changes nothing
    torch.testing.assert_close(g[2], g[0], atol=1e-5, rtol=0)
    assert (g - b).abs().max() > 0.3  # curled vs flat fingers: far apart (hand units)
    raw = _hand_motion("G", [0.0, 0.7])  # ... while the directions themselves differ
    assert (raw[0, 1] - raw[0, 0]).abs().max() > 0.1


def test_gesture_features_wrist_offset_speed_and_range_closed_form() -> None:
    from gesturegen.skeleton import NECK, UPPER_BODY, template_pose

    feats = GestureFeatures()
    x = _template_directions()[None, None].repeat(1, 5, 1, 1)  # (1, 5, J, 3), standing still
    f = feats.raw_features(x)[0]
    pose = template_pose() - template_pose()[NECK]
    centre = 0.5 * (pose[UPPER_BODY.index("neck")] + pose[UPPER_BODY.index("spine")])
    off = slice(3 * 21, 3 * 21 + 3)
    expect = (pose[UPPER_BODY.index("left_wrist")] - centre) / feats.arm_unit
    torch.testing.assert_close(f[:, off], torch.from_numpy(expect).float().expand(5, 3))
    tail = f[:, 3 * 21 + 4 : feats.per_hand]  # speeds and ranges of a still pose are zero
    assert tail.abs().max() < 1e-6 and f[:, feats.dim // 2 :].abs().max() < 1e-6


def test_gesture_features_fit_standardises_and_travels_with_the_weights() -> None:
    gen = torch.Generator().manual_seed(0)
    motion = 0.1 * torch.randn(6, T, J, 3, generator=gen) + _template_directions()
    mean, std = np.full((J, 3), 0.01, np.float32), np.full((J, 3), 2.0, np.float32)
    model = make(cfg=RecognizerConfig(channels=8, res_channels=8, n_blocks=1))
    model.features.fit(mean, std, (motion - torch.from_numpy(mean)) / torch.from_numpy(std))
    out = model.features((motion - torch.from_numpy(mean)) / torch.from_numpy(std))
    assert out.mean(dim=(0, 1)).abs().max() < 1e-3  # centred on the fitting windows
    assert torch.equal(model.features.direction_std, torch.from_numpy(std))
    state = model.state_dict()
    for key in ("direction_mean", "direction_std", "feature_mean", "feature_std"):
        assert f"features.{key}" in state
    fresh = make(5, cfg=RecognizerConfig(channels=8, res_channels=8, n_blocks=1))
    fresh.load_state_dict(state)
    torch.testing.assert_close(fresh.features(motion), model.features(motion))


def test_features_switch_changes_the_input() -> None:
    with_f = make(cfg=RecognizerConfig(channels=8, res_channels=8, n_blocks=1))
    plain = make(cfg=RecognizerConfig(channels=8, res_channels=8, n_blocks=1, features=False))
    assert plain.features is None and with_f.features is not None
    assert plain.input_proj.in_channels == 6 * J
    assert with_f.input_proj.in_channels == 6 * J + with_f.features.dim
    with pytest.raises(ValueError, match="skeleton"):
        LabelRecognizer(RecognizerConfig(), J - 1, COUNTS)
    assert LabelRecognizer(RecognizerConfig(features=False), J - 1, COUNTS).features is None
