"""The 53-joint upper-body skeleton: one definition, pure vectorised transforms.

Joint order, parents and template bone lengths follow the data tree of the reference
tracking pipeline (pelvis, spine, neck, nose, head top, both arms, 21 keypoints per hand).
Hand keypoints 0, 1, 5 and 9 hang from the body wrist; ring and pinky bases (13, 17) hang
from the hand wrist (keypoint 0). This is the *only* kinematic tree in the project.

Conventions: positions are ``(..., T, J, 3)`` float arrays, y points up. The direction-vector
form stores, for every joint, ``position - parent_position``; the root (pelvis) stores its
position relative to the origin (the neck, once a clip is normalised).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import interp1d

_FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def _hand(side: str, body_wrist: int, offset: int, thumb: tuple[float, ...]):
    names, parents, lengths = [], [], []
    names.append(f"{side}_hand_wrist")
    parents.append(body_wrist)
    lengths.append(0.004)
    for f, finger in enumerate(_FINGERS):
        for k in range(4):
            names.append(f"{side}_{finger}_{k + 1}")
            if k > 0:
                parents.append(offset + 4 * f + k)  # previous keypoint of this finger
                lengths.append(thumb[k] if f == 0 else 0.005)
            else:
                # thumb, index, middle bases hang from the body wrist; ring, pinky from hand wrist
                parents.append(body_wrist if f <= 2 else offset)
                lengths.append(thumb[0] if f == 0 else 0.03)
    return names, parents, lengths


def _build_tree():
    names = [
        "pelvis",
        "spine",
        "neck",
        "nose",
        "head_top",
        "left_shoulder",
        "left_elbow",
        "left_wrist",
        "right_shoulder",
        "right_elbow",
        "right_wrist",
    ]
    parents = [-1, 0, 1, 2, 3, 2, 5, 6, 2, 8, 9]
    lengths = [0.2, 0.1, 0.1, 0.07, 0.07, 0.05, 0.10, 0.075, 0.05, 0.10, 0.075]
    for side, wrist, thumb in (
        ("left", 7, (0.015, 0.0115, 0.009, 0.008)),
        ("right", 10, (0.01, 0.01, 0.01, 0.005)),
    ):
        n, p, ln = _hand(side, wrist, len(names), thumb)
        names += n
        parents += p
        lengths += ln
    return tuple(names), np.asarray(parents, dtype=np.int64), np.asarray(lengths, np.float32)


@dataclass(frozen=True)
class Skeleton:
    """Joint names, parent indices, template bone lengths and body-part slices."""

    names: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for the root
    bone_lengths: np.ndarray  # (J,) float32, template length of the bone ending at each joint
    parts: dict[str, slice] = field(default_factory=dict)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    @property
    def order(self) -> np.ndarray:
        """Joint indices in an order where every parent precedes its children."""
        done: list[int] = []
        seen: set[int] = set()
        while len(done) < self.n_joints:
            for j, p in enumerate(self.parents):
                if j not in seen and (p < 0 or p in seen):
                    done.append(j)
                    seen.add(j)
        return np.asarray(done)

    def children(self, joint: int) -> list[int]:
        return [j for j, p in enumerate(self.parents) if p == joint]

    @property
    def mirror_order(self) -> np.ndarray:
        """``(J,)`` joint permutation that exchanges every ``left_*`` joint with its ``right_*``
        twin (joints without a twin map to themselves)."""
        return np.asarray([self.names.index(_twin(n, self.names)) for n in self.names])


def _twin(name: str, names: tuple[str, ...]) -> str:
    for a, b in (("left_", "right_"), ("right_", "left_")):
        if name.startswith(a) and b + name[len(a) :] in names:
            return b + name[len(a) :]
    return name


def mirror_directions(directions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Raw direction vectors ``(..., J, 3)`` of the left-right mirror image of the motion.

    The body is reflected in the sagittal plane (x -> -x, x being the lateral axis), every
    joint takes its twin's vector, and each vector is rescaled from the twin's template bone
    length to its own (the two thumbs differ), so template-length input stays template-length.
    Works on numpy arrays and torch tensors alike.
    """
    order = skeleton.mirror_order
    lengths = skeleton.bone_lengths
    scale = (lengths / np.maximum(lengths[order], 1e-12))[:, None] * np.array([-1.0, 1.0, 1.0])
    if not isinstance(directions, np.ndarray):  # a torch tensor
        import torch

        scale = torch.as_tensor(scale, dtype=directions.dtype, device=directions.device)
        order = torch.as_tensor(order, device=directions.device)
    return directions[..., order, :] * scale


_NAMES, _PARENTS, _LENGTHS = _build_tree()

UPPER_BODY = Skeleton(
    names=_NAMES,
    parents=_PARENTS,
    bone_lengths=_LENGTHS,
    parts={
        "torso": slice(0, 5),
        "body": slice(0, 11),
        "left_arm": slice(5, 8),
        "right_arm": slice(8, 11),
        "left_hand": slice(11, 32),
        "right_hand": slice(32, 53),
    },
)
"""The project's one skeleton (53 joints)."""

LEFT_WRIST = UPPER_BODY.index("left_wrist")
RIGHT_WRIST = UPPER_BODY.index("right_wrist")
NECK = UPPER_BODY.index("neck")


def positions_to_directions(positions: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Positions ``(..., J, 3)`` -> direction vectors ``(..., J, 3)`` (child - parent).

    The root keeps its absolute position.
    """
    positions = np.asarray(positions)
    parent_pos = positions[..., np.maximum(skeleton.parents, 0), :]
    root = skeleton.parents < 0
    parent_pos = np.where(root[:, None], 0.0, parent_pos)
    return (positions - parent_pos).astype(positions.dtype, copy=False)


def directions_to_positions(
    directions: np.ndarray, skeleton: Skeleton = UPPER_BODY, rebone: bool = False
) -> np.ndarray:
    """Direction vectors ``(..., J, 3)`` -> positions ``(..., J, 3)`` by walking the tree.

    Args:
        directions: child - parent vectors, root absolute.
        rebone: rescale every vector to the template bone length first (fixed-length rebone).
    """
    directions = np.asarray(directions)
    if rebone:
        directions = rescale_bones(directions, skeleton)
    out = np.empty_like(directions)
    for j in skeleton.order:
        p = skeleton.parents[j]
        out[..., j, :] = directions[..., j, :] if p < 0 else out[..., p, :] + directions[..., j, :]
    return out


def rescale_bones(directions: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Rescale each direction vector ``(..., J, 3)`` to its template length (zero stays zero)."""
    norm = np.linalg.norm(directions, axis=-1, keepdims=True)
    scale = np.where(norm > 1e-12, skeleton.bone_lengths[:, None] / np.maximum(norm, 1e-12), 0.0)
    return (directions * scale).astype(directions.dtype, copy=False)


def rebone(positions: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Give positions ``(..., J, 3)`` the template bone lengths, keeping every bone direction."""
    return directions_to_positions(positions_to_directions(positions, skeleton), skeleton, True)


def bone_lengths(positions: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Lengths ``(..., J)`` of the bone ending at each joint (root: distance to origin)."""
    return np.linalg.norm(positions_to_directions(positions, skeleton), axis=-1)


def resample(motion: np.ndarray, src_fps: float, dst_fps: float = 15.0) -> np.ndarray:
    """Linearly resample ``(T, ...)`` from ``src_fps`` to ``dst_fps`` over the same duration.

    The output has ``floor((T - 1) * dst / src) + 1`` frames, sampled at ``t = k / dst_fps``.
    """
    motion = np.asarray(motion)
    n = motion.shape[0]
    if n == 0:
        return motion.copy()
    if abs(src_fps - dst_fps) < 1e-9:
        return motion.copy()
    duration = (n - 1) / src_fps
    m = int(np.floor(duration * dst_fps + 1e-6)) + 1
    if n == 1:
        return np.repeat(motion, m, axis=0)
    t_src = np.arange(n) / src_fps
    t_dst = np.arange(m) / dst_fps
    f = interp1d(t_src, motion, axis=0, kind="linear", assume_sorted=True)
    return f(np.clip(t_dst, 0, t_src[-1])).astype(motion.dtype)


def smooth(motion: np.ndarray, window: int = 3) -> np.ndarray:
    """Centred moving average over time of ``(T, ...)`` with edge padding (odd ``window``)."""
    motion = np.asarray(motion)
    if window <= 1 or motion.shape[0] < 2:
        return motion.copy()
    if window % 2 == 0:
        raise ValueError("smoothing window must be odd")
    half = window // 2
    pad = [(half, half)] + [(0, 0)] * (motion.ndim - 1)
    padded = np.pad(motion, pad, mode="edge")
    csum = np.cumsum(padded, axis=0, dtype=np.float64)
    csum = np.concatenate([np.zeros_like(csum[:1]), csum], axis=0)
    return ((csum[window:] - csum[:-window]) / window).astype(motion.dtype)


def template_pose(skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """A neutral rest pose ``(J, 3)`` with template bone lengths, neck at the origin, y up.

    Arms hang down, palms facing the body, fingers pointing down. Used by the synthetic
    corpus, the BVH rest pose and renders.
    """
    d = np.zeros((skeleton.n_joints, 3), np.float64)
    down, up = np.array([0, -1.0, 0]), np.array([0, 1.0, 0])
    d[0] = down  # pelvis below the neck
    d[1] = up
    d[2] = up
    d[3] = np.array([0, 0.6, 0.8])  # nose slightly forward
    d[4] = np.array([0, 1.0, -0.3])
    for side, sx in (("left", 1.0), ("right", -1.0)):
        sh, el, wr = (skeleton.index(f"{side}_{n}") for n in ("shoulder", "elbow", "wrist"))
        d[sh] = np.array([sx, -0.1, 0])
        d[el] = np.array([0.15 * sx, -1, 0.05])
        d[wr] = np.array([0.05 * sx, -1, 0.15])
        base = skeleton.index(f"{side}_hand_wrist")
        d[base] = np.array([0, -1.0, 0])
        spread = {"thumb": 0.9, "index": 0.35, "middle": 0.1, "ring": -0.15, "pinky": -0.4}
        for finger, s in spread.items():
            for k in range(4):
                j = skeleton.index(f"{side}_{finger}_{k + 1}")
                if finger == "thumb":
                    d[j] = np.array([0.3 * sx, -0.7, 0.6])
                else:
                    d[j] = np.array([0, -1.0, s])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    # place the pelvis so that the neck lands at the origin
    d = d * skeleton.bone_lengths[:, None]
    pos = directions_to_positions(d, skeleton)
    return (pos - pos[NECK]).astype(np.float32) + 0.0


def hand_length(skeleton: Skeleton = UPPER_BODY) -> float:
    """The template distance from the right wrist to the right middle fingertip: the unit of
    hand-frame shapes (the hand-frame loss, the recogniser's hand features)."""
    pose = template_pose(skeleton)
    tip, wrist = skeleton.index("right_middle_4"), skeleton.index("right_wrist")
    return float(np.linalg.norm(pose[tip] - pose[wrist]))
