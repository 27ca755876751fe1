"""Gesture motion on the 53-joint skeleton, rendered from label intervals.

:func:`motion_from_labels` is the one renderer: the synthetic corpus plans gestures, writes
them as label intervals and renders the motion from exactly those intervals, so the labels
are the ground truth of the motion. It can also be given hand-made intervals (say one
``phase_right = stroke`` with ``practice_right = indexing`` and ``gesture_position_right =
left``) to make test data where a known gesture happens.

Per hand, the phases become keyframes of a wrist target, finger parameters, a finger
direction and a palm normal: rest -> (prep) -> stroke path -> (post-stroke hold) -> (retr)
-> rest. A stroke without a labelled preparation or retraction gets a default one; strokes
closer than 0.8 s are chained without going back to rest. Two-bone inverse kinematics places
the elbow, :mod:`~gesturegen.corpora.synthetic.hands` the fingers; the torso sways and breathes,
the head nods on words and strokes. Bones keep the template lengths (``rebone=True``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gesturegen.corpora.synthetic.grammar import NUMBERS
from gesturegen.corpora.synthetic.hands import (
    finger_directions,
    hand_joint_indices,
    rest_params,
)
from gesturegen.corpora.synthetic.paths import StrokeForm, stroke_samples
from gesturegen.corpora.synthetic.style import SpeakerStyle
from gesturegen.corpora.synthetic.timeseries import gaussian_bumps, minimum_jerk, smooth_noise
from gesturegen.labels import load_schema
from gesturegen.records import LabelInterval, WordTiming
from gesturegen.skeleton import UPPER_BODY, directions_to_positions, template_pose

SIDES = ("left", "right")
DEFAULT_PREP_S = 0.35  # preparation added before a stroke that has none labelled
DEFAULT_RETR_S = 0.45  # retraction added after a stroke that has none labelled
CHAIN_GAP_S = 0.8  # strokes closer than this are chained without returning to rest
TOUCH_S = 0.06  # phases closer than this count as adjacent
STROKE_SAMPLES = 24
TWO_HANDED_OVERLAP = 0.5  # fraction of the shorter stroke two strokes must share
WRIST_DRIFT = 0.002  # idle drift of the resting wrists
MIN_REACH_FRACTION = 0.35  # the wrist keeps this fraction of the arm length from the shoulder
# keyframe channels: wrist target (3), fingers (8), finger direction (3), palm hint (3), activation
_POS, _FING, _DIR, _PALM, _ACT = slice(0, 3), slice(3, 11), slice(11, 14), slice(14, 17), 17
_CHANNELS = 18


@dataclass(frozen=True)
class GestureTiming:
    """One stroke of one hand as read from the phase labels (seconds).

    ``prep_start``, ``pre_start`` (pre-stroke hold) and ``retr_end`` are ``None`` when the
    phase is not labelled; ``hold_end`` equals ``end`` without a post-stroke hold.
    """

    start: float
    end: float
    hold_end: float
    prep_start: float | None
    pre_start: float | None
    retr_end: float | None
    form: StrokeForm


@lru_cache(maxsize=4096)
def _resolve(group: str, value: str) -> tuple[str, str]:
    """``(group name, class name)`` of a label value (gloss for entities and positions);
    ``""`` for "none" and for the continuous group."""
    schema = load_schema()
    g = schema.group(group)
    if not g.categorical:
        return g.name, ""
    cid = int(schema.encode(g.name, value))
    if cid <= 0:
        return g.name, ""
    cls = g.classes[cid - 1]
    return g.name, cls.gloss if g.vocabulary in ("entity", "position") else cls.name


def _canonical_intervals(intervals: Sequence[LabelInterval]) -> dict[str, list[tuple]]:
    """``{group: [(start, end, class name or gloss)]}`` for non-empty categorical values."""
    out: dict[str, list[tuple]] = {}
    for iv in intervals:
        group, value = _resolve(iv.group, str(iv.value))
        if not value or iv.end <= iv.start:
            continue
        out.setdefault(group, []).append((float(iv.start), float(iv.end), value))
    for v in out.values():
        v.sort()
    return out


def _best(spans: list[tuple], a: float, b: float) -> str:
    """Value of the span overlapping ``[a, b)`` most ("" when none overlaps)."""
    best, best_overlap = "", 0.0
    for s, e, v in spans:
        overlap = min(e, b) - max(s, a)
        if overlap > best_overlap + 1e-9:
            best, best_overlap = v, overlap
    return best


def _nearest(spans: list[tuple], a: float, b: float, within: float) -> str:
    value = _best(spans, a, b)
    if value or not spans:
        return value
    mid = 0.5 * (a + b)
    dist = [min(abs(s - mid), abs(e - mid)) for s, e, _ in spans]
    k = int(np.argmin(dist))
    return spans[k][2] if dist[k] <= within else ""


def _count_near(words: Sequence[WordTiming], a: float, b: float) -> int:
    for w in words:
        if w.end >= a - 1.5 and w.start <= b + 0.5 and w.word.lower() in NUMBERS:
            return NUMBERS[w.word.lower()]
    return 2


def parse_gestures(
    intervals: Sequence[LabelInterval], words: Sequence[WordTiming]
) -> dict[str, list[GestureTiming]]:
    """Read the strokes of both hands and their forms from label intervals.

    Values may be class names, glosses or known variants. A hand without phase labels uses
    its practice (else phrase) intervals as strokes.

    Returns:
        ``{"left": [...], "right": [...]}``, strokes in time order.
    """
    by = _canonical_intervals(intervals)
    out: dict[str, list[GestureTiming]] = {}
    for side in SIDES:
        phases = by.get(f"phase_{side}", [])
        strokes = [(s, e) for s, e, v in phases if v == "stroke"]
        if not phases:
            src = by.get(f"practice_{side}") or by.get(f"phrase_{side}") or []
            strokes = [(s, e) for s, e, _ in src]
        timings = []
        for s, e in strokes:
            pre = [p for p in phases if p[2] == "pre.hold" and abs(p[1] - s) < TOUCH_S]
            pre_start = pre[0][0] if pre else None
            lead = pre_start if pre_start is not None else s
            prep = [p for p in phases if p[2] == "prep" and abs(p[1] - lead) < TOUCH_S]
            hold = [p for p in phases if p[2] == "post.hold" and abs(p[0] - e) < TOUCH_S]
            hold_end = hold[0][1] if hold else e
            retr = [p for p in phases if p[2] == "retr" and abs(p[0] - hold_end) < TOUCH_S]
            span_end = max(hold_end, e)

            def get(group: str, a: float = s, b: float = e) -> str:
                return _best(by.get(group, []), a, b)

            position = get(f"gesture_position_{side}", s, span_end) or _best(
                by.get("spoken_position", []), s - 0.3, e + 0.3
            )
            form = StrokeForm(
                practice=get(f"practice_{side}", s, span_end),
                phrase=get(f"phrase_{side}", s, span_end),
                hand_shape=get(f"hand_shape_{side}", s, span_end),
                wrist_distance=get(f"wrist_distance_{side}", s, span_end),
                extent=get(f"extent_{side}", s, span_end),
                position=position,
                entity=_nearest(by.get("spoken_entity", []), s - 0.2, e + 0.2, 1.0),
                count=_count_near(words, s, e),
            )
            timings.append(
                GestureTiming(
                    s,
                    e,
                    hold_end,
                    prep[0][0] if prep else None,
                    pre_start,
                    retr[0][1] if retr else None,
                    form,
                )
            )
        out[side] = timings
    # mirror the strokes that both hands make together with the same practice
    for i, g in enumerate(out["left"]):
        for j, h in enumerate(out["right"]):
            overlap = min(g.end, h.end) - max(g.start, h.start)
            shorter = min(g.end - g.start, h.end - h.start)
            if overlap > TWO_HANDED_OVERLAP * shorter and g.form.practice == h.form.practice:
                out["left"][i] = dataclasses.replace(
                    g, form=dataclasses.replace(g.form, two_handed=True)
                )
                out["right"][j] = dataclasses.replace(
                    h, form=dataclasses.replace(h.form, two_handed=True)
                )
    return out


def _slerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit vectors ``(T, 3)`` with weights ``u (T,)``: constant
    angular speed, so a hand turning round does not flip in one frame."""
    dot = np.clip((a * b).sum(1), -1.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    ok = sin > 1e-4
    safe = np.where(ok, sin, 1.0)
    wa = np.where(ok, np.sin((1.0 - u) * theta) / safe, 1.0 - u)
    wb = np.where(ok, np.sin(u * theta) / safe, u)
    return wa[:, None] * a + wb[:, None] * b


class _Keyframes:
    """Keyframes of one hand: times ``(K,)``, values ``(K, C)``, eased segment flags.

    The finger-direction and palm channels hold unit vectors and are interpolated
    spherically; the others linearly.
    """

    def __init__(self) -> None:
        self.times: list[float] = []
        self.values: list[np.ndarray] = []
        self.ease: list[bool] = []

    @property
    def last_time(self) -> float:
        return self.times[-1]

    def add(self, t: float, value: np.ndarray, ease: bool = True) -> None:
        t = max(t, self.times[-1] + 1e-4) if self.times else t
        if self.times:
            self.ease.append(ease)
        value = value.copy()
        for sl in (_DIR, _PALM):
            value[sl] = _unit(value[sl])
        self.times.append(t)
        self.values.append(value)

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Interpolate at times ``(T,)`` -> ``(T, C)`` (minimum jerk on eased segments)."""
        times = np.asarray(self.times)
        values = np.stack(self.values)
        ease = np.asarray(self.ease, bool)
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        u = np.clip((t - times[k]) / (times[k + 1] - times[k]), 0.0, 1.0)
        u = np.where(ease[k], minimum_jerk(u), u)
        a, b = values[k], values[k + 1]
        out = a + u[:, None] * (b - a)
        for sl in (_DIR, _PALM):
            out[:, sl] = _slerp(a[:, sl], b[:, sl], u)
        return out


def _rest_vector(side: str, rest_wrist: np.ndarray) -> np.ndarray:
    sx = 1.0 if side == "left" else -1.0
    v = np.zeros(_CHANNELS)
    v[_POS] = rest_wrist
    v[_FING] = rest_params()
    v[_DIR] = (0.0, -1.0, 0.15)
    v[_PALM] = (-sx, 0.0, 0.2)
    v[_ACT] = 0.0
    return v


def _hand_track(
    gestures: list[GestureTiming],
    side: str,
    rest: np.ndarray,
    t: np.ndarray,
    duration: float,
    style: SpeakerStyle,
    rng: np.random.Generator,
) -> np.ndarray:
    """Channels ``(T, 18)`` of one hand over the frame times ``t``."""
    kf = _Keyframes()
    kf.add(-1.0, rest)
    prev: GestureTiming | None = None
    resting = True
    for g in gestures:
        if g.start < kf.last_time + 0.05:
            continue  # overlaps the previous stroke of this hand: not renderable, skipped
        lead = g.pre_start if g.pre_start is not None else g.start
        approach = g.prep_start if g.prep_start is not None else lead - DEFAULT_PREP_S
        approach = max(approach, kf.last_time + 1e-3)
        if prev is not None and not resting:
            if prev.retr_end is not None and prev.retr_end <= approach + TOUCH_S:
                kf.add(prev.retr_end, rest)
                resting = True
            elif prev.retr_end is None and approach - prev.hold_end > CHAIN_GAP_S:
                kf.add(min(prev.hold_end + DEFAULT_RETR_S, approach), rest)
                resting = True
        if resting:
            kf.add(approach, rest)
        sm = stroke_samples(g.form, side, STROKE_SAMPLES, style, rng)
        values = np.zeros((STROKE_SAMPLES, _CHANNELS))
        values[:, _POS], values[:, _FING] = sm.wrist, sm.fingers
        values[:, _DIR], values[:, _PALM], values[:, _ACT] = sm.hand_dir, sm.palm, 1.0
        if g.pre_start is not None:
            kf.add(g.pre_start, values[0])
        for tk, v in zip(np.linspace(g.start, g.end, STROKE_SAMPLES), values):
            kf.add(float(tk), v, ease=bool(tk == g.start))
        if g.hold_end > g.end + 1e-6:
            held = values[-1].copy()
            held[_POS] += rng.normal(0.0, 0.002, 3)  # holds are never perfectly still
            kf.add(g.hold_end, held)
        prev, resting = g, False
    if prev is not None and not resting:
        end = prev.retr_end if prev.retr_end is not None else prev.hold_end + DEFAULT_RETR_S
        kf.add(end, rest)
    kf.add(max(duration, kf.last_time) + 1.0, kf.values[-1], ease=False)
    track = kf.evaluate(t)
    track[:, _POS] += smooth_noise(t, WRIST_DRIFT, rng, 3)
    return track


def _rotation(pitch: np.ndarray, yaw: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(T, 3, 3)`` = Ry(yaw) @ Rx(pitch) @ Rz(roll)."""
    cp, sp, cy, sy, cr, sr = (
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
        np.cos(roll),
        np.sin(roll),
    )
    z, o = np.zeros_like(pitch), np.ones_like(pitch)
    rx = np.stack([o, z, z, z, cp, -sp, z, sp, cp], -1).reshape(-1, 3, 3)
    ry = np.stack([cy, z, sy, z, o, z, -sy, z, cy], -1).reshape(-1, 3, 3)
    rz = np.stack([cr, -sr, z, sr, cr, z, z, z, o], -1).reshape(-1, 3, 3)
    return ry @ rx @ rz


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _two_bone_ik(
    shoulder: np.ndarray, target: np.ndarray, upper: float, fore: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and wrist positions ``(T, 3)`` reaching for ``target`` (clamped to the reach)."""
    d = target - shoulder
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    dh = d / np.maximum(dist, 1e-9)
    reach = np.clip(dist, MIN_REACH_FRACTION * (upper + fore), (upper + fore) * 0.995)
    cos_a = np.clip((upper**2 + reach**2 - fore**2) / (2 * upper * reach), -1.0, 1.0)
    p = _unit(pole - (dh @ pole)[:, None] * dh)
    elbow = shoulder + upper * (cos_a * dh + np.sqrt(1.0 - cos_a**2) * p)
    return elbow, shoulder + reach * dh


def _head_nods(
    t: np.ndarray, words: Sequence[WordTiming], strokes: list[float], style: SpeakerStyle
) -> np.ndarray:
    """Head pitch ``(T,)``: a small dip after content-word onsets and stroke starts."""
    centres = [w.start + 0.08 for w in words if len(w.word) >= 4] + list(strokes)
    heights = [1.0] * (len(centres) - len(strokes)) + [1.5] * len(strokes)
    if not centres:
        return np.zeros_like(t)
    order = np.argsort(centres, kind="stable")
    c, h = np.asarray(centres)[order], np.asarray(heights)[order]
    return style.head * gaussian_bumps(t, c, h, 0.12).clip(0.0, 2.0)


def frame_count(duration: float, fps: float) -> int:
    """Frames covering ``duration`` seconds at ``fps``: ``ceil(duration * fps) + 1``."""
    return int(np.ceil(duration * fps - 1e-9)) + 1


def motion_from_labels(
    intervals: Sequence[LabelInterval],
    words: Sequence[WordTiming],
    duration: float,
    fps: float,
    style: SpeakerStyle,
    rng: np.random.Generator,
) -> np.ndarray:
    """Render joint positions ``(T, 53, 3)`` float32 (y up, neck at the origin) from labels.

    Args:
        intervals: label intervals (phase, phrase, practice, hand shape, wrist distance,
            extent, gesture position per hand; spoken entity/position for shapes and
            directions). Values may be class names, glosses or variants.
        words: word timings (head nods; number words set the count of counting gestures).
        duration: seconds to cover; ``T = ceil(duration * fps) + 1``.
        fps: frame rate of the output.
        style: the speaker's style (amplitude, idle sway, breathing, head nods, rest pose).
        rng: random generator for the small variations (consumed in a fixed order).

    Raises:
        LabelError: an unknown group or value in ``intervals``.
        ValueError: ``fps`` not positive or ``duration`` negative.
    """
    if fps <= 0 or duration < 0:
        raise ValueError(f"need fps > 0 and duration >= 0, got fps={fps}, duration={duration}")
    n = frame_count(duration, fps)
    t = np.arange(n) / fps
    gestures = parse_gestures(intervals, words)
    rest_pose = template_pose().astype(np.float64)
    d0 = np.zeros_like(rest_pose)
    for j, p in enumerate(UPPER_BODY.parents):
        d0[j] = rest_pose[j] - (rest_pose[p] if p >= 0 else 0.0)
    d0 = _unit(d0)

    # torso sway, breathing and head
    sway = smooth_noise(t, style.sway * 3.0, rng, 3)
    torso = _rotation(sway[:, 0], 0.5 * sway[:, 1], sway[:, 2])
    breath = 0.05 * np.sin(2 * np.pi * style.breathing_hz * t + rng.uniform(0, 2 * np.pi))
    strokes = [g.start for side in SIDES for g in gestures[side]]
    nod = _head_nods(t, words, strokes, style) + smooth_noise(t, style.head * 0.5, rng, 1)[:, 0]
    head = torso @ _rotation(nod, 0.6 * sway[:, 1], 0.3 * sway[:, 0])
    d = np.empty((n, UPPER_BODY.n_joints, 3))
    for j in range(5):
        d[:, j] = (head if j >= 3 else torso) @ d0[j]
    lengths = UPPER_BODY.bone_lengths.astype(np.float64)
    for side in SIDES:
        sx = 1.0 if side == "left" else -1.0
        sh, el, wr = (UPPER_BODY.index(f"{side}_{k}") for k in ("shoulder", "elbow", "wrist"))
        sh_dir = np.broadcast_to(d0[sh], (n, 3)).copy()
        sh_dir[:, 1] += breath
        sh_dir = _unit(np.einsum("tij,tj->ti", torso, sh_dir))
        shoulder = sh_dir * lengths[sh]
        offset = np.asarray(style.rest_offset) * np.array([sx, 1.0, 1.0])
        rest = _rest_vector(side, rest_pose[wr] + offset)
        track = _hand_track(gestures[side], side, rest, t, duration, style, rng)
        pole = np.array([0.7 * sx, -0.7, -0.25])
        elbow, wrist = _two_bone_ik(shoulder, track[:, _POS], lengths[el], lengths[wr], pole)
        forearm = _unit(wrist - elbow)
        w = track[:, _ACT : _ACT + 1]
        hand_dir = _unit((1.0 - 0.8 * w) * forearm + 0.8 * w * _unit(track[:, _DIR]))
        hint = track[:, _PALM]
        palm = hint - (hint * hand_dir).sum(1, keepdims=True) * hand_dir
        weak = np.linalg.norm(palm, axis=1) < 0.1
        if weak.any():  # hint parallel to the fingers: fall back to facing the body
            alt = np.array([0.0, 0.0, -1.0])
            palm[weak] = alt - (hand_dir[weak] @ alt)[:, None] * hand_dir[weak]
        palm = _unit(palm)
        d[:, sh], d[:, el], d[:, wr] = sh_dir, _unit(elbow - shoulder), forearm
        d[:, hand_joint_indices(side)] = finger_directions(track[:, _FING], hand_dir, palm, side)
    positions = directions_to_positions(d, UPPER_BODY, rebone=True)
    return np.round(positions, 6).astype(np.float32)
