"""MotionEmbedder (FGD feature space): shapes, deterministic mu features, training, loss."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from gesturegen.config import ConfigError, DataConfig, EmbedderConfig, load_config
from gesturegen.losses.embedder import embedder_loss
from gesturegen.models.motion_embedder import EmbedderOutput, MotionEmbedder

M, N = DataConfig().seed_frames, DataConfig().gen_frames
J = 5
FPS = 15.0
TINY = EmbedderConfig(
    latent=8,
    channels=(16, 32),
    norm_groups=4,
    fc_hidden=32,
    decoder_hidden=32,
    decoder_layers=1,
    dropout=0.0,
)


def make(seed: int = 0, cfg: EmbedderConfig = TINY) -> MotionEmbedder:
    torch.manual_seed(seed)
    return MotionEmbedder(cfg, J, M, N)


COMPONENTS = 2  # latent oscillators per motion (real motion lies on a low-dimensional manifold)
_MIX = torch.randn(COMPONENTS, J, 3, generator=torch.Generator().manual_seed(9))
_MIX[:, : J // 2] = 0.0  # the first joints ("trunk") only hold a pose, the rest ("arms") swing


def smooth_motions(batch: int, gen: torch.Generator) -> torch.Tensor:
    """``(batch, M + N, J, 3)``: a random still pose plus slow sinusoids mixed into the arms.

    Every motion has its own pose offset and, per oscillator, frequency (0.3-1.5 Hz), phase and
    amplitude (uniform in [0, 1]).
    """
    t = torch.arange(M + N, dtype=torch.float32)[None, :, None] / FPS
    shape = (batch, 1, COMPONENTS)
    freq = 0.3 + 1.2 * torch.rand(shape, generator=gen)
    phase = 2 * math.pi * torch.rand(shape, generator=gen)
    a = torch.rand(shape, generator=gen)
    waves = a * torch.sin(2 * math.pi * freq * t + phase)  # (B, T, K)
    offset = 0.3 * torch.randn(batch, 1, J, 3, generator=gen)
    return offset + torch.einsum("btk,kjc->btjc", waves, _MIX)


def train_tiny(steps: int = 200) -> tuple[MotionEmbedder, list[float], list[float]]:
    """A tiny embedder after ``steps`` Adam steps; held-out L1 before and after, train L1s."""
    model = make(1)
    gen = torch.Generator().manual_seed(0)
    held = smooth_motions(64, gen)

    def held_out_l1() -> float:
        model.eval()
        with torch.no_grad():
            out = model(held[:, :M], held[:, M:])
        model.train()
        return embedder_loss(out, held, 0.0)[1]["recon"].item()

    before = held_out_l1()
    opt = torch.optim.Adam(model.parameters(), lr=8e-3)
    train_losses = []
    model.train()
    for _ in range(steps):
        x = smooth_motions(32, gen)
        loss, parts = embedder_loss(model(x[:, :M], x[:, M:]), x, TINY.kl_weight)
        opt.zero_grad()
        loss.backward()
        opt.step()
        train_losses.append(parts["recon"].item())
    after = held_out_l1()
    return model.eval(), [before, after], train_losses


def families(batch: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Generated frames ``(batch, N, J, 3)`` of two motion families around similar poses.

    ``still``: a held pose. ``oscillating``: the arms swing at 1 Hz, both oscillators a quarter
    period apart, with a little phase jitter per clip.
    """
    poses = 0.1 * torch.randn(2, batch, 1, J, 3, generator=gen).expand(2, batch, N, J, 3)
    t = torch.arange(N, dtype=torch.float32)[None, :, None] / FPS
    quarter = torch.arange(COMPONENTS, dtype=torch.float32) * math.pi / 2
    phase = quarter + 0.3 * torch.randn(batch, 1, COMPONENTS, generator=gen)
    waves = torch.sin(2 * math.pi * t + phase)
    return poses[0], poses[1] + torch.einsum("btk,kjc->btjc", waves, _MIX)


@pytest.fixture(scope="module")
def trained() -> tuple[MotionEmbedder, list[float], list[float]]:
    return train_tiny()


def test_shapes_and_output_type() -> None:
    model = make().eval()
    x = smooth_motions(3, torch.Generator().manual_seed(0))
    out = model(x[:, :M], x[:, M:])
    assert isinstance(out, EmbedderOutput)
    assert out.recon.shape == (3, M + N, J, 3)
    assert out.mu.shape == out.logvar.shape == (3, TINY.latent)
    assert model.encode(x[:, M:]).shape == (3, model.feature_dim)
    assert model.window_frames == M + N
    with pytest.raises(ValueError, match="motion must be"):
        model.encode(x)  # M + N frames instead of N
    with pytest.raises(ValueError, match="seed must be"):
        model(x[:, : M + 1], x[:, M:])


def test_default_config_builds_for_other_window_sizes() -> None:
    cfg = EmbedderConfig()
    assert cfg.latent == 32
    for m, n in ((2, 12), (4, 30), (0, 7)):
        model = MotionEmbedder(cfg, J, m, n).eval()
        x = torch.randn(2, m + n, J, 3)
        out = model(x[:, :m], x[:, m:])
        assert out.recon.shape == (2, m + n, J, 3)
        assert out.mu.shape == (2, cfg.latent)


def test_encode_is_deterministic_and_batch_independent() -> None:
    model = make()
    x = smooth_motions(8, torch.Generator().manual_seed(2))[:, M:]
    for mode in (True, False):  # no dropout or batch statistics in the encoder: mode is moot
        model.train(mode)
        with torch.no_grad():
            batch = model.encode(x)
            alone = model.encode(x[3:4])
            shuffled = model.encode(x.flip(0))
            again = model.encode(x)
        torch.testing.assert_close(alone[0], batch[3], atol=1e-6, rtol=0)
        torch.testing.assert_close(shuffled.flip(0), batch, atol=1e-6, rtol=0)
        assert torch.equal(again, batch)


def test_eval_forward_decodes_the_mean_and_training_samples() -> None:
    model = make()
    x = smooth_motions(4, torch.Generator().manual_seed(3))
    seed, motion = x[:, :M], x[:, M:]
    with torch.no_grad():
        model.train()  # TINY has dropout 0: any difference between calls is the sampled z
        a = model(seed, motion).recon
        b = model(seed, motion).recon
        model.eval()
        out = model(seed, motion)
        torch.testing.assert_close(out.recon, model.decode(out.mu, seed), atol=0, rtol=0)
        assert torch.equal(model(seed, motion).recon, out.recon)
        torch.testing.assert_close(out.mu, model.encode(motion), atol=0, rtol=0)
    assert not torch.allclose(a, b)  # training mode reparameterises: z = mu + eps * std


def test_no_batchnorm_anywhere() -> None:
    model = make(cfg=EmbedderConfig())
    kinds = {type(m) for m in model.modules()}
    assert not any(issubclass(k, nn.modules.batchnorm._BatchNorm) for k in kinds)
    assert nn.GroupNorm in kinds


def test_training_reduces_reconstruction(trained) -> None:
    _, (before, after), losses = trained
    assert all(math.isfinite(v) for v in losses)
    assert after < 0.75 * before, (before, after)
    assert sum(losses[-20:]) / 20 < 0.75 * sum(losses[:20]) / 20


def test_features_separate_motion_families(trained) -> None:
    model, _, _ = trained
    still, moving = families(24, torch.Generator().manual_seed(5))
    with torch.no_grad():
        fs, fm = model.encode(still), model.encode(moving)
    intra = 0.5 * (torch.pdist(fs).mean() + torch.pdist(fm).mean())
    inter = torch.cdist(fs, fm).mean()
    assert inter > 2.0 * intra, (inter.item(), intra.item())


def test_loss_closed_forms() -> None:
    target = torch.randn(2, M + N, J, 3)
    zeros = torch.zeros(2, TINY.latent)
    perfect = EmbedderOutput(recon=target.clone(), mu=zeros, logvar=zeros)
    loss, parts = embedder_loss(perfect, target, kl_weight=1.0)
    assert loss.item() == pytest.approx(0.0, abs=1e-7)
    assert parts["kl"].item() == pytest.approx(0.0, abs=1e-7)

    shifted = EmbedderOutput(recon=target + 0.5, mu=torch.ones_like(zeros), logvar=zeros)
    loss, parts = embedder_loss(shifted, target, kl_weight=0.1)
    assert parts["recon"].item() == pytest.approx(0.5, rel=1e-5)  # L1
    assert parts["kl"].item() == pytest.approx(0.5, rel=1e-5)  # 0.5 * mu^2 per dim
    assert loss.item() == pytest.approx(0.5 + 0.1 * 0.5, rel=1e-5)

    _, parts = embedder_loss(shifted, target, kl_weight=0.0, huber_delta=1.0)
    assert parts["recon"].item() == pytest.approx(0.5 * 0.5**2, rel=1e-5)  # quadratic zone
    with pytest.raises(ValueError, match="differ"):
        embedder_loss(shifted, target[:, 1:], kl_weight=0.0)


def test_loss_has_gradients() -> None:
    model = make()
    x = smooth_motions(2, torch.Generator().manual_seed(4))
    loss, _ = embedder_loss(model(x[:, :M], x[:, M:]), x, kl_weight=1e-3)
    loss.backward()
    assert model.to_mu.weight.grad is not None and model.to_logvar.weight.grad.abs().sum() > 0
    assert model.encoder_convs[0].weight.grad.abs().sum() > 0


def test_config_section_and_validation() -> None:
    cfg = load_config(overrides=["embedder.latent=16", "embedder.channels=[8, 16]"])
    assert cfg.embedder.latent == 16 and cfg.embedder.channels == (8, 16)
    with pytest.raises(ConfigError, match="norm_groups"):
        EmbedderConfig(channels=(12,), norm_groups=8)
    with pytest.raises(ConfigError, match="kernel_size"):
        EmbedderConfig(kernel_size=4)
