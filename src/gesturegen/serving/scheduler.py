"""The one scheduler of the server: every session of every client, one batched step at a time.

All engine work (opening sessions, feeding audio, words and labels, the generator forward)
runs in **one worker thread**, so the event loop stays free to read and write sockets and the
sessions are never touched by two threads. What a client sends (audio, words, labels, end) is
queued on its :class:`Stream` in order, on the event loop; the step loop (an asyncio task) wakes
when something was queued or a step is done, hands every stream's queue to the worker, which
applies them (one ``feed`` per stream with all its new audio) and then runs one
:attr:`StreamEngine.step_batch` over the ready sessions: one generator forward for all of them,
whichever client they belong to. While a step runs, audio keeps arriving and more sessions
become ready for the next step, so batches grow with the load. A stream's queue holds at most
:data:`PENDING_SECONDS` of audio (or one message): past that, its connection stops reading until
the worker has taken the queue, so a fast client is slowed down by TCP, not buffered.

Each :class:`Stream` has an outbox of encoded server messages, bounded by
``max_queued_messages``: a client that reads slower than its motion is produced gets an error
and its session is closed (frames are never dropped silently: a stream either arrives whole or
ends with an error). A closed stream is forgotten at once (:meth:`StreamScheduler.close`); work
already queued for it in the worker is skipped.

A failure inside the batched step (a bug, a session in a bad state) never ends the server: the
ready sessions are then stepped one by one and only the failing one gets an error.
"""

from __future__ import annotations

import asyncio
import functools
import itertools
import logging
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from gesturegen.errors import UserError
from gesturegen.pipeline import GesturePipeline, MotionChunk
from gesturegen.serving.engine import StreamEngine
from gesturegen.serving.limits import ServeLimits
from gesturegen.serving.protocol import (
    ProtocolError,
    ServerBusy,
    StartMessage,
    done_message,
    error_message,
    frames_message,
)
from gesturegen.serving.rotations import StreamRotations

log = logging.getLogger(__name__)

T = TypeVar("T")

CLOSE = None
"""Outbox item after the last message: the connection closes the socket."""

INTERNAL_ERROR = "internal error while generating (details in the server log)"

PENDING_SECONDS = 4.0
"""Audio a stream may have queued for the worker before its connection waits."""


@dataclass(eq=False)
class Stream:
    """One open session of a client as the scheduler sees it.

    Attributes:
        id: its number (unique in the process).
        session: the engine's session.
        sample_rate: rate of the audio fed to it.
        collect: keep the chunks (``POST /generate``) instead of encoding messages.
        rotations: the rotation tracker when the client asked for rotations, else None.
        outbox: encoded messages for the client, ending with :data:`CLOSE`.
        chunks: the collected chunks (``collect`` only).
        samples: audio samples fed so far.
        closed: closed by the connection or the scheduler; nothing more runs for it.
        error: why the scheduler ended it, else None.
        n_frames: total frames, once done.
        finished: set when it is done, failed or closed.
        pending: client input not applied yet, in order: ``("audio", [pieces])``,
            ``("words", words)``, ``("labels", timeline)``, ``("end", None)``.
        pending_samples: audio samples in ``pending``.
        taken: set whenever the worker has taken ``pending``.
    """

    id: int
    session: Any
    sample_rate: int
    collect: bool = False
    rotations: StreamRotations | None = None
    outbox: asyncio.Queue = field(default_factory=asyncio.Queue)
    chunks: list[MotionChunk] = field(default_factory=list)
    samples: int = 0
    closed: bool = False
    error: str | None = None
    n_frames: int | None = None
    finished: asyncio.Event = field(default_factory=asyncio.Event)
    pending: list[tuple[str, Any]] = field(default_factory=list)
    pending_samples: int = 0
    taken: asyncio.Event = field(default_factory=asyncio.Event)

    def push(self, kind: str, value: Any) -> None:
        """Queue client input (consecutive audio pieces join one ``feed``)."""
        if kind == "audio":
            self.pending_samples += len(value)
            if self.pending and self.pending[-1][0] == "audio":
                self.pending[-1][1].append(value)
                return
            value = [value]
        self.pending.append((kind, value))

    def take(self) -> list[tuple[str, Any]]:
        """The queued input, emptied (for the worker)."""
        ops, self.pending, self.pending_samples = self.pending, [], 0
        self.taken.set()
        return ops

    @property
    def seconds(self) -> float:
        """Seconds of audio fed so far."""
        return self.samples / self.sample_rate


@dataclass
class _StepResult:
    stream: Stream
    chunks: list[MotionChunk] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    done: bool = False
    n_frames: int | None = None
    error: str | None = None


@dataclass
class SchedulerStats:
    """Counters of the step loop (``GET /health``).

    Attributes:
        steps: batched steps run.
        stepped: sessions stepped, summed over the steps (``stepped / steps``: mean batch).
        largest_batch: most sessions in one step.
        opened: sessions opened since start.
        failed: sessions ended with an error by the scheduler or the engine.
        step_seconds: time spent in ``step_batch``, summed over the steps.
    """

    steps: int = 0
    stepped: int = 0
    largest_batch: int = 0
    opened: int = 0
    failed: int = 0
    step_seconds: float = 0.0

    def to_json(self) -> dict[str, float | int]:
        mean = self.stepped / self.steps if self.steps else 0.0
        return {
            "steps": self.steps,
            "stepped": self.stepped,
            "mean_batch": round(mean, 3),
            "largest_batch": self.largest_batch,
            "opened": self.opened,
            "failed": self.failed,
            "step_seconds": round(self.step_seconds, 3),
        }


class StreamScheduler:
    """Owns the sessions and the worker thread; batches the ready sessions into steps.

    Args:
        pipeline: the loaded model.
        limits: the server's limits.
        engine: the incremental engine (sessions and ``step_batch``).
    """

    def __init__(self, pipeline: GesturePipeline, limits: ServeLimits, engine: StreamEngine):
        self.pipeline = pipeline
        self.limits = limits
        self.engine = engine
        self.stats = SchedulerStats()
        self._streams: dict[int, Stream] = {}
        self._reserved = 0  # slots taken by sessions being opened
        self._ids = itertools.count(1)
        self._executor: ThreadPoolExecutor | None = None
        self._task: asyncio.Task | None = None
        self._wake = asyncio.Event()

    # -- life -------------------------------------------------------------------------------
    async def start(self) -> None:
        """Start the worker thread and the step loop (on the running event loop)."""
        if self._task is not None:
            return
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="gesturegen-engine")
        self._wake = asyncio.Event()
        self._task = asyncio.get_running_loop().create_task(self._loop(), name="step-loop")

    async def stop(self) -> None:
        """End every stream, the step loop and the worker thread."""
        for stream in list(self._streams.values()):
            self._fail(stream, "the server is shutting down")
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
            self._task = None
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    @property
    def active(self) -> int:
        """Sessions open now (and being opened)."""
        return len(self._streams) + self._reserved

    # -- what the connections call ----------------------------------------------------------
    async def open(self, start: StartMessage, collect: bool = False) -> Stream:
        """Open a session for ``start``.

        Raises:
            ServerBusy: ``max_sessions`` sessions are open.
            ProtocolError: the engine refused the start (bad sample rate, speaker, timeline).
        """
        limit = self.limits.max_sessions
        if self.active >= limit:
            raise ServerBusy(f"server busy: {self.active} sessions open (limit {limit})")
        self._reserved += 1
        try:
            session = await self._run(
                functools.partial(
                    self.engine.open_session,
                    self.pipeline,
                    sample_rate=start.sample_rate,
                    words=start.words,
                    timeline=start.timeline,
                    speaker=start.speaker,
                    seed=start.seed,
                    temperature=start.temperature,
                )
            )
        except UserError as exc:
            raise ProtocolError(f"start: {exc}") from None
        except Exception as exc:
            raise ProtocolError(self._describe(exc)) from None
        finally:
            self._reserved -= 1
        stream = Stream(
            id=next(self._ids),
            session=session,
            sample_rate=start.sample_rate,
            collect=collect,
            rotations=StreamRotations() if start.rotations and not collect else None,
        )
        self._streams[stream.id] = stream
        self.stats.opened += 1
        return stream

    async def feed(self, stream: Stream, samples: np.ndarray) -> None:
        """Queue ``(S,)`` float32 samples for the stream's session; waits while the stream
        has more than :data:`PENDING_SECONDS` of audio queued (back-pressure).

        Raises:
            ProtocolError: the audio goes past ``max_audio_seconds``.
        """
        limit = self.limits.max_audio_seconds
        if (stream.samples + len(samples)) / stream.sample_rate > limit:
            raise ProtocolError(f"audio longer than the limit of {limit:g} s per session")
        stream.samples += len(samples)
        stream.push("audio", samples)
        self._wake.set()
        while stream.pending_samples > PENDING_SECONDS * stream.sample_rate and not stream.closed:
            stream.taken.clear()
            await stream.taken.wait()

    def add_words(self, stream: Stream, words: Sequence) -> None:
        """Queue words for the stream's transcript (appended)."""
        stream.push("words", list(words))
        self._wake.set()

    def set_timeline(self, stream: Stream, timeline: Any) -> None:
        """Queue a new label timeline (for the chunks not computed yet)."""
        stream.push("labels", timeline)
        self._wake.set()

    def end(self, stream: Stream) -> None:
        """Queue the end of the stream's audio.

        Raises:
            ProtocolError: no audio was sent.
        """
        if stream.samples == 0:
            raise ProtocolError("end before any audio: send int16 PCM first")
        stream.push("end", None)
        self._wake.set()

    def close(self, stream: Stream) -> None:
        """Forget the stream now (its client left or failed); idempotent."""
        stream.closed = True
        self._streams.pop(stream.id, None)
        stream.pending, stream.pending_samples = [], 0
        stream.taken.set()
        stream.finished.set()

    async def generate(self, start: StartMessage, audio: np.ndarray, piece_seconds: float = 10.0):
        """The whole motion of ``audio`` through one session (``POST /generate``).

        The audio is fed in pieces, so the session shares the worker and the batched steps
        with the live streams instead of holding them up.

        Args:
            start: what to generate for (``start.sample_rate`` is the rate of ``audio``).
            audio: ``(S,)`` float32 mono waveform.

        Returns:
            ``(T, J, 3)`` float32 joint positions.

        Raises:
            ServerBusy, ProtocolError: as :meth:`open`, :meth:`feed` and :meth:`end`.
        """
        stream = await self.open(start, collect=True)
        try:
            step = max(1, int(piece_seconds * start.sample_rate))
            for i in range(0, len(audio), step):
                await self.feed(stream, audio[i : i + step])
            self.end(stream)
            await stream.finished.wait()
            if stream.error is not None:
                raise ProtocolError(stream.error)
            chunks = sorted(stream.chunks, key=lambda c: c.start)
            return np.concatenate([c.positions for c in chunks]).astype(np.float32)
        finally:
            self.close(stream)

    # -- the worker -------------------------------------------------------------------------
    async def _run(self, fn: Callable[[], T]) -> T:
        if self._executor is None:
            raise RuntimeError("the scheduler is not started (use the app's lifespan)")
        return await asyncio.get_running_loop().run_in_executor(self._executor, fn)

    async def _loop(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            work = [(st, st.take()) for st in self._streams.values()]
            if not work:
                continue
            try:
                results, stepped = await self._run(functools.partial(self._step, work))
            except asyncio.CancelledError:
                raise
            except Exception:  # the worker itself failed: keep serving
                log.exception("step failed")
                continue
            for res in results:
                if res.stream.closed:
                    continue
                if res.error is not None:
                    self._fail(res.stream, res.error)
                    continue
                self._deliver(res)
            if stepped:
                self._wake.set()  # a session may be ready for its next step already

    def _step(self, work: list[tuple[Stream, list]]) -> tuple[list[_StepResult], int]:
        """Apply every stream's queued input, then one batched step over the ready sessions
        (on the worker thread).

        Returns:
            The results to deliver, and how many sessions were stepped.
        """
        results: list[_StepResult] = []
        ready: list[Stream] = []
        for stream, ops in work:
            if stream.closed:
                continue
            try:
                self._apply(stream, ops)
                if stream.session.ready():
                    ready.append(stream)
                elif stream.session.done:
                    results.append(self._result(stream, []))
            except Exception as exc:
                results.append(_StepResult(stream, error=self._describe(exc)))
        if not ready:
            return results, 0
        t0 = time.perf_counter()
        try:
            outputs = self.engine.step_batch(self.pipeline, [s.session for s in ready])
            pairs = list(zip(ready, outputs, strict=True))
        except Exception:
            log.exception(
                "batched step over %d sessions failed; stepping them one by one", len(ready)
            )
            pairs = []
            for stream in ready:
                try:
                    if not stream.session.ready():  # the failed forward left it half-stepped
                        raise RuntimeError(f"session {stream.id} lost its step in a failed batch")
                    pairs.append(
                        (stream, self.engine.step_batch(self.pipeline, [stream.session])[0])
                    )
                except Exception as exc:
                    results.append(_StepResult(stream, error=self._describe(exc)))
        self.stats.step_seconds += time.perf_counter() - t0
        self.stats.steps += 1
        self.stats.stepped += len(ready)
        self.stats.largest_batch = max(self.stats.largest_batch, len(ready))
        for stream, chunks in pairs:
            try:
                results.append(self._result(stream, chunks))
            except Exception as exc:
                results.append(_StepResult(stream, error=self._describe(exc)))
        return results, len(ready)

    @staticmethod
    def _apply(stream: Stream, ops: list[tuple[str, Any]]) -> None:
        """Hand the client's queued input to its session, in order."""
        session = stream.session
        for kind, value in ops:
            if kind == "audio":
                session.feed(value[0] if len(value) == 1 else np.concatenate(value))
            elif kind == "words":
                session.add_words(value)
            elif kind == "labels":
                session.set_timeline(value)
            else:
                session.end()

    def _result(self, stream: Stream, chunks: list[MotionChunk]) -> _StepResult:
        res = _StepResult(stream, chunks=list(chunks))
        if not stream.collect:
            for c in chunks:
                rot = stream.rotations(c.positions) if stream.rotations is not None else None
                res.messages.append(frames_message(c.start, c.positions, rot))
        res.done = bool(stream.session.done)
        if res.done:
            res.n_frames = int(stream.session.n_frames)
        return res

    @staticmethod
    def _describe(exc: Exception) -> str:
        if isinstance(exc, UserError):
            return str(exc)
        log.error("session failed", exc_info=exc)
        return INTERNAL_ERROR

    # -- back on the event loop -------------------------------------------------------------
    def _deliver(self, res: _StepResult) -> None:
        stream = res.stream
        if stream.collect:
            stream.chunks.extend(res.chunks)
        else:
            limit = self.limits.max_queued_messages
            for msg in res.messages:
                if stream.outbox.qsize() >= limit:
                    self._fail(stream, f"client reads too slowly: {limit} frames messages unread")
                    return
                stream.outbox.put_nowait(msg)
        if res.done:
            stream.n_frames = res.n_frames
            if not stream.collect:
                stream.outbox.put_nowait(done_message(res.n_frames, self.pipeline.fps))
                stream.outbox.put_nowait(CLOSE)
            self.close(stream)

    def _fail(self, stream: Stream, message: str) -> None:
        """End the stream with ``message``: its unread frames are dropped, the error is sent."""
        stream.error = message
        self.stats.failed += 1
        while not stream.outbox.empty():
            stream.outbox.get_nowait()
        stream.outbox.put_nowait(error_message(message))
        stream.outbox.put_nowait(CLOSE)
        self.close(stream)
