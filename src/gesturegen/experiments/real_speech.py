"""Does a trained model follow a real voice? The figures of ``benchmarks/real_speech.py``.

:func:`real_speech_figures` generates motion for one speech the way ``gesturegen generate``
does without ``--labels`` (``plan="speech"``: gestures planned from the words,
:mod:`gesturegen.corpora.speech_plan`; ``plan="none"``: every label group left to the model)
and scores it by :func:`gesturegen.metrics.speech_following.speech_following` against the
reference words (what was really said): wrist speed while speaking over that in pauses, the
slower arm over the faster one, and the mean wrist speed over real mocap's.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from gesturegen.corpora.speech_plan import PLANS, plan_strokes, planned_timeline_json
from gesturegen.io.timeline import parse_timeline
from gesturegen.metrics.speech_following import REAL_WRIST_SPEED, speech_following
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.records import WordTiming

TARGET = {"speaking_over_pause": 1.3, "slower_over_faster_arm": 0.5, "speed_over_real": 0.5}
REAL = {"speaking_over_pause": 1.63, "slower_over_faster_arm": 0.94, "speed_over_real": 1.0}
"""The figures of real BEAT2 mocap of such a take (the issue's table)."""


def real_speech_figures(
    pipe: GesturePipeline,
    audio: np.ndarray,
    words: Sequence[WordTiming],
    reference: Sequence[WordTiming] | None = None,
    plan: str = "speech",
    plan_seed: int = 0,
    seed: int = 0,
    temperature: float = 0.0,
    speaker: str | None = None,
) -> dict[str, float]:
    """The real-speech figures of one generation.

    Args:
        pipe: a loaded run.
        audio: ``(S,)`` mono waveform at ``pipe.sample_rate``.
        words: the words the model (and the planner) get; may be empty.
        reference: the words really said, which decide speaking and pause frames (default
            ``words``).
        plan: ``"speech"`` or ``"none"`` (see the module docstring).
        plan_seed: seed of the planner's choices.
        seed, temperature, speaker: as :class:`~gesturegen.pipeline.GenerationRequest`.

    Returns:
        ``speech_following``'s figures plus ``speed_over_real``, ``real_time_factor`` and
        ``planned_strokes`` (stroke intervals of both hands; 0 without a plan).
    """
    if plan not in PLANS:
        raise ValueError(f"plan must be one of {PLANS}, got {plan!r}")
    reference = list(words if reference is None else reference)
    duration = len(audio) / pipe.sample_rate
    t0 = time.perf_counter()
    data = None
    if plan == "speech":  # the timeline `generate` steers with, parsed as it parses it
        data = planned_timeline_json(words, duration, audio, pipe.sample_rate, seed=plan_seed)
    timeline = None if data is None else parse_timeline(data, "planned timeline", pipe.schema)
    request = GenerationRequest(
        audio, pipe.sample_rate, words, timeline, speaker, seed=seed, temperature=temperature
    )
    result = pipe.generate(request)
    seconds = time.perf_counter() - t0
    fig = speech_following(result.positions, reference, result.fps)
    fig["speed_over_real"] = fig["mean_wrist_speed"] / REAL_WRIST_SPEED
    fig["real_time_factor"] = duration / max(seconds, 1e-9)
    fig["planned_strokes"] = float(sum(plan_strokes(data)) if data is not None else 0)
    return fig
