"""Render a motion ``.npz`` (optionally beside another) as a front-view stick-figure video.

:func:`render_motion_file` is the library entry point behind ``gesturegen render``,
``gesturegen generate --video`` and the demo: it reads the motion file(s), builds the captions
(words and labels per frame), shows a second motion on the first one's clock, and encodes the
video with the audio muxed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturegen.errors import UserError
from gesturegen.io.motion_file import MotionFile, load_motion_npz
from gesturegen.render.captions import frame_captions
from gesturegen.render.stick_figure import RenderStyle, render_frames
from gesturegen.render.video import write_video
from gesturegen.skeleton import UPPER_BODY, resample

MIN_SIZE = 64  # smallest panel side in pixels


@dataclass(frozen=True)
class RenderedVideo:
    """What :func:`render_motion_file` wrote.

    Attributes:
        path: the video file.
        n_frames: frames of the video (the longer of the two motions).
        fps: frame rate (the first motion's).
        with_audio: whether audio was muxed in.
    """

    path: Path
    n_frames: int
    fps: float
    with_audio: bool

    def summary(self) -> str:
        """One line for the user: ``wrote OUT (N frames, S s at F fps, with audio)``."""
        return (
            f"wrote {self.path} ({self.n_frames} frames, {self.n_frames / self.fps:.2f} s at "
            f"{self.fps:g} fps{', with audio' if self.with_audio else ''})"
        )


def _captions(motion: MotionFile, enabled: bool) -> list[str] | None:
    """One caption line per frame (words and labels), or None when captions are off."""
    if not enabled:
        return None
    return frame_captions(
        motion.n_frames, motion.fps, motion.words, motion.labels, motion.label_groups or None
    )


def _positions(motion: MotionFile, path: Path) -> np.ndarray:
    """``(T, J, 3)`` positions of a motion file; UserError unless J is the renderer's skeleton."""
    if motion.positions.shape[1] != UPPER_BODY.n_joints:
        raise UserError(
            f"{path}: has {motion.positions.shape[1]} joints, the renderer draws the "
            f"{UPPER_BODY.n_joints}-joint skeleton"
        )
    return motion.positions


def render_motion_file(
    motion_path: str | Path,
    out: str | Path,
    audio: str | Path | None = None,
    compare: str | Path | None = None,
    *,
    title: str | None = None,
    compare_title: str | None = None,
    width: int = 640,
    height: int = 480,
    captions: bool = True,
    progress: bool = False,
) -> RenderedVideo:
    """Draw ``motion_path`` (and ``compare`` on the right) as a video at ``out``.

    Args:
        motion_path: motion ``.npz`` (from ``generate``, or a corpus clip) with ``(T, J, 3)``
            positions.
        out: output video, e.g. ``OUT.mp4`` (written atomically).
        audio: audio file to mux in (wav, mp3, ...), cut to the video length.
        compare: a second motion ``.npz`` shown on the right, resampled to the first one's
            frame rate.
        title: title of the first panel (default: the file name without suffix).
        compare_title: title of the second panel (default: its file name without suffix).
        width, height: panel size in pixels (at least 64; odd sizes are rounded down).
        captions: show the words and labels of every frame.
        progress: show a progress bar while encoding.

    Returns:
        The written video's path, length and rate.

    Raises:
        UserError: a missing or unreadable motion or audio file, a motion of another skeleton,
            a panel smaller than 64 pixels, ffmpeg failing.
    """
    if width < MIN_SIZE or height < MIN_SIZE:
        raise UserError(
            f"--width/--height must be at least {MIN_SIZE} pixels, got {width}x{height}"
        )
    motion_path = Path(motion_path)
    motion = load_motion_npz(motion_path)
    positions = _positions(motion, motion_path)
    other_pos = other_caps = None
    if compare is not None:
        compare = Path(compare)
        other = load_motion_npz(compare)
        other_pos = _positions(other, compare)
        other_caps = _captions(other, captions)
        if abs(other.fps - motion.fps) > 1e-6:  # show both on the first motion's clock
            other_pos = resample(other_pos, other.fps, motion.fps)
            if other_caps is not None:
                idx = np.minimum(
                    np.round(np.arange(len(other_pos)) * other.fps / motion.fps),
                    len(other_caps) - 1,
                ).astype(int)
                other_caps = [other_caps[i] for i in idx]
    if audio is not None and not Path(audio).is_file():
        raise UserError(f"{audio}: audio file not found")
    style = RenderStyle(width=width - width % 2, height=height - height % 2)
    n_frames = max(len(positions), 0 if other_pos is None else len(other_pos))
    if compare_title is None:
        compare_title = compare.stem if compare is not None else ""
    frames = render_frames(
        positions,
        motion.fps,
        _captions(motion, captions),
        title=title if title is not None else motion_path.stem,
        compare=other_pos,
        compare_captions=other_caps,
        compare_title=compare_title,
        style=style,
    )
    path = write_video(out, frames, motion.fps, audio, n_frames=n_frames, progress=progress)
    return RenderedVideo(
        path=Path(path), n_frames=n_frames, fps=float(motion.fps), with_audio=audio is not None
    )
