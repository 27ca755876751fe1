"""``study make``: turn condition motion folders into a study folder (design, stimuli, empty db).

A *condition* is a motion source given as ``NAME=PATH``:

* a folder of motion files ``<clip>.npz`` (as ``gesturegen generate`` writes them; the speech is
  the file's ``audio`` meta entry, relative to the file, or ``--audio-dir``);
* a corpus folder of clips ``<clip>/motion.npz`` + ``audio.wav`` (+ ``labels.tsv``), e.g. the
  motion capture itself;
* one ``.npz`` file (clip name: its stem, or its folder's name for a corpus ``motion.npz``).
  When *every* condition is a single file they all show the same clip.

The study compares the clips every condition has (or ``clips``; a named clip that a condition
lacks is an error). Every stimulus is rendered the same way (:mod:`gesturegen.study.stimuli`):
one frame rate (the lowest of the motions, others resampled to it), one camera, one audio file
per clip (the first condition's that has one), and stimuli shown together on one screen last
equally long (the shortest motion or speech among them). The folder is built next to ``DIR``
under a temporary name and renamed when complete.
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gesturegen.errors import UserError
from gesturegen.io.motion_file import load_motion_npz
from gesturegen.labels import UNANNOTATED, LabelSchema, load_schema
from gesturegen.runtime import portable_path
from gesturegen.skeleton import UPPER_BODY, resample
from gesturegen.study.design import build_design
from gesturegen.study.layout import (
    KEY_FILE,
    SOURCES_FILE,
    STIMULI_DIR,
    STUDY_FILE,
    TYPES,
    StudyDesign,
    StudyKey,
    open_db,
    write_json_atomic,
)
from gesturegen.study.stimuli import StudyCamera, render_stimulus

__all__ = ["MadeStudy", "ClipSource", "make_study", "resolve_condition", "describe_labels"]

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".mp3")
MIN_STIMULUS_S = 0.5  # a stimulus shorter than this is almost surely a broken input


@dataclass(frozen=True)
class ClipSource:
    """Where one condition's motion of one clip comes from.

    Attributes:
        motion: the motion ``.npz``.
        audio: the clip's speech, or None when the condition has none for it.
        labels_tsv: a corpus clip's ``labels.tsv`` (its annotations), or None.
    """

    motion: Path
    audio: Path | None = None
    labels_tsv: Path | None = None


@dataclass(frozen=True)
class MadeStudy:
    """What :func:`make_study` wrote.

    Attributes:
        path: the study folder.
        study_type: ``pairwise``, ``rating`` or ``match``.
        conditions: the compared conditions, in the order given.
        clips: the clips used.
        n_stimuli, n_trials, n_sequences: sizes of the design.
        trials_per_sequence: trials one rater answers (the longest sequence).
        fps: frame rate of every stimulus.
        seconds: total length of the stimulus videos.
    """

    path: Path
    study_type: str
    conditions: tuple[str, ...]
    clips: tuple[str, ...]
    n_stimuli: int
    n_trials: int
    n_sequences: int
    trials_per_sequence: int
    fps: float
    seconds: float

    def summary(self) -> str:
        """One line for the user."""
        return (
            f"wrote {self.path}: {self.study_type} study of {len(self.conditions)} conditions "
            f"({', '.join(self.conditions)}) on {_count(len(self.clips), 'clip')}; {self.n_stimuli} "
            f"stimuli ({self.seconds:.0f} s of video at {self.fps:g} fps), {self.n_sequences} "
            f"sequences of up to {self.trials_per_sequence} trials"
        )


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _audio_in(folder: Path, clip: str) -> Path | None:
    for suffix in AUDIO_SUFFIXES:
        if (folder / f"{clip}{suffix}").is_file():
            return folder / f"{clip}{suffix}"
    if (folder / clip / "audio.wav").is_file():
        return folder / clip / "audio.wav"
    return None


def _npz_source(path: Path, clip: str, audio_dir: Path | None) -> ClipSource:
    """A generated motion file: its speech from ``--audio-dir`` or from its ``audio`` meta."""
    audio = _audio_in(audio_dir, clip) if audio_dir is not None else None
    if audio is None:
        meta_audio = load_motion_npz(path).extra.get("audio")
        if isinstance(meta_audio, str) and meta_audio:
            candidate = Path(meta_audio)
            candidate = candidate if candidate.is_absolute() else path.parent / candidate
            if candidate.is_file():
                audio = candidate
    return ClipSource(path, audio)


def _corpus_source(clip_dir: Path) -> ClipSource:
    audio = clip_dir / "audio.wav"
    labels = clip_dir / "labels.tsv"
    return ClipSource(
        clip_dir / "motion.npz",
        audio if audio.is_file() else None,
        labels if labels.is_file() else None,
    )


def resolve_condition(
    name: str, path: str | Path, audio_dir: str | Path | None = None
) -> dict[str, ClipSource]:
    """The clips of one condition: clip name -> where its motion and speech are.

    Args:
        name: the condition's name (for messages).
        path: a folder of ``<clip>.npz``, a corpus folder of ``<clip>/motion.npz``, or one
            ``.npz``.
        audio_dir: a folder of ``<clip>.wav`` (or ``<clip>/audio.wav``) used before a motion
            file's own ``audio`` entry.

    Returns:
        Clip name -> :class:`ClipSource`, sorted by clip name.

    Raises:
        UserError: a missing path, a file that is not ``.npz``, a folder without motions, a clip
            given twice.
    """
    path = Path(path)
    adir = None if audio_dir is None else Path(audio_dir)
    if path.is_file():
        if path.suffix != ".npz":
            raise UserError(f"--condition {name}={path}: not a .npz motion file or a folder")
        if path.name == "motion.npz" and (path.parent / "audio.wav").is_file():
            return {path.parent.name: _corpus_source(path.parent)}
        return {path.stem: _npz_source(path, path.stem, adir)}
    if not path.is_dir():
        raise UserError(f"--condition {name}={path}: no such file or folder")
    out: dict[str, ClipSource] = {}
    for item in sorted(path.iterdir()):
        if item.name.startswith("."):
            continue
        if item.is_file() and item.suffix == ".npz":
            out[item.stem] = _npz_source(item, item.stem, adir)
        elif item.is_dir() and (item / "motion.npz").is_file():
            if item.name in out:
                raise UserError(f"--condition {name}={path}: clip {item.name!r} given twice")
            out[item.name] = _corpus_source(item)
    if not out:
        raise UserError(
            f"--condition {name}={path}: no motions in it (expected <clip>.npz files or "
            f"<clip>/motion.npz clip folders)"
        )
    return out


def _choose_clips(
    sources: Mapping[str, dict[str, ClipSource]],
    paths: Mapping[str, str | Path],
    clips: Sequence[str] | None,
) -> list[str]:
    if clips is not None:
        clips = [str(c).strip() for c in clips]
        if not clips or any(not c for c in clips):
            raise UserError("--clips: give clip names separated by commas")
        dup = sorted(c for c, n in Counter(clips).items() if n > 1)
        if dup:
            raise UserError(f"--clips: {', '.join(dup)} given more than once")
        for name, by_clip in sources.items():
            missing = [c for c in clips if c not in by_clip]
            if missing:
                raise UserError(
                    f"--condition {name}={paths[name]}: has no clip {', '.join(missing)} "
                    f"(it has {', '.join(sorted(by_clip)[:8])}"
                    f"{', ...' if len(by_clip) > 8 else ''})"
                )
        return clips
    common = set.intersection(*(set(c) for c in sources.values()))
    if not common:
        listed = "; ".join(f"{n}: {', '.join(sorted(c)[:4])}" for n, c in sources.items())
        raise UserError(f"the conditions have no clip in common ({listed})")
    return sorted(common)


@dataclass
class _Motion:
    positions: np.ndarray  # (T, J, 3) at the study's fps
    labels: np.ndarray | None  # (G, T0) at the file's own fps, None without annotations
    fps: float  # the file's own fps


def _load(source: ClipSource, schema: LabelSchema, with_labels: bool) -> _Motion:
    motion = load_motion_npz(source.motion)
    if motion.positions.shape[1:] != (UPPER_BODY.n_joints, 3):
        raise UserError(
            f"{source.motion}: has {motion.positions.shape[1]} joints, a study shows the "
            f"{UPPER_BODY.n_joints}-joint skeleton"
        )
    labels = None
    if with_labels:
        labels = _label_table(motion.labels, motion.label_groups, schema)
        if labels is None and source.labels_tsv is not None:
            from gesturegen.io.corpus_folder import read_clip
            from gesturegen.labels import rasterise

            clip = read_clip(source.labels_tsv.parent)
            labels = rasterise(
                clip.labels, clip.words, motion.n_frames, motion.fps, schema, clip.annotated_groups
            )
    return _Motion(motion.positions, labels, motion.fps)


def _label_table(
    labels: np.ndarray | None, groups: Sequence[str], schema: LabelSchema
) -> np.ndarray | None:
    """``(G, T)`` in the schema's row order, or None when nothing is annotated."""
    if labels is None or not (labels != UNANNOTATED).any():
        return None
    groups = list(groups) or list(schema.names)
    out = np.full((schema.n_groups, labels.shape[1]), UNANNOTATED, np.float32)
    for row, name in zip(labels, groups):
        if name in schema.names:
            out[schema.names.index(name)] = row
    return out


def _mode(values: np.ndarray, skip: tuple[int, ...] = ()) -> int | None:
    """The most frequent class id > 0 of ``values`` outside ``skip`` (ties: the lowest), or None."""
    ids = np.round(values[values > 0]).astype(np.int64)
    ids = ids[~np.isin(ids, skip)]
    if not len(ids):
        return None
    return int(np.bincount(ids).argmax())


DESCRIBED = (("hand_shape", "{}"), ("extent", "{} movements"))
"""The groups a hand's description names after its phrase, and how each reads."""


def describe_labels(table: np.ndarray, schema: LabelSchema | None = None) -> str:
    """A short English description of the dominant labels of a ``(G, T)`` label table.

    Per hand (right first): the most frequent gesture phrase and, over the frames of that hand's
    gestures, the most frequent hand shape and movement extent (SaGA's ``0``, "no value", is
    left out), e.g. ``"right hand: iconic gestures, C shape, large movements; left hand:
    rest"``. A hand gesturing in fewer than a tenth of the frames is at ``rest``.

    Args:
        table: ``(G, T)`` label table in the schema's row order (``-1`` unannotated).
        schema: the label schema (default: the packaged one).

    Returns:
        The description (one line).
    """
    schema = schema or load_schema()
    names = schema.names
    parts = []
    for hand in ("right", "left"):
        phrase_group = f"phrase_{hand}"
        phrase = table[names.index(phrase_group)] if phrase_group in names else None
        active = phrase > 0 if phrase is not None else np.zeros(table.shape[1], bool)
        if phrase is None or active.mean() < 0.1:
            parts.append(f"{hand} hand: rest")
            continue
        words = [f"{_gloss(schema, phrase_group, _mode(phrase[active]))} gestures"]
        for group, form in DESCRIBED:
            name = f"{group}_{hand}"
            if name not in names:
                continue
            no_value = tuple(c.id for c in schema.group(name).classes if c.name == "0")
            cls = _mode(table[names.index(name)][active], no_value)
            if cls is not None:
                words.append(form.format(_gloss(schema, name, cls)))
        parts.append(f"{hand} hand: {', '.join(words)}")
    return "; ".join(parts)


def _gloss(schema: LabelSchema, group: str, cls: int | None) -> str:
    if cls is None:
        return "unspecified"
    classes = schema.group(group).classes
    return classes[cls - 1].gloss if 1 <= cls <= len(classes) else "unspecified"


def _descriptions(
    motions: Mapping[str, Mapping[str, _Motion]], clips: Sequence[str], schema: LabelSchema
) -> dict[str, tuple[str, str]]:
    """``"<condition>/<clip>" -> (true, foil)``: the foil is the next clip's different one."""
    out: dict[str, tuple[str, str]] = {}
    for cond, by_clip in motions.items():
        text = {}
        for clip in clips:
            table = by_clip[clip].labels
            if table is None:  # the condition has none: the other conditions' table of the clip
                table = next(
                    (m[clip].labels for m in motions.values() if m[clip].labels is not None), None
                )
            if table is None:
                raise UserError(
                    f"--control: clip {clip!r} has no label table in any condition (generate "
                    f"with --labels, or use an annotated corpus clip)"
                )
            text[clip] = describe_labels(table, schema)
        for i, clip in enumerate(clips):
            foil = next(
                (
                    text[clips[(i + d) % len(clips)]]
                    for d in range(1, len(clips))
                    if text[clips[(i + d) % len(clips)]] != text[clip]
                ),
                None,
            )
            if foil is not None:
                out[f"{cond}/{clip}"] = (text[clip], foil)
    if not out:
        raise UserError(
            "--control: every clip's labels give the same description, so no foil can be "
            "offered (choose clips whose labels differ)"
        )
    return out


def _stimulus_frames(
    design: StudyDesign,
    key: StudyKey,
    motion_frames: Mapping[str, int],
    audio_frames: Mapping[str, int],
) -> dict[str, int]:
    """Frames of every stimulus: stimuli shown on one screen get the same length.

    A stimulus lasts ``min(shortest motion of its clip, its speech)``; every group of stimuli
    linked by sharing trials then takes its group's shortest length.
    """
    parent = {sid: sid for sid in key.stimuli}

    def find(s: str) -> str:
        while parent[s] != s:
            parent[s] = parent[parent[s]]
            s = parent[s]
        return s

    for trial in design.trials.values():
        for other in trial.stimuli[1:]:
            parent[find(other)] = find(trial.stimuli[0])
    base = {
        sid: min(motion_frames[sk.clip], audio_frames[sk.audio_clip])
        for sid, sk in key.stimuli.items()
    }
    group_min: dict[str, int] = {}
    for sid, n in base.items():
        root = find(sid)
        group_min[root] = min(group_min.get(root, n), n)
    return {sid: group_min[find(sid)] for sid in key.stimuli}


def _audio_seconds(path: Path) -> float:
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except Exception as exc:  # soundfile raises its own LibsndfileError
        raise UserError(f"{path}: unreadable audio ({' '.join(str(exc).split())})") from None
    return float(info.frames) / float(info.samplerate)


def _check_target(out_dir: Path) -> None:
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise UserError(f"{out_dir}: already exists and is not empty (choose a new folder)")


def make_study(
    out_dir: str | Path,
    study_type: str,
    conditions: Mapping[str, str | Path],
    clips: Sequence[str] | None = None,
    *,
    seed: int = 0,
    audio_dir: str | Path | None = None,
    control: bool = False,
    checks_per_sequence: int = 2,
    n_sequences: int | None = None,
    progress: bool = True,
) -> MadeStudy:
    """Write a complete study folder (:mod:`gesturegen.study.layout`) at ``out_dir``.

    Args:
        out_dir: the study folder to create (must not exist, or be empty).
        study_type: ``pairwise``, ``rating`` or ``match``.
        conditions: condition name -> motion folder, corpus folder or ``.npz`` file, in the
            order the user gave them.
        clips: the clips to use (default: every clip all conditions have).
        seed: seed of the design's randomisation.
        audio_dir: a folder of ``<clip>.wav`` for motion files whose ``audio`` entry is missing
            or moved.
        control: ``match`` only: add control trials "which of two label descriptions does this
            gesture show?" built from each clip's label table.
        checks_per_sequence: attention checks per sequence.
        n_sequences: sequences of the design (default: one balanced set).
        progress: show a progress bar while rendering.

    Returns:
        What was written.

    Raises:
        UserError: an unknown type, a non-empty ``out_dir``, a missing or unreadable motion or
            audio, a named clip missing from a condition, clips without speech, ``control``
            outside ``match`` or without label tables.
    """
    out_dir = Path(out_dir)
    if study_type not in TYPES:
        raise UserError(f"--type {study_type!r}: unknown (use one of {', '.join(TYPES)})")
    if control and study_type != "match":
        raise UserError(f"--control: only for --type match, not {study_type}")
    if not conditions:
        raise UserError("study make: give at least one --condition NAME=PATH")
    _check_target(out_dir)
    if audio_dir is not None and not Path(audio_dir).is_dir():
        raise UserError(f"--audio-dir {audio_dir}: no such folder")
    sources = {name: resolve_condition(name, p, audio_dir) for name, p in conditions.items()}
    if clips is None and len(sources) > 1 and all(Path(p).is_file() for p in conditions.values()):
        first = next(iter(next(iter(sources.values()))))  # one file each: one shared clip
        sources = {n: {first: next(iter(s.values()))} for n, s in sources.items()}
    clip_names = _choose_clips(sources, conditions, clips)
    audio: dict[str, Path] = {}
    for clip in clip_names:
        found = next((s[clip].audio for s in sources.values() if s[clip].audio), None)
        if found is None:
            raise UserError(
                f"clip {clip!r}: no speech found in any condition (motion files need an 'audio' "
                f"entry, or give --audio-dir with {clip}.wav)"
            )
        audio[clip] = found

    schema = load_schema()
    loaded = {
        name: {clip: _load(by_clip[clip], schema, control) for clip in clip_names}
        for name, by_clip in sources.items()
    }
    fps = min(m.fps for by_clip in loaded.values() for m in by_clip.values())
    for by_clip in loaded.values():
        for m in by_clip.values():
            m.positions = resample(m.positions, m.fps, fps).astype(np.float32)
    descriptions = _descriptions(loaded, clip_names, schema) if control else None

    design, key = build_design(
        study_type,
        list(conditions),
        clip_names,
        seed=seed,
        n_sequences=n_sequences,
        checks_per_sequence=checks_per_sequence,
        descriptions=descriptions,
    )
    motion_frames = {c: min(len(loaded[n][c].positions) for n in loaded) for c in clip_names}
    audio_frames = {c: int(np.floor(_audio_seconds(audio[c]) * fps + 1e-6)) for c in clip_names}
    frames = _stimulus_frames(design, key, motion_frames, audio_frames)
    short = [sid for sid, n in frames.items() if n < MIN_STIMULUS_S * fps]
    if short:
        sk = key.stimuli[short[0]]
        raise UserError(
            f"clip {sk.clip!r} (speech of {sk.audio_clip!r}): shorter than {MIN_STIMULUS_S} s "
            f"in some condition or its audio"
        )
    camera = StudyCamera.fit([m.positions for by_clip in loaded.values() for m in by_clip.values()])

    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / STIMULI_DIR).mkdir(parents=True)
        for sid in tqdm(
            sorted(key.stimuli), desc="render stimuli", unit="video", disable=not progress
        ):
            sk = key.stimuli[sid]
            rel = Path(design.stimuli[sid])
            if rel.parent != Path(STIMULI_DIR) or rel.suffix != ".mp4":
                raise ValueError(f"stimulus {sid}: file {rel} is not stimuli/<id>.mp4")
            cond = sk.condition if sk.condition in loaded else key.conditions[0]
            render_stimulus(
                tmp / rel,
                loaded[cond][sk.clip].positions,
                fps,
                audio[sk.audio_clip],
                n_frames=frames[sid],
                frozen=sk.kind == "frozen",
                camera=camera,
            )
        write_json_atomic(tmp / STUDY_FILE, design.to_json())
        write_json_atomic(tmp / KEY_FILE, key.to_json())
        write_json_atomic(
            tmp / SOURCES_FILE,
            _sources_json(out_dir, conditions, sources, clip_names, audio, fps, frames),
        )
        open_db(tmp).close()
        _check_target(out_dir)  # nobody wrote there meanwhile
        if out_dir.exists():
            out_dir.rmdir()
        os.replace(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    lengths = list(frames.values())
    return MadeStudy(
        path=out_dir,
        study_type=study_type,
        conditions=tuple(conditions),
        clips=tuple(clip_names),
        n_stimuli=len(key.stimuli),
        n_trials=len(design.trials),
        n_sequences=len(design.sequences),
        trials_per_sequence=max(len(s) for s in design.sequences),
        fps=float(fps),
        seconds=float(sum(lengths) / fps),
    )


def _sources_json(
    out_dir: Path,
    conditions: Mapping[str, str | Path],
    sources: Mapping[str, dict[str, ClipSource]],
    clips: Sequence[str],
    audio: Mapping[str, Path],
    fps: float,
    frames: Mapping[str, int],
) -> dict:
    """Provenance: paths relative to the study folder (the folders can move together)."""

    def rel(p: Path | str) -> str:
        return portable_path(p, out_dir)

    return {
        "conditions": {n: rel(p) for n, p in conditions.items()},
        "motions": {n: {c: rel(sources[n][c].motion) for c in clips} for n in conditions},
        "audio": {c: rel(a) for c, a in audio.items()},
        "fps": float(fps),
        "frames": dict(sorted(frames.items())),
    }
