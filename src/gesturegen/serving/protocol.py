"""The ``WS /stream`` protocol: client messages parsed into records, server messages encoded.

Client -> server (text messages are JSON objects with a ``type``; binary messages are audio)::

    {"type": "start", "sample_rate": 16000, "words": [[0.1, 0.4, "go"], ...],
     "labels": {timeline}, "speaker": "spk01", "seed": 0,
     "temperature": 0.0, "rotations": false, "plan": "speech"}  first message, exactly once
    <binary>  mono int16 little-endian PCM at sample_rate         any number, any split
    {"type": "words", "words": [[start, end, "word"], ...]}       words appended to the transcript
    {"type": "labels", "labels": {timeline} | null}               replaces the label timeline
    {"type": "end"}                                               no more audio

Only ``type`` is required in ``start``: ``sample_rate`` defaults to 16000, ``words`` to none,
``labels`` to none (every group unannotated), ``speaker`` to the unknown speaker, ``seed`` to 0,
``temperature`` to 0, ``rotations`` to false and ``plan`` to ``"speech"`` (without ``labels``, a
server with a planner plans the gestures from the words as they arrive; ``"none"``: label-free).
``labels`` is a timeline in the ``--labels``
format (``{"intervals": [...], "words": [...], "defaults": {...}}``); word times are seconds
from the start of the stream's audio.

Server -> client (JSON text)::

    {"type": "frames", "start": i, "positions": [[[x, y, z] x J] x n]}    frames i .. i + n - 1
        (+ "rotations": [[[z, x, y] x J] x n] when the start asked for them)
    {"type": "done", "frames": T, "fps": 15}                               then a normal close
    {"type": "error", "message": "..."}                                    then a close (1008)

Positions are metres-like, y up, neck at the origin, rounded to 5 decimals. Rotations are
BVH-style local joint rotations (Euler ``Z X Y`` in degrees, intrinsic, the channel order of
:mod:`gesturegen.io.bvh`), unwrapped over time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gesturegen.data.features.audio import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE
from gesturegen.errors import UserError, one_line
from gesturegen.io import timeline as timeline_io
from gesturegen.labels import LabelSchema
from gesturegen.records import Timeline, WordTiming
from gesturegen.serving.planning import PLANS

PCM_SCALE = 32768.0
"""int16 PCM sample ``s`` is the float sample ``s / PCM_SCALE``."""

DEFAULT_SAMPLE_RATE = 16000
_START_KEYS = (
    "type",
    "sample_rate",
    "words",
    "labels",
    "speaker",
    "seed",
    "temperature",
    "rotations",
    "plan",
)


class ProtocolError(UserError):
    """A malformed or refused client message: the server answers ``error`` and closes.

    Attributes:
        close_code: the WebSocket close code that follows the ``error`` message.
    """

    close_code = 1008  # policy violation


class MessageTooLarge(ProtocolError):
    """A client message over ``max_message_bytes``."""

    close_code = 1009  # message too big


class ServerBusy(ProtocolError):
    """Every session slot is taken (``max_sessions``)."""

    close_code = 1013  # try again later


@dataclass(frozen=True)
class StartMessage:
    """The ``start`` message: what the stream generates for.

    Attributes:
        sample_rate: rate of the PCM that follows, Hz.
        words: word timings known up front (seconds from the start of the audio).
        timeline: the label timeline, or None (every group unannotated).
        speaker: speaker name or id, or None (the unknown speaker).
        seed: seed of the sampled latents.
        temperature: sampling temperature (0: the latents' means).
        rotations: add BVH-style joint rotations to every ``frames`` message.
        plan: without ``labels``: ``"speech"`` (default) lets a server with a planner plan
            the gestures from the words as they arrive; ``"none"`` leaves every label group
            to the model.
    """

    sample_rate: int = DEFAULT_SAMPLE_RATE
    words: tuple[WordTiming, ...] = ()
    timeline: Timeline | None = None
    speaker: str | int | None = None
    seed: int = 0
    temperature: float = 0.0
    rotations: bool = False
    plan: str = "speech"


@dataclass(frozen=True)
class WordsMessage:
    """More words of the transcript (appended)."""

    words: tuple[WordTiming, ...]


@dataclass(frozen=True)
class LabelsMessage:
    """A new label timeline for the chunks not computed yet (None: none)."""

    timeline: Timeline | None


@dataclass(frozen=True)
class EndMessage:
    """No more audio."""


ClientMessage = StartMessage | WordsMessage | LabelsMessage | EndMessage


def _whole(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError(f"{what} must be a whole number, got {_shown(value)}")
    return value


def _shown(value: object) -> str:
    return one_line(repr(value), 60)


def parse_words(raw: object, where: str) -> tuple[WordTiming, ...]:
    """``[[start, end, "word"], ...]`` (seconds) -> word timings.

    Raises:
        ProtocolError: not a list of ``[start, end, word]`` with finite ``0 <= start <= end``.
    """
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ProtocolError(f"{where} must be a list of [start, end, word], got {_shown(raw)}")
    out = []
    for i, item in enumerate(raw):
        at = f"{where}[{i}]"
        if not isinstance(item, list) or len(item) != 3:
            raise ProtocolError(f"{at} must be [start, end, word], got {_shown(item)}")
        start, end, word = item
        for name, v in (("start", start), ("end", end)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ProtocolError(f"{at}: {name} must be a finite number, got {_shown(v)}")
        if not 0 <= start <= end:
            raise ProtocolError(f"{at}: needs 0 <= start <= end, got {start}, {end}")
        if not isinstance(word, str) or not word.strip():
            raise ProtocolError(f"{at}: word must be a non-empty string, got {_shown(word)}")
        out.append(WordTiming(float(start), float(end), word.strip()))
    return tuple(out)


def parse_timeline(raw: object, where: str, schema: LabelSchema) -> Timeline | None:
    """A ``--labels``-format mapping (or None) -> a validated timeline.

    Raises:
        ProtocolError: the timeline's own error, naming the entry.
    """
    if raw is None:
        return None
    if not isinstance(raw, Mapping):
        raise ProtocolError(f"{where} must be a timeline object or null, got {_shown(raw)}")
    try:
        return timeline_io.parse_timeline(raw, where, schema)
    except UserError as exc:
        raise ProtocolError(str(exc)) from None


def _start(data: Mapping, schema: LabelSchema) -> StartMessage:
    for key in data:
        if key not in _START_KEYS:
            raise ProtocolError(f"start: unknown key {key!r} (known: {', '.join(_START_KEYS)})")
    rate = _whole(data.get("sample_rate", DEFAULT_SAMPLE_RATE), "start.sample_rate")
    if not MIN_SAMPLE_RATE <= rate <= MAX_SAMPLE_RATE:
        raise ProtocolError(
            f"start.sample_rate must be {MIN_SAMPLE_RATE} to {MAX_SAMPLE_RATE} Hz, got {rate}"
        )
    speaker = data.get("speaker")
    if speaker is not None and (isinstance(speaker, bool) or not isinstance(speaker, (str, int))):
        raise ProtocolError(f"start.speaker must be a name, an id or null, got {_shown(speaker)}")
    temperature = data.get("temperature", 0.0)
    ok = isinstance(temperature, (int, float)) and not isinstance(temperature, bool)
    if not ok or not 0 <= temperature < math.inf:
        raise ProtocolError(
            f"start.temperature must be a finite number >= 0, got {_shown(temperature)}"
        )
    rotations = data.get("rotations", False)
    if not isinstance(rotations, bool):
        raise ProtocolError(f"start.rotations must be true or false, got {_shown(rotations)}")
    plan = data.get("plan", "speech")
    if plan not in PLANS:
        raise ProtocolError(f'start.plan must be "speech" or "none", got {_shown(plan)}')
    return StartMessage(
        sample_rate=rate,
        words=parse_words(data.get("words"), "start.words"),
        timeline=parse_timeline(data.get("labels"), "start.labels", schema),
        speaker=speaker,
        seed=_whole(data.get("seed", 0), "start.seed"),
        temperature=float(temperature),
        rotations=rotations,
        plan=plan,
    )


def _only(data: Mapping, kind: str, keys: tuple[str, ...]) -> None:
    for key in data:
        if key not in keys:
            raise ProtocolError(f"{kind}: unknown key {key!r} (known: {', '.join(keys)})")


def parse_text_message(text: str, schema: LabelSchema) -> ClientMessage:
    """One JSON text message of the client -> its record.

    Raises:
        ProtocolError: not JSON, not an object, an unknown ``type`` or a bad field.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"not a JSON message ({exc.msg} at character {exc.pos})") from None
    except RecursionError:
        raise ProtocolError("JSON message nested too deeply") from None
    if not isinstance(data, dict):
        raise ProtocolError(f"a text message must be a JSON object, got {_shown(data)}")
    kind = data.get("type")
    if kind == "start":
        return _start(data, schema)
    if kind == "words":
        _only(data, "words", ("type", "words"))
        return WordsMessage(parse_words(data.get("words"), "words.words"))
    if kind == "labels":
        _only(data, "labels", ("type", "labels"))
        if "labels" not in data:
            raise ProtocolError("labels: missing 'labels' (a timeline object or null)")
        return LabelsMessage(parse_timeline(data["labels"], "labels.labels", schema))
    if kind == "end":
        _only(data, "end", ("type",))
        return EndMessage()
    raise ProtocolError(f"unknown message type {_shown(kind)} (start, words, labels, end)")


def decode_pcm(data: bytes) -> np.ndarray:
    """A binary message -> ``(S,)`` float32 samples in ``[-1, 1)``.

    Raises:
        ProtocolError: an odd number of bytes (not int16 PCM).
    """
    if len(data) % 2:
        raise ProtocolError(f"audio message of {len(data)} bytes is not int16 PCM (odd length)")
    return np.frombuffer(data, "<i2").astype(np.float32) / PCM_SCALE


def frames_message(start: int, positions: np.ndarray, rotations: np.ndarray | None = None) -> str:
    """The ``frames`` message of output frames ``start ..``.

    Args:
        start: first output frame.
        positions: ``(n, J, 3)`` joint positions.
        rotations: ``(n, J, 3)`` local Euler ``Z X Y`` degrees, or None.
    """
    msg: dict[str, object] = {
        "type": "frames",
        "start": int(start),
        "positions": np.round(np.asarray(positions, np.float64), 5).tolist(),
    }
    if rotations is not None:
        msg["rotations"] = np.round(np.asarray(rotations, np.float64), 4).tolist()
    return json.dumps(msg, separators=(",", ":"))


def done_message(n_frames: int, fps: float) -> str:
    """The ``done`` message: the stream is complete with ``n_frames`` frames."""
    return json.dumps({"type": "done", "frames": int(n_frames), "fps": fps})


def error_message(message: str) -> str:
    """The ``error`` message (one line)."""
    return json.dumps({"type": "error", "message": one_line(message, 400)})
