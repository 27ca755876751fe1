"""Lightning Fabric set-up: devices, nodes, precision, DDP (also under ``torchrun``/SLURM)."""

from __future__ import annotations

import logging
import os

from gesturegen.config import TrainConfig
from gesturegen.runtime import THREADS_ENV, training_threads

__all__ = ["THREADS_ENV", "make_fabric", "training_threads"]

log = logging.getLogger(__name__)


def make_fabric(cfg: TrainConfig):
    """Create and launch a Fabric for the training config.

    Under ``torchrun`` (or SLURM) the process group comes from the environment; otherwise
    Fabric starts the extra local processes itself when ``devices > 1``. On CPU the torch
    thread count is set by :func:`~gesturegen.runtime.training_threads`.
    """
    import torch
    from lightning.fabric import Fabric

    accelerator = cfg.accelerator
    if accelerator == "auto":
        accelerator = "cuda" if torch.cuda.is_available() else "cpu"
    world = cfg.devices * cfg.num_nodes
    strategy = cfg.strategy
    if strategy == "auto" and world > 1:
        strategy = "ddp"
    precision = cfg.precision
    if accelerator == "cpu" and precision in ("16-mixed", "16-true"):
        log.warning("precision %s is not supported on CPU; using 32-true", precision)
        precision = "32-true"
    fabric = Fabric(
        accelerator=accelerator,
        devices=cfg.devices,
        num_nodes=cfg.num_nodes,
        strategy=strategy,
        precision=precision,
    )
    fabric.launch()
    if accelerator == "cpu":
        local = int(os.environ.get("LOCAL_WORLD_SIZE", cfg.devices if world > 1 else 1))
        torch.set_num_threads(training_threads(local))
    if fabric.world_size > 1 and fabric.global_rank == 0:
        log.info("distributed training: %d processes (%s)", fabric.world_size, strategy)
    os.environ.setdefault("GESTUREGEN_RANK", str(fabric.global_rank))
    return fabric
