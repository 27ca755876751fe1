"""Run-environment helpers: seeding, atomic writes, hashes."""

from __future__ import annotations

import hashlib
import json
import os
import random
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import numpy as np

THREADS_ENV = "GESTUREGEN_THREADS"  # torch intra-op threads of training and the generator (CPU)


def _chosen_threads() -> int | None:
    """The thread count the user chose, or None: ``GESTUREGEN_THREADS`` when set, else torch's
    current count when ``OMP_NUM_THREADS`` is set explicitly."""
    import torch

    env = os.environ.get(THREADS_ENV, "").strip()
    if env:
        return max(1, int(env))
    if os.environ.get("OMP_NUM_THREADS"):
        return torch.get_num_threads()
    return None


def cpu_threads(local_processes: int = 1) -> int:
    """Intra-op threads for one CPU process that runs the generator (inference).

    ``GESTUREGEN_THREADS`` wins when set; else an explicit ``OMP_NUM_THREADS`` is respected
    (returns torch's current count); else ``cpu_count // local_processes``, except that 2 or
    fewer cores per process give 1 thread. The generator's operators at batch 1 are small,
    and OpenMP threads that share cores wait for each other at every operator: measured on 2
    idle cores, one generator chunk at inference 6 ms (tiny) / 48 ms (paper) with 1 thread
    against 18 / 70 ms with 2 (``benchmarks/inference.py --threads 1|2``). Training has its own
    rule, :func:`training_threads`.
    """
    chosen = _chosen_threads()
    if chosen is not None:
        return chosen
    per_process = (os.cpu_count() or 1) // max(1, local_processes)
    return 1 if per_process <= 2 else per_process


def training_threads(local_processes: int = 1) -> int:
    """Intra-op threads for one CPU training process.

    ``GESTUREGEN_THREADS`` wins when set; else an explicit ``OMP_NUM_THREADS`` is respected
    (returns torch's current count); else ``cpu_count // local_processes`` (at least 1): the
    process's share of the cores. Unlike inference at batch 1 (:func:`cpu_threads`), a
    training step's operators are large enough for intra-op threads: on 2 cores with nothing
    else running, a ``tiny_pretrained`` generator step (batch 32, critic on) took 0.26 s with 2
    threads against 0.33 s with 1, and a recogniser step (128 windows) 0.68 of its 1-thread
    time (``benchmarks/train_step.py --threads 1|2 [--recognizer]``). Two trainings sharing
    the cores should each set ``GESTUREGEN_THREADS=1``.
    """
    chosen = _chosen_threads()
    if chosen is not None:
        return chosen
    return max(1, (os.cpu_count() or 1) // max(1, local_processes))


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


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """Write ``path`` by calling ``write(file)`` on a temporary file in the same folder, then
    renaming it over ``path`` (folders made as needed).

    Args:
        path: the final file.
        write: writes the whole content to the open binary file it is given.

    Returns:
        ``path``. On any error the temporary file is removed and ``path`` is unchanged.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, data) -> Path:
    """Write ``data`` as indented JSON (non-JSON values as strings) to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(data, indent=1, sort_keys=False, default=str))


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
