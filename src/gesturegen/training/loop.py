"""The shared training loop: epochs, per-corpus validation, early stopping, checkpoints, resume.

Every stage (codec, apn, generator, ...) gives the loop a ``train_step`` and a ``validate``
function; the loop owns the step counter, the schedule of checkpoints, metric logging (CSV +
TensorBoard), early stopping with restore of the best epoch, and exact resume: model and
optimiser states, epoch, batch offset inside the epoch (the sampler skips what was consumed)
and the torch (CPU and CUDA), NumPy and Python RNG states of every rank are saved every
``checkpoint_every`` steps.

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
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from gesturegen.checkpoint import RunDir
from gesturegen.config import StageConfig

log = logging.getLogger(__name__)

RECORD_ENV = "GESTUREGEN_RECORD_RANKS"  # "1": every rank writes RUN/ranks/<stage>.rank<r>.json


def recording_ranks() -> bool:
    """Whether the opt-in per-rank record (``GESTUREGEN_RECORD_RANKS=1``) is on."""
    return os.environ.get(RECORD_ENV, "") not in ("", "0")


@dataclass
class LoopState:
    epoch: int = 0  # current epoch (0-based)
    batch_in_epoch: int = 0  # batches of `epoch` already consumed
    step: int = 0  # optimiser steps done
    best_val: float = math.inf
    best_epoch: int = -1
    bad_epochs: int = 0
    history: list[dict] = field(default_factory=list)  # per-epoch validation summaries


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


class StageLoop:
    """Runs one stage to completion (or until ``max_steps``), resumable.

    Args:
        fabric: the Lightning Fabric object (devices, DDP, precision).
        run: checkpoint directory.
        stage: stage name (``codec``, ``apn``, ``generator``...).
        cfg: the stage's optimisation config.
        modules: trainable modules by weight-file name (saved as ``<name>.safetensors``).
        optimizers: optimisers by name.
    """

    def __init__(
        self,
        fabric,
        run: RunDir,
        stage: str,
        cfg: StageConfig,
        modules: dict[str, torch.nn.Module],
        optimizers: dict[str, torch.optim.Optimizer],
    ):
        self.fabric = fabric
        self.run = run
        self.stage = stage
        self.cfg = cfg
        self.modules = modules
        self.optimizers = optimizers
        self.state = LoopState()
        self.is_main = fabric.global_rank == 0
        self.logger = MetricLogger(run, stage, self.is_main)

    # -- state ----------------------------------------------------------------------------
    def _raw(self, m: torch.nn.Module) -> torch.nn.Module:
        return getattr(m, "module", m)

    def _snapshot(self, rng_per_rank: list[dict]) -> dict:
        s = self.state
        return {
            "loop": {
                "epoch": s.epoch,
                "batch_in_epoch": s.batch_in_epoch,
                "step": s.step,
                "best_val": s.best_val,
                "best_epoch": s.best_epoch,
                "bad_epochs": s.bad_epochs,
            },
            "history": [{k: float(v) for k, v in h.items()} for h in s.history],
            "modules": {k: self._raw(m).state_dict() for k, m in self.modules.items()},
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "best_modules": getattr(self, "_best_modules", None) or {},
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

    def save_checkpoint(self) -> None:
        """Write ``state/<stage>.pt`` (rank 0; every rank contributes its RNG states)."""
        rng = self._gather_rng()
        if self.is_main:
            self.run.save_state(self.stage, self._snapshot(rng))
        self.fabric.barrier()

    def try_resume(self) -> bool:
        """Restore the saved state of this stage; returns False when there is none."""
        snap = self.run.load_state(self.stage)
        if snap is None:
            return False
        loop = snap["loop"]
        self.state = LoopState(
            epoch=int(loop["epoch"]),
            batch_in_epoch=int(loop["batch_in_epoch"]),
            step=int(loop["step"]),
            best_val=float(loop["best_val"]),
            best_epoch=int(loop["best_epoch"]),
            bad_epochs=int(loop["bad_epochs"]),
            history=list(snap.get("history", [])),
        )
        for k, m in self.modules.items():
            self._raw(m).load_state_dict(snap["modules"][k])
        for k, o in self.optimizers.items():
            o.load_state_dict(snap["optimizers"][k])
        self._best_modules = snap.get("best_modules") or None
        per_rank = snap.get("rng_per_rank") or [
            {"torch": snap["torch_rng"], "python": snap["python_rng"]}
        ]
        rank = self.fabric.global_rank
        if len(per_rank) != self.fabric.world_size:
            log.warning(
                "%s: checkpoint has RNG states of %d ranks, running %d; resume is not "
                "bitwise exact",
                self.stage,
                len(per_rank),
                self.fabric.world_size,
            )
        self._rng_to_restore = per_rank[rank % len(per_rank)]
        log.info(
            "%s: resumed at epoch %d, batch %d, step %d",
            self.stage,
            self.state.epoch,
            self.state.batch_in_epoch,
            self.state.step,
        )
        return True

    def _restore_rng(self) -> None:
        pending = getattr(self, "_rng_to_restore", None)
        if pending is not None:
            _set_rng_state(pending)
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
            "stage": self.stage,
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
        path = self.run.root / "ranks" / f"{self.stage}.rank{rank}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(record), "utf-8")
        os.replace(tmp, path)

    # -- main loop ------------------------------------------------------------------------
    def fit(
        self,
        make_batches: Callable[[int, int], Iterable],
        steps_in_epoch: int,
        train_step: Callable[[object, LoopState], dict[str, float]],
        validate: Callable[[], dict[str, float]],
        on_epoch_start: Callable[[int], None] | None = None,
    ) -> LoopState:
        """Train until the epoch budget, ``max_steps`` or early stopping ends the stage.

        Args:
            make_batches: ``(epoch, start_batch) -> iterable`` of batches of that epoch,
                skipping the first ``start_batch`` ones (resume).
            steps_in_epoch: batches per epoch.
            train_step: one optimisation step; returns scalar metrics to log.
            validate: returns metrics including ``val_loss`` (already averaged per corpus).
            on_epoch_start: hook (dropout schedule, ...).
        """
        cfg, s = self.cfg, self.state
        if cfg.steps_per_epoch:
            steps_in_epoch = min(steps_in_epoch, cfg.steps_per_epoch)
        # a resumed stage that already reached max_steps or early stopping does nothing more
        stop = bool(cfg.max_steps and s.step >= cfg.max_steps) or bool(
            cfg.patience and s.bad_epochs >= cfg.patience
        )
        while s.epoch < cfg.epochs and not stop:
            if on_epoch_start is not None:
                on_epoch_start(s.epoch)
            for m in self.modules.values():
                m.train()
            batches = iter(make_batches(s.epoch, s.batch_in_epoch))
            self._restore_rng()  # after the iterator exists, so resumed RNG streams match
            bar = tqdm(
                total=steps_in_epoch,
                initial=s.batch_in_epoch,
                leave=False,
                desc=f"{self.stage} epoch {s.epoch + 1}/{cfg.epochs}",
                disable=not self.is_main,
                dynamic_ncols=True,
            )
            t0 = time.perf_counter()
            while s.batch_in_epoch < steps_in_epoch:
                try:
                    batch = next(batches)
                except StopIteration:
                    break
                metrics = train_step(batch, s)
                s.step += 1
                s.batch_in_epoch += 1
                bar.update(1)
                if s.step % 10 == 0 or s.batch_in_epoch == steps_in_epoch:
                    bar.set_postfix({k: f"{v:.3g}" for k, v in list(metrics.items())[:3]})
                    self.logger.log(s.step, s.epoch, {f"train/{k}": v for k, v in metrics.items()})
                if cfg.max_steps and s.step >= cfg.max_steps:
                    stop = True
                    break
                if cfg.checkpoint_every and s.step % cfg.checkpoint_every == 0:
                    self.save_checkpoint()
            bar.close()
            if s.batch_in_epoch < steps_in_epoch and stop:
                self.save_checkpoint()  # stopped mid-epoch by max_steps: resumable from here
                break
            for m in self.modules.values():
                m.eval()
            with torch.no_grad():
                val = validate()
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
                    self.stage,
                    s.epoch + 1,
                    cfg.epochs,
                    ", ".join(f"{k} {v:.4g}" for k, v in val.items()),
                )
            if val_loss < s.best_val - 1e-9 or math.isnan(s.best_val):
                s.best_val, s.best_epoch, s.bad_epochs = val_loss, s.epoch, 0
                self._best_modules = {
                    k: copy.deepcopy(self._raw(m).state_dict()) for k, m in self.modules.items()
                }
            else:
                s.bad_epochs += 1
            s.epoch += 1
            s.batch_in_epoch = 0
            if cfg.patience and s.bad_epochs >= cfg.patience:
                log.info(
                    "%s: early stopping after %d epochs without improvement (best epoch %d)",
                    self.stage,
                    s.bad_epochs,
                    s.best_epoch + 1,
                )
                stop = True
            if cfg.max_steps and s.step >= cfg.max_steps:
                stop = True
            self.save_checkpoint()
        self.logger.close()
        return s

    def restore_best(self) -> None:
        """Load the weights of the best validation epoch into the modules."""
        best = getattr(self, "_best_modules", None)
        if best:
            for k, m in self.modules.items():
                self._raw(m).load_state_dict(best[k])

    @property
    def finished(self) -> bool:
        s, cfg = self.state, self.cfg
        return (
            s.epoch >= cfg.epochs
            or (cfg.patience and s.bad_epochs >= cfg.patience)
            or bool(cfg.max_steps and s.step >= cfg.max_steps)
        )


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
