"""Stroke forms of the synthetic corpus: where the wrist goes and how the hand is held.

A stroke's form follows its labels: the practice picks the movement (indexing pushes the hand
toward the spoken direction, drawing and shaping trace the outline of the spoken entity,
sizing moves both hands apart, grasping closes the hand, counting taps once per counted
item...), the wrist-distance zone sets the stroke's mean distance from the body centre, the
extent the size of the wrist's path (whatever the practice) and the hand shape its fingers.
Coordinates: y up, +x is the speaker's left, +z forward, neck at the origin (the skeleton's
convention).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gesturegen.corpora.synthetic.hands import hand_shape_params, open_params
from gesturegen.corpora.synthetic.style import SpeakerStyle
from gesturegen.corpora.synthetic.timeseries import minimum_jerk

BODY_CENTRE = np.array([0.0, -0.05, 0.0])  # between neck and spine: the wrist-distance origin
# mean distance of the stroke from the body centre per wrist-distance class (close -> far)
ZONE_RADIUS = {"D-KO": 0.06, "D-CE": 0.09, "D-C": 0.12, "D-EK": 0.15, "D-O": 0.18, "0": 0.105}
DEFAULT_RADIUS = 0.12
# size of the wrist's path (bounding-box diagonal) per extent class
EXTENT_SPAN = {"0": 0.02, "SMALL": 0.04, "MEDIUM": 0.07, "LARGE": 0.12}
DEFAULT_SPAN = 0.06
# a speaker's amplitude scales the extent span only weakly, so one speaker's LARGE stays larger
# than another's MEDIUM
AMPLITUDE_POWER = 0.3
BEAT_SCALE = 0.6  # beats are quick flicks: a fraction of the extent span

# pointing direction per position gloss: (x toward the speaker's left, x toward the hand's
# own side, y, z); the second entry is multiplied by the side sign
_POINT = {
    "left": (1.0, 0.0, 0.1, 0.5),
    "right": (-1.0, 0.0, 0.1, 0.5),
    "in front": (0.0, 0.15, 0.0, 1.0),
    "behind": (0.0, 0.6, 0.7, -0.35),  # over the shoulder
    "on top": (0.0, 0.1, 1.0, 0.35),
    "below": (0.0, 0.1, -0.8, 0.6),
    "here": (0.0, 0.1, -0.6, 0.8),
    "towards": (0.0, 0.15, 0.15, 1.0),
    "next to": (0.0, 0.9, -0.1, 0.6),
    "inside": (0.0, 0.05, -1.0, 0.4),
    "around": (0.0, 0.2, -0.3, 1.0),
    "between": (0.0, 0.0, 0.0, 1.0),
    "together": (0.0, 0.0, 0.0, 1.0),
}

VERTICAL_ENTITIES = ("tower", "door", "lamp", "sculpture", "church")


@dataclass(frozen=True)
class StrokeForm:
    """Everything that decides the shape of one stroke (class names of the schema).

    ``entity`` and ``position`` are English glosses (``""`` when none applies); ``count`` is
    the number a counting gesture shows; ``two_handed`` mirrors the path for both hands.
    """

    practice: str = ""
    phrase: str = ""
    hand_shape: str = ""
    wrist_distance: str = ""
    extent: str = ""
    position: str = ""
    entity: str = ""
    count: int = 2
    two_handed: bool = False


@dataclass(frozen=True)
class StrokeSamples:
    """A stroke sampled at ``N`` points: wrist target ``(N, 3)``, finger parameters
    ``(N, 8)``, finger direction ``(N, 3)`` and palm-normal hint ``(N, 3)``."""

    wrist: np.ndarray
    fingers: np.ndarray
    hand_dir: np.ndarray
    palm: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def point_direction(position: str, sx: float) -> np.ndarray:
    """Unit pointing direction ``(3,)`` for a position gloss; ``sx`` is +1 left, -1 right."""
    x, xs, y, z = _POINT.get(position, (0.0, 0.3, 0.1, 1.0))
    return _unit(np.array([x + xs * sx, y, z]))


def _polyline(points: list[tuple[float, ...]], u: np.ndarray) -> np.ndarray:
    """Arc-length parametrised polyline through 2D (x, y) or 3D points, ``u`` in [0, 1]."""
    p = np.asarray(points, np.float64)
    if p.shape[1] == 2:
        p = np.concatenate([p, np.zeros((len(p), 1))], axis=1)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    return np.stack([np.interp(u, s, p[:, k]) for k in range(3)], axis=1)


def _circle(u: np.ndarray, r: float = 0.5, plane: str = "xz") -> np.ndarray:
    a, b = r * np.cos(2 * np.pi * u), r * np.sin(2 * np.pi * u)
    z = np.zeros_like(u)
    return np.stack([a, b, z], 1) if plane == "xy" else np.stack([a, z, b], 1)


def _lamp(u: np.ndarray) -> np.ndarray:
    up = np.stack([np.zeros_like(u), -0.5 + np.minimum(u, 0.6) / 0.6, np.zeros_like(u)], 1)
    ring = _circle(np.clip((u - 0.6) / 0.4, 0.0, 1.0), 0.15) + np.array([-0.15, 0.5, 0.0])
    return np.where((u < 0.6)[:, None], up, ring)


# Outline of each entity, local frame (x toward the hand's side, y up, z forward), span ~1.
# Shapes traced in the frontal plane have palms facing in, flat ones palms down.
ENTITY_SHAPES: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str]] = {
    "horseshoe": (
        lambda u: np.stack([0.5 * np.cos(np.pi * u), 0 * u, 0.25 - 0.5 * np.sin(np.pi * u)], 1),
        "down",
    ),
    "floor": (lambda u: np.stack([u - 0.5, 0 * u, 0 * u], 1), "down"),
    "stairs": (
        lambda u: np.stack(
            [u - 0.5, (3 * u - np.sin(6 * np.pi * u) / (2 * np.pi)) / 3 - 0.5, 0 * u], 1
        ),
        "down",
    ),
    "window": (
        lambda u: _polyline([(-0.3, -0.3), (-0.3, 0.3), (0.3, 0.3), (0.3, -0.3), (-0.3, -0.3)], u),
        "forward",
    ),
    "church": (
        lambda u: _polyline([(-0.3, -0.5), (-0.3, 0.1), (0.0, 0.5), (0.3, 0.1), (0.3, -0.5)], u),
        "in",
    ),
    "door": (lambda u: _polyline([(-0.2, -0.5), (-0.2, 0.5), (0.2, 0.5), (0.2, -0.5)], u), "in"),
    "sculpture": (
        lambda u: np.stack(
            [0.25 * np.cos(4 * np.pi * u), u - 0.5, 0.25 * np.sin(4 * np.pi * u)], 1
        ),
        "in",
    ),
    "lamp": (_lamp, "in"),
    "tower": (lambda u: np.stack([0 * u, 1.3 * (u - 0.5), 0 * u], 1), "in"),
    "bowl": (
        lambda u: np.stack([-0.5 * np.cos(np.pi * u), 0.25 - 0.5 * np.sin(np.pi * u), 0 * u], 1),
        "up",
    ),
    "street": (lambda u: np.stack([0.1 * np.sin(np.pi * u), 0 * u, u - 0.3], 1), "in"),
    "town hall": (
        lambda u: _polyline([(-0.5, -0.3), (-0.5, 0.3), (0.5, 0.3), (0.5, -0.3)], u),
        "in",
    ),
    "square": (
        lambda u: _polyline(
            [(-0.4, 0, -0.4), (0.4, 0, -0.4), (0.4, 0, 0.4), (-0.4, 0, 0.4), (-0.4, 0, -0.4)], u
        ),
        "down",
    ),
    "building": (
        lambda u: _polyline([(-0.3, -0.4), (-0.3, 0.4), (0.3, 0.4), (0.3, -0.4)], u),
        "in",
    ),
    "artwork": (
        lambda u: np.stack([0.5 * np.sin(2 * np.pi * u), 0.25 * np.sin(4 * np.pi * u), 0 * u], 1),
        "forward",
    ),
    "roof": (lambda u: _polyline([(-0.5, -0.25), (0.0, 0.25), (0.5, -0.25)], u), "down"),
    "fountain": (lambda u: _circle(u, 0.4) + np.stack([0 * u, 0.1 * u, 0 * u], 1), "down"),
    "hedge": (lambda u: np.stack([u - 0.5, 0.12 * np.sin(6 * np.pi * u), 0 * u], 1), "down"),
}
_GENERIC_SHAPE = (
    lambda u: np.stack([0.4 * np.sin(2 * np.pi * u), 0.25 * (1 - np.cos(2 * np.pi * u)), 0 * u], 1),
    "in",
)


def _palm_hint(kind: str, sx: float) -> np.ndarray:
    return {
        "down": np.array([-0.3 * sx, -1.0, 0.0]),
        "in": np.array([-sx, 0.0, 0.0]),
        "up": np.array([-0.3 * sx, 1.0, 0.0]),
        "forward": np.array([0.0, 0.0, 1.0]),
        "body": np.array([0.0, 0.0, -1.0]),
    }[kind]


def stroke_samples(
    form: StrokeForm, side: str, n: int, style: SpeakerStyle, rng: np.random.Generator
) -> StrokeSamples:
    """Sample the stroke of ``side`` (``"left"``/``"right"``) at ``n`` points.

    The points are spaced by a minimum-jerk profile, so uniform times give a bell-shaped
    velocity. Every practice's path (but a ``move`` phrase's self-touch) is scaled to a
    bounding-box diagonal of 1, so the wrist's path size is the extent span times the speaker
    amplitude to the power :data:`AMPLITUDE_POWER` (times a small random factor), and the path
    is moved along its centre's direction until its mean distance from the body centre is the
    wrist-distance radius.
    """
    sx = 1.0 if side == "left" else -1.0
    u = minimum_jerk(np.linspace(0.0, 1.0, n))
    span = EXTENT_SPAN.get(form.extent, DEFAULT_SPAN) * style.amplitude**AMPLITUDE_POWER
    span *= float(rng.uniform(0.9, 1.1))
    radius = ZONE_RADIUS.get(form.wrist_distance, DEFAULT_RADIUS)
    ex = np.array([sx, 0.0, 0.0])  # toward the hand's own side
    ey = np.array([0.0, 1.0, 0.0])
    side_x = 0.45 if form.two_handed else 0.3
    home = BODY_CENTRE + radius * _unit(np.array([side_x * sx, 0.15, 1.0]))
    fingers = np.repeat(hand_shape_params(form.hand_shape or None)[None], n, axis=0)
    hand_dir = np.repeat(_unit(np.array([0.0, 0.25, 1.0]))[None], n, axis=0)
    palm = np.repeat(_palm_hint("down", sx)[None], n, axis=0)
    d = point_direction(form.position, sx) if form.position else None
    p = form.practice
    if p in ("indexing", "grasping-indexing"):
        d = d if d is not None else point_direction("in front", sx)
        # the wrist moves toward the target but stays in front of the body (pointing behind
        # is done with the hand raised at the side, fingers pointing back)
        move = _unit(np.array([d[0], d[1], max(d[2], 0.1)]))
        home = BODY_CENTRE + 0.8 * radius * _unit(move + np.array([0.3 * sx, 0.1, 0.8]))
        length = span * (1.1 if p == "indexing" else 0.8) + 0.015
        local = (u - 0.4)[:, None] * move * length / span
        hand_dir[:] = d
    elif p == "sizing" or p == "shaping-sizing":
        home = BODY_CENTRE + radius * _unit(np.array([0.0, 0.15, 1.0]))
        if form.two_handed and form.entity in VERTICAL_ENTITIES and p == "sizing":
            local = ((0.2 + 0.5 * u) * sx)[:, None] * ey  # one hand up, the other down
            palm[:] = _palm_hint("down" if sx > 0 else "up", sx)
        else:
            out = 0.15 + 0.55 * u if form.two_handed else 0.1 + 0.5 * u
            local = out[:, None] * ex
            if p == "shaping-sizing":
                local = local - (0.4 * u**2)[:, None] * ey
            palm[:] = _palm_hint("in", sx)
    elif p == "grasping":
        local = (u - 0.3)[:, None] * _unit(np.array([0.0, -0.15, 1.0])) * 0.7
        grip = minimum_jerk(np.clip(u / 0.8, 0.0, 1.0))[:, None]
        fingers = (1.0 - grip) * open_params()[None] + grip * fingers
        hand_dir[:] = _unit(np.array([0.0, -0.3, 1.0]))
    elif p == "modelling":
        local = (0.5 * np.sin(np.pi * u))[:, None] * ex + (0.5 * np.cos(np.pi * u))[:, None] * ey
        palm[:] = _palm_hint("in", sx)
    elif p == "modelling-indexing":
        d = d if d is not None else point_direction("in front", sx)
        local = (0.3 * np.sin(np.pi * u))[:, None] * ex + (0.7 * u)[:, None] * d
        hand_dir[:] = d
    elif p == "counting":
        home = BODY_CENTRE + radius * _unit(np.array([0.35 * sx, 0.5, 1.0]))
        taps = np.abs(np.sin(np.pi * max(form.count, 1) * np.linspace(0.0, 1.0, n)))
        local = (-0.35 * taps)[:, None] * ey
        hand_dir[:] = _unit(np.array([0.0, 1.0, 0.3]))
        palm[:] = _palm_hint("forward", sx)
    elif p == "hedging":
        wobble = np.sin(4 * np.pi * np.linspace(0.0, 1.0, n))
        local = (0.25 * wobble)[:, None] * ex
        a = 0.6 * wobble[:, None]
        palm = np.cos(a) * np.array([0.0, -1.0, 0.0]) + np.sin(a) * ex
    elif p == "action":
        turn = {"left": 1.0, "right": -1.0}.get(form.position, 0.0)
        local = np.stack([turn * 0.5 * u**2, 0.08 * np.abs(np.sin(3 * np.pi * u)), u - 0.3], 1)
        hand_dir[:] = _unit(np.array([0.0, -0.3, 1.0]))
    elif p in ("shaping", "drawing", "shaping-modelling") or (p == "" and form.entity):
        shape_fn, palm_kind = ENTITY_SHAPES.get(form.entity, _GENERIC_SHAPE)
        if form.position == "around" and not form.entity:
            shape_fn, palm_kind = (lambda v: _circle(v, 0.5)), "down"
        local = shape_fn(u) * np.array([sx, 1.0, 1.0])  # mirrored for the left hand
        if form.two_handed:
            local = local + np.array([0.25 * sx, 0.0, 0.0])
        if p == "drawing":
            hand_dir[:] = _unit(np.array([0.0, 0.3, 1.0]))
        else:
            palm[:] = _palm_hint(palm_kind, sx)
    elif form.phrase == "discourse":
        local = np.stack([0.3 * u, 0.1 * u, 0.5 * u - 0.2], 1)
        palm[:] = _palm_hint("up", sx)
    elif form.phrase == "move":
        home = BODY_CENTRE + np.array([0.02 * sx, -0.02, 0.07])
        ang = 4 * np.pi * np.linspace(0.0, 1.0, n)
        local = (0.012 / span) * np.stack([np.cos(ang) - 1, np.sin(ang), 0 * ang], 1)
        hand_dir[:] = _unit(np.array([-sx, 0.0, 0.4]))
        palm[:] = _palm_hint("body", sx)
    elif form.phrase == "beat" or p in ("", "0"):
        home = BODY_CENTRE + radius * _unit(np.array([0.4 * sx, -0.6, 1.0]))
        span *= BEAT_SCALE
        local = np.stack([0 * u, 0.4 - u, 0.1 * (1.0 - u)], 1)
        hand_dir[:] = _unit(np.array([0.0, -0.2, 1.0]))
    else:  # any other practice: a generic shaping movement
        local = _GENERIC_SHAPE[0](u) * np.array([sx, 1.0, 1.0])
        palm[:] = _palm_hint("in", sx)
    if "deictic" in form.phrase and p not in ("indexing", "grasping-indexing") and d is not None:
        home = home + 0.035 * d  # iconic-deictic: the shape is placed where it is
    if form.phrase.endswith("-beat"):
        local = local - (0.15 * np.abs(np.sin(3 * np.pi * u)))[:, None] * ey
    palm = _orthogonal_palm(palm, hand_dir, sx)
    if form.phrase == "move":  # the self-touch keeps its own size and place
        wrist = home + span * local
    else:  # extent: the size of the path, whatever its practice; zone: its mean distance
        local = local / max(float(np.linalg.norm(local.max(0) - local.min(0))), 1e-6)
        wrist = _at_mean_distance(home + span * local, radius)
    return StrokeSamples(wrist=wrist, fingers=fingers, hand_dir=hand_dir, palm=palm)


def _at_mean_distance(wrist: np.ndarray, radius: float) -> np.ndarray:
    """The path ``(N, 3)`` moved along the direction of its centre from the body centre until
    its mean distance from the body centre is ``radius``."""
    out = wrist
    for _ in range(3):
        rel = out - BODY_CENTRE
        d = _unit(rel.mean(0))
        out = out + (radius - float(np.linalg.norm(rel, axis=1).mean())) * d
    return out


def _orthogonal_palm(palm: np.ndarray, hand_dir: np.ndarray, sx: float) -> np.ndarray:
    """Palm hints ``(N, 3)`` made orthogonal to the finger directions ``(N, 3)``.

    Where a hint is close to parallel to the fingers (pointing up with the palm asked to face
    down), the palm faces the body midline or forward instead, so it never flips.
    """
    out = _unit(palm)
    for fallback in ("in", "forward"):
        along = (out * hand_dir).sum(1, keepdims=True)
        weak = np.abs(along[:, 0]) > 0.8
        if not weak.any():
            break
        out[weak] = _unit(_palm_hint(fallback, sx))
    along = (out * hand_dir).sum(1, keepdims=True)
    return _unit(out - along * hand_dir)
