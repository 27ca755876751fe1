"""``gesturegen train``: run the stages in dependency order on Lightning Fabric."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.errors import UserError
from gesturegen.models.builders import guide_names
from gesturegen.training.apn_stage import ApnStage
from gesturegen.training.codec_stage import CodecStage
from gesturegen.training.control_term import control_on
from gesturegen.training.data import TrainingData
from gesturegen.training.embedder_stage import EmbedderStage, GuideStage, RecognizerStage
from gesturegen.training.fabric_setup import make_fabric
from gesturegen.training.generator_stage import GeneratorStage
from gesturegen.training.loop import StageLoop, recording_ranks
from gesturegen.training.stage import Stage

if TYPE_CHECKING:
    import lightning as L

log = logging.getLogger(__name__)

STAGES = ("codec", "apn", "embedder", "generator")  # `--stage` names, in dependency order


def stages_for(name: str, cfg: ExperimentConfig) -> list[str]:
    """The stages ``--stage name`` runs (``all``: every available one in dependency order)."""
    if name == "all":
        out = list(STAGES)
        if not cfg.generator.use_apn:
            out.remove("apn")
        return out
    if name not in STAGES:
        known = ", ".join([*STAGES, "all"])
        raise UserError(f"unknown stage {name!r} (available: {known})")
    return [name]


def loop_stages(
    name: str, fabric: L.Fabric, run: RunDir, data: TrainingData, cfg: ExperimentConfig
) -> Iterator[Stage]:
    """The loop stages of ``--stage name``, each built only once the one before has run.

    Lazily, so that every stage is built from the RNG state its predecessor left (its
    initial weights do not depend on whether a later stage exists).

    Raises:
        UserError: a stage's inputs are missing (an earlier stage's weights, annotations).
    """
    if name == "codec":
        yield CodecStage(fabric, data, cfg)
    elif name == "apn":
        yield ApnStage(fabric, run, data, cfg)
    elif name == "embedder":
        yield EmbedderStage(fabric, data, cfg)
        if data.has_annotated("train"):
            yield RecognizerStage(fabric, data, cfg)
            if control_on(cfg):  # the generator's control term reads them
                for k in range(cfg.recognizer.guides):
                    yield GuideStage(fabric, data, cfg, k)
        else:
            log.info(
                "embedder stage: no annotated corpus in the training split; the label "
                "recogniser is skipped (control accuracy will not be reported)"
            )
    elif name == "generator":
        yield GeneratorStage.from_run(fabric, run, data, cfg)
    else:
        raise UserError(f"unknown stage {name!r}")


def _open(
    run_dir: str | Path, data_dir: str | Path, cfg: ExperimentConfig, resume: bool
) -> tuple[L.Fabric, TrainingData, RunDir]:
    """The Fabric, the training data of this rank and the run directory, checked for reuse
    (:meth:`RunDir.check_reuse`, on every rank: all refuse together)."""
    fabric = make_fabric(cfg.train)
    data = TrainingData.open(
        data_dir, cfg, fabric.global_rank, fabric.world_size, record=recording_ranks()
    )
    run = RunDir(run_dir)
    run.check_reuse(cfg, data_dir, resume)
    return fabric, data, run


def train(
    run_dir: str | Path,
    data_dir: str | Path,
    cfg: ExperimentConfig,
    stage: str = "all",
    resume: bool = False,
) -> dict:
    """Train ``stage`` (or all stages) into ``run_dir``.

    With ``resume``, stages that finished under the current config are skipped and an
    interrupted one continues exactly where its last checkpoint left it.

    Raises:
        UserError: the run holds stages trained on another dataset, or (``resume``) under
            another config (:meth:`RunDir.check_reuse`).

    Returns:
        ``{stage: summary}`` of the stages that ran, as ``meta.json`` records them.
    """
    from gesturegen.runtime import seed_everything

    for key in ("corpus", "guide_corpus"):  # checked before any stage trains
        folder = getattr(cfg.recognizer, key)
        if folder and stage in ("all", "embedder") and not Path(folder).is_dir():
            raise UserError(f"recognizer.{key}: {folder} is not a corpus folder")
    fabric, data, run = _open(run_dir, data_dir, cfg, resume)
    if fabric.global_rank == 0:
        run.initialise(cfg, data_dir, data.dims())
    fabric.barrier()
    loop = StageLoop(fabric, run, data)
    results = {}
    for name in stages_for(stage, cfg):
        seed_everything(cfg.train.seed + fabric.global_rank)
        ran = [loop.run(s, resume) is not None for s in loop_stages(name, fabric, run, data, cfg)]
        if any(ran):
            results[name] = run.meta()["stages"][name]
    return results


def train_guide(
    run_dir: str | Path, data_dir: str | Path, cfg: ExperimentConfig, only_missing: bool = False
) -> dict[str, dict | None]:
    """Train only the guide recognisers (``loss.control > 0``; with ``only_missing`` those the
    run lacks) into a run whose other stages are kept, e.g. to retrain a generator with the control term on an
    earlier run's codec, aPN, embedder and recogniser (``benchmarks/control_seeds.py
    --reuse-stages``). The k-th guide (0-based, of ``recognizer.guides``) is seeded with
    ``train.seed + 1 + k`` (not the recogniser's draw), so the recognisers differ.

    Raises:
        UserError: the run's stages were trained on another dataset, or the training split
            has no annotated corpus.

    Returns:
        By guide name, its summary as ``meta.json`` records it under
        ``stages.embedder.NAME`` (only the guides it trained).
    """
    from gesturegen.runtime import seed_everything

    fabric, data, run = _open(run_dir, data_dir, cfg, resume=False)
    if not data.has_annotated("train"):
        raise UserError(f"{data_dir}: no annotated corpus in the training split; no guide")
    out = {}
    for k, name in enumerate(guide_names(cfg.recognizer.guides)):
        if only_missing and run.has_weights(name):
            continue
        seed_everything(cfg.train.seed + 1 + k + fabric.global_rank)
        out[name] = StageLoop(fabric, run, data).run(GuideStage(fabric, data, cfg, k))
    return out
