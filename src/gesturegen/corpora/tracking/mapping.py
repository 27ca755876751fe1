"""MediaPipe Holistic landmarks (pose 33 + two hands of 21) -> the 53-joint skeleton.

Pure numpy; no MediaPipe import. The steps follow the reference tracking pipeline
(``reference-implementation.md`` section 1.1) in our conventions:

1. MediaPipe axes (x right in the image, y down, z away from the camera) become skeleton axes
   (x towards the subject's left when they face the camera, y up, z towards the camera, which
   is the facing direction of the template pose): ``(x, -y, -z)``.
2. The 11 body joints come from the pose world landmarks: pelvis = mid-hips, neck =
   mid-shoulders, spine = their midpoint, nose, head top = mid-ears + ``HEAD_TOP_FACE_RATIO``
   x (mid-eyes - mid-mouth) (MediaPipe has no head-top point), shoulders, elbows, wrists.
3. Every frame is neck-centred and divided by its head-neck length.
4. Each tracked hand (image landmarks; MediaPipe's order is our 21-keypoint order: 0 wrist,
   1-4 thumb, 5-8 index, 9-12 middle, 13-16 ring, 17-20 pinky) is scaled by the head-neck
   length in the image and attached to the body wrist. A missing hand is filled with the
   template pose's hand, attached to the wrist, and gets confidence 0.
5. Frames without a person take the body linearly interpolated from their neighbours
   (confidence 0); the result is smoothed over time and given the template bone lengths
   with :func:`gesturegen.skeleton.rebone` (only bone directions of the tracker survive).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gesturegen.skeleton import UPPER_BODY, Skeleton, rebone, smooth, template_pose

N_POSE_LANDMARKS = 33
"""Landmarks of the MediaPipe (BlazePose) body model."""

N_HAND_LANDMARKS = 21
"""Landmarks of the MediaPipe hand model (same order as our hand keypoints)."""

POSE_INDEX = {
    "nose": 0,
    "left_eye": 2,
    "right_eye": 5,
    "left_ear": 7,
    "right_ear": 8,
    "mouth_left": 9,
    "mouth_right": 10,
    "left_shoulder": 11,
    "right_shoulder": 12,
    "left_elbow": 13,
    "right_elbow": 14,
    "left_wrist": 15,
    "right_wrist": 16,
    "left_hip": 23,
    "right_hip": 24,
}
"""MediaPipe pose landmark indices used by the mapping (subject's left/right)."""

HEAD_TOP_FACE_RATIO = 1.8
"""Head top = mid-ears + this x (mid-eyes - mid-mouth): eye-mouth ~7 cm, ear-crown ~13 cm."""

HAND_ATTACH_EPS = 1e-3
"""Offset (head-neck units) of a tracked hand's wrist keypoint along the forearm from the body
wrist: only its direction survives rebone (the hand-wrist bone then gets its template length)."""

SIDES = ("left", "right")

# our body joint -> MediaPipe landmarks whose mean is its position (head top: see below)
_BODY_SOURCES = {
    "pelvis": ("left_hip", "right_hip"),
    "neck": ("left_shoulder", "right_shoulder"),
    "nose": ("nose",),
    "left_shoulder": ("left_shoulder",),
    "left_elbow": ("left_elbow",),
    "left_wrist": ("left_wrist",),
    "right_shoulder": ("right_shoulder",),
    "right_elbow": ("right_elbow",),
    "right_wrist": ("right_wrist",),
}
_HEAD_TOP_SOURCES = ("left_ear", "right_ear", "left_eye", "right_eye", "mouth_left", "mouth_right")


@dataclass(frozen=True)
class FrameLandmarks:
    """One frame of MediaPipe Holistic output, in MediaPipe axes (x right, y down, z away).

    Attributes:
        pose_world: ``(33, 3)`` metres, hip-centred; NaN where no person was found.
        pose_image: ``(33, 3)`` pixels ``(x * W, y * H, z * W)``; NaN where no person.
        visibility: ``(33,)`` MediaPipe visibility in [0, 1]; 0 where no person.
        left_hand: ``(21, 3)`` pixels; NaN where the subject's left hand is missing.
        right_hand: ``(21, 3)`` pixels; NaN where the right hand is missing.
    """

    pose_world: np.ndarray
    pose_image: np.ndarray
    visibility: np.ndarray
    left_hand: np.ndarray
    right_hand: np.ndarray

    @classmethod
    def empty(cls) -> FrameLandmarks:
        """A frame where nothing was found."""
        nan_pose = np.full((N_POSE_LANDMARKS, 3), np.nan, np.float32)
        nan_hand = np.full((N_HAND_LANDMARKS, 3), np.nan, np.float32)
        return cls(
            nan_pose,
            nan_pose.copy(),
            np.zeros(N_POSE_LANDMARKS, np.float32),
            nan_hand,
            nan_hand.copy(),
        )


@dataclass(frozen=True)
class LandmarkSequence:
    """MediaPipe Holistic output over ``T`` frames (fields as :class:`FrameLandmarks`, plus T).

    Attributes:
        pose_world: ``(T, 33, 3)``.
        pose_image: ``(T, 33, 3)``.
        visibility: ``(T, 33)``.
        left_hand: ``(T, 21, 3)``.
        right_hand: ``(T, 21, 3)``.
    """

    pose_world: np.ndarray
    pose_image: np.ndarray
    visibility: np.ndarray
    left_hand: np.ndarray
    right_hand: np.ndarray

    def __post_init__(self) -> None:
        t = self.visibility.shape[0]
        want = {
            "pose_world": (t, N_POSE_LANDMARKS, 3),
            "pose_image": (t, N_POSE_LANDMARKS, 3),
            "visibility": (t, N_POSE_LANDMARKS),
            "left_hand": (t, N_HAND_LANDMARKS, 3),
            "right_hand": (t, N_HAND_LANDMARKS, 3),
        }
        for name, shape in want.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ValueError(f"LandmarkSequence.{name}: expected shape {shape}, got {got}")

    def __len__(self) -> int:
        return int(self.visibility.shape[0])

    @classmethod
    def stack(cls, frames: Sequence[FrameLandmarks]) -> LandmarkSequence:
        """Stack per-frame results into ``(T, ...)`` arrays."""
        if not frames:
            raise ValueError("LandmarkSequence.stack: no frames")
        return cls(
            *(
                np.stack([getattr(f, n) for f in frames]).astype(np.float32)
                for n in ("pose_world", "pose_image", "visibility", "left_hand", "right_hand")
            )
        )

    def slice(self, start: int, stop: int) -> LandmarkSequence:
        """Frames ``start:stop``."""
        return LandmarkSequence(
            self.pose_world[start:stop],
            self.pose_image[start:stop],
            self.visibility[start:stop],
            self.left_hand[start:stop],
            self.right_hand[start:stop],
        )

    @property
    def pose_present(self) -> np.ndarray:
        """``(T,)`` bool: a person was found (all world landmarks finite)."""
        return np.isfinite(self.pose_world).all(axis=(1, 2))

    def hand_present(self, side: str) -> np.ndarray:
        """``(T,)`` bool: the subject's ``side`` hand was found (all 21 landmarks finite)."""
        return np.isfinite(getattr(self, f"{side}_hand")).all(axis=(1, 2))


@dataclass(frozen=True)
class MappedMotion:
    """Tracked motion on the 53-joint skeleton.

    Attributes:
        positions: ``(T, 53, 3)`` float32, y up, neck at the origin, template bone lengths.
        confidence: ``(T, 53)`` float32 in [0, 1] (visibility for the body, hand presence).
        pose_present: ``(T,)`` bool, a person was tracked in the frame.
        hand_present: ``(T, 2)`` bool, left and right hand tracked.
    """

    positions: np.ndarray
    confidence: np.ndarray
    pose_present: np.ndarray
    hand_present: np.ndarray


def to_skeleton_axes(points: np.ndarray) -> np.ndarray:
    """MediaPipe axes ``(..., 3)`` (x right, y down, z away) -> skeleton axes ``(x, -y, -z)``."""
    return np.asarray(points) * np.array([1.0, -1.0, -1.0])


def _mid(pose: np.ndarray, names: Sequence[str]) -> np.ndarray:
    return pose[..., [POSE_INDEX[n] for n in names], :].mean(axis=-2)


def head_top(pose: np.ndarray) -> np.ndarray:
    """Head-top estimate ``(..., 3)`` from pose landmarks ``(..., 33, 3)`` (any axes)."""
    ears = _mid(pose, ("left_ear", "right_ear"))
    face_up = _mid(pose, ("left_eye", "right_eye")) - _mid(pose, ("mouth_left", "mouth_right"))
    return ears + HEAD_TOP_FACE_RATIO * face_up


def body_from_pose(
    pose: np.ndarray, visibility: np.ndarray, skeleton: Skeleton = UPPER_BODY
) -> tuple[np.ndarray, np.ndarray]:
    """The skeleton's body joints from pose landmarks.

    Args:
        pose: ``(T, 33, 3)`` pose landmarks (any axes; skeleton axes give skeleton positions).
        visibility: ``(T, 33)`` MediaPipe visibility.

    Returns:
        ``(positions (T, B, 3), confidence (T, B))`` for the ``B = 11`` joints of
        ``skeleton.parts["body"]`` in skeleton order; a joint built from several landmarks
        takes the lowest of their visibilities.
    """
    body = skeleton.parts["body"]
    names = skeleton.names[body]
    out = np.zeros(pose.shape[:-2] + (len(names), 3), np.float64)
    conf = np.zeros(pose.shape[:-2] + (len(names),), np.float64)

    def vis(srcs: Sequence[str]) -> np.ndarray:
        return visibility[..., [POSE_INDEX[n] for n in srcs]].min(axis=-1)

    for j, name in enumerate(names):
        if name in _BODY_SOURCES:
            out[..., j, :] = _mid(pose, _BODY_SOURCES[name])
            conf[..., j] = vis(_BODY_SOURCES[name])
        elif name == "head_top":
            out[..., j, :] = head_top(pose)
            conf[..., j] = vis(_HEAD_TOP_SOURCES)
    spine = names.index("spine")
    pelvis, neck = names.index("pelvis"), names.index("neck")
    out[..., spine, :] = 0.5 * (out[..., pelvis, :] + out[..., neck, :])
    conf[..., spine] = np.minimum(conf[..., pelvis], conf[..., neck])
    return out, conf


def head_neck_length(body: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """``(...)`` distance head top - neck of body joints ``(..., 11, 3)``."""
    top, neck = skeleton.index("head_top"), skeleton.index("neck")
    return np.linalg.norm(body[..., top, :] - body[..., neck, :], axis=-1)


def normalize_body(body: np.ndarray, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Neck-centre body joints ``(T, 11, 3)`` and divide each frame by its head-neck length."""
    centred = body - body[..., skeleton.index("neck"), None, :]
    scale = head_neck_length(body, skeleton)
    return centred / np.maximum(scale, 1e-9)[..., None, None]


def _interpolate_missing(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill frames where ``valid`` is False by linear interpolation over time (edges held)."""
    flat = values.reshape(len(values), -1).copy()
    t = np.arange(len(values))
    good = np.flatnonzero(valid)
    for c in range(flat.shape[1]):
        flat[~valid, c] = np.interp(t[~valid], good, flat[good, c])
    return flat.reshape(values.shape)


def _template_parts(skeleton: Skeleton) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Template body ``(11, 3)`` and hands relative to their body wrist ``(21, 3)``, both in
    head-neck units."""
    tmpl = template_pose(skeleton).astype(np.float64)
    scale = float(head_neck_length(tmpl[skeleton.parts["body"]], skeleton))
    hands = {
        s: (tmpl[skeleton.parts[f"{s}_hand"]] - tmpl[skeleton.index(f"{s}_wrist")]) / scale
        for s in SIDES
    }
    return tmpl[skeleton.parts["body"]] / scale, hands


def map_landmarks(
    landmarks: LandmarkSequence, smooth_window: int = 5, skeleton: Skeleton = UPPER_BODY
) -> MappedMotion:
    """MediaPipe Holistic landmarks over ``T`` frames -> 53-joint motion with confidence.

    Args:
        landmarks: the tracker output of one clip (one scene).
        smooth_window: odd window of the centred moving average (1 = no smoothing).

    Returns:
        :class:`MappedMotion` with positions ``(T, 53, 3)`` (neck-centred, template bone
        lengths, y up) and confidence ``(T, 53)``.
    """
    n = len(landmarks)
    pose_ok = landmarks.pose_present
    pose_world = np.nan_to_num(to_skeleton_axes(landmarks.pose_world.astype(np.float64)))
    pose_image = np.nan_to_num(to_skeleton_axes(landmarks.pose_image.astype(np.float64)))
    body, body_conf = body_from_pose(pose_world, landmarks.visibility.astype(np.float64), skeleton)
    body_conf = np.where(pose_ok[:, None], np.clip(body_conf, 0.0, 1.0), 0.0)
    tmpl_body, tmpl_hands = _template_parts(skeleton)
    if pose_ok.any():
        body = _interpolate_missing(normalize_body(body, skeleton), pose_ok)
    else:
        body = np.broadcast_to(tmpl_body, body.shape).copy()
    # hands are image landmarks: scale them by the head-neck length in the image plane (x, y)
    image_body, _ = body_from_pose(
        pose_image * np.array([1.0, 1.0, 0.0]), landmarks.visibility, skeleton
    )
    image_scale = np.where(pose_ok, head_neck_length(image_body, skeleton), 0.0)

    positions = np.zeros((n, skeleton.n_joints, 3), np.float64)
    confidence = np.zeros((n, skeleton.n_joints), np.float64)
    body_slice = skeleton.parts["body"]
    positions[:, body_slice] = body
    confidence[:, body_slice] = body_conf
    present = np.zeros((n, len(SIDES)), bool)
    for s, side in enumerate(SIDES):
        hand_slice = skeleton.parts[f"{side}_hand"]
        wrist = body[:, skeleton.index(f"{side}_wrist") - body_slice.start]
        elbow = body[:, skeleton.index(f"{side}_elbow") - body_slice.start]
        hand = to_skeleton_axes(getattr(landmarks, f"{side}_hand").astype(np.float64))
        ok = landmarks.hand_present(side) & pose_ok & (image_scale > 1e-6)
        present[:, s] = ok
        filled = wrist[:, None, :] + tmpl_hands[side][None]
        if ok.any():
            forearm = wrist - elbow
            forearm /= np.maximum(np.linalg.norm(forearm, axis=-1, keepdims=True), 1e-9)
            rel = (hand - hand[:, :1]) / np.maximum(image_scale, 1e-6)[:, None, None]
            tracked = (wrist + HAND_ATTACH_EPS * forearm)[:, None, :] + rel
            filled = np.where(ok[:, None, None], np.nan_to_num(tracked), filled)
        positions[:, hand_slice] = filled
        confidence[:, hand_slice] = ok[:, None].astype(np.float64)

    if smooth_window > 1:
        positions = smooth(positions, smooth_window)
    positions = rebone(positions, skeleton)
    positions = positions - positions[:, skeleton.index("neck"), None, :]
    return MappedMotion(
        positions=positions.astype(np.float32),
        confidence=confidence.astype(np.float32),
        pose_present=pose_ok,
        hand_present=present,
    )
