"""The prepared dataset's manifest: the typed record of ``OUT/manifest.json`` (format, version).

``gesturegen prepare`` (:mod:`gesturegen.data.prepare`) writes it last, so its presence marks a
complete dataset; :mod:`gesturegen.data.dataset` and the training and evaluation code read it.
:class:`DatasetManifest` holds every key, typed; :meth:`DatasetManifest.to_json` gives the
on-disk JSON object (the same keys and layout as the untyped dict earlier versions wrote) and
:meth:`DatasetManifest.from_json` parses it strictly: a missing key, an unknown key or a value of
the wrong type is a :class:`~gesturegen.errors.UserError` naming the file and the dotted key.

The manifest is one JSON object::

    {"format": "gesturegen-prepared", "format_version": 1, "complete": true,
     "version": "<gesturegen version>", "fps": 15, "window_frames": 34, "seed_frames": 4,
     "gen_frames": 30, "stride": 8, "sample_rate": 16000, "audio_fps": 60,
     "audio_frames_per_motion_frame": 4, "audio_samples": 36267, "audio_feature_dim": 44,
     "audio_feature_names": [...], "n_joints": 53, "n_label_groups": 17, "vocab_size": ...,
     "n_speakers": ..., "fields": {name: {"shape": [...], "dtype": "<f4"}},
     "splits": {split: {"n_windows", "n_clips"}}, "corpora": [{name, dir, annotated, n_clips,
     n_windows, n_windows_per_split, source_sha1, n_skipped}], "corpus_seconds": 123.4,
     "skipped": [{corpus, clip, reason}], "too_short": [{corpus, clip, n_frames}],
     ["text_feature_dim", "speech_feature_dim", "pretrained": {field: {path, config_value,
     dim, model_sha1}}], "beat_normalisers": {corpus: {split, mean_speed, mean_angle_change,
     n_frames, n_steps}}}

The bracketed keys exist only for a dataset prepared with pretrained encoders.
``beat_normalisers`` (the beat-consistency normalisers of each corpus, fitted on its
training-split ground truth) is absent in datasets prepared before it existed.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from gesturegen.errors import UserError
from gesturegen.runtime import atomic_write_text

FORMAT = "gesturegen-prepared"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"

T = TypeVar("T")


def manifest_path(path: str | Path) -> Path:
    """``path`` itself when it names a ``.json`` file, else ``path / manifest.json``."""
    path = Path(path)
    return path if path.name.endswith(".json") else path / MANIFEST


# -- parsing helpers ------------------------------------------------------------------------------
class _Object:
    """Typed, strict access to one JSON object; errors name the file and the dotted key."""

    def __init__(self, data: object, where: str, source: str) -> None:
        if not isinstance(data, Mapping):
            raise UserError(f"{source}: {where or 'manifest'}: must be a JSON object")
        self.data, self.where, self.source = data, where, source
        self.seen: set[str] = set()

    def fail(self, key: str, msg: str) -> UserError:
        at = f"{self.where}.{key}" if self.where else key
        return UserError(f"{self.source}: {at}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str) -> object:
        self.seen.add(key)
        if key not in self.data:
            raise self.fail(key, "missing")
        return self.data[key]

    def integer(self, key: str) -> int:
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"must be an integer, got {v!r}")
        return v

    def number(self, key: str) -> float:
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(key, f"must be a number, got {v!r}")
        return float(v)

    def string(self, key: str) -> str:
        v = self.raw(key)
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string, got {v!r}")
        return v

    def flag(self, key: str) -> bool:
        v = self.raw(key)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false, got {v!r}")
        return v

    def array(self, key: str) -> list:
        v = self.raw(key)
        if not isinstance(v, list):
            raise self.fail(key, f"must be a list, got {type(v).__name__}")
        return v

    def ints(self, key: str) -> tuple[int, ...]:
        v = self.array(key)
        if any(isinstance(x, bool) or not isinstance(x, int) for x in v):
            raise self.fail(key, f"must be a list of integers, got {v!r}")
        return tuple(v)

    def floats(self, key: str) -> tuple[float, ...]:
        v = self.array(key)
        if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
            raise self.fail(key, "must be a list of numbers")
        return tuple(float(x) for x in v)

    def strs(self, key: str) -> tuple[str, ...]:
        v = self.array(key)
        if any(not isinstance(x, str) for x in v):
            raise self.fail(key, "must be a list of strings")
        return tuple(v)

    def objects(self, key: str, parse: Callable[[_Object], T]) -> tuple[T, ...]:
        at = f"{self.where}.{key}" if self.where else key
        return tuple(
            _parse(x, f"{at}[{i}]", self.source, parse) for i, x in enumerate(self.array(key))
        )

    def mapping(self, key: str, parse: Callable[[_Object], T]) -> dict[str, T]:
        at = f"{self.where}.{key}" if self.where else key
        v = _Object(self.raw(key), at, self.source)
        return {str(k): _parse(x, f"{at}.{k}", self.source, parse) for k, x in v.data.items()}

    def int_mapping(self, key: str) -> dict[str, int]:
        v = self.raw(key)
        if not isinstance(v, Mapping) or any(
            isinstance(x, bool) or not isinstance(x, int) for x in v.values()
        ):
            raise self.fail(key, f"must be an object of integers, got {v!r}")
        return {str(k): x for k, x in v.items()}

    def done(self) -> None:
        unknown = [k for k in self.data if k not in self.seen]
        if unknown:
            raise self.fail(str(unknown[0]), "unknown key (written by another gesturegen?)")


def _parse(data: object, where: str, source: str, parse: Callable[[_Object], T]) -> T:
    obj = _Object(data, where, source)
    out = parse(obj)
    obj.done()
    return out


# -- records ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FieldSpec:
    """One stored per-window array: ``<split>/<name>.npy`` is ``(n_windows, *shape)``."""

    shape: tuple[int, ...]  # per window (the window axis is not included)
    dtype: str  # numpy dtype string, e.g. "<f4", "<f2", "|u1"

    def to_json(self) -> dict[str, Any]:
        return {"shape": list(self.shape), "dtype": self.dtype}

    @classmethod
    def _read(cls, o: _Object) -> FieldSpec:
        return cls(shape=o.ints("shape"), dtype=o.string("dtype"))


@dataclass(frozen=True)
class SplitInfo:
    """Window and clip counts of one split."""

    n_windows: int
    n_clips: int

    def to_json(self) -> dict[str, Any]:
        return {"n_windows": self.n_windows, "n_clips": self.n_clips}

    @classmethod
    def _read(cls, o: _Object) -> SplitInfo:
        return cls(n_windows=o.integer("n_windows"), n_clips=o.integer("n_clips"))


@dataclass(frozen=True)
class CorpusInfo:
    """One input corpus; its index in :attr:`DatasetManifest.corpora` is its corpus id."""

    name: str
    dir: str  # the corpus folder as given to prepare (absolute)
    annotated: bool  # whether any of its prepared clips carries labels
    n_clips: int
    n_windows: int
    n_windows_per_split: dict[str, int]
    source_sha1: str  # of splits.json and every clip's file names and sizes
    n_skipped: int

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "dir": self.dir,
            "annotated": self.annotated,
            "n_clips": self.n_clips,
            "n_windows": self.n_windows,
            "n_windows_per_split": dict(self.n_windows_per_split),
            "source_sha1": self.source_sha1,
            "n_skipped": self.n_skipped,
        }

    @classmethod
    def _read(cls, o: _Object) -> CorpusInfo:
        return cls(
            name=o.string("name"),
            dir=o.string("dir"),
            annotated=o.flag("annotated"),
            n_clips=o.integer("n_clips"),
            n_windows=o.integer("n_windows"),
            n_windows_per_split=o.int_mapping("n_windows_per_split"),
            source_sha1=o.string("source_sha1"),
            n_skipped=o.integer("n_skipped"),
        )


@dataclass(frozen=True)
class SkippedClip:
    """A clip prepare could not use, and why."""

    corpus: str
    clip: str
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"corpus": self.corpus, "clip": self.clip, "reason": self.reason}

    @classmethod
    def _read(cls, o: _Object) -> SkippedClip:
        return cls(corpus=o.string("corpus"), clip=o.string("clip"), reason=o.string("reason"))


@dataclass(frozen=True)
class ShortClip:
    """A valid clip shorter than one window (not used)."""

    corpus: str
    clip: str
    n_frames: int  # at the dataset's fps

    def to_json(self) -> dict[str, Any]:
        return {"corpus": self.corpus, "clip": self.clip, "n_frames": self.n_frames}

    @classmethod
    def _read(cls, o: _Object) -> ShortClip:
        return cls(corpus=o.string("corpus"), clip=o.string("clip"), n_frames=o.integer("n_frames"))


@dataclass(frozen=True)
class PretrainedModel:
    """A pretrained encoder whose features the dataset caches (``text_features``, ...)."""

    path: str  # the model folder used
    config_value: str  # the config value that named it (``default``, a path)
    dim: int  # feature width D
    model_sha1: str  # fingerprint of the model files

    def to_json(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "config_value": self.config_value,
            "dim": self.dim,
            "model_sha1": self.model_sha1,
        }

    @classmethod
    def _read(cls, o: _Object) -> PretrainedModel:
        return cls(
            path=o.string("path"),
            config_value=o.string("config_value"),
            dim=o.integer("dim"),
            model_sha1=o.string("model_sha1"),
        )


@dataclass(frozen=True)
class BeatNormaliserInfo:
    """The beat-consistency normalisers of one corpus (EMAGE mean speed, HA2G angle change),
    fitted by ``prepare`` on the ground truth of one split (the training split)."""

    split: str  # the split they were fitted on
    mean_speed: tuple[float, ...]  # (J,) mean joint speed, units/s
    mean_angle_change: tuple[float, ...]  # (P,) mean angle change per frame step
    n_frames: int
    n_steps: int

    def to_json(self) -> dict[str, Any]:
        return {
            "split": self.split,
            "mean_speed": list(self.mean_speed),
            "mean_angle_change": list(self.mean_angle_change),
            "n_frames": self.n_frames,
            "n_steps": self.n_steps,
        }

    @classmethod
    def _read(cls, o: _Object) -> BeatNormaliserInfo:
        return cls(
            split=o.string("split"),
            mean_speed=o.floats("mean_speed"),
            mean_angle_change=o.floats("mean_angle_change"),
            n_frames=o.integer("n_frames"),
            n_steps=o.integer("n_steps"),
        )


@dataclass(frozen=True)
class DatasetManifest:
    """Everything ``manifest.json`` records about a prepared dataset.

    Attributes:
        version: the gesturegen version that prepared it.
        fps: motion frame rate S.
        window_frames: T = seed_frames + gen_frames frames per window.
        seed_frames: M.
        gen_frames: N.
        stride: frames between window starts.
        sample_rate: audio rate (Hz) of the stored waveform windows.
        audio_fps: audio feature frames per second.
        audio_frames_per_motion_frame: audio feature frames per motion frame.
        audio_samples: waveform samples per window.
        audio_feature_dim: F channels of ``audio_features``.
        audio_feature_names: the F channel names.
        n_joints: J joints of ``motion``.
        n_label_groups: G rows of ``labels``.
        vocab_size: word ids (``vocab.json``).
        n_speakers: speaker ids (``vocab.json``).
        fields: every stored array, name -> per-window shape and dtype.
        splits: ``train``/``val``/``test`` -> counts.
        corpora: the input corpora in corpus-id order.
        corpus_seconds: duration of the prepared clips.
        skipped: clips that could not be used.
        too_short: valid clips shorter than one window.
        text_feature_dim: width of cached pretrained text features (0: none stored).
        speech_feature_dim: width of cached pretrained speech features (0: none stored).
        pretrained: field -> the encoder that computed it; ``None`` without encoders.
        beat_normalisers: corpus name -> its beat-consistency normalisers (training split);
            ``None`` for a dataset prepared before they were stored.
        format: always :data:`FORMAT`.
        format_version: :data:`FORMAT_VERSION` of the writer.
        complete: written last by prepare, so always true on disk.
    """

    version: str
    fps: int
    window_frames: int
    seed_frames: int
    gen_frames: int
    stride: int
    sample_rate: int
    audio_fps: int
    audio_frames_per_motion_frame: int
    audio_samples: int
    audio_feature_dim: int
    audio_feature_names: tuple[str, ...]
    n_joints: int
    n_label_groups: int
    vocab_size: int
    n_speakers: int
    fields: dict[str, FieldSpec]
    splits: dict[str, SplitInfo]
    corpora: tuple[CorpusInfo, ...]
    corpus_seconds: float
    skipped: tuple[SkippedClip, ...] = ()
    too_short: tuple[ShortClip, ...] = ()
    text_feature_dim: int = 0
    speech_feature_dim: int = 0
    pretrained: dict[str, PretrainedModel] | None = None
    beat_normalisers: dict[str, BeatNormaliserInfo] | None = None
    format: str = FORMAT
    format_version: int = FORMAT_VERSION
    complete: bool = True

    def n_windows(self, split: str) -> int:
        """Windows of ``split`` (0 for a split the manifest does not list)."""
        info = self.splits.get(split)
        return info.n_windows if info is not None else 0

    def to_json(self) -> dict[str, Any]:
        """The on-disk JSON object (keys in the order prepare has always written them)."""
        out: dict[str, Any] = {
            "format": self.format,
            "format_version": self.format_version,
            "complete": self.complete,
            "version": self.version,
            "fps": self.fps,
            "window_frames": self.window_frames,
            "seed_frames": self.seed_frames,
            "gen_frames": self.gen_frames,
            "stride": self.stride,
            "sample_rate": self.sample_rate,
            "audio_fps": self.audio_fps,
            "audio_frames_per_motion_frame": self.audio_frames_per_motion_frame,
            "audio_samples": self.audio_samples,
            "audio_feature_dim": self.audio_feature_dim,
            "audio_feature_names": list(self.audio_feature_names),
            "n_joints": self.n_joints,
            "n_label_groups": self.n_label_groups,
            "vocab_size": self.vocab_size,
            "n_speakers": self.n_speakers,
            "fields": {k: v.to_json() for k, v in self.fields.items()},
            "splits": {k: v.to_json() for k, v in self.splits.items()},
            "corpora": [c.to_json() for c in self.corpora],
            "corpus_seconds": self.corpus_seconds,
            "skipped": [s.to_json() for s in self.skipped],
            "too_short": [s.to_json() for s in self.too_short],
        }
        if self.text_feature_dim:  # absent without encoders: unchanged plain manifests
            out["text_feature_dim"] = self.text_feature_dim
        if self.speech_feature_dim:
            out["speech_feature_dim"] = self.speech_feature_dim
        if self.pretrained is not None:
            out["pretrained"] = {k: v.to_json() for k, v in self.pretrained.items()}
        if self.beat_normalisers is not None:
            out["beat_normalisers"] = {k: v.to_json() for k, v in self.beat_normalisers.items()}
        return out

    @classmethod
    def from_json(cls, data: object, source: str = MANIFEST) -> DatasetManifest:
        """Parse the JSON object of a complete manifest of this format version.

        Args:
            data: the decoded JSON.
            source: the file it came from, for error messages.

        Raises:
            UserError: not a gesturegen prepared-dataset manifest, another format version,
                incomplete, or a key missing, unknown or of the wrong type.
        """
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise UserError(
                f"{source}: not a gesturegen prepared dataset (run `gesturegen prepare`)"
            )
        version = data.get("format_version")
        if version != FORMAT_VERSION:
            raise UserError(
                f"{source}: prepared-dataset format version {version!r}, but this gesturegen "
                f"reads version {FORMAT_VERSION}; re-run `gesturegen prepare`"
            )
        if data.get("complete") is not True:
            raise UserError(f"{source}: not a complete prepared dataset (run `gesturegen prepare`)")
        return _parse(data, "", source, cls._read)

    @classmethod
    def _read(cls, o: _Object) -> DatasetManifest:
        return cls(
            format=o.string("format"),
            format_version=o.integer("format_version"),
            complete=o.flag("complete"),
            version=o.string("version"),
            fps=o.integer("fps"),
            window_frames=o.integer("window_frames"),
            seed_frames=o.integer("seed_frames"),
            gen_frames=o.integer("gen_frames"),
            stride=o.integer("stride"),
            sample_rate=o.integer("sample_rate"),
            audio_fps=o.integer("audio_fps"),
            audio_frames_per_motion_frame=o.integer("audio_frames_per_motion_frame"),
            audio_samples=o.integer("audio_samples"),
            audio_feature_dim=o.integer("audio_feature_dim"),
            audio_feature_names=o.strs("audio_feature_names"),
            n_joints=o.integer("n_joints"),
            n_label_groups=o.integer("n_label_groups"),
            vocab_size=o.integer("vocab_size"),
            n_speakers=o.integer("n_speakers"),
            fields=o.mapping("fields", FieldSpec._read),
            splits=o.mapping("splits", SplitInfo._read),
            corpora=o.objects("corpora", CorpusInfo._read),
            corpus_seconds=o.number("corpus_seconds"),
            skipped=o.objects("skipped", SkippedClip._read),
            too_short=o.objects("too_short", ShortClip._read),
            text_feature_dim=o.integer("text_feature_dim") if o.has("text_feature_dim") else 0,
            speech_feature_dim=o.integer("speech_feature_dim")
            if o.has("speech_feature_dim")
            else 0,
            pretrained=o.mapping("pretrained", PretrainedModel._read)
            if o.has("pretrained")
            else None,
            beat_normalisers=o.mapping("beat_normalisers", BeatNormaliserInfo._read)
            if o.has("beat_normalisers")
            else None,
        )


# -- files ----------------------------------------------------------------------------------------
def read_manifest(path: str | Path) -> DatasetManifest:
    """The manifest of the prepared dataset at ``path`` (its folder or its ``manifest.json``).

    Raises:
        UserError: the file is missing or not JSON, or :meth:`DatasetManifest.from_json`
            refuses it (another format version, incomplete, malformed).
    """
    file = manifest_path(path)
    if not file.is_file():
        raise UserError(f"{file}: missing (run `gesturegen prepare` first)")
    try:
        data = json.loads(file.read_text("utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{file}: cannot read ({exc})") from None
    except ValueError as exc:
        raise UserError(f"{file}: not valid JSON ({exc})") from None
    return DatasetManifest.from_json(data, str(file))


def write_manifest(path: str | Path, manifest: DatasetManifest) -> Path:
    """Write ``manifest`` atomically (a temporary name in the same folder, then a rename).

    Args:
        path: the dataset folder or the ``manifest.json`` path.
        manifest: what to write.

    Returns:
        The file written.
    """
    file = manifest_path(path)
    atomic_write_text(file, json.dumps(manifest.to_json(), indent=1, ensure_ascii=False) + "\n")
    return file


def is_prepared_dataset(path: str | Path) -> bool:
    """Whether the folder ``path`` holds a gesturegen manifest (any version, even incomplete).

    ``prepare`` uses it to decide whether an existing folder may be replaced.
    """
    try:
        data = json.loads(manifest_path(path).read_text("utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, Mapping) and data.get("format") == FORMAT
