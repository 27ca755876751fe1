"""The shared training loop: set-up, epochs, per-corpus validation, early stopping, resume.

:meth:`StageLoop.run` runs one :class:`~gesturegen.training.stage.Stage` from set-up to saved
weights. The stage says what is trained; the loop owns the rest: Fabric set-up of the stage's
modules and optimisers, the step counter, the schedule of checkpoints, metric logging (CSV +
TensorBoard), early stopping with restore of the best epoch (among the epochs the stage calls
selectable, :meth:`Stage.selectable`), the one "finished" rule
(:func:`is_finished`), the closing block and exact resume: model and optimiser states, epoch,
batch offset inside the epoch (the sampler skips what was consumed), the updates skipped for a
non-finite gradient, and the torch (CPU and CUDA), NumPy and Python RNG states of every rank are
saved every ``checkpoint_every`` steps. With ``ema_decay > 0`` in the stage config the loop also
keeps a moving average of the trainable weights (:mod:`~gesturegen.training.weight_average`):
validation, the best epoch and the saved weights are the average's, training goes on with the
live weights, and the average is part of the resumable state.

Under DDP every rank runs the loop; only rank 0 writes checkpoints, CSV and TensorBoard, and
the validation metrics of rank 0 are broadcast so all ranks take the same early-stopping and
best-epoch decisions. With ``GESTUREGEN_RECORD_RANKS=1`` each rank also writes
``RUN/ranks/<stage>.rank<r>.json`` (the dataset indices it consumed and digests of its final
weights), for the multi-process tests.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import logging
import math
import os
import random
import time
from collections.abc import Iterable, Sequence
from contextlib import AbstractContextManager, nullcontext
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from gesturegen.checkpoint import RunDir
from gesturegen.training.common import OptimizerStep
from gesturegen.training.data import TrainingData, per_corpus_mean
from gesturegen.training.stage import Stage
from gesturegen.training.state import LoopState, is_finished
from gesturegen.training.weight_average import WeightAverage

if TYPE_CHECKING:
    import lightning as L

log = logging.getLogger(__name__)

RECORD_ENV = "GESTUREGEN_RECORD_RANKS"  # "1": every rank writes RUN/ranks/<stage>.rank<r>.json


def recording_ranks() -> bool:
    """Whether the opt-in per-rank record (``GESTUREGEN_RECORD_RANKS=1``) is on."""
    return os.environ.get(RECORD_ENV, "") not in ("", "0")


class MetricLogger:
    """Append metrics to ``logs/<stage>.csv`` and TensorBoard (rank 0 only)."""

    def __init__(self, run: RunDir, stage: str, enabled: bool):
        self.enabled = enabled
        self.path = run.root / "logs" / f"{stage}.csv"
        self._tb = None
        if enabled:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                from torch.utils.tensorboard import SummaryWriter

                self._tb = SummaryWriter(str(run.root / "tb" / stage))
            except ImportError:  # pragma: no cover - tensorboard is a core dependency
                self._tb = None

    def log(self, step: int, epoch: int, metrics: dict[str, float]) -> None:
        if not self.enabled:
            return
        new = not self.path.exists()
        with open(self.path, "a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(["step", "epoch", "metric", "value"])
            for k, v in metrics.items():
                w.writerow([step, epoch, k, f"{float(v):.6g}"])
        if self._tb is not None:
            for k, v in metrics.items():
                self._tb.add_scalar(k, float(v), step)

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()


def setup_stage(
    fabric: L.Fabric, stage: Stage, state: LoopState
) -> dict[str, torch.optim.Optimizer]:
    """Set the stage's modules and optimisers up with Fabric and bind them to the stage.

    Each optimiser gets an :class:`OptimizerStep` over the (wrapped) modules whose parameters
    it holds, counting its skipped updates into ``state``.

    Returns:
        The Fabric-wrapped optimisers by name (what the loop checkpoints).
    """
    raw = stage.modules()
    modules = {k: fabric.setup_module(m) for k, m in raw.items()}
    names, plain = zip(*stage.optimizers().items())
    wrapped = fabric.setup_optimizers(*plain)  # one optimiser in: one out, not a tuple
    optimizers = dict(zip(names, wrapped if len(names) > 1 else (wrapped,)))
    updates = {}
    for name, optimizer in optimizers.items():
        held = {id(p) for group in optimizer.param_groups for p in group["params"]}
        updated = [modules[k] for k, m in raw.items() if any(id(p) in held for p in m.parameters())]
        updates[name] = OptimizerStep(
            fabric, name, optimizer, updated, stage.config.grad_clip, state
        )
    stage.bind(modules, updates)
    return optimizers


class StageLoop:
    """Runs training stages to completion (or until ``max_steps``), resumable.

    Args:
        fabric: the Lightning Fabric object (devices, DDP, precision).
        run: checkpoint directory.
        data: the prepared dataset (training loaders, validation loaders per corpus).
    """

    def __init__(self, fabric: L.Fabric, run: RunDir, data: TrainingData):
        self.fabric = fabric
        self.run_dir = run
        self.data = data
        self.is_main = fabric.global_rank == 0
        self.state = LoopState()
        self.stage: Stage | None = None
        self.modules: dict[str, nn.Module] = {}  # the stage's raw trainable modules
        self.optimizers: dict[str, torch.optim.Optimizer] = {}  # Fabric-wrapped
        self.best_modules: dict[str, dict] | None = None  # state dicts of the best epoch
        self.average: WeightAverage | None = None  # the moving average (ema_decay > 0)
        self._rng_to_restore: dict | None = None
        self.logger: MetricLogger | None = None

    # -- one stage, start to end -------------------------------------------------------------
    def run(self, stage: Stage, resume: bool = False) -> dict | None:
        """Set up, (resume,) train, then save ``stage``'s outputs and record its summary.

        With ``resume``, a stage that finished under the current config (:func:`is_finished`
        on its ``meta.json`` record, with its state file present) is skipped.

        Returns:
            The stage's summary (:meth:`Stage.summary`), or None when it was skipped.
        """
        cfg = stage.config
        recorded = self.recorded(stage)
        if (
            resume
            and recorded
            and self.run_dir.state_path(stage.name).is_file()
            and is_finished(
                cfg,
                epoch=int(recorded.get("epochs", 0)),
                step=int(recorded.get("step", 0)),
                bad_epochs=int(recorded.get("bad_epochs", 0)),
            )
        ):
            log.info("stage %s already finished; skipping", stage.name)
            return None
        if self.is_main:
            log.info("== stage %s ==", stage.name)
        self.stage, self.state = stage, LoopState()
        self.best_modules, self._rng_to_restore = None, None
        self.data.reset_consumed()
        self.modules = stage.modules()
        self.optimizers = setup_stage(self.fabric, stage, self.state)
        self.average = WeightAverage(self.modules, cfg.ema_decay) if cfg.ema_decay > 0 else None
        if resume:
            self.try_resume()
        self._fit()
        # the closing block
        if self.state.best_epoch >= 0 and not self.state.best_selectable:
            log.warning(
                "%s: training ended before any epoch the stage selects from (%s); restoring "
                "the best epoch overall (%d)",
                stage.name,
                stage.selection_rule,
                self.state.best_epoch + 1,
            )
        self.restore_best()
        self.write_rank_record(self.data.consumed)
        summary = stage.summary(self.state)
        if self.is_main:
            for name, module in stage.outputs().items():
                self.run_dir.save_weights(name, module)
            self.record(stage, summary)
        self.fabric.barrier()
        return summary

    def recorded(self, stage: Stage) -> dict | None:
        """The stage's summary as ``meta.json`` records it (None: never finished a run)."""
        stages = self.run_dir.meta().get("stages", {})
        if stage.part_of is None:
            return stages.get(stage.name)
        return (stages.get(stage.part_of) or {}).get(stage.name)

    def record(self, stage: Stage, summary: dict) -> None:
        """Write ``summary`` into ``meta.json`` (``stages.<name>``, or nested in ``part_of``)."""
        if stage.part_of is None:
            self.run_dir.update_stage(stage.name, summary)
            return
        parent = self.run_dir.meta().get("stages", {}).get(stage.part_of) or {}
        self.run_dir.update_stage(stage.part_of, {**parent, stage.name: summary})

    # -- state ----------------------------------------------------------------------------
    @staticmethod
    def _raw(m: nn.Module) -> nn.Module:
        return getattr(m, "module", m)

    def _snapshot(self, rng_per_rank: list[dict]) -> dict:
        s = self.state
        return {
            "loop": s.to_checkpoint(),
            "history": [{k: float(v) for k, v in h.items()} for h in s.history],
            "modules": {k: self._raw(m).state_dict() for k, m in self.modules.items()},
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "best_modules": self.best_modules or {},
            "average": self.average.state_dict() if self.average is not None else None,
            "torch_rng": rng_per_rank[0]["torch"],
            "python_rng": rng_per_rank[0]["python"],
            "rng_per_rank": rng_per_rank,
        }

    def _gather_rng(self) -> list[dict]:
        """The RNG states of every rank, in rank order (collective under DDP)."""
        mine = _rng_state()
        if self.fabric.world_size == 1:
            return [mine]
        import torch.distributed as dist

        out: list = [None] * self.fabric.world_size
        dist.all_gather_object(out, mine)
        return out

    @property
    def name(self) -> str:
        assert self.stage is not None, "no stage is running"
        return self.stage.name

    def save_checkpoint(self) -> None:
        """Write ``state/<stage>.pt`` (rank 0; every rank contributes its RNG states)."""
        rng = self._gather_rng()
        if self.is_main:
            self.run_dir.save_state(self.name, self._snapshot(rng))
        self.fabric.barrier()

    def try_resume(self) -> bool:
        """Restore the saved state of the running stage; returns False when there is none."""
        snap = self.run_dir.load_state(self.name)
        if snap is None:
            return False
        self.state.restore(snap["loop"], snap.get("history", []))
        for k, m in self.modules.items():
            self._raw(m).load_state_dict(snap["modules"][k])
        for k, o in self.optimizers.items():
            o.load_state_dict(snap["optimizers"][k])
        self.best_modules = snap.get("best_modules") or None
        if self.average is not None:
            if snap.get("average") is None:
                log.warning("%s: checkpoint has no weight average; it starts afresh", self.name)
            else:
                self.average.load_state_dict(snap["average"])
        per_rank = snap.get("rng_per_rank") or [
            {"torch": snap["torch_rng"], "python": snap["python_rng"]}
        ]
        rank = self.fabric.global_rank
        if len(per_rank) != self.fabric.world_size:
            log.warning(
                "%s: checkpoint has RNG states of %d ranks, running %d; resume is not "
                "bitwise exact",
                self.name,
                len(per_rank),
                self.fabric.world_size,
            )
        self._rng_to_restore = per_rank[rank % len(per_rank)]
        log.info(
            "%s: resumed at epoch %d, batch %d, step %d",
            self.name,
            self.state.epoch,
            self.state.batch_in_epoch,
            self.state.step,
        )
        return True

    def _restore_rng(self) -> None:
        if self._rng_to_restore is not None:
            _set_rng_state(self._rng_to_restore)
            self._rng_to_restore = None

    # -- multi-process record --------------------------------------------------------------
    def write_rank_record(self, consumed: Sequence[int]) -> None:
        """Opt-in (``GESTUREGEN_RECORD_RANKS=1``): this rank's data and weight digests.

        Writes ``RUN/ranks/<stage>.rank<r>.json`` with ``rank``, ``world_size``, ``step``,
        ``indices`` (dataset indices of the training windows this rank consumed, in order),
        ``indices_sha1``, ``trainable_sha1`` (parameters with ``requires_grad``), ``buffers_sha1``
        and ``per_module`` digests. Every rank writes its own file; nothing else is written.
        """
        if not recording_ranks():
            return
        rank = self.fabric.global_rank
        idx = [int(i) for i in consumed]
        record = {
            "stage": self.name,
            "rank": rank,
            "world_size": self.fabric.world_size,
            "step": self.state.step,
            "indices": idx,
            "indices_sha1": hashlib.sha1(np.asarray(idx, np.int64).tobytes()).hexdigest(),
            "trainable_sha1": _digest(
                (f"{k}.{n}", p)
                for k, m in self.modules.items()
                for n, p in self._raw(m).named_parameters()
                if p.requires_grad
            ),
            "buffers_sha1": _digest(
                (f"{k}.{n}", b)
                for k, m in self.modules.items()
                for n, b in self._raw(m).named_buffers()
            ),
            "per_module": {
                k: _digest((n, p) for n, p in self._raw(m).named_parameters() if p.requires_grad)
                for k, m in self.modules.items()
            },
        }
        path = self.run_dir.root / "ranks" / f"{self.name}.rank{rank}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(record), "utf-8")
        os.replace(tmp, path)

    # -- main loop ------------------------------------------------------------------------
    def _fit(self) -> LoopState:
        """Train the running stage until :func:`is_finished` (epochs, max_steps, patience)."""
        stage, s = self.stage, self.state
        assert stage is not None, "_fit() runs inside run(stage)"
        cfg = stage.config
        only = stage.annotated_only
        train_data = stage.training_data(self.data)
        steps_in_epoch = train_data.steps_per_epoch(cfg, annotated_only=only)
        if cfg.steps_per_epoch:
            steps_in_epoch = min(steps_in_epoch, cfg.steps_per_epoch)
        val_batches = self.data.val_batches(cfg, annotated_only=only)
        self.logger = MetricLogger(self.run_dir, stage.name, self.is_main)
        # a resumed stage that already reached max_steps or early stopping does nothing more
        while not s.finished(cfg):
            stage.on_epoch_start(s.epoch)
            for m in self.modules.values():
                m.train()
            batches = iter(
                train_data.train_loader(cfg, s.epoch, s.batch_in_epoch, annotated_only=only)
            )
            self._restore_rng()  # after the iterator exists, so resumed RNG streams match
            bar = tqdm(
                total=steps_in_epoch,
                initial=s.batch_in_epoch,
                leave=False,
                desc=f"{stage.name} epoch {s.epoch + 1}/{cfg.epochs}",
                disable=not self.is_main,
                dynamic_ncols=True,
            )
            t0 = time.perf_counter()
            stopped = False  # by max_steps, inside the epoch
            while s.batch_in_epoch < steps_in_epoch:
                try:
                    batch = next(batches)
                except StopIteration:
                    break
                metrics = stage.train_step(batch.to(self.fabric.device), s)
                if self.average is not None:
                    self.average.update()
                s.step += 1
                s.batch_in_epoch += 1
                bar.update(1)
                if s.step % 10 == 0 or s.batch_in_epoch == steps_in_epoch:
                    bar.set_postfix({k: f"{v:.3g}" for k, v in list(metrics.items())[:3]})
                    self.logger.log(s.step, s.epoch, {f"train/{k}": v for k, v in metrics.items()})
                if s.finished(cfg):  # within an epoch only max_steps can end the stage
                    stopped = True
                    break
                if cfg.checkpoint_every and s.step % cfg.checkpoint_every == 0:
                    self.save_checkpoint()
            bar.close()
            if stopped and s.batch_in_epoch < steps_in_epoch:
                self.save_checkpoint()  # stopped mid-epoch by max_steps: resumable from here
                break
            self._end_epoch(val_batches, t0)
            self.save_checkpoint()
        self.logger.close()
        return s

    def _end_epoch(self, val_batches: dict[str, Iterable], t0: float) -> None:
        """Validate, log, keep the best weights, count bad epochs, move to the next epoch
        (with the averaged weights in place when ``ema_decay > 0``)."""
        for m in self.modules.values():
            m.eval()
        with self.averaged():
            self._validate(val_batches, t0)

    def averaged(self) -> AbstractContextManager:
        """The averaged weights in the modules inside the block (``ema_decay > 0``)."""
        return self.average.applied() if self.average is not None else nullcontext()

    def _validate(self, val_batches: dict[str, Iterable], t0: float) -> None:
        """:meth:`_end_epoch` with the weights to judge in place."""
        stage, s = self.stage, self.state
        cfg = stage.config
        with torch.no_grad():
            val = per_corpus_mean(stage.val_step, val_batches, cfg.val_batches, self.fabric.device)
        if self.fabric.world_size > 1:  # one decision for all ranks (rank 0's numbers)
            val = self.fabric.broadcast(val, src=0)
        val_loss = float(val.get("val_loss", math.nan))
        summary = {
            "epoch": s.epoch,
            "val_loss": val_loss,
            "seconds": time.perf_counter() - t0,
            **val,
        }
        s.history.append(summary)
        self.logger.log(s.step, s.epoch, {f"val/{k}": v for k, v in val.items()})
        if self.is_main:
            log.info(
                "%s epoch %d/%d: %s",
                stage.name,
                s.epoch + 1,
                cfg.epochs,
                ", ".join(f"{k} {v:.4g}" for k, v in val.items()),
            )
        selectable = stage.selectable(s)
        if selectable and s.best_epoch >= 0 and not s.best_selectable:
            better = True  # the first selectable epoch replaces the fallback best
        elif not selectable and s.best_selectable:
            better = False
        else:
            better = val_loss < s.best_val - 1e-9 or math.isnan(s.best_val)
        if better:
            s.best_val, s.best_epoch, s.bad_epochs = val_loss, s.epoch, 0
            s.best_selectable = selectable
            s.counters_at_best = dict(s.counters)
            self.best_modules = {
                k: copy.deepcopy(self._raw(m).state_dict()) for k, m in self.modules.items()
            }
        elif selectable:  # early stopping waits for the selectable epochs
            s.bad_epochs += 1
        s.epoch += 1
        s.batch_in_epoch = 0
        if cfg.patience and s.bad_epochs >= cfg.patience:
            log.info(
                "%s: early stopping after %d epochs without improvement (best epoch %d)",
                stage.name,
                s.bad_epochs,
                s.best_epoch + 1,
            )

    def restore_best(self) -> None:
        """Load the weights of the best validation epoch into the modules."""
        if self.best_modules:
            for k, m in self.modules.items():
                self._raw(m).load_state_dict(self.best_modules[k])


def _digest(named_tensors: Iterable[tuple[str, torch.Tensor]]) -> str:
    """SHA-1 over ``name`` and raw bytes of each tensor, sorted by name."""
    h = hashlib.sha1()
    for name, t in sorted(named_tensors, key=lambda kv: kv[0]):
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _rng_state() -> dict:
    """This process's RNG states (torch CPU, CUDA if available, NumPy, Python)."""
    np_state = np.random.get_state()
    state = {
        "torch": torch.get_rng_state(),
        "python": list(_flatten_py_state(random.getstate())),
        "numpy": {
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "gauss": float(np_state[4]),
        },
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state()
    return state


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(_unflatten_py_state(state["python"]))
    if "numpy" in state:
        n = state["numpy"]
        keys = np.asarray(n["keys"].numpy(), np.uint32)
        np.random.set_state(("MT19937", keys, n["pos"], n["has_gauss"], n["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state(state["cuda"])


def _flatten_py_state(state) -> list[int]:
    version, internal, gauss = state
    return [int(version), *[int(x) for x in internal], 0 if gauss is None else 1]


def _unflatten_py_state(flat) -> tuple:
    flat = [int(x) for x in flat]
    return (flat[0], tuple(flat[1:-1]), None)
