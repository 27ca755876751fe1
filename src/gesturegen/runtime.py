"""Run-environment helpers: seeding, atomic writes, hashes."""

from __future__ import annotations

import hashlib
import json
import os
import random
from pathlib import Path

import numpy as np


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
