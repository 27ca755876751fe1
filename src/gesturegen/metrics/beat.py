"""Beat consistency (BC) between audio onsets and motion beats, with the field's named variants.

Kernel (``peers-and-metrics.md`` §3.2, shared by all gesture variants): for every **audio**
onset ``a`` take the distance ``d_a`` to the nearest **motion** beat and average
``exp(-d_a^2 / (2 sigma^2))`` over the audio onsets. Extra motion beats therefore cost nothing;
missed audio onsets do. (The dance "BeatAlign" averages over motion beats instead: a different
quantity, not offered.) A beat train with no beats scores 0 (``d = inf``).

Variants (:data:`BEAT_VARIANTS`), as the survey describes the public code:

``emage`` (default; EMAGE 2024, GestureLSM, ``emage_evaltools.BC``)
    Per-joint speed by central differences, divided by the dataset's mean per-joint speed;
    motion beats are local minima (``argrelextrema(np.less, order=7)`` at 30 fps) whose
    normalised speed is > 0.3; BC is computed per joint and averaged over 13 upper-body joints;
    the first and last 2 s are ignored; sigma 0.3; audio onsets ``librosa.onset.onset_detect``
    (hop 512); clips pooled weighted by their scored frame count.
``ha2g`` (HA2G / DiffGesture)
    Motion beats are local minima of the summed, mean-normalised change of 4 joint angles
    (both shoulders and elbows) between consecutive frames, kept when the dip to a neighbour is
    >= 0.03; sigma 0.1; plain librosa onsets; clips without motion beats are skipped and clips
    are pooled weighted by their number of audio onsets.
``beat2022`` (BEAT / CaMN 2022)
    Local minima (order 2 at 15 fps) of the right wrist's forward-difference speed, no
    threshold; onsets backtracked on RMS; sigma 0.3; clips pooled with equal weight.

Differences from the originals, on purpose: we work on our joint **positions** (BEAT 2022 used
BVH Euler channels, HA2G direction vectors of the 10-joint TED skeleton); the minima ``order``
is defined at the original frame rate and scaled to the clip's fps (EMAGE's 7 frames at 30 fps
become 4 at our 15 fps); HA2G's angle-change normalisers are the dataset means of our data
(``mean_angle_change``), not TED's constants; and onset times use the true sample rate (BEAT
2022 converted frames to seconds at librosa's default 22050 Hz for 16 kHz audio).

EMAGE's 13 joints on our skeleton (:data:`EMAGE_JOINTS`). EMAGE uses SMPL-X joints
3, 6, 9, 12-21: spine1-3, neck, both collars, head, both shoulders, elbows and wrists. Our
53-joint tree has 11 body joints, so there is no one-to-one map. We keep the count (13) and the
coverage: trunk and head (SMPL-X spine1-3, neck, head -> our pelvis, spine, neck, nose,
head_top), shoulder girdle (collars + shoulders -> our shoulders, which sit on the clavicle
line), elbows -> elbows, wrists -> wrists, and spend the two remaining slots on the palms
(``left_middle_1``, ``right_middle_1``, the middle-finger bases), which carry the hand motion
our tree has and SMPL-X's body list lacks. A joint whose normaliser (mean speed) is 0 cannot be
normalised (EMAGE would divide by zero) and is left out of the average, with a log message.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import argrelextrema

from gesturegen.metrics.kinematics import joint_speed
from gesturegen.metrics.onsets import detect_onset_times
from gesturegen.skeleton import UPPER_BODY, Skeleton

log = logging.getLogger(__name__)

EMAGE_JOINTS: tuple[str, ...] = (
    "pelvis",
    "spine",
    "neck",
    "nose",
    "head_top",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_middle_1",
    "right_middle_1",
)
"""The 13 joints of the EMAGE-style variant (mapping in the module docstring)."""

HA2G_ANGLE_JOINTS: tuple[tuple[str, str], ...] = (
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
)
"""HA2G's 4 angles: each pair names two joints whose incoming bones (joint - parent) form the
angle, i.e. the shoulder angle (clavicle line vs upper arm) and the elbow angle of each arm."""

_EPS = 1e-12


@dataclass(frozen=True)
class BeatVariant:
    """One named beat-consistency definition.

    Attributes:
        name: variant name.
        sigma: kernel width in seconds.
        detector: ``"speed"`` (minima of joint speed) or ``"angle"`` (HA2G angle change).
        joints: joints scanned by the speed detector, one beat train each.
        angle_joints: joint pairs of the angle detector (one summed train).
        order: ``argrelextrema`` order in frames at ``ref_fps``.
        ref_fps: frame rate the original ``order`` was defined at.
        difference: ``"central"`` or ``"forward"`` velocity (speed detector).
        normalise: divide speed by its mean before thresholding (speed detector).
        speed_threshold: keep minima with normalised speed > this (None: keep all).
        dip_threshold: keep angle minima whose dip to a neighbour is >= this (None: keep all).
        trim_s: ignore onsets and beats within this many seconds of either clip end.
        onset_backtrack_rms: backtrack audio onsets on RMS energy (BEAT 2022).
        pooling: clip weight when pooling: ``"frames"``, ``"onsets"`` or ``"clips"``.
        skip_without_beats: give weight 0 to clips without any motion beat (HA2G).
    """

    name: str
    sigma: float
    detector: str
    joints: tuple[str, ...] = ()
    angle_joints: tuple[tuple[str, str], ...] = ()
    order: int = 1
    ref_fps: float = 15.0
    difference: str = "central"
    normalise: bool = False
    speed_threshold: float | None = None
    dip_threshold: float | None = None
    trim_s: float = 0.0
    onset_backtrack_rms: bool = False
    pooling: str = "clips"
    skip_without_beats: bool = False

    def order_frames(self, fps: float) -> int:
        """The minima order scaled to ``fps`` (rounded half up, at least 1)."""
        return max(1, int(math.floor(self.order * fps / self.ref_fps + 0.5)))


BEAT_VARIANTS: dict[str, BeatVariant] = {
    "emage": BeatVariant(
        name="emage",
        sigma=0.3,
        detector="speed",
        joints=EMAGE_JOINTS,
        order=7,
        ref_fps=30.0,
        difference="central",
        normalise=True,
        speed_threshold=0.3,
        trim_s=2.0,
        pooling="frames",
    ),
    "ha2g": BeatVariant(
        name="ha2g",
        sigma=0.1,
        detector="angle",
        angle_joints=HA2G_ANGLE_JOINTS,
        order=1,
        ref_fps=15.0,
        dip_threshold=0.03,
        pooling="onsets",
        skip_without_beats=True,
    ),
    "beat2022": BeatVariant(
        name="beat2022",
        sigma=0.3,
        detector="speed",
        joints=("right_wrist",),
        order=2,
        ref_fps=15.0,
        difference="forward",
        onset_backtrack_rms=True,
        pooling="clips",
    ),
}
"""Named variants; the default everywhere is ``"emage"``."""


def get_variant(variant: str | BeatVariant) -> BeatVariant:
    """Look a variant up by name (a :class:`BeatVariant` passes through)."""
    if isinstance(variant, BeatVariant):
        return variant
    try:
        return BEAT_VARIANTS[variant]
    except KeyError:
        known = ", ".join(BEAT_VARIANTS)
        raise ValueError(f"unknown beat-consistency variant {variant!r} (known: {known})") from None


@dataclass(frozen=True)
class BeatScore:
    """Beat consistency of one clip and its weight for pooling.

    ``score`` is NaN and ``weight`` 0 when the clip cannot be scored: no audio onset in the
    scored span, a clip no longer than twice ``trim_s`` (nothing left after trimming), or no
    motion beat under a variant that skips such clips (HA2G). Pooling ignores such clips.
    """

    score: float
    weight: float
    n_onsets: int
    n_motion_beats: int


def beat_consistency(
    audio_onsets_s: np.ndarray,
    motion_beats_s: np.ndarray | Sequence[np.ndarray],
    sigma: float | None = None,
    variant: str | BeatVariant = "emage",
) -> float:
    """Gaussian-kernel beat consistency, audio onsets -> nearest motion beat (§3.2).

    ``BC = mean_a exp(-min_m (a - m)^2 / (2 sigma^2))`` over audio onsets ``a``; with several
    beat trains (one per joint, EMAGE) the per-train scores are averaged. A train without beats
    scores 0.

    Args:
        audio_onsets_s: ``(A,)`` audio onset times in seconds, A >= 1.
        motion_beats_s: ``(B,)`` motion beat times in seconds, or a sequence of such trains.
        sigma: kernel width in seconds; ``None`` takes the variant's (0.3 EMAGE/BEAT, 0.1 HA2G).
        variant: only used for the default sigma.

    Returns:
        BC in ``[0, 1]``; 1 when every audio onset coincides with a motion beat.

    Raises:
        ValueError: without audio onsets, with no beat train, or with ``sigma <= 0``.
    """
    sigma = get_variant(variant).sigma if sigma is None else float(sigma)
    if sigma <= 0:
        raise ValueError(f"sigma must be > 0, got {sigma}")
    onsets = np.asarray(audio_onsets_s, dtype=np.float64).reshape(-1)
    if onsets.size == 0:
        raise ValueError("need at least one audio onset for beat consistency")
    if isinstance(motion_beats_s, np.ndarray) and motion_beats_s.ndim <= 1:
        trains = [np.asarray(motion_beats_s, dtype=np.float64).reshape(-1)]
    else:
        trains = [np.asarray(t, dtype=np.float64).reshape(-1) for t in motion_beats_s]
    if not trains:
        raise ValueError("no motion beat train given")
    scores = []
    for beats in trains:
        if beats.size == 0:
            scores.append(0.0)
            continue
        d = np.abs(onsets[:, None] - beats[None, :]).min(axis=1)
        scores.append(float(np.exp(-(d**2) / (2.0 * sigma**2)).mean()))
    return float(np.mean(scores))


def _normaliser(
    values: np.ndarray | float | None, own: np.ndarray, selected: Sequence[int], n_total: int
) -> np.ndarray:
    """Per-channel normaliser ``(C,)`` from a scalar, a full-skeleton or a selected-joint array."""
    if values is None:
        return own
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 1:
        return np.full(len(selected), float(v[0]))
    if v.size == n_total:
        return v[list(selected)]
    if v.size == len(selected):
        return v
    raise ValueError(
        f"normaliser has {v.size} values; expected 1, {n_total} (all joints) or "
        f"{len(selected)} (the variant's joints)"
    )


def _minima(signal: np.ndarray, order: int) -> np.ndarray:
    return argrelextrema(signal, np.less, order=order)[0]


def bone_angle_change(
    positions: np.ndarray,
    angle_joints: Sequence[tuple[str, str]] = HA2G_ANGLE_JOINTS,
    skeleton: Skeleton = UPPER_BODY,
) -> np.ndarray:
    """Per-frame change of joint angles ``(T-1, P)``, in units of pi per frame step.

    The angle of a pair ``(a, b)`` is the angle between the incoming bones of joints a and b
    (``p[j] - p[parent(j)]``), divided by pi as in HA2G.

    Args:
        positions: ``(T, J, 3)`` positions on ``skeleton``, T >= 2.
        angle_joints: P joint-name pairs.
        skeleton: the kinematic tree.
    """
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim != 3 or x.shape[0] < 2 or x.shape[-1] != 3:
        raise ValueError(f"expected positions (T >= 2, J, 3), got {x.shape}")
    angles = []
    for a_name, b_name in angle_joints:
        bones = []
        for name in (a_name, b_name):
            j = skeleton.index(name)
            p = skeleton.parents[j]
            if p < 0:
                raise ValueError(f"joint {name!r} is the root and has no incoming bone")
            v = x[:, j] - x[:, p]
            bones.append(v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS))
        cos = np.clip(np.einsum("tc,tc->t", bones[0], bones[1]), -1.0, 1.0)
        angles.append(np.arccos(cos) / np.pi)
    return np.abs(np.diff(np.stack(angles, axis=-1), axis=0))


def dataset_mean_angle_change(
    clips: Iterable[np.ndarray],
    angle_joints: Sequence[tuple[str, str]] = HA2G_ANGLE_JOINTS,
    skeleton: Skeleton = UPPER_BODY,
) -> np.ndarray:
    """Step-weighted mean of :func:`bone_angle_change` ``(P,)`` over clips (HA2G normaliser).

    Args:
        clips: ``(T_i, J, 3)`` ground-truth position arrays, all at the evaluation fps.
    """
    total, steps = None, 0
    for clip in clips:
        if np.asarray(clip).shape[0] < 2:
            continue
        change = bone_angle_change(clip, angle_joints, skeleton)
        total = change.sum(axis=0) if total is None else total + change.sum(axis=0)
        steps += change.shape[0]
    if total is None:
        raise ValueError("no clip with at least 2 frames")
    return total / steps


@dataclass(frozen=True)
class BeatNormalisers:
    """The dataset normalisers of the beat detectors, with their pooling weights.

    Attributes:
        mean_speed: ``(J,)`` frame-weighted mean joint speed (EMAGE normaliser), units/s.
        mean_angle_change: ``(P,)`` step-weighted mean angle change (HA2G normaliser).
        n_frames: frames behind ``mean_speed``.
        n_steps: frame steps behind ``mean_angle_change``.
    """

    mean_speed: np.ndarray
    mean_angle_change: np.ndarray
    n_frames: int
    n_steps: int


def beat_normalisers(clips: Iterable[np.ndarray], fps: float) -> BeatNormalisers:
    """Both beat normalisers of some ground-truth clips (compute them on the training split).

    Equal to ``dataset_mean_speed(clips, fps)`` and ``dataset_mean_angle_change(clips)``;
    clips with fewer than 2 frames are skipped.

    Args:
        clips: ``(T_i, J, 3)`` position arrays at ``fps``.
        fps: frame rate.

    Raises:
        ValueError: no clip has 2 frames.
    """
    parts = []
    for clip in clips:
        x = np.asarray(clip, dtype=np.float64)
        if x.shape[0] < 2:
            continue
        parts.append(
            BeatNormalisers(
                mean_speed=joint_speed(x, fps).mean(axis=0),
                mean_angle_change=bone_angle_change(x).mean(axis=0),
                n_frames=x.shape[0],
                n_steps=x.shape[0] - 1,
            )
        )
    return merge_beat_normalisers(parts)


def merge_beat_normalisers(parts: Iterable[BeatNormalisers]) -> BeatNormalisers:
    """Pool normalisers of disjoint clip sets, weighted by their frames and steps.

    Raises:
        ValueError: nothing to merge.
    """
    parts = [p for p in parts if p.n_frames > 0]
    if not parts:
        raise ValueError("no clip with at least 2 frames")
    frames = sum(p.n_frames for p in parts)
    steps = sum(p.n_steps for p in parts)
    speed = sum(np.asarray(p.mean_speed, np.float64) * p.n_frames for p in parts) / frames
    angle = sum(np.asarray(p.mean_angle_change, np.float64) * p.n_steps for p in parts) / steps
    return BeatNormalisers(speed, angle, frames, steps)


def _speed_beats(
    x: np.ndarray,
    fps: float,
    spec: BeatVariant,
    joint_ids: list[int],
    mean_speed: np.ndarray | float | None,
    order: int,
    skeleton: Skeleton,
) -> list[np.ndarray]:
    if spec.difference == "forward":
        speed = np.linalg.norm(np.diff(x[:, joint_ids], axis=0), axis=-1) * fps  # (T-1, C)
    else:
        speed = joint_speed(x[:, joint_ids], fps)  # (T, C)
    norm = np.ones(len(joint_ids))
    if spec.normalise:
        if mean_speed is None:
            log.debug("beat consistency: speed normalised by the clip's own mean speed")
        norm = _normaliser(mean_speed, speed.mean(axis=0), joint_ids, x.shape[1])
    trains = []
    for c, j in enumerate(joint_ids):
        if spec.normalise and norm[c] <= _EPS:
            log.info("beat consistency: joint %s has mean speed 0; left out", skeleton.names[j])
            continue
        s = speed[:, c] / norm[c]
        idx = _minima(s, order)
        if spec.speed_threshold is not None:
            idx = idx[s[idx] > spec.speed_threshold]
        trains.append(idx / fps)
    return trains


def _angle_beats(
    x: np.ndarray,
    fps: float,
    spec: BeatVariant,
    mean_angle_change: np.ndarray | float | None,
    order: int,
    skeleton: Skeleton,
) -> list[np.ndarray]:
    change = bone_angle_change(x, spec.angle_joints, skeleton)  # (T-1, P)
    pairs = list(range(change.shape[1]))
    norm = _normaliser(mean_angle_change, change.mean(axis=0), pairs, len(pairs))
    used = norm > _EPS
    if not used.any():
        return [np.zeros(0)]
    summed = (change[:, used] / norm[used]).sum(axis=1) / used.sum()
    signal = np.concatenate([[0.0], summed])  # signal[t]: change from t-1 to t (HA2G padding)
    idx = _minima(signal, order)
    if spec.dip_threshold is not None:
        left = signal[np.maximum(idx - 1, 0)] - signal[idx]
        right = signal[np.minimum(idx + 1, signal.size - 1)] - signal[idx]
        idx = idx[(left >= spec.dip_threshold) | (right >= spec.dip_threshold)]
    return [idx / fps]


def motion_beats(
    positions: np.ndarray,
    fps: float,
    joints: Sequence[str] | None = None,
    variant: str | BeatVariant = "emage",
    mean_speed: np.ndarray | float | None = None,
    mean_angle_change: np.ndarray | float | None = None,
    order: int | None = None,
    skeleton: Skeleton = UPPER_BODY,
) -> list[np.ndarray]:
    """Motion beat times of one clip, one train per scanned joint (speed) or one (angle).

    Args:
        positions: ``(T, J, 3)`` joint positions at ``fps``.
        fps: frame rate.
        joints: joint names for the speed detector (default: the variant's); not allowed for
            the angle detector (HA2G), which uses the variant's ``angle_joints``.
        variant: a name in :data:`BEAT_VARIANTS` or a :class:`BeatVariant`.
        mean_speed: speed normaliser in units/s for variants that normalise (EMAGE): a scalar,
            ``(J,)`` for all joints or one value per selected joint; compute it on ground truth
            with :func:`gesturegen.metrics.kinematics.dataset_mean_speed`. ``None`` normalises
            by the clip's **own** mean speed, which is not EMAGE's definition: the threshold
            then adapts to each clip and numbers are not comparable with EMAGE's.
        mean_angle_change: ``(P,)`` or scalar normaliser of the angle detector (HA2G), from
            :func:`dataset_mean_angle_change`; ``None`` uses the clip's own mean.
        order: override of the minima order in frames at ``fps``.
        skeleton: the kinematic tree.

    Minima are strict, as ``scipy.signal.argrelextrema(np.less)`` in the originals: two frames
    with exactly equal speed at the bottom of a dip are not a minimum.

    Returns:
        A list of ``(B_c,)`` arrays of beat times in seconds (frame index / fps; for the
        forward-difference speed, the index of the step's first frame). Joints with a zero
        normaliser are left out.
    """
    spec = get_variant(variant)
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim != 3 or x.shape[-1] != 3 or x.shape[1] != skeleton.n_joints:
        raise ValueError(f"expected positions (T, {skeleton.n_joints}, 3), got {x.shape}")
    if x.shape[0] < 3:
        raise ValueError(f"need at least 3 frames to find motion beats, got {x.shape[0]}")
    k = spec.order_frames(fps) if order is None else int(order)
    if spec.detector == "angle":
        if joints is not None:
            raise ValueError(f"variant {spec.name!r} uses joint angles; joints cannot be set")
        return _angle_beats(x, fps, spec, mean_angle_change, k, skeleton)
    if spec.detector != "speed":
        raise ValueError(f"unknown beat detector {spec.detector!r}")
    names = spec.joints if joints is None else tuple(joints)
    if not names:
        raise ValueError("no joints to scan for motion beats")
    return _speed_beats(x, fps, spec, [skeleton.index(n) for n in names], mean_speed, k, skeleton)


def audio_onsets(
    audio: np.ndarray, sr: int, hop_length: int = 512, backtrack_rms: bool = False
) -> np.ndarray:
    """Audio onset times in seconds with librosa's default onset detector.

    Computed in numpy by :func:`gesturegen.metrics.onsets.detect_onset_times` (the same
    onsets as librosa, without its numba compile on first import).

    Args:
        audio: ``(S,)`` mono waveform (any float scale).
        sr: sample rate in Hz.
        hop_length: hop of the onset envelope in samples (512, as EMAGE and librosa's default).
        backtrack_rms: move each onset back to the preceding RMS-energy minimum (BEAT 2022's
            ``onset_bt_rms``); ``False`` is ``librosa.onset.onset_detect(units='time')``
            (EMAGE, HA2G).

    Returns:
        ``(A,)`` onset times in seconds, ascending (empty for silence or too short audio).
    """
    return detect_onset_times(audio, sr, hop_length, backtrack_rms)


def clip_beat_consistency(
    positions: np.ndarray,
    fps: float,
    audio_onsets_s: np.ndarray,
    variant: str | BeatVariant = "emage",
    mean_speed: np.ndarray | float | None = None,
    mean_angle_change: np.ndarray | float | None = None,
    skeleton: Skeleton = UPPER_BODY,
) -> BeatScore:
    """Beat consistency of one clip under a named variant, with its pooling weight.

    Motion beats come from :func:`motion_beats` on the whole clip; onsets and beats within
    ``trim_s`` of either end (EMAGE: 2 s) are then dropped, so the detectors see no artificial
    edges. Get the onsets with ``audio_onsets(audio, sr, backtrack_rms=spec.onset_backtrack_rms)``.

    Args:
        positions: ``(T, J, 3)`` positions at ``fps``.
        fps: frame rate.
        audio_onsets_s: ``(A,)`` onset times in seconds from the clip start.
        variant: variant name or spec.
        mean_speed: see :func:`motion_beats`.
        mean_angle_change: see :func:`motion_beats`.
        skeleton: the kinematic tree.

    Returns:
        A :class:`BeatScore`; pool clips with :func:`pooled_beat_consistency`.
    """
    spec = get_variant(variant)
    n_frames = np.asarray(positions).shape[0]
    duration = n_frames / fps
    lo, hi = spec.trim_s, duration - spec.trim_s
    onsets = np.asarray(audio_onsets_s, dtype=np.float64).reshape(-1)
    onsets = onsets[(onsets >= lo) & (onsets <= hi)]
    if hi <= lo or onsets.size == 0:
        return BeatScore(float("nan"), 0.0, int(onsets.size), 0)
    trains = motion_beats(
        positions,
        fps,
        variant=spec,
        mean_speed=mean_speed,
        mean_angle_change=mean_angle_change,
        skeleton=skeleton,
    )
    trains = [t[(t >= lo) & (t <= hi)] for t in trains]
    n_beats = int(sum(t.size for t in trains))
    if not trains or (spec.skip_without_beats and n_beats == 0):
        return BeatScore(float("nan"), 0.0, int(onsets.size), n_beats)
    score = beat_consistency(onsets, trains, sigma=spec.sigma)
    if spec.pooling == "frames":
        weight = float(n_frames - 2 * round(spec.trim_s * fps))
    elif spec.pooling == "onsets":
        weight = float(onsets.size)
    else:
        weight = 1.0
    return BeatScore(score, max(weight, 0.0), int(onsets.size), n_beats)


def pooled_beat_consistency(scores: Iterable[BeatScore]) -> float:
    """Weighted mean of clip scores (weights from the variant's pooling rule).

    Raises:
        ValueError: when no clip has a positive weight.
    """
    items = [s for s in scores if s.weight > 0 and np.isfinite(s.score)]
    if not items:
        raise ValueError("no clip could be scored for beat consistency")
    w = np.array([s.weight for s in items])
    return float(np.dot(w, [s.score for s in items]) / w.sum())
