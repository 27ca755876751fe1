"""Per-source joint maps onto the 53-joint upper body, and the mapping itself.

A :class:`JointMap` says, for some of our joints, which source joint (or mean of several)
sits there. :func:`map_to_upper_body` turns source world positions into our layout:

1. gather the mapped joints (confidence 1; every other joint gets confidence 0);
2. turn the source's up axis to +y (``up_axis="auto"``: the axis closest to the median
   pelvis -> neck direction) and rotate about y so that the body faces +z (left shoulder at +x;
   one rotation per clip by default, or per frame);
3. centre on the neck and scale so that the neck -> head distance matches our template;
4. fill every unmapped joint from the template pose (:func:`gesturegen.skeleton.template_pose`):
   its template bone vector, rotated with the joint's *guide* (a source segment whose observed
   direction stands for a template segment, e.g. the source neck -> head for our head) or, by
   default, with the rotation (shortest arc) that carries the template bone of the nearest
   mapped ancestor onto the observed one. A mapped bone of zero length in a frame is filled the
   same way (its confidence stays 1);
5. rebone to the template bone lengths (:func:`gesturegen.skeleton.rebone`) and centre on the
   neck again.

Maps shipped: CMU BVH, Bandai-Namco BVH, Mixamo BVH and SMPL-X (55 joints, as in BEAT2).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gesturegen.errors import UserError
from gesturegen.skeleton import NECK, UPPER_BODY, positions_to_directions, rebone, template_pose

_EPS = 1e-8
REQUIRED = (
    "pelvis",
    "neck",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
"""Our joints every map must provide (the facing and the arms come from them)."""

_FINGERS = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(frozen=True)
class Guide:
    """Fill ``joints`` (when unmapped) with the rotation that carries the template segment
    ``template`` (our joint names ``(a, b)``) onto the observed source segment ``source``."""

    joints: tuple[str, ...]
    source: tuple[str, str]
    template: tuple[str, str]


@dataclass(frozen=True)
class JointMap:
    """Which source joints give which of our 53 joints.

    Attributes:
        name: short source name (``cmu``, ``bandai``, ``mixamo``, ``smplx``).
        joints: our joint name -> source joint names (their mean is used).
        head: source joint whose distance from the mapped neck sets the scale.
        guides: fill rules for unmapped joints (see :class:`Guide`).
        up_axis: ``"auto"`` or one of ``"x" "y" "z" "-x" "-y" "-z"``.
    """

    name: str
    joints: dict[str, tuple[str, ...]]
    head: str
    guides: tuple[Guide, ...] = ()
    up_axis: str = "auto"
    aliases: dict[str, str] = field(default_factory=dict)

    def source_names(self) -> set[str]:
        return {s for src in self.joints.values() for s in src} | {self.head}


def canonical_joint_name(name: str) -> str:
    """Source joint names compared without namespace (``mixamorig:``), case and separators."""
    name = name.rsplit(":", 1)[-1].rsplit("|", 1)[-1]
    return re.sub(r"[^0-9a-z]", "", name.casefold())


def _side_maps(fmt: str, sides: dict[str, str], parts: dict[str, str]) -> dict[str, tuple[str]]:
    out = {}
    for side, s in sides.items():
        for ours, theirs in parts.items():
            out[f"{side}_{ours}"] = (fmt.format(s=s, part=theirs),)
    return out


def _hand_guides(pairs: dict[str, tuple[str, str]], tmpl_end: str) -> tuple[Guide, ...]:
    """Guides that turn the whole template hand with one observed hand segment per side."""
    guides = []
    for side, seg in pairs.items():
        joints = (f"{side}_hand_wrist",) + tuple(
            f"{side}_{f}_{k}" for f in _FINGERS for k in range(1, 5)
        )
        guides.append(Guide(joints, seg, (f"{side}_wrist", f"{side}_{tmpl_end}")))
    return tuple(guides)


def _head_guide(neck: str, head: str) -> Guide:
    return Guide(("nose", "head_top"), (neck, head), ("neck", "head_top"))


CMU = JointMap(
    name="cmu",
    joints={
        "pelvis": ("Hips",),
        "spine": ("Spine",),
        "neck": ("Neck",),
        **_side_maps(
            "{s}{part}",
            {"left": "Left", "right": "Right"},
            {"shoulder": "Arm", "elbow": "ForeArm", "wrist": "Hand"},
        ),
        "left_middle_1": ("LFingers",),
        "right_middle_1": ("RFingers",),
    },
    head="Head",
    guides=(
        _head_guide("Neck", "Head"),
        *_hand_guides(
            {"left": ("LeftHand", "LFingers"), "right": ("RightHand", "RFingers")}, "middle_1"
        ),
    ),
)
"""CMU mocap BVH (31 joints). Its hand is a wrist plus one finger segment (``LFingers``) and a
thumb joint at the wrist (no direction): the template hand is turned with the wrist ->
``LFingers`` segment; only the middle-finger base is measured."""

BANDAI = JointMap(
    name="bandai",
    joints={
        "pelvis": ("Hips",),
        "spine": ("Spine", "Chest"),
        "neck": ("Neck",),
        **_side_maps(
            "{part}_{s}",
            {"left": "L", "right": "R"},
            {"shoulder": "UpperArm", "elbow": "LowerArm", "wrist": "Hand"},
        ),
    },
    head="Head",
    guides=(_head_guide("Neck", "Head"),),
)
"""Bandai-Namco Research Motion BVH (22 joints, no fingers: the hands follow the forearm)."""

_MIXAMO_FINGERS = {f"{f}_{k}": f"Hand{f.capitalize()}{k}" for f in _FINGERS for k in range(1, 5)}
MIXAMO = JointMap(
    name="mixamo",
    joints={
        "pelvis": ("Hips",),
        "spine": ("Spine1",),
        "neck": ("Neck",),
        **_side_maps(
            "{s}{part}",
            {"left": "Left", "right": "Right"},
            {"shoulder": "Arm", "elbow": "ForeArm", "wrist": "Hand", **_MIXAMO_FINGERS},
        ),
    },
    head="Head",
    guides=(_head_guide("Neck", "Head"),),
)
"""Mixamo-style BVH (``mixamorig:`` prefixes ignored), fingers included."""

SMPLX_JOINT_NAMES = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "jaw",
    "left_eye_smplhf",
    "right_eye_smplhf",
    *(
        f"{s}_{f}{k}"
        for s in ("left", "right")
        for f in ("index", "middle", "pinky", "ring", "thumb")
        for k in (1, 2, 3)
    ),
)
"""The 55 SMPL-X joints in model order (BEAT2 ``poses`` is ``(T, 55 * 3)`` in this order)."""


def _smplx_joints() -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {
        "pelvis": ("pelvis",),
        "spine": ("spine2",),
        "neck": ("neck",),
        "nose": ("left_eye_smplhf", "right_eye_smplhf"),
    }
    for s in ("left", "right"):
        out[f"{s}_shoulder"] = (f"{s}_shoulder",)
        out[f"{s}_elbow"] = (f"{s}_elbow",)
        out[f"{s}_wrist"] = (f"{s}_wrist",)
        for f in _FINGERS:  # SMPL-X has joints 1..3 per finger; the tips (our 4) are filled
            for k in (1, 2, 3):
                out[f"{s}_{f}_{k}"] = (f"{s}_{f}{k}",)
    return out


SMPLX = JointMap(name="smplx", joints=_smplx_joints(), head="head", up_axis="auto")
"""SMPL-X (BEAT2): body, fingers without tips; the nose is the midpoint of the eyes."""

BVH_MAPS: tuple[JointMap, ...] = (CMU, BANDAI, MIXAMO)
ALL_MAPS: dict[str, JointMap] = {m.name: m for m in (CMU, BANDAI, MIXAMO, SMPLX)}


def choose_map(source_names: Sequence[str], maps: Sequence[JointMap] = BVH_MAPS) -> JointMap:
    """The map whose required joints are all present and that covers most source joints.

    Raises:
        UserError: no map fits (the message lists what the best one lacks).
    """
    have = {canonical_joint_name(n) for n in source_names}
    best, best_missing, best_score = None, None, -1
    for m in maps:
        needed = {canonical_joint_name(s) for ours in REQUIRED for s in m.joints.get(ours, ())}
        missing = sorted(needed - have)
        score = len({canonical_joint_name(s) for s in m.source_names()} & have)
        if not missing and score > best_score:
            best, best_score = m, score
        if best_missing is None or len(missing) < len(best_missing):
            best_missing = missing
    if best is None:
        raise UserError(
            f"no joint map fits this skeleton (closest map lacks "
            f"{', '.join(best_missing or [])}; joints: {', '.join(source_names)})"
        )
    return best


# ----------------------------------------------------------------------------- geometry


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)


def shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` carrying unit vectors ``a`` onto unit vectors ``b``.

    ``a`` and ``b`` broadcast against each other (``(..., 3)``). Antiparallel pairs get a half
    turn about an axis perpendicular to ``a``; a zero vector gives the identity.
    """
    a, b = np.broadcast_arrays(_unit(np.asarray(a, np.float64)), _unit(np.asarray(b, np.float64)))
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    vx = np.zeros(v.shape + (3,))
    vx[..., 0, 1], vx[..., 0, 2] = -v[..., 2], v[..., 1]
    vx[..., 1, 0], vx[..., 1, 2] = v[..., 2], -v[..., 0]
    vx[..., 2, 0], vx[..., 2, 1] = -v[..., 1], v[..., 0]
    k = np.where(c > -1 + 1e-6, 1.0 / (1.0 + np.maximum(c, -1 + 1e-6)), 0.0)
    rot = np.eye(3) + vx + (vx @ vx) * k[..., None, None]
    flip = c <= -1 + 1e-6
    if np.any(flip):
        aa = a[flip]
        helper = np.where(np.abs(aa[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        axis = _unit(np.cross(aa, helper))
        rot[flip] = 2 * axis[:, :, None] * axis[:, None, :] - np.eye(3)
    zero = (np.linalg.norm(a, axis=-1) < 0.5) | (np.linalg.norm(b, axis=-1) < 0.5)
    rot[zero] = np.eye(3)
    return rot


def _axis_vector(axis: str) -> np.ndarray:
    sign = -1.0 if axis.startswith("-") else 1.0
    v = np.zeros(3)
    v["xyz".index(axis[-1])] = sign
    return v


def _y_rotation(theta: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` about +y by ``theta`` (radians)."""
    c, s = np.cos(theta), np.sin(theta)
    rot = np.zeros(np.shape(theta) + (3, 3))
    rot[..., 0, 0], rot[..., 0, 2] = c, s
    rot[..., 1, 1] = 1.0
    rot[..., 2, 0], rot[..., 2, 2] = -s, c
    return rot


def _gather(positions: np.ndarray, names: Sequence[str], jmap: JointMap):
    index = {canonical_joint_name(n): i for i, n in enumerate(names)}

    def pick(src: Sequence[str]) -> np.ndarray | None:
        idx = [index.get(canonical_joint_name(s)) for s in src]
        if any(i is None for i in idx):
            return None
        return positions[:, idx].mean(axis=1)

    n_frames = positions.shape[0]
    out = np.zeros((n_frames, UPPER_BODY.n_joints, 3))
    mapped = np.zeros(UPPER_BODY.n_joints, bool)
    for ours, src in jmap.joints.items():
        p = pick(src)
        if p is not None:
            out[:, UPPER_BODY.index(ours)] = p
            mapped[UPPER_BODY.index(ours)] = True
    missing = [j for j in REQUIRED if not mapped[UPPER_BODY.index(j)]]
    if missing:
        raise UserError(f"joint map {jmap.name!r}: source lacks joints for {', '.join(missing)}")
    head = pick([jmap.head])
    return out, mapped, head, pick


def map_to_upper_body(
    positions: np.ndarray,
    names: Sequence[str],
    jmap: JointMap,
    facing: str = "clip",
) -> tuple[np.ndarray, np.ndarray]:
    """Source world positions -> our 53-joint positions and confidence.

    Args:
        positions: ``(T, Js, 3)`` source joint positions (any units and up axis).
        names: ``Js`` source joint names.
        jmap: the joint map for this source.
        facing: ``"clip"`` (one rotation about the vertical for the whole clip, keeping
            turns of the body), ``"frame"`` (face +z in every frame) or ``"none"``.

    Returns:
        ``(positions (T, 53, 3) float32 with template bone lengths, neck at the origin, y up,
        facing +z; confidence (T, 53) float32: 1 measured, 0 filled from the template)``.

    Raises:
        UserError: the source lacks a required joint or ``facing`` is unknown.
    """
    if facing not in ("clip", "frame", "none"):
        raise UserError(f"facing must be clip, frame or none, got {facing!r}")
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 3 or positions.shape[1] != len(names) or positions.shape[-1] != 3:
        raise ValueError(f"positions must be (T, {len(names)}, 3), got {positions.shape}")
    gathered, mapped, head, pick = _gather(positions, names, jmap)
    guide_src = {g: (pick([g.source[0]]), pick([g.source[1]])) for g in jmap.guides}

    # 1. up axis -> +y, 2. facing +z
    pel, nk = UPPER_BODY.index("pelvis"), NECK
    if jmap.up_axis == "auto":
        up_dir = np.median(gathered[:, nk] - gathered[:, pel], axis=0)
        axis = int(np.argmax(np.abs(up_dir)))
        up = np.zeros(3)
        up[axis] = np.sign(up_dir[axis]) or 1.0
    else:
        up = _axis_vector(jmap.up_axis)
    rot = shortest_arc(up, np.array([0.0, 1.0, 0.0]))  # (3, 3)
    ls, rs = UPPER_BODY.index("left_shoulder"), UPPER_BODY.index("right_shoulder")
    left = (gathered[:, ls] - gathered[:, rs]) @ rot.T  # (T, 3)
    if facing != "none":
        theta = np.arctan2(left[:, 2], left[:, 0])  # angle of the shoulder line in x-z
        if facing == "clip":
            theta = np.full_like(theta, np.arctan2(np.sin(theta).mean(), np.cos(theta).mean()))
        rot = _y_rotation(theta) @ rot  # (T, 3, 3)
    else:
        rot = np.broadcast_to(rot, (positions.shape[0], 3, 3))

    def apply(p: np.ndarray) -> np.ndarray:  # (T, ..., 3)
        return np.einsum("tij,t...j->t...i", rot, p)

    gathered = apply(gathered)
    origin = gathered[:, nk : nk + 1].copy()
    gathered = gathered - origin
    # 3. scale: neck -> head distance like the template's neck -> head top
    tmpl = template_pose().astype(np.float64)
    ref = np.linalg.norm(tmpl[UPPER_BODY.index("head_top")] - tmpl[nk])
    if head is not None:
        dist = np.median(np.linalg.norm(apply(head) - origin[:, 0], axis=-1))
    else:
        dist = np.median(np.linalg.norm(gathered[:, ls] - gathered[:, rs], axis=-1))
        ref = np.linalg.norm(tmpl[ls] - tmpl[rs])
    scale = ref / dist if dist > _EPS else 1.0
    gathered *= scale

    # 4. fill unmapped joints from the template
    tmpl_dir = positions_to_directions(tmpl)
    guide_of: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for g, (a, b) in guide_src.items():
        if a is None or b is None:
            continue
        observed = apply(b) - apply(a)  # (T, 3), direction only
        t0, t1 = (UPPER_BODY.index(n) for n in g.template)
        r = shortest_arc(tmpl[t1] - tmpl[t0], observed)
        for name in g.joints:
            guide_of.setdefault(UPPER_BODY.index(name), r)
    out = np.zeros_like(gathered)
    parents = UPPER_BODY.parents
    for j in UPPER_BODY.order:
        p = parents[j]
        if p < 0:
            out[:, j] = gathered[:, j]  # the root is always mapped (REQUIRED)
            continue
        if j in guide_of:
            r = guide_of[j]
        else:
            a = p
            while a >= 0 and not mapped[a]:
                a = parents[a]
            pa = parents[a] if a >= 0 else -1
            if a < 0 or pa < 0:
                r = np.broadcast_to(np.eye(3), out.shape[:1] + (3, 3))
            else:
                r = shortest_arc(tmpl[a] - tmpl[pa], out[:, a] - out[:, pa])
        filled = out[:, p] + np.einsum("tij,j->ti", r, tmpl_dir[j])
        if mapped[j]:
            bone = gathered[:, j] - out[:, p]
            short = np.linalg.norm(bone, axis=-1) < 1e-6 * max(ref, _EPS)
            out[:, j] = np.where(short[:, None], filled, gathered[:, j])
        else:
            out[:, j] = filled
    # 5. template bone lengths, neck at the origin
    out = rebone(out)
    out = out - out[:, nk : nk + 1]
    confidence = np.broadcast_to(mapped.astype(np.float32), out.shape[:2]).copy()
    return out.astype(np.float32), confidence
