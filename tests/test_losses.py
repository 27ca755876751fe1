"""Loss functions: closed forms, invariances and the torch forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gesturegen import skeleton as sk
from gesturegen.losses import (
    acceleration_loss,
    codec_loss,
    critic_loss,
    gaussian_kl,
    generator_adversarial_loss,
    hand_shape_loss,
    huber,
    joint_huber,
    position_losses,
    spectral_loss,
    supervised_contrastive_loss,
    velocity_loss,
    wgan_div_penalty,
)
from gesturegen.modules.kinematics import directions_to_positions_torch

SKEL = sk.UPPER_BODY
J = SKEL.n_joints


def test_huber_closed_forms():
    x = torch.randn(4, 5)
    assert huber(x, x).item() == 0.0
    zero = torch.zeros(1)
    # quadratic zone: 0.5 * d^2 / delta; linear zone: |d| - delta / 2
    assert huber(torch.tensor([0.05]), zero).item() == pytest.approx(0.5 * 0.05**2 / 0.1)
    assert huber(torch.tensor([1.0]), zero).item() == pytest.approx(1.0 - 0.05)
    assert huber(torch.tensor([1.0]), zero, delta=2.0).item() == pytest.approx(0.25)


def test_joint_huber_weights_hands():
    t = torch.zeros(2, 3, J, 3)
    body, hand = t.clone(), t.clone()
    body[..., SKEL.parts["body"], :] = 0.05
    hand[..., SKEL.parts["left_hand"], :] = 0.05
    one = huber(torch.tensor([0.05]), torch.zeros(1)).item()
    assert joint_huber(body, t, SKEL.parts).item() == pytest.approx(one)
    assert joint_huber(hand, t, SKEL.parts, hand_weight=4.0).item() == pytest.approx(4 * one)
    assert codec_loss(hand, t, torch.tensor(2.0), 0.25, SKEL.parts).item() == pytest.approx(
        4 * one + 0.5
    )


def test_velocity_and_acceleration_losses():
    target = torch.randn(2, 6, J, 3)
    t = torch.arange(6.0).view(1, -1, 1, 1)
    offset, drift = target + 0.3, target + 0.02 * t
    assert velocity_loss(offset, target).item() == pytest.approx(0.0, abs=1e-7)
    assert velocity_loss(drift, target).item() == pytest.approx(0.5 * 0.02**2 / 0.1, rel=1e-4)
    assert acceleration_loss(drift, target).item() == pytest.approx(0.0, abs=1e-7)
    bent = target + 0.01 * t**2
    assert acceleration_loss(bent, target).item() == pytest.approx(0.5 * 0.02**2 / 0.1, rel=1e-4)
    # signed differences: a mirrored motion is penalised although |velocity| matches
    assert velocity_loss(-target, target) > 0


def test_gaussian_kl():
    z = torch.zeros(3, 4)
    assert gaussian_kl(z, z).item() == 0.0
    assert gaussian_kl(torch.ones(3, 4), z).item() == pytest.approx(0.5)
    lv = torch.full((3, 4), float(np.log(2.0)))
    assert gaussian_kl(z, lv).item() == pytest.approx(-0.5 * (1 + np.log(2.0) - 2.0))


def test_adversarial_closed_forms():
    real, fake = torch.tensor([1.0, 3.0]), torch.tensor([-1.0, 0.0])
    assert critic_loss(real, fake).item() == pytest.approx(-0.5 - 2.0)
    assert generator_adversarial_loss(fake).item() == pytest.approx(0.5)


def test_wgan_div_penalty_of_a_linear_critic():
    torch.manual_seed(0)
    w = torch.randn(5, 3, requires_grad=True)
    real = torch.randn(4, 5, 3, requires_grad=True)
    fake = torch.randn(4, 5, 3, requires_grad=True)

    def score(x: torch.Tensor) -> torch.Tensor:
        return (x * w).sum(dim=(1, 2))

    k, p = 2.0, 6.0
    pen = wgan_div_penalty(score(real), real, score(fake), fake, k=k, p=p)
    norm = w.detach().norm()
    # grad of w.x is w for every sample: (k/2) * (|w|^p + |w|^p) = k * |w|^p
    assert pen.item() == pytest.approx((k * norm**p).item(), rel=1e-5)
    (gw,) = torch.autograd.grad(pen, w)  # double backward: d/dw of k |w|^p = k p |w|^(p-2) w
    torch.testing.assert_close(gw, k * p * norm ** (p - 2) * w.detach(), rtol=1e-5, atol=1e-5)


def test_supervised_contrastive_prefers_clusters():
    torch.manual_seed(0)
    labels = torch.arange(4).repeat_interleave(4)
    centres = torch.randn(4, 8) * 3
    clustered = centres[labels] + 0.1 * torch.randn(16, 8)
    shuffled = clustered[torch.randperm(16)]
    a = supervised_contrastive_loss(clustered, labels)
    b = supervised_contrastive_loss(shuffled, labels)
    assert a < b
    # no anchor has a positive: zero, finite, with a gradient path
    emb = torch.randn(5, 8, requires_grad=True)
    loss = supervised_contrastive_loss(emb, torch.arange(5))
    assert loss.item() == 0.0
    loss.backward()
    assert torch.isfinite(emb.grad).all()
    single = torch.randn(1, 8, requires_grad=True)
    supervised_contrastive_loss(single, torch.zeros(1, dtype=torch.long)).backward()
    assert torch.isfinite(single.grad).all()


def test_torch_kinematics_matches_numpy():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(3, 7, J, 3))
    expect = sk.directions_to_positions(d)
    got = directions_to_positions_torch(torch.from_numpy(d), SKEL.parents).numpy()
    np.testing.assert_allclose(got, expect, atol=1e-12)
    d32 = torch.from_numpy(d.astype(np.float32)).requires_grad_(True)
    directions_to_positions_torch(d32, SKEL.parents).sum().backward()
    assert d32.grad.abs().sum() > 0


def test_position_losses():
    rng = np.random.default_rng(1)
    pos = sk.rebone(rng.normal(size=(2, 5, J, 3)))
    dirs = torch.from_numpy(sk.positions_to_directions(pos)).float()
    mean, std = 0.1, 2.0
    norm = (dirs - mean) / std

    def denorm(x):
        return x * std + mean

    same = position_losses(norm, norm, denorm, SKEL)
    assert set(same) == {"position", "bone_length", "lr_distance", "hand_distance"}
    for name, v in same.items():
        assert v.item() == pytest.approx(0.0, abs=1e-6), name  # template lengths: bone loss 0
    shifted = dirs.clone()
    shifted[..., 0, :] += 0.3  # move the root: every joint moves, nothing relative changes
    out = position_losses((shifted - mean) / std, norm, denorm, SKEL)
    assert out["position"] > 0
    assert out["lr_distance"].item() == pytest.approx(0.0, abs=1e-6)
    assert out["hand_distance"].item() == pytest.approx(0.0, abs=1e-6)
    longer = dirs * 1.5
    out = position_losses((longer - mean) / std, norm, denorm, SKEL)
    assert out["bone_length"] > 0
    tgt = position_losses((longer - mean) / std, norm, denorm, SKEL, bone_reference="target")
    assert tgt["bone_length"].item() == pytest.approx(out["bone_length"].item(), rel=1e-5)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the 3x3 rotation by ``angle`` about ``axis``."""
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_hand_shape_loss_sees_the_shape_not_where_the_hand_points():
    """Rotating a whole hand about its wrist changes nothing; bending one finger does; the
    term is 0 for equal motion and has gradients."""
    pos = sk.template_pose(SKEL)[None].astype(np.float64)  # (1, J, 3)
    dirs = torch.from_numpy(sk.positions_to_directions(pos)).float()

    def ident(x):
        return x

    assert hand_shape_loss(dirs, dirs, ident, SKEL).item() == pytest.approx(0.0, abs=1e-7)
    hand = list(range(J)[SKEL.parts["right_hand"]])
    turned = pos.copy()
    wrist = pos[0, SKEL.index("right_wrist")]
    rot = _rotation(np.array([0.3, 1.0, -0.4]), 1.1)
    turned[0, hand] = (pos[0, hand] - wrist) @ rot.T + wrist
    turned_dirs = torch.from_numpy(sk.positions_to_directions(turned)).float()
    assert joint_huber(turned_dirs, dirs, SKEL.parts).item() > 1e-5  # body-frame terms see it
    assert hand_shape_loss(turned_dirs, dirs, ident, SKEL).item() == pytest.approx(0.0, abs=1e-6)
    bent = pos.copy()
    tip = SKEL.index("right_index_4")
    i3 = pos[0, SKEL.index("right_index_3")]
    along = pos[0, tip] - i3
    side = pos[0, SKEL.index("right_index_1")] - pos[0, SKEL.index("right_pinky_1")]
    curl = np.cross(along, side)  # perpendicular to the bone: the fingertip curls
    bent[0, tip] = i3 + curl / np.linalg.norm(curl) * np.linalg.norm(along)
    bent_dirs = torch.from_numpy(sk.positions_to_directions(bent)).float().requires_grad_(True)
    loss = hand_shape_loss(bent_dirs, dirs, ident, SKEL)
    assert loss.item() > 1e-4
    loss.backward()
    assert bent_dirs.grad.abs().sum() > 0


def test_spectral_loss():
    t = torch.arange(4000) / 16000
    a = torch.sin(2 * torch.pi * 200 * t).unsqueeze(0)
    b = torch.sin(2 * torch.pi * 900 * t).unsqueeze(0)
    assert spectral_loss(a, a).item() == pytest.approx(0.0, abs=1e-6)
    assert spectral_loss(b, a) > spectral_loss(0.9 * a, a) > 0
