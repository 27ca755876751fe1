"""Atomic file writes of the studio project: a temporary name in the same folder, then rename.

Every file of a project folder goes through :func:`atomic_write`, so a crash, a full disk or a
killed server never leaves a half-written ``project.json``, ``timeline.json`` or audio file:
the old file stays until the new one is complete.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """Write ``path`` by calling ``write(file)`` on a temporary file, then renaming it.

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
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_json(path: str | Path, data: object) -> Path:
    """Write ``data`` as UTF-8 JSON (indented, key order kept) to ``path`` atomically."""
    text = json.dumps(data, indent=1, ensure_ascii=False, allow_nan=False)
    return atomic_write_bytes(path, (text + "\n").encode("utf-8"))
