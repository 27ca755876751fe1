"""Render one study stimulus: a motion as a stick-figure video with a clip's speech muxed in.

Every stimulus of a study looks the same apart from the motion: one panel size, one frame rate,
no captions (they would show the words and the labels), no title (it would name the
condition), and one camera fitted to the poses of *all* stimuli of the study (a per-video
camera would zoom in on a model that moves little, which tells the condition apart). A
*frozen* stimulus (an attention check) holds the first pose for the whole length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturegen.render.stick_figure import RenderStyle, render_frames
from gesturegen.render.video import write_video
from gesturegen.skeleton import UPPER_BODY

__all__ = ["STIMULUS_STYLE", "StudyCamera", "render_stimulus"]

STIMULUS_STYLE = RenderStyle(width=640, height=480)
"""Panel size and look of every stimulus (hand insets on: hand shapes stay readable)."""

CAMERA_FRAMES = 4000  # poses kept to fit the shared camera (a subsample of every stimulus)


@dataclass(frozen=True)
class StudyCamera:
    """The poses the one camera of a study is fitted to.

    The stick-figure renderer fits its camera (body view and hand insets) to these poses
    (``render_frames(camera_poses=...)``) instead of the drawn frames, so every stimulus of a
    study is filmed by exactly the same camera.

    Attributes:
        poses: ``(R, J, 3)`` joint positions drawn from every motion of the study.
    """

    poses: np.ndarray

    @classmethod
    def fit(cls, motions: Sequence[np.ndarray], max_frames: int = CAMERA_FRAMES) -> StudyCamera:
        """A camera for ``motions`` (each ``(T_i, J, 3)``): an even subsample of their frames.

        Raises:
            ValueError: no motion or a motion of another shape.
        """
        if not motions:
            raise ValueError("a camera needs at least one motion")
        allpos = np.concatenate([_checked(m) for m in motions])
        step = max(1, math.ceil(len(allpos) / max_frames))
        return cls(np.ascontiguousarray(allpos[::step], np.float32))


def _checked(positions: np.ndarray) -> np.ndarray:
    positions = np.asarray(positions, np.float32)
    if positions.ndim != 3 or positions.shape[1:] != (UPPER_BODY.n_joints, 3) or not len(positions):
        raise ValueError(f"positions must be (T, {UPPER_BODY.n_joints}, 3), got {positions.shape}")
    return positions


def render_stimulus(
    out: str | Path,
    positions: np.ndarray,
    fps: float,
    audio: str | Path | None,
    *,
    n_frames: int | None = None,
    frozen: bool = False,
    camera: StudyCamera | None = None,
    style: RenderStyle = STIMULUS_STYLE,
) -> Path:
    """Write one stimulus video (atomically) at ``out``.

    Args:
        out: the ``.mp4`` to write.
        positions: ``(T, J, 3)`` joint positions at ``fps``.
        fps: frame rate of ``positions`` and of the video.
        audio: speech to mux in (cut to the video length), or None for a silent video.
        n_frames: frames of the video (default ``T``); shorter motions hold their last pose.
        frozen: hold the first pose for the whole video (the attention-check stimulus).
        camera: the study's shared camera (default: fitted to ``positions`` alone).
        style: panel size and look.

    Returns:
        The written path.

    Raises:
        UserError: an unreadable audio file or ffmpeg failing (from the video writer).
        ValueError: positions of another shape, ``n_frames`` < 1.
    """
    positions = _checked(positions)
    n = len(positions) if n_frames is None else int(n_frames)
    if n < 1:
        raise ValueError(f"n_frames must be >= 1, got {n}")
    if frozen:
        shown = np.repeat(positions[:1], n, axis=0)
    else:
        shown = positions[:n]
        if len(shown) < n:
            shown = np.concatenate([shown, np.repeat(shown[-1:], n - len(shown), axis=0)])
    poses = None if camera is None else camera.poses
    frames = render_frames(shown, fps, None, title="", style=style, camera_poses=poses)
    return write_video(out, frames, fps, audio, n_frames=n)
