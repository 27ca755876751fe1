"""The corpus a studio may pick clips from (``--corpus DIR``): its clip list and one clip's
audio, words, labels-as-timeline and motion."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import ClipError, list_clips, read_clip, read_meta, read_splits
from gesturegen.io.timeline_export import label_intervals_to_json
from gesturegen.labels import LabelSchema, rasterise
from gesturegen.records import WordTiming
from gesturegen.skeleton import resample
from gesturegen.studio.errors import NotFoundError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClipSummary:
    """One row of ``GET /api/clips``."""

    id: str
    split: str | None  # train | val | test; None when splits.json does not list it
    duration: float  # seconds of audio
    words: int  # words in words.tsv
    annotated: bool  # has labels.tsv

    def to_json(self) -> dict:
        return {
            "id": self.id,
            "split": self.split,
            "duration": round(self.duration, 3),
            "words": self.words,
            "annotated": self.annotated,
        }


@dataclass(frozen=True)
class StudioClip:
    """A clip as the studio loads it (audio and motion at the model's rates)."""

    id: str
    audio: np.ndarray  # (S,) float32 at sample_rate
    sample_rate: int
    words: list[WordTiming]
    timeline: dict  # the clip's labels as a timeline JSON object
    positions: np.ndarray  # (T, J, 3) float32 at fps
    fps: float
    labels: np.ndarray  # (G, T) the clip's label table at fps
    speaker: str = "unknown"  # the clip's speaker (meta.json)


class StudioCorpus:
    """A corpus folder (:mod:`gesturegen.io.corpus_folder` layout), read lazily.

    Args:
        root: the corpus folder.

    Raises:
        UserError: not a folder, or no ``splits.json`` in it.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise UserError(f"{self.root}: --corpus must be a corpus folder")
        try:
            self.splits = read_splits(self.root)
        except FileNotFoundError:
            raise UserError(f"{self.root}: not a corpus folder (no splits.json)") from None
        except ValueError as exc:  # json.JSONDecodeError
            raise UserError(f"{self.root / 'splits.json'}: not valid JSON ({exc})") from None
        self._summaries: list[ClipSummary] | None = None

    def clip_ids(self) -> list[str]:
        """The clip folders, sorted."""
        return list_clips(self.root)

    def summaries(self) -> list[ClipSummary]:
        """Every clip folder with its split, duration, word count and annotation flag
        (computed once, from file headers; a clip that cannot be read is left out)."""
        if self._summaries is None:
            out = []
            for cid in self.clip_ids():
                d = self.root / cid
                try:
                    duration = float(sf.info(str(d / "audio.wav")).duration)
                    n_words = sum(
                        1
                        for line in (d / "words.tsv").read_text("utf-8-sig").splitlines()
                        if line.strip()
                    )
                    meta = read_meta(d / "meta.json") if (d / "meta.json").is_file() else {}
                except (OSError, RuntimeError, UnicodeDecodeError, ClipError) as exc:
                    log.warning("%s: left out of the clip list (%s)", d, exc)
                    continue
                annotated = (d / "labels.tsv").is_file() or bool(meta.get("annotated"))
                out.append(ClipSummary(cid, self.splits.get(cid), duration, n_words, annotated))
            self._summaries = out
        return list(self._summaries)

    def load(self, clip_id: str, schema: LabelSchema, sample_rate: int, fps: float) -> StudioClip:
        """Read one clip for the studio.

        Args:
            clip_id: the clip folder's name.
            schema: the label schema of the model.
            sample_rate: the model's audio rate (the audio is resampled to it).
            fps: the model's frame rate (the motion is resampled to it).

        Raises:
            NotFoundError: no such clip.
            UserError: a clip that fails validation (naming the file).
        """
        from gesturegen.data.features.audio import checked_resample

        if clip_id not in self.clip_ids():
            raise NotFoundError(f"unknown clip {clip_id[:60]!r} in {self.root}")
        d = self.root / clip_id
        clip = read_clip(d)
        audio = checked_resample(d / "audio.wav", clip.audio, clip.sample_rate, sample_rate)
        positions = resample(np.asarray(clip.positions, np.float32), clip.fps, fps)
        if clip.labels is None:
            timeline: dict = {"intervals": [], "words": [], "defaults": {}}
        else:
            timeline = label_intervals_to_json(clip.labels, schema, clip.annotated_groups)
        labels = rasterise(
            clip.labels, clip.words, len(positions), fps, schema, clip.annotated_groups
        )
        return StudioClip(
            id=clip_id,
            audio=audio,
            sample_rate=sample_rate,
            words=list(clip.words),
            timeline=timeline,
            positions=positions.astype(np.float32),
            fps=float(fps),
            labels=labels,
            speaker=clip.speaker,
        )
