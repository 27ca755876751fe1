"""A small Python client of ``gesturegen serve``: stream a WAV file, get its motion.

It speaks the ``WS /stream`` protocol of ``docs/serve.md``: a JSON ``start`` message, binary
pieces of mono int16 PCM (paced at real time, or as fast as possible), a JSON ``end``; it
collects the ``frames`` messages until ``done``. Copy it into an engine integration freely: it
imports only the Python standard library, numpy and ``websockets`` (>= 13), nothing else of
gesturegen.

    from gesturegen.client import stream_wav
    motion = stream_wav("ws://127.0.0.1:8765/stream", "speech.wav",
                        words=[(0.2, 0.5, "go"), (0.5, 0.9, "left")], out="motion.npz")
    motion.positions.shape    # (T, 53, 3), T = round(duration * fps)
"""

from __future__ import annotations

import asyncio
import json
import os
import time
import wave
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["StreamError", "StreamedMotion", "read_wav", "stream_audio", "stream_wav"]


class StreamError(RuntimeError):
    """The server answered ``error`` (the message is the server's), or broke the protocol."""


@dataclass
class StreamedMotion:
    """The motion of one stream.

    Attributes:
        positions: ``(T, J, 3)`` float32 joint positions (y up, neck at the origin).
        fps: frame rate.
        rotations: ``(T, J, 3)`` float32 local Euler angles (``Z X Y``, degrees) when asked
            for, else None.
        chunk_starts: first frame of every ``frames`` message, in order.
        latencies: seconds per ``frames`` message, from the moment the audio of its last frame
            was sent (or the ``end``, for frames past the audio) until the message arrived.
        seconds: wall time of the whole stream, connect to ``done``.
    """

    positions: np.ndarray
    fps: float
    rotations: np.ndarray | None = None
    chunk_starts: list[int] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)
    seconds: float = 0.0

    def save_npz(self, path: str | Path) -> Path:
        """Write ``positions`` and ``fps`` (and ``rotations``) as ``.npz`` (atomic write).

        The file loads with ``gesturegen.io.motion_file.load_motion_npz`` (and ``gesturegen
        render``): the 53-joint skeleton is implied.
        """
        path = Path(path)
        arrays = {"positions": self.positions.astype(np.float32), "fps": np.float32(self.fps)}
        if self.rotations is not None:
            arrays["x_rotations"] = self.rotations.astype(np.float32)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        try:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path


def read_wav(path: str | Path) -> tuple[np.ndarray, int]:
    """A PCM WAV file as ``(mono int16 samples (S,), sample rate)``.

    8-, 16-, 24- and 32-bit integer PCM are read; several channels are averaged.

    Raises:
        ValueError: not a PCM WAV file (float WAVs: convert them to int16 first).
    """
    try:
        with wave.open(str(path), "rb") as w:
            width, channels, rate = w.getsampwidth(), w.getnchannels(), w.getframerate()
            raw = w.readframes(w.getnframes())
    except (wave.Error, EOFError) as exc:
        raise ValueError(f"{path}: not a PCM WAV file ({exc})") from None
    if width == 1:
        x = (np.frombuffer(raw, np.uint8).astype(np.float64) - 128) * 256
    elif width == 2:
        x = np.frombuffer(raw, "<i2").astype(np.float64)
    elif width == 3:
        b = np.frombuffer(raw, np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        x = (np.where(v >= 1 << 23, v - (1 << 24), v) / 256).astype(np.float64)
    elif width == 4:
        x = np.frombuffer(raw, "<i4").astype(np.float64) / 65536
    else:
        raise ValueError(f"{path}: {8 * width}-bit samples are not supported")
    x = x.reshape(-1, channels).mean(axis=1)
    return np.clip(np.round(x), -32768, 32767).astype(np.int16), rate


def _words(words: Sequence | None) -> list[list]:
    return [[float(w[0]), float(w[1]), str(w[2])] for w in (words or ())]


def _labels(labels: Mapping | str | Path | None) -> object:
    if labels is None or isinstance(labels, Mapping):
        return labels
    return json.loads(Path(labels).read_text("utf-8"))  # a JSON timeline file


async def stream_audio(
    url: str,
    pcm: np.ndarray,
    sample_rate: int,
    *,
    words: Sequence | None = None,
    labels: Mapping | str | Path | None = None,
    speaker: str | int | None = None,
    seed: int = 0,
    temperature: float = 0.0,
    rotations: bool = False,
    plan: str = "speech",
    realtime: bool = True,
    piece_seconds: float = 0.1,
    updates: Sequence[tuple[float, Mapping]] = (),
    open_timeout: float = 10.0,
) -> StreamedMotion:
    """Stream ``pcm`` to the server and collect its motion.

    Args:
        url: the stream endpoint, e.g. ``ws://127.0.0.1:8765/stream``.
        pcm: ``(S,)`` mono int16 samples (floats in ``[-1, 1]`` are converted).
        sample_rate: their rate in Hz.
        words: ``[(start_s, end_s, word), ...]`` known up front.
        labels: a label timeline (a mapping in the ``--labels`` format, or a JSON file path).
        speaker: speaker name or id (None: the unknown speaker).
        seed, temperature: sampling of the latents (temperature 0: deterministic).
        rotations: also receive BVH-style joint rotations.
        plan: without ``labels``: ``"speech"`` (a server with a planner plans the gestures
            from the words) or ``"none"`` (label-free).
        realtime: pace the audio at real time (False: send it as fast as the server takes it).
        piece_seconds: audio per binary message.
        updates: ``(seconds, message)`` pairs: each ``words`` or ``labels`` message is sent
            once the audio up to ``seconds`` has been sent (e.g. words as a recogniser finds
            them: ``(2.0, {"type": "words", "words": [[1.2, 1.6, "church"]]})``).
        open_timeout: seconds to wait for the connection.

    Returns:
        The motion, ``round(duration * fps)`` frames.

    Raises:
        StreamError: the server's ``error`` message, or frames missing or out of order.
        OSError: the server cannot be reached.
    """
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    pcm = np.asarray(pcm)
    if pcm.dtype.kind == "f":
        pcm = np.clip(np.round(pcm * 32768.0), -32768, 32767).astype(np.int16)
    pcm = pcm.astype("<i2").reshape(-1)
    step = max(1, int(round(piece_seconds * sample_rate)))
    start = {
        "type": "start",
        "sample_rate": int(sample_rate),
        "words": _words(words),
        "labels": _labels(labels),
        "speaker": speaker,
        "seed": int(seed),
        "temperature": float(temperature),
        "rotations": bool(rotations),
        "plan": plan,
    }
    sent: list[tuple[int, float]] = []  # (samples sent so far, time)
    t_begin = time.perf_counter()
    async with connect(url, compression=None, max_size=64 << 20, open_timeout=open_timeout) as ws:

        async def send() -> None:
            await ws.send(json.dumps(start))
            todo = sorted(updates, key=lambda u: u[0])
            t0 = time.perf_counter()
            for i in range(0, len(pcm), step):
                while todo and todo[0][0] * sample_rate <= i:
                    await ws.send(json.dumps(todo.pop(0)[1]))
                if realtime:
                    delay = t0 + i / sample_rate - time.perf_counter()
                    if delay > 0:
                        await asyncio.sleep(delay)
                await ws.send(pcm[i : i + step].tobytes())
                sent.append((min(i + step, len(pcm)), time.perf_counter()))
            for _, message in todo:
                await ws.send(json.dumps(message))
            await ws.send(json.dumps({"type": "end"}))
            sent.append((len(pcm) + 1, time.perf_counter()))  # the end: covers every frame

        sender = asyncio.create_task(send())
        chunks: list[tuple[int, list, list | None]] = []
        arrivals: list[float] = []
        fps = None
        n_frames = None
        try:
            while True:
                try:
                    raw = await ws.recv()
                except ConnectionClosed as exc:
                    raise StreamError(f"the server closed the stream before done ({exc})") from None
                msg = json.loads(raw)
                kind = msg.get("type")
                if kind == "error":
                    raise StreamError(msg.get("message", "error"))
                if kind == "done":
                    n_frames, fps = int(msg["frames"]), float(msg.get("fps", 15))
                    break
                if kind != "frames":
                    raise StreamError(f"unexpected message type {kind!r}")
                arrivals.append(time.perf_counter())
                chunks.append((int(msg["start"]), msg["positions"], msg.get("rotations")))
        finally:
            if not sender.done():
                sender.cancel()
            await asyncio.gather(sender, return_exceptions=True)
    latencies = [t - _sent_at(sent, c, fps, sample_rate) for c, t in zip(chunks, arrivals)]
    return _assemble(chunks, n_frames, fps, latencies, time.perf_counter() - t_begin)


def _sent_at(sent: list[tuple[int, float]], chunk: tuple, fps: float, sample_rate: int) -> float:
    """When the audio of the chunk's last frame was sent (the ``end`` for frames past it)."""
    start, positions, _ = chunk
    needed = int(np.ceil((start + len(positions)) / fps * sample_rate))
    for n, t in sent:
        if n >= needed:
            return t
    return sent[-1][1] if sent else time.perf_counter()


def _assemble(chunks, n_frames, fps, latencies, seconds) -> StreamedMotion:
    expected = 0
    for start, positions, _ in chunks:
        if start != expected:
            raise StreamError(f"frames message starts at {start}, expected {expected}")
        expected += len(positions)
    if expected != n_frames:
        raise StreamError(f"done says {n_frames} frames but {expected} arrived")
    positions = np.asarray([f for _, p, _ in chunks for f in p], np.float32)
    rot = None
    if chunks and chunks[0][2] is not None:
        rot = np.asarray([f for _, _, r in chunks for f in r], np.float32)
    return StreamedMotion(
        positions=positions.reshape(n_frames, -1, 3),
        fps=fps,
        rotations=rot,
        chunk_starts=[c[0] for c in chunks],
        latencies=latencies,
        seconds=seconds,
    )


def stream_wav(
    url: str,
    wav_path: str | Path,
    words: Sequence | None = None,
    labels: Mapping | str | Path | None = None,
    *,
    out: str | Path | None = None,
    **options,
) -> StreamedMotion:
    """Stream a WAV file to the server (paced at real time) and return, or write, its motion.

    Args:
        url: the stream endpoint, e.g. ``ws://127.0.0.1:8765/stream``.
        wav_path: a PCM WAV file (any rate and channel count; mixed down to mono).
        words: ``[(start_s, end_s, word), ...]`` of its transcript, if known.
        labels: a label timeline (mapping or JSON file).
        out: also write the motion as ``.npz`` here.
        options: more keywords of :func:`stream_audio` (``speaker``, ``seed``, ``rotations``,
            ``realtime=False`` to send as fast as possible, ...).

    Returns:
        The motion.
    """
    pcm, rate = read_wav(wav_path)
    motion = asyncio.run(stream_audio(url, pcm, rate, words=words, labels=labels, **options))
    if out is not None:
        motion.save_npz(out)
    return motion
