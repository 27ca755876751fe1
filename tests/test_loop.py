"""The shared stage loop: exact resume, early stopping with restore of the best epoch,
the one "finished" rule, skipped-update counts saved with the loop state."""

import dataclasses
import math

import pytest
import torch
from lightning.fabric import Fabric

from gesturegen.checkpoint import RunDir
from gesturegen.config import ConfigError, StageConfig
from gesturegen.training.common import OptimizerStep
from gesturegen.training.loop import StageLoop
from gesturegen.training.stage import Stage
from gesturegen.training.state import LoopState, is_finished
from gesturegen.training.weight_average import WeightAverage, decay_at

X = torch.randn(64, 5, generator=torch.Generator().manual_seed(0))
Y = X @ torch.arange(5.0) + 0.1


@dataclasses.dataclass
class ToyBatch:
    x: torch.Tensor
    y: torch.Tensor

    def to(self, device):
        return ToyBatch(self.x.to(device), self.y.to(device))

    def __len__(self) -> int:
        return len(self.x)


class ToyData:
    """What the loop reads from a TrainingData: 8 shuffled batches of 8 per epoch."""

    def __init__(self):
        self.consumed: list[int] = []

    def reset_consumed(self):
        self.consumed.clear()

    def steps_per_epoch(self, cfg, annotated_only=False):
        return 8

    def train_loader(self, cfg, epoch, start, annotated_only=False):
        order = torch.randperm(64, generator=torch.Generator().manual_seed(epoch))
        for b in range(start, 8):
            idx = order[b * 8 : (b + 1) * 8]
            self.consumed.extend(idx.tolist())
            yield ToyBatch(X[idx], Y[idx])

    def val_batches(self, cfg, annotated_only=False):
        return {"toy": [ToyBatch(X, Y)]}


class ToyStage(Stage):
    name = "toy"

    def __init__(self, fabric, cfg, val_losses=None, poison_steps=()):
        super().__init__(fabric)
        self.config = cfg
        self.model = torch.nn.Sequential(torch.nn.Dropout(0.2), torch.nn.Linear(5, 1))
        self.opt = torch.optim.SGD(self.model.parameters(), lr=0.05)
        self.calls = iter(val_losses or [])
        self.scripted = val_losses is not None
        self.poison_steps = set(poison_steps)  # steps whose gradient is non-finite

    def modules(self):
        return {"toy": self.model}

    def optimizers(self):
        return {"opt": self.opt}

    def bind(self, modules, updates):
        self.wrapped, self.update = modules["toy"], updates["opt"]

    def train_step(self, batch, state):
        loss = ((self.wrapped(batch.x).squeeze(-1) - batch.y) ** 2).mean()
        if state.step in self.poison_steps:
            loss = loss * float("inf")
        self.update(loss)
        return {"loss": loss.item()}

    def val_step(self, batch):
        if self.scripted:
            return {"loss": torch.tensor(next(self.calls))}
        return {"loss": ((self.wrapped(batch.x).squeeze(-1) - batch.y) ** 2).mean()}


def _run(tmp, cfg, resume=False, **stage_args):
    torch.manual_seed(0)
    fabric = Fabric(accelerator="cpu", devices=1)
    stage = ToyStage(fabric, cfg, **stage_args)
    loop = StageLoop(fabric, RunDir(tmp), ToyData())
    loop.run(stage, resume=resume)
    return stage.model, loop


def test_resume_gives_identical_weights(tmp_path):
    cfg = StageConfig(epochs=3, checkpoint_every=3, patience=0)
    full, _ = _run(tmp_path / "a", cfg)
    _run(tmp_path / "b", dataclasses.replace(cfg, max_steps=11))  # "killed" mid-epoch 2
    assert RunDir(tmp_path / "b").load_state("toy")["loop"]["step"] == 11
    resumed, loop = _run(tmp_path / "b", cfg, resume=True)
    assert loop.state.step == 24
    for p, q in zip(full.parameters(), resumed.parameters()):
        assert torch.equal(p, q)
    assert (tmp_path / "a" / "logs" / "toy.csv").read_text().count("val/val_loss") == 3


def test_early_stopping_restores_best(tmp_path):
    cfg = StageConfig(epochs=10, checkpoint_every=0, patience=2)
    model, loop = _run(tmp_path, cfg, val_losses=[3.0, 1.0, 2.0, 2.5, 0.1])
    assert loop.state.epoch == 4 and loop.state.best_epoch == 1  # stopped after 2 bad epochs
    best = loop.best_modules["toy"]
    loop.restore_best()
    assert torch.equal(model[1].weight, best["1.weight"])
    # the closing block saved the best epoch's weights and recorded the summary
    run = RunDir(tmp_path)
    saved = torch.nn.Linear(5, 1)
    run.load_weights("toy", torch.nn.Sequential(torch.nn.Dropout(0.2), saved))
    assert torch.equal(saved.weight, best["1.weight"])
    assert run.meta()["stages"]["toy"]["best_epoch"] == 2


@pytest.mark.parametrize(
    ("epoch", "step", "bad", "done"),
    [(2, 5, 0, False), (3, 5, 0, True), (1, 7, 0, True), (1, 5, 2, True), (1, 5, 1, False)],
)
def test_one_finished_rule(epoch, step, bad, done):
    cfg = StageConfig(epochs=3, max_steps=7, patience=2)
    assert is_finished(cfg, epoch, step, bad) is done
    assert LoopState(epoch=epoch, step=step, bad_epochs=bad).finished(cfg) is done
    assert not is_finished(dataclasses.replace(cfg, max_steps=0, patience=0), 2, 10**6, 10**6)


def test_finished_stage_is_skipped_on_resume(tmp_path):
    cfg = StageConfig(epochs=2, checkpoint_every=0, patience=0)
    _run(tmp_path, cfg)
    weights = tmp_path / "toy.safetensors"
    before = weights.stat().st_mtime_ns
    fabric = Fabric(accelerator="cpu", devices=1)
    assert StageLoop(fabric, RunDir(tmp_path), ToyData()).run(ToyStage(fabric, cfg), True) is None
    assert weights.stat().st_mtime_ns == before
    # a larger epoch budget continues the stage from its checkpoint
    _, loop = _run(tmp_path, dataclasses.replace(cfg, epochs=3), resume=True)
    assert loop.state.epoch == 3 and loop.state.step == 24


def test_skipped_updates_are_counted_on_the_loop_state_and_resumed(tmp_path):
    cfg = StageConfig(epochs=2, checkpoint_every=0, patience=0, grad_clip=0.0)
    poison = (2, 12)  # one skipped update in each epoch
    _, loop = _run(tmp_path / "a", dataclasses.replace(cfg, max_steps=10), poison_steps=poison)
    assert loop.state.skipped_updates == {"opt": 1}
    assert RunDir(tmp_path / "a").load_state("toy")["loop"]["skipped_updates"] == {"opt": 1}
    model, loop = _run(tmp_path / "a", cfg, resume=True, poison_steps=poison)
    assert loop.state.skipped_updates == {"opt": 2}
    assert all(torch.isfinite(p).all() for p in model.parameters())


def test_optimizer_step_skips_non_finite_gradients():
    fabric = Fabric(accelerator="cpu", devices=1)
    lin = torch.nn.Linear(2, 1)
    opt = torch.optim.AdamW(lin.parameters(), lr=0.1)
    state = LoopState()
    update = OptimizerStep(fabric, "lin", opt, [lin], 0.5, state)
    before = [p.detach().clone() for p in lin.parameters()]
    assert not update((lin(torch.tensor([[math.inf, 1.0]])) * 0.0).sum())
    assert all(torch.equal(p, q) for p, q in zip(lin.parameters(), before))
    assert all(p.grad is None for p in lin.parameters())
    assert update.skipped == 1 and state.skipped_updates == {"lin": 1}
    assert update(lin(torch.ones(1, 2)).sum())
    assert not all(torch.equal(p, q) for p, q in zip(lin.parameters(), before))
    assert update.skipped == 1


class WarmupStage(ToyStage):
    """Selects only epochs from ``first`` on (a GAN warm-up); counts steps from then on."""

    selection_rule = "toy epochs after the warm-up"

    def __init__(self, fabric, cfg, first, **kwargs):
        super().__init__(fabric, cfg, **kwargs)
        self.first = first

    def train_step(self, batch, state):
        if state.epoch >= self.first:
            state.counters["late"] = state.counters.get("late", 0) + 1
        return super().train_step(batch, state)

    def selectable(self, state):
        return state.epoch >= self.first


def _run_warmup(tmp, cfg, first, resume=False, **stage_args):
    torch.manual_seed(0)
    fabric = Fabric(accelerator="cpu", devices=1)
    stage = WarmupStage(fabric, cfg, first, **stage_args)
    loop = StageLoop(fabric, RunDir(tmp), ToyData())
    loop.run(stage, resume=resume)
    return stage.model, loop


def test_selection_only_among_selectable_epochs_with_fallback(tmp_path, caplog):
    """The best epoch overall is in the warm-up; the restored one is the best after it."""
    losses = [1.0, 0.1, 0.5, 0.3, 0.4, 0.6]  # epochs 0..5; the warm-up is epochs 0..2
    cfg = StageConfig(epochs=6, checkpoint_every=0, patience=2)
    _, loop = _run_warmup(tmp_path / "a", cfg, 3, val_losses=losses)
    s = loop.state
    # patience counts selectable epochs only: epochs 1..2 (worse than 0.1) did not stop it
    assert s.epoch == 6 and s.best_epoch == 3 and s.best_selectable and s.bad_epochs == 2
    assert s.best_val == pytest.approx(0.3)
    assert s.counters == {"late": 24} and s.counters_at_best == {"late": 8}
    assert RunDir(tmp_path / "a").meta()["stages"]["toy"]["best_epoch"] == 4
    assert "training ended before any epoch" not in caplog.text
    # every epoch selectable (the default): the plain rule, best epoch 1
    _, plain = _run(tmp_path / "b", cfg, val_losses=losses)
    assert plain.state.best_epoch == 1 and plain.state.epoch == 4  # early-stopped
    # training ends inside the warm-up: the best epoch overall, with a warning
    _, loop = _run_warmup(tmp_path / "c", dataclasses.replace(cfg, epochs=3), 3, val_losses=losses)
    assert loop.state.best_epoch == 1 and not loop.state.best_selectable
    assert "training ended before any epoch the stage selects from" in caplog.text
    assert "toy epochs after the warm-up" in caplog.text


def test_selection_state_is_resumed_exactly(tmp_path):
    cfg = StageConfig(epochs=4, checkpoint_every=3, patience=0)
    full, a = _run_warmup(tmp_path / "a", cfg, 2)
    _run_warmup(tmp_path / "b", dataclasses.replace(cfg, max_steps=21), 2)  # mid epoch 2
    saved = RunDir(tmp_path / "b").load_state("toy")["loop"]
    assert saved["counters"] == {"late": 5} and saved["best_selectable"] is False
    resumed, b = _run_warmup(tmp_path / "b", cfg, 2, resume=True)
    assert (b.state.best_epoch, b.state.counters_at_best) == (
        a.state.best_epoch,
        a.state.counters_at_best,
    )
    assert a.state.best_epoch >= 2 and b.state.counters == a.state.counters == {"late": 16}
    for p, q in zip(full.parameters(), resumed.parameters()):
        assert torch.equal(p, q)


# -- the moving average of the weights (StageConfig.ema_decay) -------------------------------


def test_weight_average_follows_the_closed_form_and_swaps_back():
    live = torch.nn.Linear(3, 1)
    frozen = torch.nn.Linear(3, 1).requires_grad_(False)
    avg = WeightAverage({"live": live, "frozen": frozen}, 0.9)
    assert set(avg.shadow) == {"live.weight", "live.bias"}  # frozen weights are not averaged
    start = live.weight.detach().clone()
    expected = start.clone()
    for t in range(30):
        with torch.no_grad():
            live.weight.add_(1.0)
        d = min(0.9, (1 + t) / (10 + t))
        expected = d * expected + (1 - d) * live.weight.detach()
        avg.update()
    assert decay_at(0.9, 0) == pytest.approx(0.1) and decay_at(0.9, 1000) == 0.9
    assert torch.allclose(avg.shadow["live.weight"], expected)
    now = live.weight.detach().clone()
    with avg.applied():
        assert torch.allclose(live.weight, expected)
        assert not torch.allclose(live.weight, now)
    assert torch.equal(live.weight, now)  # the live weights are back after the block
    state = avg.state_dict()
    other = WeightAverage({"live": live, "frozen": frozen}, 0.9)
    other.load_state_dict(state)
    assert other.updates == 30 and torch.equal(
        other.shadow["live.weight"], avg.shadow["live.weight"]
    )


def test_ema_decay_saves_the_averaged_weights_and_resumes_exactly(tmp_path):
    cfg = StageConfig(epochs=3, checkpoint_every=3, patience=0, ema_decay=0.9)
    plain, _ = _run(tmp_path / "plain", dataclasses.replace(cfg, ema_decay=0.0))
    averaged, loop = _run(tmp_path / "a", cfg)
    # the same training steps as without the average, but the restored (saved) weights are
    # the average's at the best epoch, not the live ones
    saved = torch.nn.Sequential(torch.nn.Dropout(0.2), torch.nn.Linear(5, 1))
    RunDir(tmp_path / "a").load_weights("toy", saved)
    assert torch.equal(saved[1].weight, averaged[1].weight)
    assert not torch.allclose(saved[1].weight, plain[1].weight)
    assert torch.equal(loop.best_modules["toy"]["1.weight"], saved[1].weight)
    best = loop.state.best_epoch
    assert loop.state.history[best]["val_loss"] == loop.state.best_val
    # the average does not change training: the live weights at the end are the plain run's
    live_a = RunDir(tmp_path / "a").load_state("toy")["modules"]["toy"]
    live_plain = RunDir(tmp_path / "plain").load_state("toy")["modules"]["toy"]
    assert torch.equal(live_a["1.weight"], live_plain["1.weight"])
    shadow = RunDir(tmp_path / "a").load_state("toy")["average"]["shadow"]["toy.1.weight"]
    assert not torch.allclose(shadow, live_a["1.weight"])
    # killed mid-epoch 2 and resumed: the average (and so the saved weights) are identical
    _run(tmp_path / "b", dataclasses.replace(cfg, max_steps=11))
    assert RunDir(tmp_path / "b").load_state("toy")["average"]["updates"] == 11
    resumed, _ = _run(tmp_path / "b", cfg, resume=True)
    for p, q in zip(averaged.parameters(), resumed.parameters()):
        assert torch.equal(p, q)


def test_ema_decay_out_of_range_is_a_config_error():
    with pytest.raises(ConfigError, match="ema_decay"):
        StageConfig(ema_decay=1.0)
