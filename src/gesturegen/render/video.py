"""MP4 writing through the ffmpeg binary of ``imageio-ffmpeg`` (H.264, yuv420p, AAC audio)."""

from __future__ import annotations

import itertools
import logging
import os
import subprocess
from collections.abc import Iterable
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from tqdm import tqdm

from gesturegen.errors import UserError

log = logging.getLogger(__name__)

__all__ = ["write_video", "probe_video"]


def write_video(
    path: str | Path,
    frames: Iterable[np.ndarray],
    fps: float,
    audio_path: str | Path | None = None,
    n_frames: int | None = None,
    crf: int = 23,
    progress: bool = False,
) -> Path:
    """Encode RGB frames to a video file (temp name in the same folder, then renamed).

    Args:
        path: output, e.g. ``out.mp4``.
        frames: ``(H, W, 3)`` uint8 frames, all the same size (even sizes are padded).
        fps: frame rate.
        audio_path: audio to mux in (any format ffmpeg reads), cut to the video length when
            ``n_frames`` is known.
        n_frames: number of frames, for the progress bar and the audio cut (default:
            ``len(frames)`` when available).
        crf: x264 quality (lower is better; 18-28 is sensible).
        progress: show a tqdm progress bar.

    Returns:
        The written path.

    Raises:
        UserError: missing audio, no frames, or ffmpeg failing (message names the file).
    """
    path = Path(path)
    if audio_path is not None:
        _check_audio(Path(audio_path))
    if n_frames is None and hasattr(frames, "__len__"):
        n_frames = len(frames)  # type: ignore[arg-type]
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise UserError(f"{path}: no frames to write")
    first = np.asarray(first)
    if first.ndim != 3 or first.shape[2] != 3:
        raise ValueError(f"frames must be (H, W, 3), got {first.shape}")
    h, w = first.shape[:2]
    pad = ((0, h % 2), (0, w % 2), (0, 0))
    out_params = ["-crf", str(crf), "-preset", "veryfast", "-movflags", "+faststart"]
    if audio_path is not None and n_frames:
        out_params += ["-t", f"{n_frames / fps:.4f}"]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix or '.mp4'}")
    writer = imageio_ffmpeg.write_frames(
        str(tmp),
        size=(w + w % 2, h + h % 2),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=None,
        macro_block_size=2,
        ffmpeg_log_level="error",
        output_params=out_params,
        audio_path=None if audio_path is None else str(audio_path),
        audio_codec=None if audio_path is None else "aac",
    )
    try:
        writer.send(None)
        for frame in tqdm(
            itertools.chain([first], it),
            total=n_frames,
            disable=not progress,
            desc=f"render {path.name}",
            unit="frame",
        ):
            frame = np.asarray(frame, np.uint8)
            if frame.shape[:2] != (h, w):
                raise ValueError(f"frame size changed from {(h, w)} to {frame.shape[:2]}")
            if h % 2 or w % 2:
                frame = np.pad(frame, pad, mode="edge")
            writer.send(np.ascontiguousarray(frame))
        writer.close()
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise RuntimeError("no output produced")
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:
        raise UserError(f"{path}: ffmpeg failed to write the video ({exc})") from None
    finally:
        writer.close()
        tmp.unlink(missing_ok=True)
    log.debug("wrote %s", path)
    return path


def _check_audio(path: Path) -> None:
    """Raise :class:`UserError` unless ffmpeg can decode the start of ``path``."""
    if not path.is_file():
        raise UserError(f"{path}: audio file not found")
    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-v",
        "error",
        "-i",
        str(path),
        "-t",
        "0.1",
        "-vn",
        "-f",
        "null",
        "-",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        reason = (result.stderr.strip().splitlines() or ["unknown error"])[-1]
        raise UserError(f"{path}: not a readable audio file ({reason})")


def probe_video(path: str | Path) -> dict:
    """Frame count, duration and whether an audio stream exists: ``{frames, seconds, audio}``."""
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    info = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
        capture_output=True,
        text=True,
    ).stderr
    return {"frames": int(n), "seconds": float(secs), "audio": "Audio:" in info}
