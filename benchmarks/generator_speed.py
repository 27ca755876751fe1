"""Generator speed per 2-s chunk: FLOPs, wall time, GFLOP/s and real-time factor, before/after.

For each config (``tiny``, ``paper``; ``paper_pretrained`` when its widths differ, i.e. when
its pretrained speech/text encoders are installed) it builds the generator with random weights
(speed does not depend on training), in eval mode, and times one inference chunk of
``M + N`` frames (the pipeline's call) at batch 1 and batch 8 on the **plain** path
(``GestureGenerator.forward`` under ``torch.no_grad``, what the pipeline ran before) and on the
**fast** path (:meth:`GestureGenerator.infer`), side by side in one run, and prints:

* ``GFLOP``: FLOPs of one call (``torch.utils.flop_counter.FlopCounterMode``; matmuls,
  convolutions and attention, not elementwise ops), counted on the plain path: the counter
  does not see the fast path's oneDNN linears (its own count is printed beside the speed-up);
  the fast path also skips the small speaker-decision network;
* ``ms``: least wall time of one call, over rounds that alternate the two paths;
* ``GFLOP/s``: FLOPs / wall time;
* ``x rt``: real-time factor, seconds of motion produced per second of compute (a chunk
  advances ``N`` frames, i.e. ``N / fps`` s, per stream; at batch 8 the figure counts all 8);
* ``max|diff|``: the largest absolute difference between the two paths' motion on the same
  inputs (labels, words and pretrained features set);
* with one torch thread on a machine of two or more CPUs the fast path runs on two lanes
  (:mod:`gesturegen.modules.lanes`); a third row, ``1 lane``, times it with the second lane
  switched off;
* the GFLOP/s of a 2048^3 fp32 matmul measured in the same run (the machine's reference).

Timings on a shared machine vary from run to run: compare the ratios of one run.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/generator_speed.py [--threads 2]
        [--configs tiny paper paper_pretrained] [--batches 1 8] [--repeats 30] [--profile]

``--profile`` also prints the ``torch.profiler`` table (self CPU time per op) of both paths
of the paper config at batch 1.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from functools import partial

# Before torch loads OpenMP: spinning worker threads distort timings on a shared machine.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import torch  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from gesturegen.config import ExperimentConfig, load_config  # noqa: E402
from gesturegen.data.features.audio import feature_dim  # noqa: E402
from gesturegen.data.windows import WindowLayout  # noqa: E402
from gesturegen.dims import ModelDims  # noqa: E402
from gesturegen.models import builders  # noqa: E402
from gesturegen.models.generator import GeneratorInputs, GestureGenerator  # noqa: E402
from gesturegen.modules import lanes  # noqa: E402

N_SPEAKERS = 4
ROUNDS = 3  # timing rounds, alternating the two paths


def pretrained_widths(cfg: ExperimentConfig) -> dict[str, int]:
    """``{"text_feature_dim": D, "speech_feature_dim": D}`` of the config's encoders (the
    installed models are loaded to read them); empty when it has none or they are missing."""
    if not (cfg.data.speech_encoder_path or cfg.data.text_encoder_path):
        return {}
    try:
        from gesturegen.data.features.pretrained_cache import DIM_KEYS, PretrainedFeatures

        found = PretrainedFeatures.from_config(cfg.data, use_cache=False)
    except Exception as exc:  # noqa: BLE001 - an optional extra; say why and go on
        print(f"{cfg.name}: pretrained encoders unavailable ({type(exc).__name__}: {exc})")
        return {}
    return {} if found is None else {DIM_KEYS[k]: d for k, d in found.dims.items()}


def build(name: str, seed: int = 0) -> tuple[GestureGenerator, ExperimentConfig, ModelDims]:
    """The generator of a packaged config with random weights, in eval mode."""
    cfg = load_config(name)
    dims = ModelDims.from_config(
        cfg,
        audio_feature_dim=feature_dim(cfg.data),
        vocab_size=cfg.data.max_vocab + 2,
        n_speakers=N_SPEAKERS,
        **pretrained_widths(cfg),
    )
    torch.manual_seed(seed)
    gen = builders.build_fresh_generator(cfg, dims)
    return gen.eval(), cfg, dims


def random_inputs(
    cfg: ExperimentConfig, dims: ModelDims, batch: int, seed: int = 0
) -> GeneratorInputs:
    """One inference chunk of ``M + N`` frames for ``batch`` streams (random, valid values).

    Shapes as in :class:`GeneratorInputs`; labels mix unannotated (-1), "none" (0) and class
    entries; pretrained features are given iff the generator reads them.
    """
    g = torch.Generator().manual_seed(seed)
    lay = WindowLayout.from_config(cfg.data)
    t, r = lay.window_frames, lay.audio_frames_per_motion_frame
    labels = torch.empty(batch, len(dims.label_groups), t)
    for row, group in enumerate(dims.label_groups):
        if group.categorical:
            labels[:, row] = torch.randint(-1, group.n_classes + 1, (batch, t), generator=g)
        else:
            labels[:, row] = torch.rand(batch, t, generator=g)
    labels[:, :, : t // 4] = -1.0  # a stretch without annotation
    return GeneratorInputs(
        seed=torch.randn(batch, lay.seed_frames, dims.n_joints, 3, generator=g),
        audio_features=torch.randn(batch, t * r, dims.audio_feature_dim, generator=g),
        words=torch.randint(0, dims.vocab_size, (batch, t), generator=g),
        labels=labels,
        speaker=torch.randint(0, dims.n_speakers, (batch,), generator=g),
        audio=0.1 * torch.randn(batch, lay.audio_samples, generator=g),
        text_features=(
            torch.randn(batch, t, dims.text_feature_dim, generator=g)
            if dims.text_feature_dim
            else None
        ),
        speech_features=(
            torch.randn(batch, t, dims.speech_feature_dim, generator=g)
            if dims.speech_feature_dim
            else None
        ),
    )


def plain(gen: GestureGenerator, inputs: GeneratorInputs) -> torch.Tensor:
    """The pipeline's call before the fast path: ``forward`` under ``no_grad``."""
    with torch.no_grad():
        return gen(inputs).motion


def fast(gen: GestureGenerator, inputs: GeneratorInputs) -> torch.Tensor:
    """The fast inference path (two lanes where :func:`lanes.active`)."""
    return gen.infer(inputs)


def fast_one_lane(gen: GestureGenerator, inputs: GeneratorInputs) -> torch.Tensor:
    """The fast inference path with the second lane switched off (:func:`lanes.allowed`)."""
    with lanes.allowed(False):
        return gen.infer(inputs)


def best_ms(fn, repeats: int, warmup: int = 2) -> float:
    """Least wall time of ``repeats`` calls of ``fn()`` in milliseconds (the least is the
    figure that other users' load on a shared machine disturbs least)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000.0 * min(times)


def count_flops(fn) -> int:
    """FLOPs of one call of ``fn`` (matmuls, convolutions, attention)."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def matmul_gflops(n: int = 2048, repeats: int = 5) -> float:
    """GFLOP/s of an ``n^3`` fp32 matmul on this machine now."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    ms = best_ms(lambda: a @ b, repeats, warmup=1)
    return 2 * n**3 / (ms / 1000.0) / 1e9


def bench(name: str, batches: list[int], repeats: int) -> None:
    gen, cfg, dims = build(name)
    lay = WindowLayout.from_config(cfg.data)
    seconds = lay.gen_frames / lay.fps  # motion a chunk advances per stream
    params = builders.count_parameters(gen)["trainable"] / 1e6
    print(
        f"\n{name}: {params:.1f} M trainable parameters, chunk {lay.window_frames} frames "
        f"({seconds:.1f} s new per stream), text/speech features "
        f"{dims.text_feature_dim}/{dims.speech_feature_dim}"
    )
    print(
        f"{'config':17s} {'B':>2s} {'path':6s} {'GFLOP':>7s} {'ms':>8s} {'GFLOP/s':>8s} "
        f"{'x rt':>7s}  {'matmul GFLOP/s':>14s}  max|diff|"
    )
    for b in batches:
        inputs = random_inputs(cfg, dims, b, seed=b)
        diff = (plain(gen, inputs) - fast(gen, inputs)).abs().max().item()
        ref = matmul_gflops()
        paths = {"before": partial(plain, gen, inputs), "after": partial(fast, gen, inputs)}
        if lanes.active():  # the same fast path on one lane, for the lanes' share
            paths["1 lane"] = partial(fast_one_lane, gen, inputs)
        # the work of a chunk: the plain path's count (FlopCounterMode does not see the fast
        # path's oneDNN linears, so its own count is lower than the work it does)
        work = count_flops(paths["before"])
        seen = count_flops(paths["after"])
        # alternate the paths in rounds (the other users' load moves); keep each one's best
        ms = {path: float("inf") for path in paths}
        for _ in range(ROUNDS):
            for path, fn in paths.items():
                ms[path] = min(ms[path], best_ms(fn, max(1, repeats // ROUNDS)))
        for path in paths:
            print(
                f"{name:17s} {b:2d} {path:6s} {work / 1e9:7.3f} {ms[path]:8.2f} "
                f"{work / 1e9 / (ms[path] / 1000):8.1f} "
                f"{b * seconds / (ms[path] / 1000):7.1f}  {ref:14.1f}  {diff:.2e}"
            )
        print(
            f"{name:17s} {b:2d} speed-up after/before: {ms['before'] / ms['after']:.2f}x "
            f"(FlopCounterMode sees {seen / 1e9:.3f} GFLOP of the fast path: not its oneDNN "
            "linears)"
        )


def profile(name: str, rows: int = 25) -> None:
    """Print the profiler's self-CPU table of both paths at batch 1."""
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as run_profile

    gen, cfg, dims = build(name)
    inputs = random_inputs(cfg, dims, 1)
    for path, fn in (("before", plain), ("after", fast)):
        for _ in range(3):
            fn(gen, inputs)
        with run_profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(10):
                fn(gen, inputs)
        print(f"\nprofile {name} B=1 {path} (10 calls)")
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=["tiny", "paper", "paper_pretrained"])
    parser.add_argument("--batches", nargs="+", type=int, default=[1, 8])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    torch.set_num_threads(args.threads)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"{2 if lanes.active() else 1} lane(s) (gesturegen.modules.lanes; machine shared)"
    )
    for name in args.configs:
        bench(name, args.batches, args.repeats)
    if args.profile:
        profile("paper")


if __name__ == "__main__":
    main()
