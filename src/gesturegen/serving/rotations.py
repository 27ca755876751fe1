"""BVH-style joint rotations of streamed chunks, continuous over the whole stream.

The rotations are those :func:`gesturegen.io.bvh.write_bvh` writes: per frame, inverse
kinematics onto the template rest pose (:func:`~gesturegen.io.bvh.world_rotations`), local to
the parent, as Euler angles in the file's channel order (``Z X Y``, intrinsic, degrees),
unwrapped over time. The unwrapping carries over from one chunk to the next, so the angles of a
stream equal the rotation channels of the BVH of its whole motion. (The BVH file also gives 15
joints exact position channels; a stream sends positions anyway, so it carries rotations only.)
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gesturegen.io.bvh import ROTATION_ORDER, local_rotations, world_rotations
from gesturegen.skeleton import UPPER_BODY, Skeleton


class StreamRotations:
    """Euler rotations of consecutive chunks of one stream.

    Args:
        skeleton: the skeleton of the positions.
    """

    def __init__(self, skeleton: Skeleton = UPPER_BODY) -> None:
        self.skeleton = skeleton
        self._last: np.ndarray | None = None  # (1, J, 3) angles of the previous frame

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        """Rotations of the next chunk.

        Args:
            positions: ``(n, J, 3)`` joint positions of the frames after the previous call's.

        Returns:
            ``(n, J, 3)`` float64 local Euler angles (``Z X Y``, degrees), unwrapped over the
            stream so far.
        """
        local = local_rotations(world_rotations(positions, self.skeleton), self.skeleton)
        euler = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler(ROTATION_ORDER, degrees=True)
        euler = euler.reshape(local.shape[:2] + (3,))
        if self._last is not None:
            euler = np.unwrap(np.concatenate([self._last, euler]), axis=0, period=360.0)[1:]
        else:
            euler = np.unwrap(euler, axis=0, period=360.0)
        if len(euler):
            self._last = euler[-1:]
        return euler
