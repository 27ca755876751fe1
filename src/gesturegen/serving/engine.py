"""The incremental engine the server drives: how it opens a session and steps a batch.

The server codes to the :class:`gesturegen.streaming.StreamSession` contract (``feed``,
``add_words``, ``set_timeline``, ``end``, ``ready``, ``done``, ``n_frames``) and steps every
ready session of every client with one :func:`gesturegen.streaming.step_batch` call.
:func:`default_engine` is that engine; :class:`StreamEngine` names the two entry points so the
server can be given another implementation of the same contract.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from gesturegen.pipeline import GesturePipeline, MotionChunk


@dataclass(frozen=True)
class StreamEngine:
    """The two entry points of an incremental engine.

    Attributes:
        open_session: ``(pipeline, *, sample_rate, words, timeline, speaker, seed,
            temperature) -> session``; raises UserError on a bad sample rate, speaker,
            timeline or temperature.
        step_batch: ``(pipeline, sessions) -> chunks per session`` (``[]`` for a session that
            was not ready), one batched generator forward over the ready ones.
    """

    open_session: Callable[..., Any]
    step_batch: Callable[[GesturePipeline, Sequence[Any]], list[list[MotionChunk]]]


def default_engine() -> StreamEngine:
    """The package's streaming engine (:mod:`gesturegen.streaming`)."""
    from gesturegen.streaming import StreamSession, step_batch

    return StreamEngine(open_session=StreamSession, step_batch=step_batch)
