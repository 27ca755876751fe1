"""Generator training-step throughput and parameter counts for the tiny and paper configs.

Usage::

    python benchmarks/train_step.py [--configs tiny paper]
        [--batch N] [--warmup 2] [--steps 3] [--threads 0] [--device cpu]

For every config: builds the frozen codecs and aPN, the generator and the critic exactly as the
generator stage does (``gesturegen.models.builders``), prints the parameter count of every
sub-network, then times full generator-stage steps (``training.generator_stage.GeneratorStage.step``
with the critic update and the adversarial term on) on a batch of real-shaped random tensors:
a few warm-up steps, then timed steps. One line per figure. For the paper config this also
shows that the full-size model builds and runs forward/backward on CPU.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from gesturegen.config import ExperimentConfig, load_config
from gesturegen.data.batch import GestureBatch
from gesturegen.data.features.audio import feature_dim
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.normalization import Normalizer
from gesturegen.data.windows import window_audio_samples
from gesturegen.dims import ModelDims
from gesturegen.labels import load_schema
from gesturegen.models import builders
from gesturegen.skeleton import UPPER_BODY, positions_to_directions, template_pose
from gesturegen.training.fabric_setup import training_threads
from gesturegen.training.generator_stage import GeneratorStage
from gesturegen.training.loop import setup_stage
from gesturegen.training.state import LoopState

ROOT = Path(__file__).resolve().parents[1]
# the reference generator's trainable size: ~75 M in its README, 70-80 M estimated from its
# layer sizes (reference-implementation.md 2.8); compared against the range 75-85 M
REFERENCE_GENERATOR = (75e6, 85e6)
N_SPEAKERS = 8  # speaker table of the random batch (id 0 = unknown)


def bench_dims(cfg: ExperimentConfig) -> ModelDims:
    """Dims of a dataset prepared with ``cfg`` (full vocabulary, a few speakers)."""
    return ModelDims.from_config(
        cfg,
        audio_feature_dim=feature_dim(cfg.data),
        vocab_size=cfg.data.max_vocab + 2,
        n_speakers=N_SPEAKERS,
        n_joints=UPPER_BODY.n_joints,
    )


def random_batch(cfg: ExperimentConfig, dims: ModelDims, b: int, seed: int = 0) -> GestureBatch:
    """A real-shaped batch: unit-normal motion, speech-level audio, valid label values.

    Shapes follow ``gesturegen.data.batch``: motion ``(B, T, J, 3)``, audio ``(B, S)``,
    audio_features ``(B, T * r, F)``, onsets ``(B, T * r)``, words ``(B, T)``, labels
    ``(B, G, T)`` (half the samples annotated, the rest ``-1``), speaker/corpus ``(B,)``.
    """
    g = torch.Generator().manual_seed(seed)
    t, r = dims.window_frames, dims.audio_frames_per_frame
    labels = torch.full((b, len(dims.label_groups), t), -1.0)
    for row, group in enumerate(dims.label_groups):
        if group.categorical:
            values = torch.randint(0, group.n_classes + 1, (b, t), generator=g).float()
        else:
            values = torch.rand(b, t, generator=g)
        labels[: b // 2 + 1, row] = values[: b // 2 + 1]
    annotated = torch.zeros(b, dtype=torch.bool)
    annotated[: b // 2 + 1] = True
    return GestureBatch(
        motion=torch.randn(b, t, dims.n_joints, 3, generator=g),
        audio=0.1 * torch.randn(b, window_audio_samples(cfg.data), generator=g),
        audio_features=torch.randn(b, t * r, dims.audio_feature_dim, generator=g),
        onsets=(torch.rand(b, t * r, generator=g) < 0.1).float(),
        words=torch.randint(0, dims.vocab_size, (b, t), generator=g),
        labels=labels,
        speaker=torch.randint(1, dims.n_speakers, (b,), generator=g),
        corpus=annotated.long() ^ 1,
        annotated=annotated,
    )


def build_all(cfg: ExperimentConfig, dims: ModelDims) -> dict[str, torch.nn.Module]:
    """Frozen codec, audio codec and aPN, then generator and critic (as the stage builds them)."""
    codec = builders.build_codec(cfg, dims).freeze()
    audio_codec = (
        builders.build_audio_codec(cfg, dims).freeze() if cfg.generator.use_audio_codec else None
    )
    predictor = None
    if cfg.generator.use_apn:
        predictor = builders.build_apn(cfg, dims, codec).freeze()
    out = {
        "codec": codec,
        "audio_codec": audio_codec,
        "apn": predictor,
        "generator": builders.build_generator(cfg, dims, codec, predictor, audio_codec),
        "critic": builders.build_critic(cfg, dims),
    }
    return {k: v for k, v in out.items() if v is not None}


def print_counts(name: str, modules: dict[str, torch.nn.Module]) -> int:
    """One line per sub-network; returns the generator's trainable parameter count.

    The generator's own children get a line each; its frozen injected modules (codec, aPN,
    audio codec) are reported once under their own names.
    """
    frozen = set(modules["generator"].frozen_modules())  # its direct frozen children
    for mod_name, module in modules.items():
        counts = builders.count_parameters(module)
        for part, n in counts.items():
            if part in ("total", "trainable"):
                label = f"{mod_name} ({part})"
            elif mod_name == "generator" and part not in frozen:
                label = f"{mod_name}.{part}"
            else:
                continue
            print(f"{name:6s} params {label:34s} {n:>12,d}")
    return builders.count_parameters(modules["generator"])["trainable"]


def time_steps(
    name: str,
    cfg: ExperimentConfig,
    dims: ModelDims,
    modules: dict,
    batch_size: int,
    warmup: int,
    steps: int,
    device: str,
) -> float:
    """Samples per second of full generator-stage steps (critic update + adversarial term).

    Raises:
        ValueError: fewer than one warm-up or timed step.
        RuntimeError: a warm-up step gave non-finite losses.
    """
    from lightning.fabric import Fabric

    if warmup < 1 or steps < 1:
        raise ValueError("need at least one warm-up and one timed step")

    fabric = Fabric(accelerator=device, devices=1, precision=cfg.train.precision)
    generator, critic = modules["generator"], modules["critic"]
    mean = positions_to_directions(template_pose()).astype(np.float32)
    space = MotionSpace(Normalizer(mean, np.full_like(mean, 0.1))).as_module()
    stage = GeneratorStage(fabric, cfg, generator, critic, space)
    setup_stage(fabric, stage, LoopState())  # as the training loop sets a stage up
    batch = random_batch(cfg, dims, batch_size)
    generator.train()
    critic.train()
    t0 = time.perf_counter()
    for _ in range(warmup):
        metrics = stage.step(batch.to(fabric.device), adversarial=True)
    first = time.perf_counter() - t0
    if not all(np.isfinite(v) for v in metrics.values()):
        raise RuntimeError(f"{name}: non-finite training metrics {metrics}")
    if device == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(steps):
        stage.step(batch.to(fabric.device), adversarial=True)
    if device == "cuda":
        torch.cuda.synchronize()
    elapsed = time.perf_counter() - t0
    rate = batch_size * steps / elapsed
    print(f"{name:6s} warm-up {warmup} step(s) (forward+backward, critic on): {first:.2f} s")
    print(
        f"{name:6s} generator step with critic: {rate:.2f} samples/s "
        f"({elapsed / steps:.3f} s/step, batch {batch_size}, {steps} timed steps, "
        f"{torch.get_num_threads()} thread(s), {device})"
    )
    return rate


def time_recognizer(
    name: str, cfg: ExperimentConfig, windows: int, warmup: int, steps: int, device: str
) -> None:
    """Times label-recogniser training steps (forward, backward, Adam) on random directions of
    ``windows`` training windows; prints one line."""
    schema = load_schema()
    recognizer = builders.build_recognizer(cfg, UPPER_BODY.n_joints, schema).to(device)
    optimizer = torch.optim.Adam(recognizer.parameters(), lr=1e-3)
    frames = cfg.data.seed_frames + cfg.data.gen_frames
    motion = torch.randn(windows, frames, UPPER_BODY.n_joints, 3, device=device)

    def step() -> None:
        loss = sum(logits.float().mean() for logits in recognizer(motion))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    for _ in range(warmup):
        step()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    seconds = (time.perf_counter() - start) / max(steps, 1)
    print(
        f"{name} recogniser step: {seconds:.3f} s/step ({windows} windows, {steps} timed steps, "
        f"{torch.get_num_threads()} thread(s), {device})"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--configs",
        nargs="+",
        default=["tiny", "paper"],
        help="packaged config names or YAML paths",
    )
    p.add_argument("--batch", type=int, default=0, help="batch size (0: the config's)")
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument(
        "--threads",
        type=int,
        default=0,
        help="torch threads (0: what `gesturegen train` uses on CPU)",
    )
    p.add_argument("--device", default="cpu", help="cpu | cuda")
    p.add_argument(
        "--recognizer",
        action="store_true",
        help="also time label-recogniser steps (its batch, twice with recognizer.mirror)",
    )
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    elif args.device == "cpu":
        torch.set_num_threads(training_threads())
    load_schema()
    for path in args.configs:
        cfg = load_config(path)
        name = cfg.name
        torch.manual_seed(cfg.train.seed)
        dims = bench_dims(cfg)
        modules = build_all(cfg, dims)
        n_gen = print_counts(name, modules)
        low, high = REFERENCE_GENERATOR
        print(
            f"{name:6s} generator trainable {n_gen / 1e6:.2f} M vs reference ~{low / 1e6:.0f}-"
            f"{high / 1e6:.0f} M ({n_gen / ((low + high) / 2):.2f}x the midpoint)"
        )
        batch = args.batch or cfg.train.generator.batch_size
        time_steps(name, cfg, dims, modules, batch, args.warmup, args.steps, args.device)
        if args.recognizer:
            rec_batch = cfg.train.recognizer.batch_size * (2 if cfg.recognizer.mirror else 1)
            time_recognizer(name, cfg, rec_batch, args.warmup, args.steps, args.device)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
