"""The WGAN-div adversary as one component, and the generator stage's step around it."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import torch
from lightning.fabric import Fabric

from gesturegen.config import load_config
from gesturegen.dims import ModelDims
from gesturegen.models import builders
from gesturegen.models.generator import CriticConditions
from gesturegen.training.adversarial import WGANDivCritic
from gesturegen.training.common import OptimizerStep, make_optimizer
from gesturegen.training.state import LoopState

ROOT = Path(__file__).resolve().parents[1]


def _adversary(b: int = 3):
    """A tiny-config critic as one WGANDivCritic, with (real, fake, conditions) for it."""
    torch.manual_seed(0)
    cfg = load_config("tiny")
    dims = ModelDims.from_config(cfg, audio_feature_dim=8, vocab_size=12, n_speakers=3)
    critic = builders.build_critic(cfg, dims)
    fabric = Fabric(accelerator="cpu", devices=1)
    optimizer = fabric.setup_optimizers(make_optimizer(critic.parameters(), cfg.train.generator))
    wrapped = fabric.setup_module(critic)
    state = LoopState()
    update = OptimizerStep(fabric, "critic", optimizer, [wrapped], 0.5, state)
    adversary = WGANDivCritic(wrapped, update, cfg.loss.penalty_k, cfg.loss.penalty_p)
    g = torch.Generator().manual_seed(1)
    t, j = dims.window_frames, dims.n_joints
    cond = CriticConditions(
        audio=torch.randn(b, t, dims.audio_feature_dim * dims.audio_frames_per_frame, generator=g),
        text=torch.randn(b, t, cfg.generator.text_dim, generator=g),
        labels=torch.zeros(b, len(dims.label_groups), t),
    )
    real = torch.randn(b, t, j, 3, generator=g)
    fake = torch.randn(b, t, j, 3, generator=g)
    return adversary, critic, state, real, fake, cond


def test_update_trains_the_critic_only():
    adversary, critic, state, real, fake, cond = _adversary()
    before = [p.detach().clone() for p in critic.parameters()]
    fake = fake.requires_grad_(True)
    metrics = adversary.update(real, fake, cond)
    assert set(metrics) == {"critic"} and math.isfinite(metrics["critic"])
    assert any(not torch.equal(p, q) for p, q in zip(critic.parameters(), before))
    assert fake.grad is None  # the critic update sees the fake motion detached
    assert adversary.skipped == 0 and state.skipped_updates == {}


def test_generator_loss_reaches_the_fake_not_the_critic():
    adversary, critic, _, _, fake, cond = _adversary()
    fake = fake.requires_grad_(True)
    loss = adversary.generator_loss(fake, cond)
    assert loss.shape == ()
    loss.backward()
    assert fake.grad is not None and torch.isfinite(fake.grad).all() and fake.grad.abs().sum() > 0
    assert all(p.grad is None for p in critic.parameters())
    assert all(p.requires_grad for p in critic.parameters())  # toggled back


def test_non_finite_critic_update_is_skipped_and_counted():
    adversary, critic, state, real, fake, cond = _adversary()
    before = [p.detach().clone() for p in critic.parameters()]
    fake = fake.clone()
    fake[0, 0, 0, 0] = math.inf
    adversary.update(real, fake, cond)
    assert all(torch.equal(p, q) for p, q in zip(critic.parameters(), before))
    assert adversary.skipped == 1 and state.skipped_updates == {"critic": 1}


def test_generator_stage_step_trains_generator_and_critic():
    """One tiny-config generator-stage step with the adversarial term, as the benchmark runs it."""
    spec = importlib.util.spec_from_file_location(
        "train_step", ROOT / "benchmarks" / "train_step.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    cfg = load_config("tiny")
    torch.manual_seed(0)
    dims = bench.bench_dims(cfg)
    modules = bench.build_all(cfg, dims)
    gen, critic = modules["generator"], modules["critic"]
    before = {n: p.detach().clone() for n, p in gen.named_parameters() if p.requires_grad}
    critic_before = [p.detach().clone() for p in critic.parameters()]
    frozen = {n: p.detach().clone() for n, p in gen.named_parameters() if not p.requires_grad}
    rate = bench.time_steps(
        "tiny", cfg, dims, modules, batch_size=2, warmup=1, steps=1, device="cpu"
    )
    assert rate > 0  # the warm-up step checks that every metric is finite
    changed = [
        n for n, p in gen.named_parameters() if p.requires_grad and not torch.equal(p, before[n])
    ]
    assert len(changed) > 0.9 * len(before)
    assert any(not torch.equal(p, q) for p, q in zip(critic.parameters(), critic_before))
    assert all(torch.equal(p, frozen[n]) for n, p in gen.named_parameters() if n in frozen)
