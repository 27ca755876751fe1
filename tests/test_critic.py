"""MotionCritic: output shape, conditioning, WGAN-div double backward, no BatchNorm/RNN."""

from __future__ import annotations

import torch
from torch import nn

from gesturegen.config import CriticConfig
from gesturegen.losses import critic_loss, wgan_div_penalty
from gesturegen.models.critic import MotionCritic
from gesturegen.skeleton import UPPER_BODY

J, T, A, X, G = UPPER_BODY.n_joints, 12, 6, 5, 17
TINY = CriticConfig(channels=16, res_channels=8, n_blocks=2, label_hidden=8, head_hidden=16)


def inputs(b: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    labels = torch.randint(-1, 5, (b, G, T), generator=g).float()
    return (
        torch.randn(b, T, J, 3, generator=g),
        torch.randn(b, T, A, generator=g),
        torch.randn(b, T, X, generator=g),
        labels,
    )


def make() -> MotionCritic:
    torch.manual_seed(0)
    return MotionCritic(TINY, J, T, A, X, G)


def test_output_shape_and_conditioning():
    critic = make()
    motion, audio, text, labels = inputs()
    score = critic(motion, audio, text, labels)
    assert score.shape == (3,)
    for i, alt in enumerate((audio + 1, text + 1)):
        args = [motion, audio, text, labels]
        args[1 + i] = alt
        assert not torch.allclose(critic(*args), score)
    # unannotated frames are told apart from annotated "none" frames (mask channel)
    none = torch.zeros_like(labels)
    unannotated = torch.full_like(labels, -1.0)
    assert not torch.allclose(
        critic(motion, audio, text, none), critic(motion, audio, text, unannotated)
    )


def test_no_batchnorm_or_rnn():
    banned = (nn.modules.batchnorm._BatchNorm, nn.RNNBase, nn.RNNCellBase)
    assert not [m for m in make().modules() if isinstance(m, banned)]


def test_penalty_double_backward_reaches_parameters():
    critic = make()
    real, audio, text, labels = inputs(4)
    fake = inputs(4, seed=1)[0]
    real.requires_grad_(True)
    fake.requires_grad_(True)
    rs = critic(real, audio, text, labels)
    fs = critic(fake, audio, text, labels)
    penalty = wgan_div_penalty(rs, real, fs, fake, k=2.0, p=6.0)
    loss = critic_loss(rs, fs) + penalty
    grads = torch.autograd.grad(
        penalty, list(critic.parameters()), allow_unused=True, retain_graph=True
    )
    flat = torch.cat([g.reshape(-1) for g in grads if g is not None])
    assert torch.isfinite(flat).all() and flat.abs().sum() > 0
    loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in critic.parameters() if p.grad is not None)
