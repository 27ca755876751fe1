"""MotionCritic: output shape, conditioning, WGAN-div double backward, no BatchNorm/RNN,
its activation from the config."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from gesturegen.config import CRITIC_ACTIVATIONS, ConfigError, CriticConfig, ExperimentConfig
from gesturegen.dims import ModelDims
from gesturegen.losses import critic_loss, wgan_div_penalty
from gesturegen.models.builders import CRITIC_ACTIVATION_FACTORIES, build_critic
from gesturegen.models.critic import MotionCritic
from gesturegen.modules.activations import ActivationFactory, StableMish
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


def make(activation: ActivationFactory = StableMish) -> MotionCritic:
    torch.manual_seed(0)
    return MotionCritic(TINY, J, T, A, X, G, activation=activation)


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


def _penalty_grads(critic: MotionCritic, scale: float) -> torch.Tensor:
    real, audio, text, labels = inputs(4)
    fake = inputs(4, seed=1)[0]
    real, fake = (real * scale).requires_grad_(True), (fake * scale).requires_grad_(True)
    rs = critic(real, audio, text, labels)
    fs = critic(fake, audio, text, labels)
    penalty = wgan_div_penalty(rs, real, fs, fake, k=2.0, p=6.0)
    grads = torch.autograd.grad(penalty, list(critic.parameters()), allow_unused=True)
    return torch.cat([g.reshape(-1) for g in grads if g is not None])


def test_stable_mish_is_mish_with_finite_second_derivatives():
    x = torch.tensor([-300.0, -5.0, 0.0, 1.0, 90.0, 300.0], requires_grad=True)
    act = StableMish()
    assert torch.allclose(act(x), F.mish(x), atol=1e-6)
    (g,) = torch.autograd.grad(act(x).sum(), x, create_graph=True)
    (g2,) = torch.autograd.grad(g.sum(), x)
    assert torch.isfinite(g2).all()


def test_critic_activation_comes_from_the_config():
    assert set(CRITIC_ACTIVATION_FACTORIES) == set(CRITIC_ACTIVATIONS)
    cfg = ExperimentConfig(critic=TINY)
    assert cfg.critic.activation == "stable_mish"  # the default
    dims = ModelDims.from_config(cfg, audio_feature_dim=A, vocab_size=10, n_speakers=2)
    stable = build_critic(cfg, dims)
    plain = build_critic(
        dataclasses.replace(cfg, critic=dataclasses.replace(TINY, activation="mish")), dims
    )
    assert any(isinstance(m, StableMish) for m in stable.modules())
    assert not any(isinstance(m, nn.Mish) for m in stable.modules())
    assert any(isinstance(m, nn.Mish) for m in plain.modules())
    assert not any(isinstance(m, StableMish) for m in plain.modules())
    # the conv blocks inside the critic get it too
    n_stable = sum(isinstance(m, StableMish) for m in stable.temporal.modules())
    assert n_stable == 2 * TINY.n_blocks + 1
    with pytest.raises(ConfigError, match="critic.activation"):
        CriticConfig(activation="relu")


def test_penalty_double_backward_is_finite_for_large_inputs():
    """Inputs that drive the activations far beyond 88, where the fused Mish's double backward
    overflows: with StableMish every parameter gradient of the penalty stays finite."""
    critic = make(StableMish)
    largest = []
    hooks = [
        m.register_forward_hook(lambda _m, args, _out: largest.append(args[0].abs().max()))
        for m in critic.modules()
        if isinstance(m, StableMish)
    ]
    flat = _penalty_grads(critic, scale=1000.0)
    for h in hooks:
        h.remove()
    assert max(largest) > 88.0  # the regime the fused Mish cannot differentiate twice
    assert torch.isfinite(flat).all() and flat.abs().sum() > 0
