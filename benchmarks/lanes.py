"""Where the paper generator's two lanes spend their time (``gesturegen.modules.lanes``).

Builds the paper-size generator (random weights, batch 1, one torch thread) and prints:

* for the fastest of ``--repeats`` calls of ``GestureGenerator.infer``, every
  ``lanes.run_pair`` in call order: the time of lane 1 (the calling thread), of lane 2 (the
  worker) and the pair's wall time, so the imbalance and the waiting show;
* the conditions' first lane (every condition but the audio codec) alone, beside the audio
  codec on the worker (the lanes as they run), and beside a GIL-free 1024^2 matrix product on
  the worker (the same work without Python between operators): the share the GIL takes;
* with ``--widths``, tiny-config generators at those backbone widths on one lane and on two
  (``lanes.MIN_WIDTH`` lifted for the measurement): where two lanes start to pay.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/lanes.py [--repeats 20] [--widths 64 128 256 384]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from functools import partial
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from generator_speed import best_ms, build, random_inputs  # noqa: E402

from gesturegen.modules import lanes  # noqa: E402


def timeline(gen, inputs, repeats: int) -> None:
    """Print the lanes of the fastest call."""
    original = lanes.run_pair
    log: list[tuple[str, float, float, float]] = []

    def timed(first, second):
        times = {}

        def wrap(fn, key):
            def run():
                start = time.perf_counter()
                out = fn()
                times[key] = time.perf_counter() - start
                return out

            return run

        start = time.perf_counter()
        out = original(wrap(first, 1), wrap(second, 2))
        caller = sys._getframe(1).f_code.co_qualname
        log.append((caller, times[1], times[2], time.perf_counter() - start))
        return out

    modules = [m for m in list(sys.modules.values()) if getattr(m, "run_pair", None) is original]
    for module in modules:
        module.run_pair = timed
    try:
        best = None
        for _ in range(repeats):
            log.clear()
            start = time.perf_counter()
            gen.infer(inputs)
            total = time.perf_counter() - start
            if best is None or total < best[0]:
                best = (total, list(log))
    finally:
        for module in modules:
            module.run_pair = original
    total, pairs = best
    print(f"fastest infer of {repeats}: {1000 * total:.2f} ms; its lanes (ms):")
    print(f"{'pair':36s} {'lane 1':>7s} {'lane 2':>7s} {'wall':>7s}")
    for name, a, b, wall in pairs:
        print(f"{name:36s} {1000 * a:7.2f} {1000 * b:7.2f} {1000 * wall:7.2f}")
    wall = sum(p[3] for p in pairs)
    print(f"{'in pairs':36s} {'':7s} {'':7s} {1000 * wall:7.2f} (the rest runs on lane 1 alone)")


def contention(gen, inputs, repeats: int) -> None:
    """The conditions' first lane alone, beside the audio codec, beside a matrix product."""
    conditions = [(k, c) for k, c in gen.conditions.items() if not c.second_lane]
    codec = [c for c in gen.conditions.values() if c.second_lane]

    def first_lane():
        return {k: c.infer(inputs) for k, c in conditions}

    x = torch.randn(1024, 1024)
    besides = {"alone": None, "beside the audio codec": lambda: [c.infer(inputs) for c in codec]}
    besides["beside a 1024^2 matmul (no Python)"] = lambda: x @ x
    for label, other in besides.items():
        stop = threading.Event()

        def loop(other=other, stop=stop):
            torch.set_num_threads(1)
            with torch.inference_mode():
                while not stop.is_set():
                    other()

        worker = threading.Thread(target=loop) if other else None
        if worker:
            worker.start()
            time.sleep(0.1)
        ms = best_ms(first_lane, repeats)
        stop.set()
        if worker:
            worker.join()
        print(f"conditions' first lane {label}: {ms:.2f} ms")


def widths(values: list[int], repeats: int) -> None:
    """Tiny-config generators of backbone width ``values`` on one lane and on two."""
    from generator_speed import fast, fast_one_lane

    from gesturegen.config import load_config
    from gesturegen.data.features.audio import feature_dim
    from gesturegen.dims import ModelDims
    from gesturegen.models import builders

    before, lanes.MIN_WIDTH = lanes.MIN_WIDTH, 0
    try:
        for width in values:
            cfg = load_config("tiny", [f"generator.hidden={width}", "generator.heads=4"])
            dims = ModelDims.from_config(
                cfg,
                audio_feature_dim=feature_dim(cfg.data),
                vocab_size=cfg.data.max_vocab + 2,
                n_speakers=4,
            )
            torch.manual_seed(0)
            gen = builders.build_fresh_generator(cfg, dims).eval()
            inputs = random_inputs(cfg, dims, 1)
            two = min(best_ms(partial(fast, gen, inputs), repeats) for _ in range(3))
            one = min(best_ms(partial(fast_one_lane, gen, inputs), repeats) for _ in range(3))
            print(f"tiny, hidden {width}: two lanes {two:.2f} ms, one lane {one:.2f} ms per chunk")
    finally:
        lanes.MIN_WIDTH = before


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--widths", type=int, nargs="*", default=[])
    args = parser.parse_args()
    torch.set_num_threads(1)
    gen, cfg, dims = build("paper")
    inputs = random_inputs(cfg, dims, 1)
    print(f"torch {torch.__version__}, 1 thread, lanes active: {lanes.active()}")
    with torch.inference_mode():
        timeline(gen, inputs, args.repeats)
        contention(gen, inputs, args.repeats)
    if args.widths:
        widths(args.widths, args.repeats)


if __name__ == "__main__":
    main()
