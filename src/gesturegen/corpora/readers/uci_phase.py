"""Reader for the UCI "Gesture Phase Segmentation" data (Madeo, Wagner, Peres; CC BY 4.0).

Each recording ``NAME`` comes as two CSV files:

* ``NAME_raw.csv``: one row per Kinect frame, 18 coordinates (x, y, z of left hand, right hand,
  head, spine, left wrist, right wrist, in :data:`COORDINATES` order), for some recordings a
  ``timestamp`` column (milliseconds), and a label. The label vocabulary differs by recording:
  ``E``/``G`` (rest / gesture) in A1, A2, full phase names (``Rest``, ``Preparation``, ...,
  once spelled ``Preparação``) in B1, C1.
* ``NAME_va3.csv``: 32 velocity/acceleration features computed with a displacement of 3 frames,
  and the human phase label ``D`` (rest), ``P``, ``S``, ``H``, ``R``.

Alignment (measured on the four fixture recordings, see ``docs/uci_phase.md``): the va3 file
has :data:`VA3_OFFSET` fewer rows than the raw file, and va3 row ``i`` is raw frame
``i + VA3_OFFSET``: with that offset the labels agree on every frame (``E``/``Rest`` <-> ``D``,
``G`` <-> any of ``P/S/H/R``) and the va3 hand velocity correlates with the raw displacement
``x[i + 4] - x[i + 1]`` at |r| > 0.96. :func:`read_recording` returns both files on that common
frame axis, with the va3 phase labels as the ground truth.

The files are not uniform (CRLF line ends, a UTF-8 byte-order mark, no final newline, optional
timestamp column); the reader accepts all of these.
"""

from __future__ import annotations

import csv
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError

PHASES: tuple[str, ...] = ("D", "P", "S", "H", "R")
"""Phase codes in class-index order: rest, preparation, stroke, hold, retraction."""

PHASE_NAMES: dict[str, str] = {
    "D": "rest",
    "P": "preparation",
    "S": "stroke",
    "H": "hold",
    "R": "retraction",
}
"""Phase code -> English name."""

COORDINATES: tuple[str, ...] = tuple(
    f"{joint}{axis}" for joint in ("lh", "rh", "h", "s", "lw", "rw") for axis in "xyz"
)
"""The 18 raw coordinate columns in file order (``lhx, lhy, lhz, rhx, ..., rwz``)."""

N_VA3_FEATURES = 32
"""Numeric columns of a ``_va3.csv`` file."""

VA3_OFFSET = 4
"""va3 row ``i`` describes raw frame ``i + VA3_OFFSET`` (the first raw frames have no va3 row)."""

NOMINAL_FPS = 30.0
"""Kinect frame rate, used when a raw file has no timestamp column."""

RAW_LABELS: dict[str, str] = {
    "e": "D",
    "rest": "D",
    "g": "G",
    "preparation": "P",
    "preparacao": "P",
    "stroke": "S",
    "hold": "H",
    "retraction": "R",
}
"""Lower-cased, accent-stripped raw label -> ``D/P/S/H/R``, or ``G`` (gesture, phase unknown)."""


@dataclass(frozen=True)
class RawFile:
    """One ``_raw.csv`` file.

    Attributes:
        positions: ``(N, 18)`` float32 coordinates in :data:`COORDINATES` order.
        labels: ``(N,)`` str labels normalised by :data:`RAW_LABELS` (``D/P/S/H/R`` or ``G``).
        timestamps_ms: ``(N,)`` int64 milliseconds, or ``None`` when the file has none.
    """

    positions: np.ndarray
    labels: np.ndarray
    timestamps_ms: np.ndarray | None


@dataclass(frozen=True)
class PhaseRecording:
    """One recording with raw and va3 data on a common frame axis of ``T`` frames.

    Attributes:
        name: recording name (``a1``, ``b1``, ...).
        positions: ``(T, 18)`` float32 raw coordinates (raw frames ``VA3_OFFSET ...``).
        va3: ``(T, 32)`` float32 velocity/acceleration features of the same frames.
        phases: ``(T,)`` int64 index into :data:`PHASES` (the va3 human labels).
        raw_labels: ``(T,)`` str raw labels of the same frames (``D/P/S/H/R`` or ``G``).
        timestamps_ms: ``(T,)`` int64 milliseconds, or ``None`` when the raw file has none.
        fps: frame rate: from the median timestamp step, else :data:`NOMINAL_FPS`.
    """

    name: str
    positions: np.ndarray
    va3: np.ndarray
    phases: np.ndarray
    raw_labels: np.ndarray
    timestamps_ms: np.ndarray | None
    fps: float

    @property
    def num_frames(self) -> int:
        """``T``, the number of aligned frames."""
        return int(self.phases.shape[0])


def _rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header (lower-cased, stripped) and non-empty data rows of a CSV file."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            rows = [[c.strip() for c in r] for r in csv.reader(fh) if any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from exc
    if len(rows) < 2:
        raise UserError(f"{path}: no data rows")
    return [h.lower() for h in rows[0]], rows[1:]


def _floats(path: Path, rows: list[list[str]], cols: slice) -> np.ndarray:
    """Rows' ``cols`` as float32 ``(N, C)``; UserError naming the first bad line."""
    try:
        return np.asarray([[float(c) for c in r[cols]] for r in rows], dtype=np.float32)
    except ValueError as exc:
        raise UserError(f"{path}: non-numeric value ({exc})") from exc


def _norm_label(text: str) -> str:
    """Lower-cased label without accents (``Preparação`` -> ``preparacao``)."""
    decomposed = unicodedata.normalize("NFKD", text)
    return "".join(c for c in decomposed if not unicodedata.combining(c)).lower()


def read_raw(path: str | Path) -> RawFile:
    """Read a ``_raw.csv`` file (with or without a ``timestamp`` column).

    Raises:
        UserError: unreadable file, wrong columns, non-numeric value or unknown label.
    """
    path = Path(path)
    header, rows = _rows(path)
    n_coord = len(COORDINATES)
    if tuple(header[:n_coord]) != COORDINATES or header[-1] != "phase":
        raise UserError(f"{path}: expected columns {','.join(COORDINATES)}[,timestamp],phase")
    has_ts = len(header) == n_coord + 2 and header[n_coord] == "timestamp"
    if len(header) != n_coord + 1 + int(has_ts):
        raise UserError(f"{path}: unexpected header {','.join(header)}")
    bad = [i + 2 for i, r in enumerate(rows) if len(r) != len(header)]
    if bad:
        raise UserError(f"{path}: line {bad[0]} has the wrong number of columns")
    positions = _floats(path, rows, slice(0, n_coord))
    timestamps = None
    if has_ts:
        try:
            timestamps = np.asarray([int(r[n_coord]) for r in rows], dtype=np.int64)
        except ValueError as exc:
            raise UserError(f"{path}: bad timestamp ({exc})") from exc
    labels = []
    for i, r in enumerate(rows):
        code = RAW_LABELS.get(_norm_label(r[-1]))
        if code is None:
            raise UserError(f"{path}: line {i + 2}: unknown label {r[-1]!r}")
        labels.append(code)
    return RawFile(positions, np.asarray(labels), timestamps)


def read_va3(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``_va3.csv`` file.

    Returns:
        ``(features, phases)``: ``(M, 32)`` float32 and ``(M,)`` int64 index into :data:`PHASES`.

    Raises:
        UserError: unreadable file, wrong column count, non-numeric value or unknown phase.
    """
    path = Path(path)
    header, rows = _rows(path)
    if len(header) != N_VA3_FEATURES + 1 or header[-1] != "phase":
        raise UserError(f"{path}: expected {N_VA3_FEATURES} feature columns and 'Phase'")
    bad = [i + 2 for i, r in enumerate(rows) if len(r) != len(header)]
    if bad:
        raise UserError(f"{path}: line {bad[0]} has the wrong number of columns")
    features = _floats(path, rows, slice(0, N_VA3_FEATURES))
    index = {p: i for i, p in enumerate(PHASES)}
    phases = []
    for i, r in enumerate(rows):
        if r[-1].upper() not in index:
            raise UserError(f"{path}: line {i + 2}: unknown phase {r[-1]!r} (known: D P S H R)")
        phases.append(index[r[-1].upper()])
    return features, np.asarray(phases, dtype=np.int64)


def read_recording(folder: str | Path, name: str) -> PhaseRecording:
    """Read ``folder/NAME_raw.csv`` and ``folder/NAME_va3.csv`` on a common frame axis.

    Raw frames ``VA3_OFFSET ...`` are paired with va3 rows ``0 ...``; the pairing is checked
    (same length, raw rest/gesture/phase labels consistent with the va3 phase on every frame).

    Raises:
        UserError: a file is missing or malformed, or the two files do not align.
    """
    folder = Path(folder)
    raw_path, va3_path = folder / f"{name}_raw.csv", folder / f"{name}_va3.csv"
    for p in (raw_path, va3_path):
        if not p.is_file():
            raise UserError(f"{p}: file not found")
    raw = read_raw(raw_path)
    va3, phases = read_va3(va3_path)
    n_raw, n_va3 = raw.positions.shape[0], va3.shape[0]
    if n_raw - VA3_OFFSET != n_va3:
        raise UserError(
            f"{va3_path}: {n_va3} rows, expected {n_raw - VA3_OFFSET} "
            f"({raw_path.name} has {n_raw} frames, offset {VA3_OFFSET})"
        )
    labels = raw.labels[VA3_OFFSET:]
    va3_codes = np.asarray(PHASES)[phases]
    ok = np.where(labels == "G", va3_codes != "D", labels == va3_codes)
    if not ok.all():
        first = int(np.flatnonzero(~ok)[0])
        raise UserError(
            f"{raw_path}: label {labels[first]!r} at frame {first + VA3_OFFSET} disagrees with "
            f"{va3_path.name} row {first} phase {va3_codes[first]!r}"
        )
    ts = None if raw.timestamps_ms is None else raw.timestamps_ms[VA3_OFFSET:]
    fps = NOMINAL_FPS
    if ts is not None and len(ts) > 1:
        step = float(np.median(np.diff(ts)))
        if step <= 0:
            raise UserError(f"{raw_path}: timestamps do not increase")
        fps = 1000.0 / step
    return PhaseRecording(
        name=name,
        positions=raw.positions[VA3_OFFSET:],
        va3=va3,
        phases=phases,
        raw_labels=labels,
        timestamps_ms=ts,
        fps=fps,
    )


def list_recordings(folder: str | Path) -> list[str]:
    """Sorted names ``NAME`` with both ``NAME_raw.csv`` and ``NAME_va3.csv`` in ``folder``."""
    folder = Path(folder)
    raws = {p.name[: -len("_raw.csv")] for p in folder.glob("*_raw.csv")}
    return sorted(n for n in raws if (folder / f"{n}_va3.csv").is_file())
