"""``.npz`` archives of named arrays, read so that every bad file is one clear error.

Motion files of every kind (our ``motion.npz``, SMPL-X / BEAT2 takes, ``<rec>.motion.npz``
tracking output) are ``.npz`` archives. :func:`read_npz` opens one without pickles and reads
the named arrays eagerly, so a truncated or corrupt archive (bad zip structure, CRC errors,
an ``.npy`` or a pickle instead of an archive, object arrays) fails here with a
:class:`~gesturegen.errors.UserError` naming the file, never later with ``BadZipFile`` or
``EOFError``. :func:`numbers` and :func:`scalar` check what was read: numeric dtype, finite
values, a plausible range.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError, one_line

__all__ = ["read_npz", "numbers", "scalar"]


def read_npz(
    path: str | Path, required: Sequence[str], optional: Sequence[str] = ()
) -> dict[str, np.ndarray]:
    """The arrays ``required`` (and those of ``optional`` present) of an ``.npz`` archive.

    Raises:
        UserError: the file is missing, not an ``.npz`` archive, truncated or corrupt, holds
            pickled objects, or lacks a required array (one line naming the file).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: file not found")
    try:
        with open(path, "rb") as f:  # our handle: closed even when numpy fails half-way
            return _read_arrays(path, f, required, optional)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({one_line(exc.strerror or exc, 120)})") from None


def _read_arrays(path: Path, f, required: Sequence[str], optional: Sequence[str]):
    try:
        archive = np.load(f, allow_pickle=False)
    except Exception as exc:  # EOFError, ValueError (pickle), BadZipFile, ...
        raise UserError(f"{path}: not a readable .npz archive ({one_line(exc, 120)})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise UserError(f"{path}: a single array, not an .npz archive of named arrays")
    try:
        names = list(archive.files)
        missing = [k for k in required if k not in names]
        if missing:
            raise UserError(
                f"{path}: no {missing[0]!r} array (arrays: {', '.join(names[:12]) or 'none'})"
            )
        return {k: np.asarray(archive[k]) for k in (*required, *optional) if k in names}
    except UserError:
        raise
    except Exception as exc:  # BadZipFile (CRC, header), EOFError, zlib.error, ValueError
        raise UserError(f"{path}: corrupt .npz archive ({one_line(exc, 120)})") from None
    finally:
        archive.close()


def numbers(path: str | Path, name: str, array: np.ndarray) -> np.ndarray:
    """``array`` as float64 after checking it is numeric and finite.

    Raises:
        UserError: a non-numeric dtype, or NaN / inf values (naming the file and array).
    """
    if array.dtype.kind not in "biuf":
        raise UserError(f"{path}: {name} must hold numbers, not {array.dtype}")
    values = np.asarray(array, np.float64)
    if not np.isfinite(values).all():
        raise UserError(f"{path}: {name} contains NaN or inf")
    return values


def scalar(
    path: str | Path,
    name: str,
    array: np.ndarray,
    lo: float = -np.inf,
    hi: float = np.inf,
) -> float:
    """One finite number in ``(lo, hi]`` from a 0-d (or one-element) array.

    Raises:
        UserError: not a single number, not finite or out of range.
    """
    if array.size != 1:
        raise UserError(f"{path}: {name} must be one number, got shape {array.shape}")
    value = float(numbers(path, name, array).reshape(()))
    if not lo < value <= hi:
        raise UserError(f"{path}: {name} must be in ({lo:g}, {hi:g}], got {value:g}")
    return value
