"""Standardisation fitted on the training split: motion directions and audio features.

``clip_directions`` turns positions into direction vectors with template bone lengths;
:class:`Normalizer` holds the mean and std ``(J, 3)`` fitted on the training split only
(streaming, float64 sums) and is saved as ``normalizer.npz`` (plain arrays, no pickle).

:class:`AudioStats` is the audio counterpart, saved as ``audio_stats.npz`` beside it: the
loudness rule the waveform went through (:mod:`gesturegen.data.features.loudness`) and the
per-channel mean and std ``(F,)`` of the audio features of the training split, so that the
model sees features near N(0, 1) in training batches and at inference alike.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from gesturegen.data.features.loudness import LoudnessSettings
from gesturegen.errors import UserError
from gesturegen.io.npz import read_npz
from gesturegen.skeleton import NECK, UPPER_BODY, Skeleton, positions_to_directions, rescale_bones

log = logging.getLogger(__name__)

STD_FLOOR = 1e-4  # std of (near-)constant coordinates, e.g. fixed-length bones along one axis
# std of a (near-)constant audio feature channel, in feature units (log power: 0.1 = 0.43 dB),
# so a channel that never moved in training (a mel band above a band-limited corpus) is not
# blown up by orders of magnitude when it moves at inference
FEATURE_STD_FLOOR = 0.1
AUDIO_STATS = "audio_stats.npz"


def _save_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """Write plain arrays to an ``.npz`` atomically (temp name in the same folder, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def clip_directions(positions: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Direction vectors ``(T, J, 3)`` float32 of neck-centred, reboned positions.

    Equal to ``positions_to_directions(rebone(positions - positions[:, neck]))``: every vector
    has its template bone length; the root vector points from the neck to the pelvis.

    Args:
        positions: ``(T, J, 3)`` joint positions (any fps; prepare passes 15 fps).
        skeleton: the kinematic tree.
    """
    positions = np.asarray(positions, np.float32)
    centred = positions - positions[..., NECK : NECK + 1, :]
    return rescale_bones(positions_to_directions(centred, skeleton), skeleton).astype(np.float32)


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


class Normalizer:
    """Standardisation of direction vectors ``(..., J, 3)``: ``(x - mean) / std``.

    Args:
        mean: ``(J, 3)`` mean of the training directions.
        std: ``(J, 3)`` standard deviation, floored at :data:`STD_FLOOR`.
    """

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        mean = np.asarray(mean, np.float64)
        std = np.asarray(std, np.float64)
        if mean.ndim != 2 or mean.shape[-1] != 3 or std.shape != mean.shape:
            raise ValueError(f"mean/std must be (J, 3), got {mean.shape} and {std.shape}")
        self.mean = mean.astype(np.float32)
        self.std = np.maximum(std, STD_FLOOR).astype(np.float32)

    @property
    def n_joints(self) -> int:
        return self.mean.shape[0]

    def _stats_like(self, x: Any):
        if _is_torch(x):
            import torch

            dtype = x.dtype if x.is_floating_point() else torch.float32
            return (
                torch.as_tensor(self.mean, dtype=dtype, device=x.device),
                torch.as_tensor(self.std, dtype=dtype, device=x.device),
            )
        return self.mean, self.std

    def normalize(self, directions: Any) -> Any:
        """``(..., J, 3)`` directions -> model space ``(x - mean) / std`` (numpy or torch)."""
        mean, std = self._stats_like(directions)
        if not _is_torch(directions):
            directions = np.asarray(directions, np.float32)
        return (directions - mean) / std

    def denormalize(self, normalized: Any) -> Any:
        """Inverse of :meth:`normalize`: ``(..., J, 3)`` model space -> direction vectors."""
        mean, std = self._stats_like(normalized)
        if not _is_torch(normalized):
            normalized = np.asarray(normalized, np.float32)
        return normalized * std + mean

    def save(self, path: str | Path) -> None:
        """Write ``mean`` and ``std`` to an ``.npz`` atomically (temp name, then rename)."""
        _save_npz(path, mean=self.mean, std=self.std)

    @classmethod
    def load(cls, path: str | Path) -> Normalizer:
        """Read a ``normalizer.npz``; :class:`UserError` naming the file when it is unusable."""
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: normaliser file not found")
        z = read_npz(path, ("mean", "std"))
        try:
            return cls(z["mean"], z["std"])
        except ValueError as exc:
            raise UserError(f"{path}: not a normaliser file ({exc})") from None


class NormalizerAccumulator:
    """Streaming mean/std of direction vectors ``(..., J, 3)`` (Chan et al. merge, float64)."""

    def __init__(self, n_joints: int = UPPER_BODY.n_joints) -> None:
        self.count = 0
        self.mean = np.zeros((n_joints, 3), np.float64)
        self.m2 = np.zeros((n_joints, 3), np.float64)

    def update(self, directions: np.ndarray) -> None:
        """Add a batch of frames ``(..., J, 3)``."""
        x = np.asarray(directions, np.float64).reshape(-1, *self.mean.shape)
        n = x.shape[0]
        if n == 0:
            return
        mean_b = x.mean(axis=0)
        m2_b = ((x - mean_b) ** 2).sum(axis=0)
        total = self.count + n
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2_b + delta**2 * (self.count * n / total)
        self.count = total

    def finalize(self, skeleton: Skeleton = UPPER_BODY) -> Normalizer:
        """The fitted :class:`Normalizer`: per-coordinate mean, one angular scale.

        The scale of bone ``j`` is ``s * length_j`` where ``s`` is the pooled standard
        deviation of the *unit* direction vectors over all bones and axes. So every bone's
        direction error counts alike whatever its length, and nearly constant coordinates
        (the spine, a finger that barely moves) are not blown up to unit variance, which a
        per-coordinate standard deviation would do (tracking noise would then dominate the
        losses).
        """
        if self.count == 0:
            raise ValueError("no frames to fit the normaliser on")
        lengths = np.asarray(skeleton.bone_lengths, np.float64)[: self.mean.shape[0], None]
        unit_var = (self.m2 / self.count) / np.maximum(lengths, 1e-12) ** 2
        scale = float(np.sqrt(max(unit_var.mean(), 1e-12)))
        return Normalizer(self.mean, np.broadcast_to(scale * lengths, self.mean.shape).copy())


class AudioStats:
    """How a dataset's audio reaches the model: its loudness rule and feature standardisation.

    Args:
        loudness: the rule the waveform went through before features and codec windows.
        mean: ``(F,)`` per-channel mean of the training split's audio features.
        std: ``(F,)`` per-channel standard deviation, floored at :data:`FEATURE_STD_FLOOR`.
    """

    def __init__(self, loudness: LoudnessSettings, mean: np.ndarray, std: np.ndarray) -> None:
        mean = np.asarray(mean, np.float64).reshape(-1)
        std = np.asarray(std, np.float64).reshape(-1)
        if std.shape != mean.shape:
            raise ValueError(f"mean/std must be (F,), got {mean.shape} and {std.shape}")
        self.loudness = loudness
        self.mean = mean.astype(np.float32)
        self.std = np.maximum(std, FEATURE_STD_FLOOR).astype(np.float32)

    @property
    def n_channels(self) -> int:
        """F."""
        return self.mean.shape[0]

    def standardize(self, features: np.ndarray) -> np.ndarray:
        """Audio features ``(..., F)`` -> ``(x - mean) / std`` float32.

        Raises:
            ValueError: the last axis is not F wide.
        """
        x = np.asarray(features, np.float32)
        if x.shape[-1] != self.n_channels:
            raise ValueError(f"expected (..., {self.n_channels}) features, got {x.shape}")
        return (x - self.mean) / self.std

    def save(self, path: str | Path) -> None:
        """Write ``audio_stats.npz`` atomically (plain arrays and scalars, no pickle)."""
        s = self.loudness
        _save_npz(
            path,
            mean=self.mean,
            std=self.std,
            loudness=np.array(s.mode),
            loudness_target_db=np.float64(s.target_db),
            loudness_max_gain_db=np.float64(s.max_gain_db),
            loudness_window_s=np.float64(s.window_s),
        )

    @classmethod
    def load(cls, path: str | Path) -> AudioStats:
        """Read an ``audio_stats.npz``; :class:`UserError` naming the file when unusable."""
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: audio statistics file not found")
        keys = ("mean", "std", "loudness", "loudness_target_db", "loudness_max_gain_db")
        z = read_npz(path, (*keys, "loudness_window_s"))
        try:
            loudness = LoudnessSettings(
                mode=str(z["loudness"]),
                target_db=float(z["loudness_target_db"]),
                max_gain_db=float(z["loudness_max_gain_db"]),
                window_s=float(z["loudness_window_s"]),
            )
            return cls(loudness, z["mean"], z["std"])
        except ValueError as exc:
            raise UserError(f"{path}: not an audio statistics file ({exc})") from None

    @classmethod
    def load_or_none(cls, folder: str | Path, note: bool = False) -> AudioStats | None:
        """``folder/audio_stats.npz``, or None for a dataset or run prepared before loudness
        normalisation and feature standardisation: its audio then goes in unchanged and its
        features unstandardised, as it was trained.

        Args:
            folder: a prepared dataset or a run directory.
            note: log one line (info) when the file is absent.
        """
        path = Path(folder) / AUDIO_STATS
        if path.is_file():
            return cls.load(path)
        (log.info if note else log.debug)(
            "%s: no %s (prepared before loudness normalisation): audio and audio features "
            "go in as they are",
            folder,
            AUDIO_STATS,
        )
        return None


class FeatureStatsAccumulator:
    """Streaming per-channel mean/std of feature frames ``(..., F)`` (Chan et al., float64)."""

    def __init__(self, n_channels: int) -> None:
        self.count = 0
        self.mean = np.zeros(n_channels, np.float64)
        self.m2 = np.zeros(n_channels, np.float64)

    def update(self, features: np.ndarray) -> None:
        """Add feature frames ``(..., F)``."""
        x = np.asarray(features, np.float64).reshape(-1, self.mean.shape[0])
        n = x.shape[0]
        if n == 0:
            return
        mean_b = x.mean(axis=0)
        m2_b = ((x - mean_b) ** 2).sum(axis=0)
        total = self.count + n
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2_b + delta**2 * (self.count * n / total)
        self.count = total

    def finalize(self, loudness: LoudnessSettings) -> AudioStats:
        """The fitted :class:`AudioStats` (population std per channel)."""
        if self.count == 0:
            raise ValueError("no feature frames to fit the audio statistics on")
        return AudioStats(loudness, self.mean, np.sqrt(self.m2 / self.count))
