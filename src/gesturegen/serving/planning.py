"""The gesture planner a server may be given, and the plan of a live stream's words.

``gesturegen serve`` passes :func:`gesturegen.corpora.speech_plan.planned_timeline_json`
(the serving layer does not import ``corpora``; the command hands it in). ``POST /generate``
plans a whole file as ``gesturegen generate`` does. A ``WS /stream`` session without ``labels``
is planned from the words it has so far, again on every ``words`` message, until the client
sends ``labels`` of its own. A stream's audio arrives after its words, so its accents sit 35%
into each word (the planner's rule without audio), and the plan reaches
:data:`PLAN_TAIL_S` past the last word's end: its plan can differ from the offline plan of the
same speech, which places the accents on the audio.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from gesturegen.io import timeline as timeline_io
from gesturegen.labels import LabelSchema
from gesturegen.records import Timeline, WordTiming

PLANS = ("speech", "none")
"""The ``plan`` choices of a request without labels: plan from the words, or label-free."""

Planner = Callable[[list, float, "np.ndarray | None", int], "dict | None"]
"""``(words, duration_s, audio or None, sample_rate) -> timeline object or None``: the
gestures planned from the speech (None: nothing to plan on)."""

PLAN_TAIL_S = 1.0
"""How far past the last word a stream's plan reaches (room for the last gesture's end)."""


def planned_timeline(
    planner: Planner,
    words: Sequence[WordTiming],
    duration: float,
    audio: np.ndarray | None,
    sample_rate: int,
    schema: LabelSchema,
) -> Timeline | None:
    """The parsed plan of ``words`` (None: no words, nothing planned)."""
    if not words:
        return None
    data = planner(list(words), duration, audio, sample_rate)
    if data is None:
        return None
    return timeline_io.parse_timeline(data, "planned timeline", schema)


def stream_timeline(
    planner: Planner, words: Sequence[WordTiming], sample_rate: int, schema: LabelSchema
) -> Timeline | None:
    """The parsed plan of a stream's words so far, or None (no words, nothing planned)."""
    if not words:
        return None
    horizon = max(w.end for w in words) + PLAN_TAIL_S
    return planned_timeline(planner, words, horizon, None, sample_rate, schema)
