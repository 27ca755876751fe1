"""Mish at inference: PyTorch's fused ``F.mish`` against the project's closed form.

:func:`gesturegen.modules.activations.mish` switches to a closed form under
``torch.inference_mode``. This prints, for the activation shapes of the paper-size generator
at batch 1, the least wall time of each over ``--repeats`` calls on one torch thread, the
ratio, and the largest absolute difference.

    .venv/bin/python benchmarks/activations.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F

from gesturegen.modules.activations import mish

# (shape, where): the audio codec's encoder activations, a backbone layer, the codec decoder's
SHAPES = [
    ((10, 64, 800), "audio codec encoder"),
    ((1, 34, 500), "backbone, H 500"),
    ((34, 256, 4), "motion codec decoder"),
]


def best_us(fn, x: torch.Tensor, repeats: int) -> float:
    """Least wall time of ``fn(x)`` in microseconds."""
    fn(x)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn(x)
        best = min(best, time.perf_counter() - start)
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(0)
    print(f"torch {torch.__version__}, 1 thread")
    print(f"{'shape':>16} {'where':22} {'F.mish us':>10} {'closed us':>10} {'ratio':>6} max|diff|")
    with torch.inference_mode():
        for shape, where in SHAPES:
            x = 3 * torch.randn(shape, generator=g)
            fused = best_us(F.mish, x, args.repeats)
            closed = best_us(mish, x, args.repeats)
            diff = (mish(x) - F.mish(x)).abs().max().item()
            name = "x".join(map(str, shape))
            print(
                f"{name:>16} {where:22} {fused:10.1f} {closed:10.1f} {fused / closed:6.2f} {diff:.1e}"
            )


if __name__ == "__main__":
    main()
