"""The studio project folder: its state, kept on disk with atomic writes after every change.

Layout of a project folder (``docs/studio.md``)::

    PROJECT/
      project.json        the state: audio, words, settings, versions (their timelines), revision
      timeline.json       the label timeline being edited (a valid ``generate --labels`` file)
      timeline.bak.json   the timeline before the last clip load or import replaced it
      audio.wav           the speech, mono 16-bit PCM at the model's rate
      ground_truth.npz    the loaded corpus clip's motion at the model's frame rate (if any)
      versions/<id>.npz   every generated version (``gesturegen.io.motion_file`` format)

Every change goes to disk before the call returns (each file through a temporary name and a
rename, :func:`gesturegen.runtime.atomic_write`): the timeline on every ``PUT``, a version as soon as
it is generated. Opening the folder again restores all of it. Version ids (``v1``, ``v2``,
...) are never reused, also after a delete. Derived data (the waveform peaks) is computed
when the project opens, not stored.

A :class:`StudioProject` is shared by the server's request threads and its generation worker;
every method holds its lock.
"""

from __future__ import annotations

import io
import json
import logging
import math
import re
import threading
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import soundfile as sf

from gesturegen.errors import UserError, one_line
from gesturegen.io.motion_file import save_motion_npz
from gesturegen.io.timeline import parse_timeline
from gesturegen.io.timeline_export import normalized_timeline_json
from gesturegen.labels import LabelSchema
from gesturegen.records import Timeline, WordTiming
from gesturegen.runtime import atomic_write, atomic_write_bytes
from gesturegen.studio.errors import NotFoundError
from gesturegen.studio.waveform import waveform_peaks

log = logging.getLogger(__name__)

FORMAT = "gesturegen-studio-project"
VERSION = 1
PROJECT_FILE = "project.json"
TIMELINE_FILE = "timeline.json"
TIMELINE_BACKUP = "timeline.bak.json"
AUDIO_FILE = "audio.wav"
GROUND_TRUTH_FILE = "ground_truth.npz"
VERSIONS_DIR = "versions"
GROUND_TRUTH = "ground_truth"
"""The version id of the ground truth (the loaded clip's motion)."""

MAX_NAME = 120
_VERSION_ID = re.compile(r"^v[1-9][0-9]{0,8}$")


def check_name(value: object, what: str = "name") -> str:
    """A version name: a non-empty string of one line, at most :data:`MAX_NAME` characters.

    Raises:
        UserError: anything else.
    """
    if not isinstance(value, str) or not value.strip():
        raise UserError(f"{what} must be a non-empty string")
    text = " ".join(value.split())
    if len(text) > MAX_NAME:
        raise UserError(f"{what} is longer than {MAX_NAME} characters")
    return text


def check_seed(value: object) -> int:
    """A generation seed: a whole number in ``[0, 2**63)``.

    Raises:
        UserError: anything else (a bool, a float, a negative or huge number).
    """
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
        raise UserError(f"seed must be a whole number from 0 to 2**63 - 1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class AudioInfo:
    """The project's speech (``audio.wav``)."""

    file: str  # the name it was uploaded as, or the clip's audio file
    duration: float  # seconds
    sample_rate: int  # Hz of audio.wav
    source: str  # "upload" | "clip:<id>"


@dataclass(frozen=True)
class Settings:
    """What the next generation uses besides the audio, words and timeline."""

    seed: int = 0
    temperature: float = 0.0
    speaker: str | None = None  # a speaker name the model knows; None: the unknown speaker


@dataclass(frozen=True)
class VersionInfo:
    """One generated version (``versions/<id>.npz``) and what it was generated from."""

    id: str
    name: str
    created: str  # ISO 8601, UTC
    seed: int
    temperature: float
    speaker: str  # the resolved speaker name
    frames: int
    timeline: dict = field(default_factory=dict)  # the timeline JSON object it used
    words_from: str = "none"
    audio: str = ""  # the audio file it was generated for


@dataclass
class ProjectState:
    """Everything ``project.json`` holds (the timeline itself lives in ``timeline.json``)."""

    name: str
    audio: AudioInfo | None = None
    words: list[WordTiming] = field(default_factory=list)
    words_from: str = "none"
    versions: list[VersionInfo] = field(default_factory=list)
    ground_truth: bool = False
    settings: Settings = field(default_factory=Settings)
    revision: int = 0
    next_version: int = 1


def words_json(words: Sequence[WordTiming]) -> list[list]:
    """Word timings as ``[[start, end, word], ...]`` (seconds rounded to milliseconds)."""
    return [[round(float(w.start), 3), round(float(w.end), 3), w.word] for w in words]


def atomic_write_json(path: Path, data: object) -> Path:
    """Write ``data`` as strict UTF-8 JSON (no NaN, key order kept, a final newline) atomically."""
    text = json.dumps(data, indent=1, ensure_ascii=False, allow_nan=False)
    return atomic_write_bytes(path, (text + "\n").encode("utf-8"))


def _state_to_json(state: ProjectState) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": state.name,
        "audio": None if state.audio is None else asdict(state.audio),
        "words": words_json(state.words),
        "words_from": state.words_from,
        "versions": [asdict(v) for v in state.versions],
        "ground_truth": state.ground_truth,
        "settings": asdict(state.settings),
        "revision": state.revision,
        "next_version": state.next_version,
    }


class _Reader:
    """Reads ``project.json`` fields with one clear error per bad field."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, where: str, msg: str) -> UserError:
        return UserError(f"{self.path}: {where}: {msg} (a corrupt studio project)")

    def get(self, data: Mapping, key: str, kind, where: str = ""):
        at = f"{where}.{key}" if where else key
        if key not in data:
            raise self.fail(at, "missing")
        value = data[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        ok = isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds)
        if not ok:
            raise self.fail(
                at, f"expected {'/'.join(k.__name__ for k in kinds)}, got {value!r:.60}"
            )
        if isinstance(value, float) and not math.isfinite(value):
            raise self.fail(at, "not a finite number")
        return value

    def state(self, data: object) -> ProjectState:
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise UserError(f"{self.path}: not a gesturegen studio project file")
        if data.get("version") != VERSION:
            raise UserError(
                f"{self.path}: studio project version {data.get('version')!r}, this gesturegen "
                f"reads version {VERSION}"
            )
        audio = data.get("audio")
        if audio is not None:
            if not isinstance(audio, dict):
                raise self.fail("audio", "expected an object or null")
            audio = AudioInfo(
                file=self.get(audio, "file", str, "audio"),
                duration=float(self.get(audio, "duration", (int, float), "audio")),
                sample_rate=self.get(audio, "sample_rate", int, "audio"),
                source=self.get(audio, "source", str, "audio"),
            )
        words = []
        for i, w in enumerate(self.get(data, "words", list)):
            if (
                not isinstance(w, list)
                or len(w) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w[:2])
                or not isinstance(w[2], str)
            ):
                raise self.fail(f"words[{i}]", "expected [start, end, word]")
            words.append(WordTiming(float(w[0]), float(w[1]), w[2]))
        versions = []
        for i, v in enumerate(self.get(data, "versions", list)):
            where = f"versions[{i}]"
            if not isinstance(v, dict):
                raise self.fail(where, "expected an object")
            vid = self.get(v, "id", str, where)
            if not _VERSION_ID.match(vid):
                raise self.fail(f"{where}.id", f"not a version id: {vid!r:.40}")
            speaker = v.get("speaker")
            versions.append(
                VersionInfo(
                    id=vid,
                    name=self.get(v, "name", str, where),
                    created=self.get(v, "created", str, where),
                    seed=self.get(v, "seed", int, where),
                    temperature=float(self.get(v, "temperature", (int, float), where)),
                    speaker="" if speaker is None else str(speaker),
                    frames=self.get(v, "frames", int, where),
                    timeline=self.get(v, "timeline", dict, where),
                    words_from=str(v.get("words_from", "none")),
                    audio=str(v.get("audio", "")),
                )
            )
        settings = self.get(data, "settings", dict)
        speaker = settings.get("speaker")
        if speaker is not None and not isinstance(speaker, str):
            raise self.fail("settings.speaker", "expected a string or null")
        return ProjectState(
            name=self.get(data, "name", str),
            audio=audio,
            words=words,
            words_from=self.get(data, "words_from", str),
            versions=versions,
            ground_truth=self.get(data, "ground_truth", bool),
            settings=Settings(
                seed=self.get(settings, "seed", int, "settings"),
                temperature=float(self.get(settings, "temperature", (int, float), "settings")),
                speaker=speaker,
            ),
            revision=self.get(data, "revision", int),
            next_version=self.get(data, "next_version", int),
        )


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_bytes().decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise UserError(
            f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}); "
            "a corrupt studio project"
        ) from None
    except RecursionError:
        raise UserError(f"{path}: JSON nested too deeply") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({one_line(exc.strerror or exc)})") from None


@dataclass(frozen=True)
class GenerationInputs:
    """A snapshot of what a generation uses (taken under the lock, so later edits do not
    change a running job)."""

    audio_path: Path
    audio_file: str
    words: tuple[WordTiming, ...]
    words_from: str
    timeline_json: dict
    timeline: Timeline
    settings: Settings
    name: str | None  # the new version's name (None: "version <n>")


class StudioProject:
    """The state of one project folder (see the module docstring for the layout).

    Open it with :meth:`open`; every mutating method saves before it returns and bumps
    :attr:`revision`.

    Args:
        root: the project folder.
        state: its state.
        timeline: the timeline JSON object (validated).
        schema: the label schema timelines are validated with.
    """

    def __init__(self, root: Path, state: ProjectState, timeline: dict, schema: LabelSchema):
        self.root = root
        self.schema = schema
        self._state = state
        self._timeline = normalized_timeline_json(timeline)
        self._peaks = np.zeros((0, 2), np.float32)
        self.lock = threading.RLock()

    # -- paths ----------------------------------------------------------------------------
    @property
    def audio_path(self) -> Path:
        return self.root / AUDIO_FILE

    @property
    def timeline_path(self) -> Path:
        return self.root / TIMELINE_FILE

    @property
    def ground_truth_path(self) -> Path:
        return self.root / GROUND_TRUTH_FILE

    @property
    def versions_dir(self) -> Path:
        return self.root / VERSIONS_DIR

    def version_path(self, vid: str) -> Path:
        """The motion file of version ``vid`` (``ground_truth``: the clip's motion).

        Raises:
            NotFoundError: no such version.
        """
        with self.lock:
            if vid == GROUND_TRUTH:
                if not self._state.ground_truth:
                    raise NotFoundError("this project has no ground truth (load a corpus clip)")
                return self.ground_truth_path
            self.version(vid)
            return self.versions_dir / f"{vid}.npz"

    # -- opening --------------------------------------------------------------------------
    @classmethod
    def open(cls, root: str | Path, schema: LabelSchema) -> StudioProject:
        """Open the project folder ``root``, creating it (and the folder) when new.

        Raises:
            UserError: a corrupt ``project.json`` or ``timeline.json``, a folder that holds
                other files but no project, a path that is not a folder.
        """
        root = Path(root)
        if root.exists() and not root.is_dir():
            raise UserError(f"{root}: --project must be a folder, this is a file")
        project_file = root / PROJECT_FILE
        if not project_file.is_file():
            others = (
                [p.name for p in root.iterdir() if not p.name.startswith(".")]
                if root.is_dir()
                else []
            )
            if others:
                raise UserError(
                    f"{root}: not a studio project (no {PROJECT_FILE}) and not empty; "
                    "name a new or empty folder"
                )
            root.mkdir(parents=True, exist_ok=True)
            state = ProjectState(name=root.resolve().name or "studio")
            project = cls(root, state, {}, schema)
            with project.lock:
                project._write_timeline()
                project._save()
            log.info("created studio project %s", root)
            return project
        state = _Reader(project_file).state(_read_json(project_file))
        timeline: dict = {}
        if (root / TIMELINE_FILE).is_file():
            data = _read_json(root / TIMELINE_FILE)
            parse_timeline(data, str(root / TIMELINE_FILE), schema)  # one line if it is bad
            timeline = data  # type: ignore[assignment]
        project = cls(root, state, timeline, schema)
        project._check_files()
        return project

    def _check_files(self) -> None:
        """Reconcile the state with the files after opening (a file deleted by hand)."""
        st = self._state
        changed = False
        if st.audio is not None:
            try:
                audio, sr = sf.read(self.audio_path, dtype="float32", always_2d=True)
                self._peaks = waveform_peaks(audio.mean(axis=1), sr)
            except Exception as exc:  # soundfile raises its own error types
                log.warning(
                    "%s: unreadable (%s); the project has no audio now", self.audio_path, exc
                )
                st.audio = None
                changed = True
        if st.ground_truth and not self.ground_truth_path.is_file():
            log.warning("%s: missing; the project has no ground truth now", self.ground_truth_path)
            st.ground_truth = False
            changed = True
        kept = []
        for v in st.versions:
            if (self.versions_dir / f"{v.id}.npz").is_file():
                kept.append(v)
            else:
                log.warning(
                    "%s: version %s (%s) has no motion file; dropped", self.root, v.id, v.name
                )
        if len(kept) != len(st.versions):
            st.versions = kept
            changed = True
        numbers = [int(v.id[1:]) for v in st.versions]
        if numbers and st.next_version <= max(numbers):
            st.next_version = max(numbers) + 1
            changed = True
        if changed:
            self._save()

    # -- saving ---------------------------------------------------------------------------
    def _save(self) -> None:
        atomic_write_json(self.root / PROJECT_FILE, _state_to_json(self._state))

    def _write_timeline(self) -> None:
        atomic_write_json(self.timeline_path, self._timeline)

    def _changed(self) -> int:
        self._state.revision += 1
        self._save()
        return self._state.revision

    # -- reading --------------------------------------------------------------------------
    @property
    def revision(self) -> int:
        return self._state.revision

    @property
    def audio(self) -> AudioInfo | None:
        return self._state.audio

    @property
    def words(self) -> list[WordTiming]:
        with self.lock:
            return list(self._state.words)

    @property
    def settings(self) -> Settings:
        return self._state.settings

    @property
    def timeline_json(self) -> dict:
        with self.lock:
            return json.loads(json.dumps(self._timeline))

    def version(self, vid: str) -> VersionInfo:
        """The version ``vid``.

        Raises:
            NotFoundError: no such version.
        """
        with self.lock:
            for v in self._state.versions:
                if v.id == vid:
                    return v
        raise NotFoundError(f"unknown version {vid[:40]!r}")

    def state_json(self) -> dict:
        """The whole state as ``GET /api/project`` answers it (peaks included)."""
        with self.lock:
            st = self._state
            return {
                "name": st.name,
                "audio": None if st.audio is None else asdict(st.audio),
                "peaks": np.round(self._peaks.astype(np.float64), 4).tolist(),
                "words": words_json(st.words),
                "words_from": st.words_from,
                "timeline": self.timeline_json,
                "versions": [asdict(v) for v in st.versions],
                "ground_truth": st.ground_truth,
                "settings": asdict(st.settings),
                "revision": st.revision,
            }

    def read_audio(self) -> tuple[np.ndarray, int]:
        """``(samples (S,) float32, sample rate)`` of ``audio.wav``.

        Raises:
            UserError: the project has no audio.
        """
        with self.lock:
            if self._state.audio is None:
                raise UserError("the project has no audio yet (upload audio or pick a clip)")
            audio, sr = sf.read(self.audio_path, dtype="float32", always_2d=True)
        return audio.mean(axis=1), int(sr)

    # -- changes --------------------------------------------------------------------------
    def set_audio(self, audio: np.ndarray, sample_rate: int, file: str, source: str) -> int:
        """Store new speech: ``audio.wav`` replaced, words and ground truth cleared, the
        timeline and the versions kept.

        Args:
            audio: ``(S,)`` mono samples at ``sample_rate``.
            sample_rate: Hz.
            file: the name to show (the uploaded file's name).
            source: ``"upload"`` or ``"clip:<id>"``.

        Returns:
            The new revision.
        """
        with self.lock:
            self._store_audio(audio, sample_rate, file, source)
            return self._changed()

    def _store_audio(self, audio: np.ndarray, sample_rate: int, file: str, source: str) -> None:
        audio = np.asarray(audio, np.float32).reshape(-1)

        def write(fh) -> None:
            buf = io.BytesIO()
            sf.write(buf, np.clip(audio, -1.0, 1.0), sample_rate, format="WAV", subtype="PCM_16")
            fh.write(buf.getvalue())

        atomic_write(self.audio_path, write)
        st = self._state
        st.audio = AudioInfo(file, round(len(audio) / sample_rate, 6), int(sample_rate), source)
        st.words, st.words_from = [], "none"
        self._clear_ground_truth()
        self._peaks = waveform_peaks(audio, sample_rate)

    def _clear_ground_truth(self) -> None:
        self._state.ground_truth = False
        self.ground_truth_path.unlink(missing_ok=True)

    def set_words(self, words: Sequence[WordTiming], words_from: str) -> int:
        """Replace the transcript; returns the new revision."""
        with self.lock:
            self._state.words = list(words)
            self._state.words_from = words_from
            return self._changed()

    def check_timeline(self, data: object, source: str = "timeline") -> Timeline:
        """``data`` parsed as a timeline JSON object.

        Raises:
            UserError: one line naming ``source``, the entry and the problem.
        """
        return parse_timeline(data, source, self.schema)

    def set_timeline(self, data: object, backup: bool = False) -> int:
        """Validate and save the timeline (``timeline.json``); nothing is saved when invalid.

        Args:
            data: the timeline JSON object.
            backup: first keep the current timeline as ``timeline.bak.json`` (when a clip load
                or an import replaces it rather than an edit).

        Returns:
            The new revision.

        Raises:
            UserError: an invalid timeline (one line).
        """
        self.check_timeline(data)
        with self.lock:
            self._store_timeline(data, backup)  # type: ignore[arg-type]
            return self._changed()

    def _store_timeline(self, data: Mapping, backup: bool) -> None:
        old = self._timeline
        if backup and (old["intervals"] or old["words"] or old["defaults"]):
            atomic_write_json(self.root / TIMELINE_BACKUP, old)
        self._timeline = normalized_timeline_json(data)
        self._write_timeline()

    def set_settings(self, settings: Settings) -> int:
        """Replace the generation settings (checked by the caller); returns the new revision."""
        with self.lock:
            self._state.settings = settings
            return self._changed()

    def load_clip(
        self,
        audio: np.ndarray,
        sample_rate: int,
        clip_id: str,
        words: Sequence[WordTiming],
        timeline: dict,
        ground_truth: tuple[np.ndarray, float, np.ndarray | None],
        speaker: str | None = None,
    ) -> int:
        """Replace audio, words, timeline and ground truth by a corpus clip's (one change; the
        timeline before it is kept as ``timeline.bak.json``); with ``speaker`` (the clip's
        speaker, when the model knows it) the settings' speaker becomes it.

        Args:
            audio: ``(S,)`` mono samples at ``sample_rate``.
            sample_rate: Hz.
            clip_id: the clip.
            words: its transcript.
            timeline: its labels as a timeline JSON object.
            ground_truth: ``(positions (T, J, 3), fps, labels (G, T) | None)`` of its motion.
            speaker: the speaker to generate as, or None to keep the settings' speaker.

        Returns:
            The new revision.
        """
        self.check_timeline(timeline, f"clip {clip_id}")
        positions, fps, labels = ground_truth
        with self.lock:
            self._store_audio(audio, sample_rate, f"{clip_id}/audio.wav", f"clip:{clip_id}")
            save_motion_npz(
                self.ground_truth_path, positions, fps, labels, words, {"clip": clip_id}
            )
            st = self._state
            st.ground_truth = True
            st.words, st.words_from = list(words), "clip"
            self._store_timeline(timeline, backup=True)
            if speaker is not None:
                st.settings = replace(st.settings, speaker=speaker)
            return self._changed()

    def snapshot(self, name: str | None) -> GenerationInputs:
        """What a generation started now uses.

        Raises:
            UserError: no audio yet.
        """
        with self.lock:
            st = self._state
            if st.audio is None:
                raise UserError("the project has no audio yet (upload audio or pick a clip)")
            data = self.timeline_json
            return GenerationInputs(
                audio_path=self.audio_path,
                audio_file=st.audio.file,
                words=tuple(st.words),
                words_from=st.words_from,
                timeline_json=data,
                timeline=self.check_timeline(data),
                settings=st.settings,
                name=name,
            )

    def add_version(
        self,
        inputs: GenerationInputs,
        positions: np.ndarray,
        fps: float,
        labels: np.ndarray,
        speaker: str,
    ) -> VersionInfo:
        """Save a generated motion as a new version (the next id: ``v1``, ``v2``, ...).

        Args:
            inputs: the snapshot it was generated from.
            positions: ``(T, J, 3)`` joint positions.
            fps: frame rate.
            labels: ``(G, T)`` the label table the model received.
            speaker: the resolved speaker name.

        Returns:
            The new version's entry.
        """
        s = inputs.settings
        with self.lock:
            number = self._state.next_version
            info = VersionInfo(
                id=f"v{number}",
                name=inputs.name or f"version {number}",
                created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                seed=s.seed,
                temperature=s.temperature,
                speaker=speaker,
                frames=int(len(positions)),
                timeline=inputs.timeline_json,
                words_from=inputs.words_from,
                audio=inputs.audio_file,
            )
            extra = {
                "seed": s.seed,
                "speaker": speaker,
                "temperature": s.temperature,
                "words_from": inputs.words_from,
                "audio": inputs.audio_file,
                "name": info.name,
                "timeline": json.dumps(inputs.timeline_json, ensure_ascii=False),
            }
            path = self.versions_dir / f"{info.id}.npz"
            save_motion_npz(path, positions, fps, labels, inputs.words, extra, schema=self.schema)
            self._state.versions.append(info)
            self._state.next_version = number + 1
            self._changed()
        return info

    def rename_version(self, vid: str, name: str) -> int:
        """Rename a version; returns the new revision (raises NotFoundError)."""
        with self.lock:
            old = self.version(vid)
            self._state.versions = [
                replace(v, name=name) if v.id == old.id else v for v in self._state.versions
            ]
            return self._changed()

    def delete_version(self, vid: str) -> int:
        """Delete a version's entry and file; returns the new revision (raises NotFoundError)."""
        with self.lock:
            old = self.version(vid)
            self._state.versions = [v for v in self._state.versions if v.id != old.id]
            self._changed()  # the entry goes first: a crash leaves a stray file, not a dead entry
            (self.versions_dir / f"{old.id}.npz").unlink(missing_ok=True)
            return self._state.revision
