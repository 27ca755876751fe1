"""Video -> corpus: MediaPipe Holistic tracking mapped to the 53-joint skeleton, with QC.

``mapping``, ``quality`` and ``scenes`` are pure numpy; ``holistic`` imports MediaPipe only when
a tracker is built (the ``tracking`` extra); ``video`` reads frames and audio with the ffmpeg of
imageio-ffmpeg; ``track`` puts them together (``gesturegen track``).
"""

from gesturegen.corpora.tracking.mapping import (
    FrameLandmarks,
    LandmarkSequence,
    MappedMotion,
    map_landmarks,
)
from gesturegen.corpora.tracking.quality import QualityReport, quality_report
from gesturegen.corpora.tracking.scenes import (
    CutDetector,
    detect_cuts,
    grey_thumbnail,
    scene_ranges,
)
from gesturegen.corpora.tracking.track import TrackReport, track_video, track_videos

__all__ = [
    "CutDetector",
    "FrameLandmarks",
    "LandmarkSequence",
    "MappedMotion",
    "QualityReport",
    "TrackReport",
    "detect_cuts",
    "grey_thumbnail",
    "map_landmarks",
    "quality_report",
    "scene_ranges",
    "track_video",
    "track_videos",
]
