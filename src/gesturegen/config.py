"""Typed experiment configuration: frozen dataclasses, strict YAML loading, ``--set`` overrides.

Unknown keys and wrong types are errors that name the dotted path. The resolved config is
saved as ``config.yaml`` next to every prepared dataset and checkpoint.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config file or override that does not match the schema."""


@dataclass(frozen=True)
class DataConfig:
    """Windows, audio features and corpus mixing (prepare + loaders)."""

    fps: int = 15  # model frame rate S
    seed_frames: int = 4  # M: seed frames per window
    gen_frames: int = 30  # N: generated frames per window
    stride: int = 8  # frames between training windows
    sample_rate: int = 16000  # audio rate (Hz)
    audio_frames_per_motion_frame: int = 4  # audio feature rate = fps * this (60 Hz)
    n_mels: int = 40  # log-mel bands
    max_vocab: int = 4000  # word vocabulary size cap (train split), ids 0 pad, 1 unknown
    annotated_ratio: float = 0.2  # share of annotated-corpus samples per batch (paper: 1 of 5)
    speech_encoder_path: str = ""  # optional local wav2vec2/whisper folder (features cached)
    text_encoder_path: str = ""  # optional local BERT-family folder (features cached)

    def __post_init__(self) -> None:
        if self.seed_frames < 1 or self.gen_frames < 1:
            raise ConfigError("data.seed_frames and data.gen_frames must be positive")
        if not 0.0 <= self.annotated_ratio <= 1.0:
            raise ConfigError("data.annotated_ratio must be in [0, 1]")

    @property
    def window_frames(self) -> int:
        """M + N frames per window."""
        return self.seed_frames + self.gen_frames

    @property
    def audio_fps(self) -> int:
        return self.fps * self.audio_frames_per_motion_frame


@dataclass(frozen=True)
class CodecConfig:
    """MotionCodec (VQ_G): hierarchical two-level VQ-VAE over 4-frame windows."""

    window: int = 4  # frames per codec window
    channels: int = 256
    res_channels: int = 128
    n_res_blocks: int = 4
    codebook_size: int = 512
    code_dim: int = 4
    top_tokens: int = 4  # top-level code ids per window
    bottom_tokens: int = 16  # bottom-level code ids per window
    ema_decay: float = 0.99
    commitment_weight: float = 0.25
    dead_code_threshold: float = 1e-3  # restart codes used less than this share of the time


@dataclass(frozen=True)
class ModelConfig:
    """Generator (GRU-Transformer + encoders + temporal aligner)."""

    hidden: int = 500
    dropout: float = 0.1
    use_labels: bool = True
    use_label_predictor: bool = True


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation shared by the stages."""

    seed: int = 0
    batch_size: int = 190
    lr: float = 2e-5
    epochs: int = 100


@dataclass(frozen=True)
class ExperimentConfig:
    name: str = "default"
    data: DataConfig = field(default_factory=DataConfig)
    codec: CodecConfig = field(default_factory=CodecConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read YAML (or defaults), apply ``section.key=value`` overrides, validate strictly."""
    raw: dict = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"{p}: config file not found")
        try:
            raw = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{p}: not valid YAML ({exc.__class__.__name__})") from None
        if not isinstance(raw, dict):
            raise ConfigError(f"{p}: top level must be a mapping")
    for item in overrides:
        dotted, eq, value = item.partition("=")
        if not eq or not dotted:
            raise ConfigError(f"override {item!r}: expected key=value")
        *parents, leaf = dotted.split(".")
        node = raw
        for key in parents:
            nxt = node.setdefault(key, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {item!r}: {key} is not a section")
            node = nxt
        node[leaf] = yaml.safe_load(value)
    return config_from_dict(raw)


def config_from_dict(raw: dict) -> ExperimentConfig:
    return _build(ExperimentConfig, raw, prefix="")


def config_to_dict(cfg) -> dict:
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            v = config_to_dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def save_config(cfg: ExperimentConfig, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(config_to_dict(cfg), sort_keys=False))


def _build(cls: type, raw: dict, prefix: str):
    if not isinstance(raw, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise ConfigError(f"unknown config key: {', '.join(prefix + k for k in unknown)}")
    kwargs = {k: _coerce(hints[k], v, f"{prefix}{k}") for k, v in raw.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None


def _coerce(hint, value, where: str):
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, prefix=f"{where}.")
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(hint)
        elem = args[0] if args else typing.Any
        return tuple(_coerce(elem, v, f"{where}[{i}]") for i, v in enumerate(value))
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, where)
            except ConfigError:
                continue
        raise ConfigError(f"{where}: {value!r} does not match {hint}")
    if hint is typing.Any:
        return value
    if hint is float and isinstance(value, (int, str)) and not isinstance(value, bool):
        try:
            return float(value)  # PyYAML reads `3e-4` as a string
        except ValueError:
            raise ConfigError(f"{where}: expected float, got {value!r}") from None
    if hint is bool and not isinstance(value, bool):
        raise ConfigError(f"{where}: expected bool, got {value!r}")
    if hint is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(f"{where}: expected int, got {value!r}")
    if isinstance(hint, type) and not isinstance(value, hint):
        raise ConfigError(f"{where}: expected {hint.__name__}, got {value!r}")
    return value
