"""BVH motion files: export positions as joint rotations (inverse kinematics), read any BVH.

Export (:func:`write_bvh`) writes the 53-joint hierarchy of :mod:`gesturegen.skeleton`
(fingers included). The rest pose is :func:`~gesturegen.skeleton.template_pose`; every
``OFFSET`` is a template bone vector. Rotation channels are ``Zrotation Xrotation Yrotation``
(local rotation ``Rz @ Rx @ Ry``, intrinsic Z-X-Y), degrees, unwrapped over time. The root
(pelvis) has 6 channels (``Xposition Yposition Zposition`` first). Leaves (head top, finger
tips) are joints with zero rotation and an ``End Site`` half a bone further.

Inverse kinematics, per frame: the world rotation of a joint is the rotation that carries its
rest-pose child bones onto the observed ones. One child: the shortest-arc rotation. Several
children (neck, body wrists, hand wrists): a weighted Kabsch (SVD) fit of all child
directions, weighted by the number of joints below each child, so a residual falls where it
moves fewest joints. Local rotations are ``R_parent^T @ R_joint``.

No single rotation can match several children that do not move rigidly together (a shrug
moves a shoulder relative to the nose; finger bases spread). By default (``exact=True``) the
children of multi-child joints (nose, shoulders, hand wrists, finger bases: 15 joints) also get
``Xposition Yposition Zposition`` channels holding their exact offset in the parent's frame, so
FK of the file reproduces the positions (up to print precision) for any motion with template
bone lengths; the rotations stay the Kabsch fit, so a rig driven only by rotations still looks
right. ``exact=False`` writes rotation channels only (3 per non-root joint), exact for motion in
which those joints move rigidly and a best fit otherwise.

Import (:func:`read_bvh`) parses any hierarchy (any channel order, position channels on any
joint replacing its offset) and runs forward kinematics, returning world positions in the
file's units.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gesturegen.errors import UserError
from gesturegen.skeleton import UPPER_BODY, Skeleton, template_pose

__all__ = ["write_bvh", "read_bvh", "world_rotations", "local_rotations", "BvhJoint"]

ROTATION_ORDER = "ZXY"
_EPS = 1e-9


# ----------------------------------------------------------------------------- rotations


def _shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` taking unit vectors ``a`` (``(3,)`` or ``(T, 3)``) onto unit
    vectors ``b`` ``(T, 3)``."""
    a = np.broadcast_to(a, b.shape)
    v = np.cross(a, b)  # (T, 3)
    c = (a * b).sum(-1)  # (T,)
    vx = np.zeros(b.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2] = -v[..., 2], v[..., 1]
    vx[..., 1, 0], vx[..., 1, 2] = v[..., 2], -v[..., 0]
    vx[..., 2, 0], vx[..., 2, 1] = -v[..., 1], v[..., 0]
    safe = np.where(c > -1 + 1e-6, 1.0 / (1.0 + np.maximum(c, -1 + 1e-6)), 0.0)
    rot = np.eye(3) + vx + (vx @ vx) * safe[..., None, None]
    flip = c <= -1 + 1e-6
    if flip.any():  # antiparallel: half turn about an axis perpendicular to a
        for t in np.flatnonzero(flip):
            axis = np.cross(a[t], [1.0, 0, 0] if abs(a[t][0]) < 0.9 else [0, 1.0, 0])
            axis /= np.linalg.norm(axis)
            rot[t] = 2 * np.outer(axis, axis) - np.eye(3)
    return rot


def _kabsch(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` minimising ``sum_c w_c |R a_c - b_tc|^2``.

    Args:
        a: ``(C, 3)`` rest vectors; b: ``(T, C, 3)`` observed vectors; w: ``(C,)`` or ``(T, C)``.
    """
    w = np.broadcast_to(w, b.shape[:-1])
    h = np.einsum("tc,ci,tcj->tij", w, a, b)  # (T, 3, 3)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    fix = np.zeros(h.shape)
    fix[:, 0, 0] = fix[:, 1, 1] = 1.0
    fix[:, 2, 2] = d
    return np.swapaxes(vt, -1, -2) @ fix @ np.swapaxes(u, -1, -2)


def _subtree_sizes(skeleton: Skeleton) -> np.ndarray:
    size = np.ones(skeleton.n_joints)
    for j in skeleton.order[::-1]:
        p = skeleton.parents[j]
        if p >= 0:
            size[p] += size[j]
    return size


def world_rotations(
    positions: np.ndarray, skeleton: Skeleton = UPPER_BODY, rest: np.ndarray | None = None
) -> np.ndarray:
    """World rotation matrices ``(T, J, 3, 3)`` that carry the rest pose's bones onto ``positions``.

    Args:
        positions: ``(T, J, 3)`` joint positions.
        rest: ``(J, 3)`` rest pose (default: the skeleton's template pose).

    Returns:
        Per joint the rotation of its child bones (leaves: the parent's rotation).
    """
    positions = np.asarray(positions, np.float64)
    rest = np.asarray(template_pose(skeleton) if rest is None else rest, np.float64)
    n_frames, n_joints = positions.shape[:2]
    sizes = _subtree_sizes(skeleton)
    world = np.empty((n_frames, n_joints, 3, 3))
    for j in skeleton.order:
        p = skeleton.parents[j]
        children = skeleton.children(j)
        if not children:
            world[:, j] = world[:, p] if p >= 0 else np.eye(3)
            continue
        a = rest[children] - rest[j]  # (C, 3)
        a_len = np.linalg.norm(a, axis=-1)
        b = positions[:, children] - positions[:, j : j + 1]  # (T, C, 3)
        b_len = np.linalg.norm(b, axis=-1)
        if len(children) == 1:
            b_unit = b[:, 0] / np.maximum(b_len[:, :1], _EPS)
            a_unit = a[0] / max(a_len[0], _EPS)
            if p >= 0:
                # the swing from the rest bone as the parent carries it: small angles and
                # the parent's twist, where the arc from the rest pose itself nears a half
                # turn (a curled finger) and rounding flips its axis
                carried = world[:, p] @ a_unit  # (T, 3)
                rot = _shortest_arc(carried, b_unit) @ world[:, p]
            else:
                rot = _shortest_arc(a_unit, b_unit)
            degenerate = b_len[:, 0] < _EPS
        else:
            b_scaled = b * (a_len / np.maximum(b_len, _EPS))[..., None]
            weights = sizes[children] * (b_len > _EPS)
            rot = _kabsch(a, b_scaled, weights)
            degenerate = weights.sum(axis=-1) == 0
        if degenerate.any():  # bones of zero length: keep the parent's orientation
            rot[degenerate] = world[degenerate, p] if p >= 0 else np.eye(3)
        world[:, j] = rot
    return world


def local_rotations(world: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """World rotations ``(T, J, 3, 3)`` -> rotations relative to the parent ``(T, J, 3, 3)``."""
    local = world.copy()
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            local[:, j] = np.swapaxes(world[:, p], -1, -2) @ world[:, j]
    return local


def translated_joints(skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Boolean ``(J,)``: joints whose parent has several children (they get position channels)."""
    counts = np.bincount(skeleton.parents[skeleton.parents >= 0], minlength=skeleton.n_joints)
    return np.array([p >= 0 and counts[p] > 1 for p in skeleton.parents])


# ----------------------------------------------------------------------------- writing


def _fmt(values: np.ndarray, digits: int) -> str:
    return " ".join(f"{v:.{digits}f}" for v in values)


def write_bvh(
    path: str | Path,
    positions: np.ndarray,
    fps: float,
    skeleton: Skeleton = UPPER_BODY,
    scale: float = 1.0,
    exact: bool = True,
) -> Path:
    """Write positions ``(T, J, 3)`` as a BVH with joint rotations (atomic write).

    Args:
        path: output ``.bvh``.
        positions: ``(T, J, 3)`` world positions, y up, on ``skeleton``.
        fps: frame rate (``Frame Time = 1 / fps``).
        scale: factor applied to offsets and positions (e.g. 100 for centimetres).
        exact: give the children of multi-child joints (nose, shoulders, hand wrists, finger
            bases) position channels holding their exact offset in the parent's frame, so
            non-rigid motion there (shrugs, head turns, palm spread) is reproduced exactly.
            ``False`` writes rotation channels only and relies on the Kabsch fit there.

    Returns:
        The written path.
    """
    path = Path(path)
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 3 or positions.shape[1:] != (skeleton.n_joints, 3):
        raise ValueError(f"positions must be (T, {skeleton.n_joints}, 3), got {positions.shape}")
    if not np.isfinite(positions).all():
        raise ValueError("positions contain NaN or inf")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    rest = template_pose(skeleton).astype(np.float64)
    world = world_rotations(positions, skeleton, rest)  # (T, J, 3, 3)
    local = local_rotations(world, skeleton)
    euler = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler(ROTATION_ORDER, degrees=True)
    euler = np.unwrap(euler.reshape(local.shape[:2] + (3,)), axis=0, period=360.0)
    moved = translated_joints(skeleton) & exact
    parent_world = world[:, np.maximum(skeleton.parents, 0)]
    rel = positions - positions[:, np.maximum(skeleton.parents, 0)]
    translation = np.einsum("tjki,tjk->tji", parent_world, rel) * scale  # R_parent^T @ rel

    root = int(np.flatnonzero(skeleton.parents < 0)[0])
    rot_axes = " ".join(f"{a}rotation" for a in ROTATION_ORDER)
    pos_axes = "Xposition Yposition Zposition"
    lines = ["HIERARCHY"]
    order: list[int] = []

    def emit(j: int, depth: int) -> None:
        ind = "  " * depth
        order.append(j)
        p = skeleton.parents[j]
        offset = np.zeros(3) if p < 0 else (rest[j] - rest[p]) * scale
        lines.append(f"{ind}{'ROOT' if p < 0 else 'JOINT'} {skeleton.names[j]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET {_fmt(offset, 6)}")
        if p < 0 or moved[j]:
            lines.append(f"{ind}  CHANNELS 6 {pos_axes} {rot_axes}")
        else:
            lines.append(f"{ind}  CHANNELS 3 {rot_axes}")
        children = skeleton.children(j)
        for c in children:
            emit(c, depth + 1)
        if not children:
            tip = offset * 0.5 if p >= 0 and np.linalg.norm(offset) > 0 else np.array([0, 0.01, 0])
            lines.extend(
                [f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET {_fmt(tip, 6)}", f"{ind}  }}"]
            )
        lines.append(f"{ind}}}")

    emit(root, 0)
    lines += ["MOTION", f"Frames: {positions.shape[0]}", f"Frame Time: {1.0 / fps:.8f}"]
    root_pos = positions[:, root] * scale
    for t in range(positions.shape[0]):
        parts = []
        for j in order:
            if j == root:
                parts.append(_fmt(root_pos[t], 6))
            elif moved[j]:
                parts.append(_fmt(translation[t, j], 6))
            parts.append(_fmt(euler[t, j], 4))
        lines.append(" ".join(parts))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text("\n".join(lines) + "\n", "ascii")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


# ----------------------------------------------------------------------------- reading


@dataclass
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray  # (3,)
    channels: list[str]
    first_channel: int  # column of its first channel in the motion data


class _Tokens:
    def __init__(self, path: Path, text: str):
        self.path = path
        self.items: list[tuple[str, int]] = []
        for n, line in enumerate(text.splitlines(), 1):
            self.items += [(tok, n) for tok in line.replace("{", " { ").replace("}", " } ").split()]
        self.i = 0

    def error(self, msg: str) -> UserError:
        n = self.items[min(self.i, len(self.items) - 1)][1] if self.items else 1
        return UserError(f"{self.path}:{n}: {msg}")

    def peek(self) -> str:
        return self.items[self.i][0] if self.i < len(self.items) else ""

    def next(self) -> str:
        if self.i >= len(self.items):
            raise self.error("unexpected end of file")
        self.i += 1
        return self.items[self.i - 1][0]

    def expect(self, word: str) -> None:
        got = self.next()
        if got.lower() != word.lower():
            self.i -= 1
            raise self.error(f"expected {word!r}, got {got!r}")

    def number(self) -> float:
        """The next token as a finite number (NaN, inf and overflowing numbers are errors)."""
        tok = self.next()
        try:
            value = float(tok)
        except ValueError:
            self.i -= 1
            raise self.error(f"expected a number, got {tok[:40]!r}") from None
        if not np.isfinite(value):
            self.i -= 1
            raise self.error(f"expected a finite number, got {tok[:40]!r}")
        return value

    def count(self, what: str) -> int:
        """The next token as a whole number ``>= 0`` (a count)."""
        value = self.number()
        if value < 0 or value != int(value):
            self.i -= 1
            raise self.error(f"{what} must be a whole number >= 0, got {value:g}")
        return int(value)


_CHANNELS = {f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}
MIN_FRAME_TIME = 1e-5  # 100 kHz
MAX_FRAME_TIME = 10.0


MAX_DEPTH = 200
"""Deepest joint nesting read (real skeletons are far shallower; deeper is a broken file)."""


def _parse_joint(
    tok: _Tokens, name: str, parent: int, joints: list[BvhJoint], n_ch: int, depth: int = 0
) -> int:
    if depth > MAX_DEPTH:
        raise tok.error(f"joints nested more than {MAX_DEPTH} deep")
    tok.expect("{")
    index = len(joints)
    tok.expect("OFFSET")
    offset = np.array([tok.number() for _ in range(3)])
    channels: list[str] = []
    if tok.peek().upper() == "CHANNELS":
        tok.next()
        count = tok.count("CHANNELS")
        if count > len(_CHANNELS):
            raise tok.error(f"joint {name!r} has {count} channels (at most {len(_CHANNELS)})")
        for _ in range(count):
            ch = tok.next()
            key = ch[0].upper() + ch[1:].lower()
            if key not in _CHANNELS:
                tok.i -= 1
                raise tok.error(f"unknown channel {ch!r} in joint {name!r}")
            channels.append(key)
    joints.append(BvhJoint(name, parent, offset, channels, n_ch))
    n_ch += len(channels)
    while True:
        word = tok.next()
        if word == "}":
            return n_ch
        if word.upper() == "JOINT":
            n_ch = _parse_joint(tok, tok.next(), index, joints, n_ch, depth + 1)
        elif word.upper() == "END":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            for _ in range(3):
                tok.number()
            tok.expect("}")
        else:
            tok.i -= 1
            raise tok.error(f"expected JOINT, End Site or '}}' in joint {name!r}, got {word!r}")


def _axis_matrices(axis: str, angles_deg: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` about the world ``axis`` ("X", "Y" or "Z") by ``angles_deg``."""
    a = np.deg2rad(angles_deg)
    c, s = np.cos(a), np.sin(a)
    i, k = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]
    out = np.zeros(a.shape + (3, 3))
    out[..., "XYZ".index(axis), "XYZ".index(axis)] = 1.0
    out[..., i, i] = c
    out[..., k, k] = c
    out[..., i, k] = -s
    out[..., k, i] = s
    return out


def read_bvh(path: str | Path) -> tuple[np.ndarray, float, list[str], np.ndarray]:
    """Read any BVH file and compute joint world positions by forward kinematics.

    Args:
        path: a ``.bvh`` file (any hierarchy and channel order).

    Returns:
        ``(positions (T, J, 3) float64 in file units, fps, joint_names, parents (J,) int)`` in
        the file's joint order (End Sites are not joints).

    Raises:
        UserError: unreadable or malformed file (message with file and line).
    """
    path = Path(path)
    try:
        text = path.read_text("utf-8", errors="replace")
    except FileNotFoundError:
        raise UserError(f"{path}: file not found") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    tok = _Tokens(path, text)
    tok.expect("HIERARCHY")
    joints: list[BvhJoint] = []
    n_ch = 0
    while tok.peek().upper() == "ROOT":
        tok.next()
        n_ch = _parse_joint(tok, tok.next(), -1, joints, n_ch)
    if not joints:
        raise tok.error("no ROOT joint")
    tok.expect("MOTION")
    tok.expect("Frames:")
    n_frames = tok.count("Frames")
    tok.expect("Frame")
    tok.expect("Time:")
    frame_time = tok.number()
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise tok.error(
            f"Frame Time must be {MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} s, got {frame_time:g}"
        )
    start = tok.i
    try:
        data = np.array([float(t) for t, _ in tok.items[start:]], np.float64)
    except ValueError:
        raise UserError(f"{path}: motion data contains a non-number") from None
    if not np.isfinite(data).all():
        raise UserError(f"{path}: motion data contains NaN or inf")
    if data.size != n_frames * n_ch:
        raise UserError(
            f"{path}: motion data has {data.size} values, expected "
            f"{n_frames} frames x {n_ch} channels = {n_frames * n_ch}"
        )
    data = data.reshape(n_frames, n_ch)
    positions = np.zeros((n_frames, len(joints), 3))
    world = np.zeros((n_frames, len(joints), 3, 3))
    for j, joint in enumerate(joints):
        trans = np.broadcast_to(joint.offset, (n_frames, 3)).copy()
        rot = np.broadcast_to(np.eye(3), (n_frames, 3, 3)).copy()
        for k, ch in enumerate(joint.channels):
            col = data[:, joint.first_channel + k]
            axis = "XYZ".index(ch[0])
            if ch.endswith("position"):
                trans[:, axis] = col
            else:
                rot = rot @ _axis_matrices(ch[0], col)
        if joint.parent < 0:
            positions[:, j] = trans
            world[:, j] = rot
        else:
            p = joint.parent
            positions[:, j] = positions[:, p] + np.einsum("tij,tj->ti", world[:, p], trans)
            world[:, j] = world[:, p] @ rot
    if not np.isfinite(positions).all():
        raise UserError(f"{path}: motion values too large (joint positions overflow)")
    parents = np.array([jt.parent for jt in joints], np.int64)
    return positions, 1.0 / frame_time, [jt.name for jt in joints], parents
