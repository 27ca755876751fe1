"""Scene cuts: a frame-difference detector on downscaled grey frames. Pure numpy.

A frame starts a new scene when the mean absolute difference between its grey thumbnail
(``grid x grid`` cell means, values in [0, 1]) and the previous frame's exceeds a threshold.
Camera pans and moving people change cell means slowly; a cut changes most cells at once.
"""

from __future__ import annotations

import numpy as np

GREY_WEIGHTS = np.array([0.299, 0.587, 0.114])
"""ITU-R BT.601 luma weights of R, G, B."""


def grey_thumbnail(frame: np.ndarray, grid: int = 32) -> np.ndarray:
    """Mean grey value of ``grid x grid`` cells of an RGB frame.

    Args:
        frame: ``(H, W, 3)`` uint8 RGB (or ``(H, W)`` grey) with ``H, W >= grid``.
        grid: cells per side.

    Returns:
        ``(grid, grid)`` float32 in [0, 1].
    """
    frame = np.asarray(frame)
    grey = (
        frame.astype(np.float32) @ GREY_WEIGHTS.astype(np.float32)
        if frame.ndim == 3
        else (frame.astype(np.float32))
    )
    h, w = grey.shape
    if h < grid or w < grid:
        raise ValueError(f"frame {h}x{w} is smaller than the {grid}x{grid} scene grid")
    rows = np.linspace(0, h, grid + 1).astype(np.int64)[:-1]
    cols = np.linspace(0, w, grid + 1).astype(np.int64)[:-1]
    sums = np.add.reduceat(np.add.reduceat(grey, rows, axis=0), cols, axis=1)
    counts = np.outer(np.diff(np.append(rows, h)), np.diff(np.append(cols, w)))
    scale = 255.0 if np.issubdtype(frame.dtype, np.integer) else 1.0
    return (sums / counts / scale).astype(np.float32)


def thumbnail_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference of two thumbnails ``(grid, grid)`` (0 = identical, 1 = max)."""
    return float(np.abs(np.asarray(a, np.float32) - np.asarray(b, np.float32)).mean())


def detect_cuts(differences: np.ndarray, threshold: float, min_gap: int = 1) -> list[int]:
    """Frames that start a new scene.

    Args:
        differences: ``(T,)`` difference of frame ``t`` to frame ``t - 1`` (``differences[0]``
            is ignored).
        threshold: a difference above this is a cut.
        min_gap: a cut closer than this many frames to the previous cut is ignored.

    Returns:
        Sorted frame indices ``t >= 1`` where a scene starts (frame 0 is not listed).
    """
    cuts: list[int] = []
    last = 0
    for t in np.flatnonzero(np.asarray(differences) > threshold):
        if t >= 1 and t - last >= min_gap:
            cuts.append(int(t))
            last = int(t)
    return cuts


def scene_ranges(n_frames: int, cuts: list[int]) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` frame ranges of the scenes between ``cuts`` (covers all frames)."""
    bounds = [0] + [c for c in sorted(cuts) if 0 < c < n_frames] + [n_frames]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


class CutDetector:
    """Streaming form of :func:`detect_cuts` over frames as they are decoded.

    Args:
        threshold: mean thumbnail difference that counts as a cut.
        grid: thumbnail cells per side.
        min_gap: frames a new cut must be away from the previous one.
    """

    def __init__(self, threshold: float, grid: int = 32, min_gap: int = 1) -> None:
        self.threshold, self.grid, self.min_gap = threshold, grid, min_gap
        self._prev: np.ndarray | None = None
        self._index = -1
        self._last_cut = 0
        self.differences: list[float] = []

    def update(self, frame: np.ndarray) -> bool:
        """Feed the next ``(H, W, 3)`` frame; True when it starts a new scene."""
        thumb = grey_thumbnail(frame, self.grid)
        self._index += 1
        diff = 0.0 if self._prev is None else thumbnail_difference(thumb, self._prev)
        self._prev = thumb
        self.differences.append(diff)
        if (
            self._index >= 1
            and diff > self.threshold
            and self._index - self._last_cut >= self.min_gap
        ):
            self._last_cut = self._index
            return True
        return False
