"""One ``WS /stream`` connection, from its ``start`` to ``done``, an error or the client leaving.

Two tasks per connection: the *receiver* reads client messages one at a time, checks them and
queues them on the stream (it stops reading while the stream has a few seconds of audio queued,
so a client that sends faster than the engine takes audio is slowed down by TCP, not
buffered), and the *sender* writes the stream's outbox. Whichever ends first ends the connection:

* the sender after ``done`` (normal close, 1000) or a scheduler error (1008, 1011 internal);
* the receiver on a malformed or refused message: the server sends ``error`` and closes
  (1008; 1009 for an oversized message; 1013 when the server is busy);
* the receiver when the client disconnects or is idle for ``idle_seconds`` before its ``end``.

In every case the session is closed at once (:meth:`StreamScheduler.close`), and no client
input can raise out of :func:`serve_stream`.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging

from starlette.websockets import WebSocket

from gesturegen.labels import LabelSchema
from gesturegen.serving.limits import ServeLimits
from gesturegen.serving.planning import Planner, stream_timeline
from gesturegen.serving.protocol import (
    EndMessage,
    LabelsMessage,
    MessageTooLarge,
    ProtocolError,
    StartMessage,
    WordsMessage,
    decode_pcm,
    error_message,
    parse_text_message,
)
from gesturegen.serving.scheduler import CLOSE, INTERNAL_ERROR, Stream, StreamScheduler

log = logging.getLogger(__name__)

SEND_TIMEOUT_S = 5.0
"""How long the final ``error`` message and close may take before the socket is dropped."""


class _Disconnected(Exception):
    """The client closed the socket or went away."""


class _Connection:
    def __init__(
        self,
        ws: WebSocket,
        scheduler: StreamScheduler,
        limits: ServeLimits,
        schema: LabelSchema,
        planner: Planner | None = None,
    ):
        self.ws = ws
        self.scheduler = scheduler
        self.limits = limits
        self.schema = schema
        self.planner = planner
        self.planning = False  # the labels are planned from the words (none of the client's)
        self.words: list = []  # every word so far (what the plan is made from)
        self.sample_rate = 16000
        self.ended = False  # the client sent its end

    async def receive(self) -> bytes | str:
        """The next client message (bytes: audio, str: JSON text).

        Raises:
            _Disconnected: the client left.
            ProtocolError: idle past ``idle_seconds``, or a message over the size limit.
        """
        timeout = None if self.ended else self.limits.idle_seconds
        try:
            msg = await asyncio.wait_for(self.ws.receive(), timeout)
        except asyncio.TimeoutError:
            raise ProtocolError(
                f"no message for {self.limits.idle_seconds:g} s: closing the idle stream"
            ) from None
        except RuntimeError:  # receive after the socket closed
            raise _Disconnected from None
        if msg["type"] == "websocket.disconnect":
            raise _Disconnected
        data = msg.get("bytes")
        if data is None:
            data = msg.get("text") or ""
            size = len(data.encode("utf-8", "surrogatepass"))
        else:
            size = len(data)
        if size > self.limits.max_message_bytes:
            raise MessageTooLarge(
                f"message of {size} bytes exceeds the limit of {self.limits.max_message_bytes} "
                "bytes (send audio in smaller pieces)"
            )
        return data

    async def first(self) -> StartMessage:
        data = await self.receive()
        if isinstance(data, bytes):
            raise ProtocolError("the first message must be the JSON start message, got audio")
        msg = parse_text_message(data, self.schema)
        if not isinstance(msg, StartMessage):
            raise ProtocolError("the first message must be a start message")
        self.planning = self.planner is not None and msg.timeline is None and msg.plan == "speech"
        self.words, self.sample_rate = list(msg.words), msg.sample_rate
        if self.planning and msg.words:
            msg = dataclasses.replace(msg, timeline=self.plan())
        return msg

    def plan(self):
        """The plan of the words so far (:func:`~gesturegen.serving.planning.stream_timeline`)."""
        assert self.planner is not None
        return stream_timeline(self.planner, self.words, self.sample_rate, self.schema)

    async def receive_loop(self, stream: Stream) -> None:
        while True:
            data = await self.receive()
            if self.ended:
                raise ProtocolError("message after end")
            if isinstance(data, bytes):
                await self.scheduler.feed(stream, decode_pcm(data))
                continue
            msg = parse_text_message(data, self.schema)
            if isinstance(msg, StartMessage):
                raise ProtocolError("start sent twice")
            if isinstance(msg, WordsMessage):
                self.scheduler.add_words(stream, msg.words)
                if self.planning:  # re-planned with the new words, for the chunks not yet made
                    self.words += msg.words
                    self.scheduler.set_timeline(stream, self.plan())
            elif isinstance(msg, LabelsMessage):
                self.planning = False  # the client's labels from now on
                self.scheduler.set_timeline(stream, msg.timeline)
            elif isinstance(msg, EndMessage):
                self.scheduler.end(stream)
                self.ended = True

    async def send_loop(self, stream: Stream) -> None:
        while True:
            item = await stream.outbox.get()
            if item is CLOSE:
                break
            try:
                await self.ws.send_text(item)
            except Exception:  # the client went away while we wrote
                raise _Disconnected from None
        code = 1000 if stream.error is None else 1011 if stream.error == INTERNAL_ERROR else 1008
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.ws.close(code), SEND_TIMEOUT_S)

    async def refuse(self, exc: ProtocolError) -> None:
        """Send ``error`` and close (best effort: the client may be gone)."""
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.ws.send_text(error_message(str(exc))), SEND_TIMEOUT_S)
            await asyncio.wait_for(self.ws.close(exc.close_code), SEND_TIMEOUT_S)

    async def run(self) -> None:
        stream: Stream | None = None
        tasks: list[asyncio.Task] = []
        try:
            stream = await self.scheduler.open(await self.first())
            tasks = [
                asyncio.create_task(self.receive_loop(stream)),
                asyncio.create_task(self.send_loop(stream)),
            ]
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            receiver = tasks[0]
            if receiver in done and receiver.exception() is not None:
                raise receiver.exception()
        except ProtocolError as exc:
            await self.stop(stream, tasks)
            await self.refuse(exc)
        except _Disconnected:
            pass
        finally:
            await self.stop(stream, tasks)

    async def stop(self, stream: Stream | None, tasks: list[asyncio.Task]) -> None:
        """Close the session now and end both tasks (idempotent)."""
        if stream is not None:
            self.scheduler.close(stream)
        for t in tasks:
            t.cancel()
        if tasks:
            await asyncio.wait(tasks)
            for t in tasks:  # retrieved, so asyncio does not log them as lost
                if not t.cancelled():
                    t.exception()


async def serve_stream(
    ws: WebSocket,
    scheduler: StreamScheduler,
    limits: ServeLimits,
    schema: LabelSchema,
    planner: Planner | None = None,
) -> None:
    """Serve one ``WS /stream`` connection to its end (never raises on client input).

    With a ``planner``, a session whose start has no ``labels`` (and no ``"plan": "none"``) is
    steered by the gestures planned from its words (:mod:`gesturegen.serving.planning`)."""
    try:
        await ws.accept()
    except Exception:  # the client left during the handshake
        return
    try:
        await _Connection(ws, scheduler, limits, schema, planner).run()
    except Exception:  # a bug, not client input: log it, keep the server
        log.exception("stream connection failed")
        with contextlib.suppress(Exception):
            await ws.close(1011)
