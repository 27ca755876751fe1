"""``gesturegen train``: train the model stages into a checkpoint directory."""

from __future__ import annotations

import argparse
import logging

from gesturegen.config import load_config

NAME = "train"
HELP = "train the stages (codec, apn, embedder, generator) on a prepared dataset"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", metavar="RUN", help="checkpoint directory to create or resume")
    p.add_argument("--data", required=True, help="prepared dataset (gesturegen prepare)")
    p.add_argument("--config", help="experiment YAML (e.g. configs/tiny.yaml)")
    p.add_argument(
        "--stage", default="all", help="codec | apn | embedder | generator | all (default)"
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted run exactly")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. train.generator.lr=1e-4",
    )
    p.add_argument("--devices", type=int, help="devices per node (Fabric)")
    p.add_argument("--num-nodes", type=int, help="number of nodes (Fabric)")
    p.add_argument("--precision", help="Fabric precision, e.g. 32-true, bf16-mixed")
    p.add_argument("--accelerator", help="cpu | cuda | auto")


def run(args: argparse.Namespace) -> int:
    from gesturegen.training.run import train

    sets = list(args.set)
    for flag, key in (
        ("devices", "train.devices"),
        ("num_nodes", "train.num_nodes"),
        ("precision", "train.precision"),
        ("accelerator", "train.accelerator"),
    ):
        value = getattr(args, flag)
        if value is not None:
            sets.append(f"{key}={value}")
    cfg = load_config(args.config, sets)
    results = train(args.run, args.data, cfg, args.stage, args.resume)
    for name, info in results.items():
        log.info(
            "stage %s: %d steps, best epoch %d, best val loss %.4g",
            name,
            info["step"],
            info["best_epoch"],
            info["best_val_loss"],
        )
    log.info("checkpoint: %s", args.run)
    return 0
