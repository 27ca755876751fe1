"""The data-derived sizes every model builder needs (:class:`ModelDims`).

They come from the skeleton, the prepared dataset's manifest, the vocabularies and the label
schema, so no model file types a dimension literal. A run stores them in ``meta.json``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

from gesturegen.config import ExperimentConfig
from gesturegen.labels import LabelGroup, LabelSchema, load_schema
from gesturegen.skeleton import UPPER_BODY


def _schema_groups() -> tuple[LabelGroup, ...]:
    return load_schema().groups


@dataclass(frozen=True)
class ModelDims:
    """Data-derived sizes every builder needs.

    Attributes:
        n_joints: joints J of the skeleton.
        window_frames: T = M + N frames of a training window.
        seed_frames: M seed frames.
        audio_feature_dim: F channels of the frame-aligned audio features.
        audio_frames_per_frame: r audio feature frames per motion frame.
        sample_rate: audio sample rate (Hz).
        fps: motion frame rate.
        vocab_size: word ids (0 pad, 1 unknown, then words).
        n_speakers: speaker ids (0 unknown/default).
        label_groups: label groups in row order of the label array (the schema's).
        text_feature_dim: width of cached pretrained word vectors (0 = none).
        speech_feature_dim: width of cached pretrained speech features (0 = none).
    """

    n_joints: int
    window_frames: int
    seed_frames: int
    audio_feature_dim: int
    audio_frames_per_frame: int
    sample_rate: int
    fps: int
    vocab_size: int
    n_speakers: int
    label_groups: tuple[LabelGroup, ...] = field(default_factory=_schema_groups)
    text_feature_dim: int = 0
    speech_feature_dim: int = 0

    @classmethod
    def from_config(
        cls,
        cfg: ExperimentConfig,
        *,
        audio_feature_dim: int,
        vocab_size: int,
        n_speakers: int,
        text_feature_dim: int = 0,
        speech_feature_dim: int = 0,
        n_joints: int = UPPER_BODY.n_joints,
        label_groups: tuple[LabelGroup, ...] | None = None,
    ) -> ModelDims:
        """Dims from the data section of ``cfg`` plus the sizes a prepared dataset records."""
        return cls(
            n_joints=n_joints,
            window_frames=cfg.data.window_frames,
            seed_frames=cfg.data.seed_frames,
            audio_feature_dim=audio_feature_dim,
            audio_frames_per_frame=cfg.data.audio_frames_per_motion_frame,
            sample_rate=cfg.data.sample_rate,
            fps=cfg.data.fps,
            vocab_size=vocab_size,
            n_speakers=n_speakers,
            label_groups=_schema_groups() if label_groups is None else tuple(label_groups),
            text_feature_dim=text_feature_dim,
            speech_feature_dim=speech_feature_dim,
        )

    @property
    def label_class_counts(self) -> tuple[int, ...]:
        """``C_g + 1`` for every categorical group, in row order."""
        return tuple(g.n_classes + 1 for g in self.label_groups if g.categorical)

    def to_json(self) -> dict:
        """The JSON form stored in a run's ``meta.json`` (label groups by name only)."""
        raw = asdict(self)
        raw["label_groups"] = [g.name for g in self.label_groups]
        return raw

    @classmethod
    def from_json(cls, raw: Mapping, schema: LabelSchema) -> ModelDims:
        """Dims from :meth:`to_json` output; the label groups come from ``schema``."""
        known = {f for f in cls.__dataclass_fields__ if f != "label_groups"}
        return cls(**{k: v for k, v in raw.items() if k in known}, label_groups=schema.groups)
