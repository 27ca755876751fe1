"""``gesturegen train``: run the stages in dependency order on Lightning Fabric."""

from __future__ import annotations

import logging
from pathlib import Path

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.errors import UserError
from gesturegen.training.apn_stage import run_apn_stage
from gesturegen.training.codec_stage import run_codec_stage
from gesturegen.training.data import TrainingData
from gesturegen.training.embedder_stage import run_embedder_stage
from gesturegen.training.fabric_setup import make_fabric
from gesturegen.training.generator_stage import run_generator_stage
from gesturegen.training.loop import recording_ranks

log = logging.getLogger(__name__)

STAGES = {
    "codec": run_codec_stage,
    "apn": run_apn_stage,
    "embedder": run_embedder_stage,
    "generator": run_generator_stage,
}
ORDER = ("codec", "apn", "embedder", "generator")


def stages_for(name: str, cfg: ExperimentConfig) -> list[str]:
    """The stages ``--stage name`` runs (``all``: every available one in dependency order)."""
    if name == "all":
        out = [s for s in ORDER if s in STAGES]
        if not cfg.generator.use_apn:
            out.remove("apn")
        return out
    if name not in STAGES:
        known = ", ".join([*STAGES, "all"])
        raise UserError(f"unknown stage {name!r} (available: {known})")
    return [name]


def train(
    run_dir: str | Path,
    data_dir: str | Path,
    cfg: ExperimentConfig,
    stage: str = "all",
    resume: bool = False,
) -> dict:
    """Train ``stage`` (or all stages) into ``run_dir``; returns per-stage summaries."""
    from gesturegen.runtime import seed_everything

    fabric = make_fabric(cfg.train)
    data = TrainingData.open(
        data_dir, cfg, fabric.global_rank, fabric.world_size, record=recording_ranks()
    )
    run = RunDir(run_dir)
    if fabric.global_rank == 0:
        run.initialise(cfg, data_dir, data.dims())
    fabric.barrier()
    results = {}
    for name in stages_for(stage, cfg):
        seed_everything(cfg.train.seed + fabric.global_rank)
        if resume and _finished(run, name, cfg):
            log.info("stage %s already finished; skipping", name)
            continue
        if fabric.global_rank == 0:
            log.info("== stage %s ==", name)
        results[name] = STAGES[name](fabric, run, data, cfg, resume)
    return results


def _finished(run: RunDir, stage: str, cfg: ExperimentConfig) -> bool:
    """Whether ``stage`` completed under the *current* config (so ``--resume`` skips it).

    A stage stopped by ``max_steps`` is not finished for a config with a larger (or no)
    ``max_steps``: resuming continues it from its checkpoint.
    """
    info = run.meta().get("stages", {}).get(stage)
    if not info or not run.state_path(stage).is_file():
        return False
    st = getattr(cfg.train, stage)
    return (
        int(info.get("epochs", 0)) >= st.epochs
        or bool(st.patience and int(info.get("bad_epochs", 0)) >= st.patience)
        or bool(st.max_steps and int(info.get("step", 0)) >= st.max_steps)
    )
