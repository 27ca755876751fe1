"""An approximate SMPL-X rest skeleton and forward kinematics for axis-angle poses.

The SMPL-X body model (mesh, joint regressor, shape space) is licensed and not shipped.
``resources/smplx_template.yaml`` holds an *approximate* rest skeleton: 55 joint locations in
metres (y up, facing +z, T-pose) in SMPL-X order. Forward kinematics on it turns SMPL-X /
BEAT2 poses into joint positions whose bone directions follow the data but whose bone lengths
are those of this template, not of the subject (``betas`` are ignored). The readers rebone to
the project's template afterwards, so only directions matter downstream.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from gesturegen.corpora.readers.joint_maps import SMPLX_JOINT_NAMES


@dataclass(frozen=True)
class SmplxTemplate:
    """Joint names ``(55,)``, parents ``(55,)`` (-1 root) and rest positions ``(55, 3)``."""

    names: tuple[str, ...]
    parents: np.ndarray
    rest: np.ndarray

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def offsets(self) -> np.ndarray:
        """Rest bone vectors ``(55, 3)`` (child - parent; the root keeps its position)."""
        par = self.rest[np.maximum(self.parents, 0)]
        return np.where((self.parents < 0)[:, None], self.rest, self.rest - par)


@lru_cache(maxsize=1)
def load_smplx_template() -> SmplxTemplate:
    """The packaged approximate SMPL-X skeleton (cached)."""
    text = (
        resources.files("gesturegen").joinpath("resources/smplx_template.yaml").read_text("utf-8")
    )
    raw = yaml.safe_load(text)
    joints = raw["joints"]
    names = tuple(str(j["name"]) for j in joints)
    if names != SMPLX_JOINT_NAMES:
        raise RuntimeError("resources/smplx_template.yaml: joint order differs from SMPL-X")
    parents = np.array([int(j["parent"]) for j in joints], np.int64)
    rest = np.array([j["rest"] for j in joints], np.float64)
    for j, p in enumerate(parents):
        if p >= j:
            raise RuntimeError("resources/smplx_template.yaml: parents must precede children")
    return SmplxTemplate(names, parents, rest)


def smplx_forward_kinematics(
    poses: np.ndarray, trans: np.ndarray | None = None, template: SmplxTemplate | None = None
) -> np.ndarray:
    """Axis-angle poses -> joint world positions on the approximate template.

    Args:
        poses: ``(T, 3 * J)`` or ``(T, J, 3)`` axis-angle rotations (radians) of the J=55 joints
            relative to their parents (joint 0: global orientation). Fewer joints (e.g. the
            first 22 body joints) leave the rest at their rest rotation.
        trans: ``(T, 3)`` root translation, or ``None``.
        template: the skeleton (default: :func:`load_smplx_template`).

    Returns:
        ``(T, 55, 3)`` positions in metres.
    """
    tpl = template or load_smplx_template()
    poses = np.asarray(poses, np.float64)
    n_frames = poses.shape[0]
    aa = poses.reshape(n_frames, -1, 3)
    if aa.shape[1] > tpl.n_joints:
        aa = aa[:, : tpl.n_joints]
    full = np.zeros((n_frames, tpl.n_joints, 3))
    full[:, : aa.shape[1]] = aa
    local = Rotation.from_rotvec(full.reshape(-1, 3)).as_matrix().reshape(n_frames, -1, 3, 3)
    world = np.empty_like(local)
    pos = np.empty((n_frames, tpl.n_joints, 3))
    offsets = tpl.offsets
    for j, p in enumerate(tpl.parents):
        if p < 0:
            world[:, j] = local[:, j]
            pos[:, j] = tpl.rest[j]
        else:
            world[:, j] = world[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + np.einsum("tij,j->ti", world[:, p], offsets[j])
    if trans is not None:
        pos = pos + np.asarray(trans, np.float64).reshape(n_frames, 1, 3)
    return pos
