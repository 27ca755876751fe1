"""Videos -> corpus clips: track, split at scene cuts, map, check quality, write.

Per video: frames are decoded once; each frame feeds the scene-cut detector and then the
tracker (reset at every cut, so tracking state never crosses a cut). Each scene of at least
``min_clip_seconds`` becomes one clip ``<video stem>_sNNN`` (NNN = scene number, stable whether
or not other scenes are kept) with the scene's audio (16 kHz mono) and, when a same-stem word
file (``.TextGrid``, ``.vtt``, ``.tsv``, ``.json``) lies beside the video, its words. Clips that
fail quality control are reported and skipped unless ``quality_filter=False``. All clips of
one video share a split in ``splits.json`` (existing entries are kept).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from tqdm import tqdm

from gesturegen.config import TrackingConfig
from gesturegen.corpora.readers.common import (
    SAMPLE_RATE,
    assign_splits,
    clip_words,
    read_side_words,
    sanitize_id,
)
from gesturegen.corpora.tracking.mapping import FrameLandmarks, LandmarkSequence, map_landmarks
from gesturegen.corpora.tracking.quality import QualityReport, quality_report
from gesturegen.corpora.tracking.scenes import CutDetector, scene_ranges
from gesturegen.corpora.tracking.video import VideoInfo, extract_audio, read_frames
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import ClipError, validate_clip, write_clip
from gesturegen.records import Clip, WordTiming

log = logging.getLogger(__name__)


class FrameTracker(Protocol):
    """What :func:`track_video` needs from a tracker (:class:`HolisticTracker` or a fake)."""

    def process(self, frame: np.ndarray) -> FrameLandmarks: ...

    def reset(self) -> None: ...

    def close(self) -> None: ...


TrackerFactory = Callable[[TrackingConfig], FrameTracker]


@dataclass
class TrackedVideo:
    """Tracker output of one whole video.

    Attributes:
        info: frame rate and sizes.
        landmarks: ``T`` frames of landmarks.
        scenes: ``[(start, stop), ...]`` frame ranges between scene cuts (cover all frames).
        tracking_seconds: wall time spent inside the tracker.
        wall_seconds: wall time of decoding + cut detection + tracking.
        tracker: the tracker's ``description`` (its class name if it has none).
    """

    info: VideoInfo
    landmarks: LandmarkSequence
    scenes: list[tuple[int, int]]
    tracking_seconds: float
    wall_seconds: float
    tracker: str = ""


@dataclass
class ClipOutcome:
    """What happened to one scene."""

    clip_id: str
    video: str
    start_s: float
    end_s: float
    quality: QualityReport | None
    written: bool
    reason: str = ""


@dataclass
class TrackReport:
    """Result of :func:`track_videos`."""

    clips: list[ClipOutcome] = field(default_factory=list)
    failed_videos: list[tuple[str, str]] = field(default_factory=list)
    frames: int = 0
    tracking_seconds: float = 0.0
    wall_seconds: float = 0.0
    quality_filter: bool = True

    @property
    def written(self) -> list[str]:
        return [c.clip_id for c in self.clips if c.written]

    @property
    def tracking_fps(self) -> float:
        """Frames per second inside the tracker."""
        return self.frames / self.tracking_seconds if self.tracking_seconds > 0 else 0.0

    def lines(self) -> list[str]:
        """Human-readable summary, one item per line."""
        out = []
        for c in self.clips:
            span = f"{c.start_s:.2f}-{c.end_s:.2f} s"
            qc = f" [{c.quality.summary()}]" if c.quality is not None else ""
            what = "wrote" if c.written else "skipped"
            out.append(
                f"{what} {c.clip_id} ({c.video} {span}){qc}" + (f": {c.reason}" if c.reason else "")
            )
        out += [f"failed {v}: {reason}" for v, reason in self.failed_videos]
        fps = f", {self.tracking_fps:.1f} frames/s tracking" if self.frames else ""
        out.append(
            f"{len(self.written)} clip(s) written of {len(self.clips)} scene(s), "
            f"{self.frames} frames{fps}" + ("" if self.quality_filter else ", quality filter OFF")
        )
        return out


def default_tracker(cfg: TrackingConfig) -> FrameTracker:
    """MediaPipe Holistic (imported here, lazily)."""
    from gesturegen.corpora.tracking.holistic import HolisticTracker

    return HolisticTracker(cfg)


def track_video(
    path: str | Path,
    cfg: TrackingConfig,
    tracker: FrameTracker,
    progress: bool = True,
) -> TrackedVideo:
    """Decode a video once, detect scene cuts and track every frame.

    Args:
        path: the video.
        cfg: ``max_frame_side``, ``scene_threshold`` and ``scene_grid`` are used here.
        tracker: reset at every cut; not closed.

    Raises:
        UserError: unreadable video or one without frames.
    """
    start = time.perf_counter()
    info, frames = read_frames(path, cfg.max_frame_side)
    detector = CutDetector(cfg.scene_threshold, cfg.scene_grid)
    out: list[FrameLandmarks] = []
    cuts: list[int] = []
    spent = 0.0
    bar = tqdm(
        frames,
        total=info.expected_frames or None,
        desc=Path(path).name,
        unit="frame",
        disable=not progress,
        leave=False,
    )
    for frame in bar:
        if detector.update(frame):
            cuts.append(len(out))
            tracker.reset()
        t0 = time.perf_counter()
        out.append(tracker.process(frame))
        spent += time.perf_counter() - t0
    bar.close()
    if not out:
        raise UserError(f"{path}: no video frames decoded")
    scenes = scene_ranges(len(out), cuts)
    log.info(
        "%s: %d frames at %.3g fps, %d scene(s), tracking %.1f frames/s",
        path,
        len(out),
        info.fps,
        len(scenes),
        len(out) / spent if spent > 0 else 0.0,
    )
    return TrackedVideo(
        info,
        LandmarkSequence.stack(out),
        scenes,
        spent,
        time.perf_counter() - start,
        str(getattr(tracker, "description", type(tracker).__name__)),
    )


def scene_words(words: Sequence[WordTiming], start_s: float, end_s: float) -> list[WordTiming]:
    """Words overlapping ``[start_s, end_s)``, shifted to the scene start and cut to it."""
    inside = [
        WordTiming(w.start - start_s, w.end - start_s, w.word)
        for w in words
        if w.end > start_s and w.start < end_s
    ]
    return clip_words(inside, end_s - start_s)


def _clip_id(video: Path, scene: int) -> str:
    return f"{sanitize_id(video.stem)}_s{scene:03d}"


def track_videos(
    videos: Sequence[str | Path],
    out_dir: str | Path,
    cfg: TrackingConfig,
    *,
    quality_filter: bool = True,
    tracker_factory: TrackerFactory | None = None,
    speaker: str | None = None,
    corpus: str | None = None,
    language: str = "en",
    split_seed: int = 0,
    sample_rate: int = SAMPLE_RATE,
    progress: bool = True,
) -> TrackReport:
    """Track videos into clips of a corpus folder (see the module doc).

    Args:
        videos: video files.
        out_dir: corpus folder (created; clips with the same id are replaced).
        cfg: tracking, scene and quality settings.
        quality_filter: skip clips that fail quality control (False keeps them, logged).
        tracker_factory: builds a tracker per video (default: MediaPipe Holistic).
        speaker: speaker id of every clip (default: the video's stem).
        corpus: ``corpus`` field of meta.json (default: the folder name).
        language: ``language`` field of meta.json.
        split_seed: seed of the train/val/test draw by video.

    Returns:
        A :class:`TrackReport`; videos that cannot be read are listed in ``failed_videos``.
    """
    out_dir = Path(out_dir)
    if tracker_factory is None:
        from gesturegen.corpora.tracking.holistic import load_mediapipe

        load_mediapipe()  # fails early, with the install hint, before any video is read
        tracker_factory = default_tracker
    report = TrackReport(quality_filter=quality_filter)
    if not quality_filter:
        log.warning(
            "quality filter OFF (--no-quality-filter): clips failing quality control "
            "are written anyway, with quality.passed = false in meta.json"
        )
    recordings: dict[str, str] = {}
    for video in map(Path, videos):
        try:
            words, words_path = read_side_words(video.stem, [video.parent])
            tracker = tracker_factory(cfg)
            try:
                tracked = track_video(video, cfg, tracker, progress)
            finally:
                tracker.close()
            audio = extract_audio(video, sample_rate)
        except UserError as exc:
            log.debug("%s", exc)
            report.failed_videos.append((str(video), str(exc)))
            continue
        if words_path is not None:
            log.info("%s: %d words from %s", video, len(words), words_path)
        report.frames += len(tracked.landmarks)
        report.tracking_seconds += tracked.tracking_seconds
        report.wall_seconds += tracked.wall_seconds
        for k, (a, b) in enumerate(tracked.scenes):
            fields = {
                "speaker": speaker or sanitize_id(video.stem),
                "corpus": corpus or out_dir.name,
                "language": language,
            }
            outcome = _make_clip(
                video,
                k,
                a,
                b,
                tracked,
                audio,
                words,
                cfg,
                quality_filter,
                out_dir,
                sample_rate,
                fields,
            )
            report.clips.append(outcome)
            if outcome.written:
                recordings[outcome.clip_id] = sanitize_id(video.stem)
            elif outcome.quality is not None and not outcome.quality.passed:
                log.warning(
                    "skipped %s: quality control failed (%s)",
                    outcome.clip_id,
                    "; ".join(outcome.quality.reasons),
                )
    if recordings:
        assign_splits(out_dir, recordings, seed=split_seed)
    return report


def _make_clip(
    video: Path,
    scene: int,
    start: int,
    stop: int,
    tracked: TrackedVideo,
    audio: np.ndarray,
    words: list[WordTiming],
    cfg: TrackingConfig,
    quality_filter: bool,
    out_dir: Path,
    sample_rate: int,
    fields: dict,
) -> ClipOutcome:
    fps = tracked.info.fps
    start_s, end_s = start / fps, stop / fps
    outcome = ClipOutcome(_clip_id(video, scene), video.name, start_s, end_s, None, False)
    if end_s - start_s < cfg.min_clip_seconds:
        outcome.reason = (
            f"scene of {end_s - start_s:.2f} s is shorter than "
            f"tracking.min_clip_seconds = {cfg.min_clip_seconds:g}"
        )
        return outcome
    motion = map_landmarks(tracked.landmarks.slice(start, stop), cfg.smooth_window)
    qc = quality_report(motion.positions, motion.confidence, fps, cfg)
    outcome.quality = qc
    if not qc.passed and quality_filter:
        outcome.reason = "quality control failed (--no-quality-filter keeps it)"
        return outcome
    clip_audio = audio[int(round(start_s * sample_rate)) : int(round(end_s * sample_rate))]
    if clip_audio.size == 0:
        outcome.reason = "the audio track ends before this scene"
        return outcome
    clip = Clip(
        clip_id=outcome.clip_id,
        positions=motion.positions,
        fps=fps,
        audio=clip_audio,
        sample_rate=sample_rate,
        words=scene_words(words, start_s, end_s),
        labels=None,
        confidence=motion.confidence,
        extra_meta={
            "source_video": video.name,
            "start_s": round(start_s, 4),
            "end_s": round(end_s, 4),
            "tracker": tracked.tracker,
            "frame_size": list(tracked.info.size),
            "quality": qc.to_dict(),
            "quality_filter": quality_filter,
        },
        **fields,
    )
    try:
        validate_clip(clip, out_dir / clip.clip_id)
    except ClipError as exc:
        outcome.reason = str(exc)
        return outcome
    write_clip(out_dir, clip)
    outcome.written = True
    return outcome
