"""The model's motion space: positions <-> normalised direction vectors, numpy and torch.

One object owns the whole conversion so that prepare, inference, evaluation, the position
losses and render all speak the same representation by construction:

- :meth:`MotionSpace.encode`: joint positions -> neck-centred, reboned direction vectors
  (child - parent, every vector at its template bone length; the root vector points from the
  neck to the pelvis) -> standardised with the dataset :class:`Normalizer`.
- :meth:`MotionSpace.decode` / :meth:`MotionSpace.decode_torch`: the inverse, optionally
  reboning the denormalised vectors to the template bone lengths before walking the tree.

The statistics are the dataset's ``normalizer.npz`` (copied into every run), so
:meth:`MotionSpace.load` reads that file. The position -> direction rule itself is
:func:`~gesturegen.data.normalization.clip_directions` (one definition, shared with the
normaliser's fit in ``prepare``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gesturegen.data.normalization import Normalizer, clip_directions
from gesturegen.skeleton import UPPER_BODY, Skeleton, directions_to_positions

if TYPE_CHECKING:
    import torch

    from gesturegen.modules.motion_space import MotionSpaceModule


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


class MotionSpace:
    """Positions ``(..., J, 3)`` <-> model-space directions ``(..., J, 3)`` for one skeleton.

    Numpy throughout; the torch methods import torch on first use (so ``prepare`` and the
    CLI start without it).

    Args:
        normalizer: the dataset's train-split direction statistics (``(J, 3)`` mean/std).
        skeleton: the kinematic tree (parents, template bone lengths); default the project's
            one :data:`~gesturegen.skeleton.UPPER_BODY`.
    """

    def __init__(self, normalizer: Normalizer, skeleton: Skeleton = UPPER_BODY) -> None:
        if normalizer.n_joints != skeleton.n_joints:
            raise ValueError(
                f"normaliser has {normalizer.n_joints} joints, skeleton {skeleton.n_joints}"
            )
        self.normalizer = normalizer
        self.skeleton = skeleton

    @classmethod
    def load(cls, path: str | Path, skeleton: Skeleton = UPPER_BODY) -> MotionSpace:
        """The motion space of a ``normalizer.npz`` (a dataset's or a run's copy).

        Raises:
            UserError: the file is missing or not a normaliser file.
        """
        return cls(Normalizer.load(path), skeleton)

    @property
    def n_joints(self) -> int:
        """Joints ``J`` of the skeleton."""
        return self.skeleton.n_joints

    @property
    def mean(self) -> np.ndarray:
        """``(J, 3)`` float32 mean of the training directions."""
        return self.normalizer.mean

    @property
    def std(self) -> np.ndarray:
        """``(J, 3)`` float32 scale of the training directions."""
        return self.normalizer.std

    # ------------------------------------------------------------------ numpy or torch
    def normalize(self, directions: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Raw direction vectors ``(..., J, 3)`` -> model space ``(x - mean) / std``.

        Numpy in, float32 numpy out; a torch tensor keeps its device and float dtype.
        """
        if _is_torch(directions):
            return self.normalizer.normalize(directions)
        return np.asarray(self.normalizer.normalize(directions), np.float32)

    def denormalize(self, normalized: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Model space ``(..., J, 3)`` -> raw direction vectors ``x * std + mean``."""
        if _is_torch(normalized):
            return self.normalizer.denormalize(normalized)
        return np.asarray(self.normalizer.denormalize(normalized), np.float32)

    # ------------------------------------------------------------------ numpy
    def directions(self, positions: np.ndarray) -> np.ndarray:
        """Positions ``(..., J, 3)`` -> raw (unnormalised) direction vectors ``(..., J, 3)``.

        Neck-centred and reboned: every vector has its template bone length, the root
        vector points from the neck to the pelvis. Translation-invariant. float32.
        """
        positions = np.asarray(positions, np.float32)
        self._check_joints(positions.shape)
        return clip_directions(positions, self.skeleton)

    def encode(self, positions: np.ndarray) -> np.ndarray:
        """Positions ``(..., T, J, 3)`` -> normalised model-space directions, same shape, float32."""
        return self.normalize(self.directions(positions))

    def canonical(self, positions: np.ndarray) -> np.ndarray:
        """Positions ``(..., J, 3)`` as the model space sees them: neck-centred, reboned.

        Equal to ``decode(encode(positions))`` up to float error, without the normalise
        round trip. float32.
        """
        return self.to_positions(self.directions(positions))

    def to_positions(self, directions: np.ndarray, rebone: bool = False) -> np.ndarray:
        """Raw direction vectors ``(..., J, 3)`` -> positions ``(..., J, 3)`` float32."""
        directions = np.asarray(directions, np.float32)
        self._check_joints(directions.shape)
        return directions_to_positions(directions, self.skeleton, rebone=rebone).astype(np.float32)

    def decode(self, normalized: np.ndarray, rebone: bool = True) -> np.ndarray:
        """Model-space directions ``(..., J, 3)`` -> positions ``(..., J, 3)`` float32.

        Args:
            normalized: normalised direction vectors (the generator's output space).
            rebone: rescale every denormalised vector to its template bone length before
                walking the tree (what inference does: bone lengths stay fixed).
        """
        return self.to_positions(self.denormalize(np.asarray(normalized, np.float32)), rebone)

    # ------------------------------------------------------------------ torch
    def decode_torch(self, normalized: torch.Tensor, rebone: bool = False) -> torch.Tensor:
        """Model-space directions ``(..., J, 3)`` -> positions ``(..., J, 3)`` (differentiable).

        Args:
            normalized: normalised direction vectors, any float dtype and device.
            rebone: rescale every denormalised vector to its template bone length first
                (zero vectors stay zero); off by default so losses see the raw prediction.
        """
        from gesturegen.modules.motion_space import decode_positions

        self._check_joints(tuple(normalized.shape))
        return decode_positions(self.denormalize(normalized), self.skeleton, rebone)

    def as_module(self) -> MotionSpaceModule:
        """A torch module holding mean and std as (non-persistent) buffers: moves with
        ``.to(device)``; ``forward`` denormalises, ``decode`` rebuilds positions."""
        from gesturegen.modules.motion_space import MotionSpaceModule

        return MotionSpaceModule(self.mean, self.std, self.skeleton)

    def _check_joints(self, shape: tuple[int, ...]) -> None:
        if len(shape) < 2 or shape[-1] != 3 or shape[-2] != self.n_joints:
            raise ValueError(f"expected (..., {self.n_joints}, 3) motion, got {tuple(shape)}")


def __getattr__(name: str) -> Any:
    """``MotionSpaceModule`` (torch) on first use, so importing this module needs no torch."""
    if name == "MotionSpaceModule":
        from gesturegen.modules.motion_space import MotionSpaceModule

        return MotionSpaceModule
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
