"""Video input for tracking: RGB frames through ``imageio_ffmpeg.read_frames``, audio at 16 kHz.

Both use the ffmpeg binary that ``imageio-ffmpeg`` ships (a core dependency); nothing else is
needed to read a video.
"""

from __future__ import annotations

import logging
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturegen.corpora.readers.common import SAMPLE_RATE
from gesturegen.errors import UserError

log = logging.getLogger(__name__)


class _DropResizeNote(logging.Filter):
    """imageio-ffmpeg warns whenever the read size differs from the source: we ask for it."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "is different from the source frame size" not in record.getMessage()


logging.getLogger("imageio_ffmpeg").addFilter(_DropResizeNote())


@dataclass(frozen=True)
class VideoInfo:
    """What ffmpeg reports about a video, and the size frames are delivered at.

    Attributes:
        path: the video file.
        fps: frames per second (ffmpeg's average rate).
        size: ``(width, height)`` of the delivered frames (after any downscale).
        source_size: ``(width, height)`` in the file.
        duration: seconds (0 when ffmpeg does not know).
    """

    path: Path
    fps: float
    size: tuple[int, int]
    source_size: tuple[int, int]
    duration: float

    @property
    def expected_frames(self) -> int:
        """Frame count estimated from duration x fps (for progress bars)."""
        return max(int(round(self.duration * self.fps)), 0)


def scaled_size(width: int, height: int, max_side: int) -> tuple[int, int]:
    """``(w, h)`` with the longer side at most ``max_side`` (0 = unchanged), both even."""
    if max_side <= 0 or max(width, height) <= max_side:
        return width, height
    scale = max_side / max(width, height)
    return max(2, int(round(width * scale / 2)) * 2), max(2, int(round(height * scale / 2)) * 2)


def read_frames(path: str | Path, max_side: int = 0) -> tuple[VideoInfo, Iterator[np.ndarray]]:
    """Open a video for reading.

    Args:
        path: any video ffmpeg reads.
        max_side: downscale frames whose longer side exceeds this (0 = never).

    Returns:
        ``(info, frames)``: frames yields ``(H, W, 3)`` uint8 RGB arrays.

    Raises:
        UserError: missing or unreadable video, or no video stream.
    """
    import imageio_ffmpeg

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: video file not found")
    try:
        probe = imageio_ffmpeg.read_frames(str(path))
        meta = next(probe)
        probe.close()
    except (OSError, RuntimeError, StopIteration) as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "ffmpeg failed"
        raise UserError(f"{path}: cannot read video ({msg})") from None
    fps = float(meta.get("fps") or 0.0)
    if not fps > 0:
        raise UserError(f"{path}: ffmpeg reports no frame rate (is there a video stream?)")
    src = tuple(int(v) for v in meta["size"])
    size = scaled_size(src[0], src[1], max_side)
    params = ["-vf", f"scale={size[0]}:{size[1]}"] if size != src else None
    info = VideoInfo(
        path=path, fps=fps, size=size, source_size=src, duration=float(meta.get("duration") or 0.0)
    )
    if size != src:
        log.debug("%s: frames downscaled from %dx%d to %dx%d", path, *src, *size)

    def frames() -> Iterator[np.ndarray]:
        gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24", output_params=params)
        try:
            got = next(gen)
            w, h = (int(v) for v in got["size"])
            for raw in gen:
                yield np.frombuffer(raw, np.uint8).reshape(h, w, 3)
        finally:
            gen.close()

    return info, frames()


def extract_audio(path: str | Path, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """The sound track of a video as mono float32 ``(S,)`` in [-1, 1] at ``sample_rate``.

    ffmpeg mixes all channels down to one and resamples; samples come back as 16-bit PCM.

    Raises:
        UserError: the video has no audio stream or ffmpeg fails (the message names the file).
    """
    import imageio_ffmpeg

    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-nostdin",
        "-v",
        "error",
        "-i",
        str(path),
        "-vn",
        "-ac",
        "1",
        "-ar",
        str(sample_rate),
        "-f",
        "s16le",
        "-acodec",
        "pcm_s16le",
        "-",
    ]
    proc = subprocess.run(cmd, capture_output=True)
    if proc.returncode != 0:
        lines = proc.stderr.decode("utf-8", "replace").strip().splitlines() or ["ffmpeg failed"]
        raise UserError(f"{path}: cannot extract audio ({lines[-1]})")
    audio = np.frombuffer(proc.stdout, np.int16).astype(np.float32) / 32768.0
    if audio.size == 0:
        raise UserError(f"{path}: no audio stream (a corpus clip needs the speech)")
    return audio
