"""Run-environment helpers: seeding, atomic writes, hashes."""

from __future__ import annotations

import hashlib
import json
import os
import random
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

THREADS_ENV = "GESTUREGEN_THREADS"  # torch intra-op threads of training and the generator (CPU)


def cpu_threads(local_processes: int = 1) -> int:
    """Intra-op threads for one CPU process that trains or runs the generator.

    ``GESTUREGEN_THREADS`` wins when set; else an explicit ``OMP_NUM_THREADS`` is respected
    (returns torch's current count); else ``cpu_count // local_processes``, except that 2 or
    fewer cores per process give 1 thread. The small models of the CPU configs gain little from
    intra-op parallelism, while OpenMP threads that share cores wait for each other at every
    operator: measured on 2 idle cores, a tiny-config training step 0.338 s with 1 thread and
    0.366 s with 2, and one generator chunk at inference 6 ms (tiny) / 48 ms (paper) with 1
    thread against 18 / 70 ms with 2 (``benchmarks/inference.py --threads 1|2``).
    """
    import torch

    env = os.environ.get(THREADS_ENV, "").strip()
    if env:
        return max(1, int(env))
    if os.environ.get("OMP_NUM_THREADS"):
        return torch.get_num_threads()
    per_process = (os.cpu_count() or 1) // max(1, local_processes)
    return 1 if per_process <= 2 else per_process


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads, restored afterwards (None: unchanged).

    Switching costs well under a millisecond, so it can wrap every generator call while the
    rest of the process (feature extractors with their own thread pools) keeps its count.
    """
    import torch

    before = torch.get_num_threads()
    if n is None or n == before:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (CPU and CUDA) for a reproducible run."""
    import torch

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write text to ``path`` via a temporary file in the same folder, then rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text, "utf-8")
    os.replace(tmp, path)


def atomic_write_json(path: str | Path, data) -> None:
    atomic_write_text(path, json.dumps(data, indent=1, sort_keys=False, default=str))


def file_sha1(path: str | Path, limit: int | None = None) -> str:
    """SHA-1 of a file's bytes (the first ``limit`` bytes when given)."""
    h = hashlib.sha1()
    with open(path, "rb") as f:
        remaining = limit
        while True:
            chunk = f.read(1 << 20 if remaining is None else min(1 << 20, remaining))
            if not chunk:
                break
            h.update(chunk)
            if remaining is not None:
                remaining -= len(chunk)
                if remaining <= 0:
                    break
    return h.hexdigest()


def portable_path(path: str | Path, base: str | Path) -> str:
    """``path`` relative to the folder ``base``, POSIX-style, for provenance in output files.

    Output files never record absolute paths: a report, a run's ``meta.json`` or a motion file
    names its inputs relative to its own folder, so the folders can move together.
    """
    return Path(os.path.relpath(os.path.abspath(path), os.path.abspath(base))).as_posix()
