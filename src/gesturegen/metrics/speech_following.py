"""Does the motion follow a voice? Wrist speed while speaking vs in pauses, arm balance, level.

All functions are pure. Positions are ``(T, J, 3)`` in skeleton units at ``fps``; speeds are
units per frame (the unit of the real-speech benchmark's reference, 0.0118 for a BEAT2 take).

* :func:`speaking_mask`: frames inside a word, and frames at least ``pause_gap`` seconds from
  every word (the pauses); frames in neither are ignored.
* :func:`speech_following`: the three figures of ``benchmarks/real_speech.py``:
  ``speaking_over_pause`` (mean wrist speed while speaking over that in pauses; > 1 when the
  motion gestures with the voice), ``slower_over_faster_arm`` (the slower wrist's mean speed
  over the faster one's; 1 = both arms move alike, 0 = one arm frozen) and ``mean_wrist_speed``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gesturegen.records import WordTiming
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST

PAUSE_GAP_S = 0.5  # a pause frame is at least this far from any word
REAL_WRIST_SPEED = 0.0118
"""Mean wrist speed (units per frame) of a BEAT2 take's mocap in our skeleton units: the
reference ``speed_over_real`` of the real-speech benchmarks divides by."""


def speaking_mask(
    words: Sequence[WordTiming], n_frames: int, fps: float, pause_gap: float = PAUSE_GAP_S
) -> tuple[np.ndarray, np.ndarray]:
    """``(speaking, pause)`` boolean ``(T,)`` masks; frame ``k`` sits at ``k / fps``.

    A frame is *speaking* inside ``[start, end)`` of a word, a *pause* when its distance to
    every word interval is at least ``pause_gap`` seconds. With no words, every frame is a pause.
    """
    t = np.arange(n_frames) / float(fps)
    speaking = np.zeros(n_frames, bool)
    dist = np.full(n_frames, np.inf)
    for w in words:
        speaking |= (t >= w.start) & (t < w.end)
        d = np.maximum(np.maximum(w.start - t, t - w.end), 0.0)
        dist = np.minimum(dist, d)
    return speaking, dist >= pause_gap


def wrist_speeds(positions: np.ndarray) -> np.ndarray:
    """Per-frame speed ``(T, 2)`` of the (right, left) wrist, units per frame.

    Frame ``k`` gets the step from ``k - 1`` to ``k`` (frame 0 the first step).
    """
    p = np.asarray(positions, np.float64)[:, [RIGHT_WRIST, LEFT_WRIST]]
    if len(p) < 2:
        return np.zeros((len(p), 2))
    v = np.linalg.norm(np.diff(p, axis=0), axis=-1)
    return np.concatenate([v[:1], v], axis=0)


def speech_following(
    positions: np.ndarray,
    words: Sequence[WordTiming],
    fps: float,
    pause_gap: float = PAUSE_GAP_S,
) -> dict[str, float]:
    """The three real-speech figures of a motion and the words it was made for.

    Returns:
        ``speaking_over_pause`` (NaN when there are no speaking or no pause frames),
        ``slower_over_faster_arm``, ``mean_wrist_speed`` (both wrists), ``right_speed``,
        ``left_speed``, ``speaking_frames`` and ``pause_frames``.
    """
    speed = wrist_speeds(positions)
    both = speed.mean(axis=1)
    speaking, pause = speaking_mask(words, len(speed), fps, pause_gap)
    ratio = float("nan")
    if speaking.any() and pause.any() and both[pause].mean() > 0:
        ratio = float(both[speaking].mean() / both[pause].mean())
    right, left = (float(x) for x in speed.mean(axis=0))
    faster = max(right, left)
    return {
        "speaking_over_pause": ratio,
        "slower_over_faster_arm": min(right, left) / faster if faster > 0 else float("nan"),
        "mean_wrist_speed": float(both.mean()),
        "right_speed": right,
        "left_speed": left,
        "speaking_frames": int(speaking.sum()),
        "pause_frames": int(pause.sum()),
    }
