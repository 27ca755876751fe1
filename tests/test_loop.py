"""The shared stage loop: exact resume, early stopping with restore of the best epoch."""

import dataclasses

import torch
from lightning.fabric import Fabric

from gesturegen.checkpoint import RunDir
from gesturegen.config import StageConfig
from gesturegen.training.loop import StageLoop

X = torch.randn(64, 5, generator=torch.Generator().manual_seed(0))
Y = X @ torch.arange(5.0) + 0.1


def _batches(epoch, start):
    order = torch.randperm(64, generator=torch.Generator().manual_seed(epoch))
    for b in range(start, 8):
        idx = order[b * 8 : (b + 1) * 8]
        yield X[idx], Y[idx]


def _run(tmp, cfg, resume=False, val_losses=None):
    torch.manual_seed(0)
    fabric = Fabric(accelerator="cpu", devices=1)
    model = torch.nn.Sequential(torch.nn.Dropout(0.2), torch.nn.Linear(5, 1))
    opt = torch.optim.SGD(model.parameters(), lr=0.05)
    loop = StageLoop(fabric, RunDir(tmp), "toy", cfg, {"toy": model}, {"opt": opt})
    if resume:
        assert loop.try_resume()
    calls = iter(val_losses or [])

    def step(batch, state):
        x, y = batch
        loss = ((model(x).squeeze(-1) - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        return {"loss": loss.item()}

    def validate():
        if val_losses is not None:
            return {"val_loss": next(calls)}
        return {"val_loss": ((model(X).squeeze(-1) - Y) ** 2).mean().item()}

    loop.fit(_batches, 8, step, validate)
    return model, loop


def test_resume_gives_identical_weights(tmp_path):
    cfg = StageConfig(epochs=3, checkpoint_every=3, patience=0)
    full, _ = _run(tmp_path / "a", cfg)
    _run(tmp_path / "b", dataclasses.replace(cfg, max_steps=11))  # "killed" mid-epoch 2
    resumed, loop = _run(tmp_path / "b", cfg, resume=True)
    assert loop.state.step == 24
    for p, q in zip(full.parameters(), resumed.parameters()):
        assert torch.equal(p, q)
    assert (tmp_path / "a" / "logs" / "toy.csv").read_text().count("val/val_loss") == 3


def test_early_stopping_restores_best(tmp_path):
    cfg = StageConfig(epochs=10, checkpoint_every=0, patience=2)
    model, loop = _run(tmp_path, cfg, val_losses=[3.0, 1.0, 2.0, 2.5, 0.1])
    assert loop.state.epoch == 4 and loop.state.best_epoch == 1  # stopped after 2 bad epochs
    best = loop._best_modules["toy"]
    loop.restore_best()
    assert torch.equal(model[1].weight, best["1.weight"])
