"""The paper backbone's 4-layer bidirectional GRU: ``nn.GRU`` against the fast path.

``torch.nn.GRU(1000, 500, num_layers=4, bidirectional=True)`` (the paper config's G2) over 34
steps, random weights, eval mode, one torch thread: the least wall time of ``--repeats`` calls
of ``nn.GRU``, of :class:`gesturegen.modules.recurrent.FastGRU` on one lane (both directions
per batched step) and on two lanes (:mod:`gesturegen.modules.lanes`, when this machine gives
a second lane), at each batch size, with the largest difference to ``nn.GRU``.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/gru_speed.py [--batches 1 4 8 16] [--repeats 10]
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from generator_speed import best_ms  # noqa: E402

from gesturegen.modules import lanes  # noqa: E402
from gesturegen.modules.recurrent import FastGRU  # noqa: E402


def one_lane(fast: FastGRU, x: torch.Tensor) -> torch.Tensor:
    """The fast path with the second lane switched off (:func:`lanes.allowed`)."""
    with lanes.allowed(False):
        return fast(x)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 4, 8, 16])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    gru = torch.nn.GRU(1000, 500, num_layers=4, batch_first=True, bidirectional=True).eval()
    fast = FastGRU(gru)
    two = lanes.active()
    print(f"torch {torch.__version__}, 1 thread, second lane: {'yes' if two else 'no'}")
    print(f"{'batch':>5s} {'nn.GRU ms':>10s} {'one lane ms':>12s} {'two lanes ms':>13s} max|diff|")
    with torch.inference_mode():
        for b in args.batches:
            x = torch.randn(b, 34, 1000)
            ref = gru(x)[0]
            plain = best_ms(partial(gru, x), args.repeats)
            single = best_ms(partial(one_lane, fast, x), args.repeats)
            double = best_ms(partial(fast, x), args.repeats) if two else float("nan")
            diff = max(
                (one_lane(fast, x) - ref).abs().max().item(), (fast(x)[0] - ref).abs().max().item()
            )
            print(f"{b:5d} {plain:10.1f} {single:12.1f} {double:13.1f} {diff:.1e}")


if __name__ == "__main__":
    main()
