"""Handedness of label control: a stroke asked of one hand moves that wrist more.

The protocol of the steering test and of the demo's per-clip table: for each hand and each
interval, every label group is annotated as "nothing" except an indexing deictic stroke of that
hand inside the interval (so the other hand is asked for no gesture); the clip is generated once
per interval, and the mean wrist speed of both wrists inside the interval is measured. The
ratio for a hand is its wrist's speed over the other wrist's when that hand is asked.

Hand shape (:func:`shape_contrast`): a one-hand stroke with only the phase rows and the hand's
shape row annotated (a partial timeline; every other group unspecified), once per shape of
:data:`SHAPE_CONTRAST`; the fingertip ratio (index tip over middle tip, distances to the hand
wrist) tells an extended index (``G``, about 2 in the synthetic ground truth) from a flat hand
(``B``, about 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gesturegen.labels import UNANNOTATED, LabelSchema
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.records import Clip
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, UPPER_BODY

STROKE_INTERVALS = ((2.0, 4.0), (6.0, 8.0), (10.0, 12.0))  # seconds
_STROKE = (("phase", "stroke"), ("practice", "indexing"), ("phrase", "deictic"))
_WRISTS = {"right": RIGHT_WRIST, "left": LEFT_WRIST}


def stroke_table(
    schema: LabelSchema, n_frames: int, fps: float, hand: str, start: float, end: float
) -> np.ndarray:
    """``(G, T)``: every group annotated as nothing except a ``hand`` stroke in ``[start, end)``."""
    table = np.zeros((schema.n_groups, n_frames), np.float32)
    s, e = int(start * fps), int(end * fps)
    for group, value in _STROKE:
        name = f"{group}_{hand}"
        table[schema.group(name).index, s:e] = schema.encode(name, value)
    return table


def wrist_speed(positions: np.ndarray, joint: int, frames: slice) -> float:
    """Mean speed (units per frame) of ``joint`` of ``(T, J, 3)`` positions over ``frames``."""
    p = positions[frames, joint]
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=-1).mean())


@dataclass(frozen=True)
class Handedness:
    """Wrist speeds of one clip under one-hand stroke requests.

    Attributes:
        speeds: asked hand -> ``{"right": speed, "left": speed}``, means over the intervals.
        intervals: the intervals used (those inside the clip).
    """

    speeds: dict[str, dict[str, float]]
    intervals: tuple[tuple[float, float], ...]

    def ratio(self, hand: str) -> float:
        """The asked wrist's speed over the other wrist's, when ``hand`` is asked."""
        other = "left" if hand == "right" else "right"
        return self.speeds[hand][hand] / max(self.speeds[hand][other], 1e-12)


def _setting(
    pipe: GesturePipeline, clip: Clip, intervals: Sequence[tuple[float, float]]
) -> tuple[tuple[tuple[float, float], ...], int, str | None]:
    """The intervals inside ``clip``, its frame count and the speaker the run knows (or None).

    Raises:
        ValueError: no interval lies inside the clip.
    """
    inside = tuple((s, e) for s, e in intervals if e <= clip.duration)
    if not inside:
        raise ValueError(f"clip {clip.clip_id}: no stroke interval inside {clip.duration:.1f} s")
    n = pipe.frames_for_samples(len(clip.audio), clip.sample_rate)
    return inside, n, clip.speaker if pipe.knows_speaker(clip.speaker) else None


def handedness(
    pipe: GesturePipeline,
    clip: Clip,
    intervals: Sequence[tuple[float, float]] = STROKE_INTERVALS,
    seed: int = 0,
) -> Handedness:
    """Generate ``clip`` under a one-hand stroke per interval and hand; measure both wrists.

    Raises:
        ValueError: no interval lies inside the clip.
    """
    inside, n, speaker = _setting(pipe, clip, intervals)
    speeds: dict[str, dict[str, float]] = {}
    for hand in ("right", "left"):
        got = {side: [] for side in _WRISTS}
        for start, end in inside:
            table = stroke_table(pipe.schema, n, pipe.fps, hand, start, end)
            span = slice(int(start * pipe.fps), int(end * pipe.fps))
            request = GenerationRequest(
                clip.audio, clip.sample_rate, clip.words, table, speaker, seed
            )
            positions = pipe.generate(request).positions
            for side, joint in _WRISTS.items():
                got[side].append(wrist_speed(positions, joint, span))
        speeds[hand] = {side: float(np.mean(v)) for side, v in got.items()}
    return Handedness(speeds=speeds, intervals=inside)


# -- hand shape ---------------------------------------------------------------------------
SHAPE_CONTRAST = ("G", "B")  # index extended vs flat hand
SETTLE_FRAMES = 5  # frames at the start of a stroke interval left out (the fingers move there)


def shape_table(
    schema: LabelSchema,
    n_frames: int,
    fps: float,
    hand: str,
    start: float,
    end: float,
    shape: str,
) -> np.ndarray:
    """``(G, T)``: a ``hand`` stroke with hand shape ``shape`` in ``[start, end)``, a partial
    timeline: both phase rows are annotated (the other hand: nothing), the hand-shape row of
    ``hand`` holds ``shape`` inside the interval, every other group is unspecified (-1)."""
    table = np.full((schema.n_groups, n_frames), UNANNOTATED, np.float32)
    s, e = int(start * fps), int(end * fps)
    for side in ("left", "right"):
        table[schema.group(f"phase_{side}").index] = 0
    table[schema.group(f"phase_{hand}").index, s:e] = schema.encode(f"phase_{hand}", "stroke")
    row = schema.group(f"hand_shape_{hand}").index
    table[row] = 0
    table[row, s:e] = schema.encode(f"hand_shape_{hand}", shape)
    return table


def fingertip_ratio(positions: np.ndarray, hand: str, frames: slice) -> float:
    """Mean over ``frames`` of the index-tip-to-wrist over the middle-tip-to-wrist distance
    of ``hand`` (``positions (T, J, 3)``): about 2 for an extended index over a curled middle
    finger (``G``), about 1 for a flat hand (``B``)."""
    wrist = UPPER_BODY.index(f"{hand}_hand_wrist")
    index = UPPER_BODY.index(f"{hand}_index_4")
    middle = UPPER_BODY.index(f"{hand}_middle_4")
    p = positions[frames]
    a = np.linalg.norm(p[:, index] - p[:, wrist], axis=-1)
    b = np.linalg.norm(p[:, middle] - p[:, wrist], axis=-1)
    return float(np.mean(a / np.maximum(b, 1e-9)))


def shape_contrast(
    pipe: GesturePipeline,
    clip: Clip,
    hand: str = "right",
    shapes: Sequence[str] = SHAPE_CONTRAST,
    intervals: Sequence[tuple[float, float]] = STROKE_INTERVALS,
    seed: int = 0,
) -> dict[str, float]:
    """``{shape: fingertip ratio}`` of ``hand`` under :func:`shape_table` requests, the mean
    over the intervals inside ``clip`` (leaving out the first :data:`SETTLE_FRAMES` of each).

    Raises:
        ValueError: no interval lies inside the clip.
    """
    inside, n, speaker = _setting(pipe, clip, intervals)
    request = GenerationRequest(clip.audio, clip.sample_rate, clip.words, None, speaker, seed)
    prepared = pipe.prepare(request)
    out = {}
    for shape in shapes:
        tables = np.stack(
            [shape_table(pipe.schema, n, pipe.fps, hand, s, e, shape) for s, e in inside]
        )
        positions = pipe.generate_variants(prepared, tables)
        ratios = [
            fingertip_ratio(p, hand, slice(int(s * pipe.fps) + SETTLE_FRAMES, int(e * pipe.fps)))
            for p, (s, e) in zip(positions, inside)
        ]
        out[shape] = float(np.mean(ratios))
    return out
