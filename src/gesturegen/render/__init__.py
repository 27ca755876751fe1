"""Video renders of motion: front-view stick figures with captions, encoded with ffmpeg."""

from gesturegen.render.captions import frame_captions
from gesturegen.render.motion_file import RenderedVideo, render_motion_file
from gesturegen.render.stick_figure import RenderStyle, render_frames
from gesturegen.render.video import probe_video, write_video

__all__ = [
    "RenderStyle",
    "RenderedVideo",
    "frame_captions",
    "probe_video",
    "render_frames",
    "render_motion_file",
    "write_video",
]
