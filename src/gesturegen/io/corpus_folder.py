"""The corpus folder format: one folder per clip, plus ``splits.json``.

Layout of a corpus directory::

    CORPUS/
      splits.json                 {clip_id: "train" | "val" | "test"}
      <clip_id>/
        motion.npz                positions (T,53,3) float32, fps, joint_names, [confidence (T,53)]
        audio.wav                 16 kHz mono
        words.tsv                 start<TAB>end<TAB>word   (seconds)
        labels.tsv                group<TAB>start<TAB>end<TAB>value   (annotated clips only)
        meta.json                 {"speaker", "corpus", "language", "annotated",
                                   ["annotated_groups"], ...}

An annotated clip annotates every label group unless ``meta.json`` lists
``annotated_groups``: the groups it has annotations for (e.g. the tiers a SaGA recording has).
Any other group is *not given* (``-1`` in every frame), not "nothing" (``0``).

Writers go through a temporary name and rename, so a half-written clip never looks complete.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import soundfile as sf

from gesturegen.errors import UserError, one_line
from gesturegen.io.npz import numbers, read_npz, scalar
from gesturegen.labels import LabelError, load_schema
from gesturegen.records import Clip, LabelInterval, WordTiming
from gesturegen.skeleton import UPPER_BODY

SPLITS = ("train", "val", "test")
MAX_AUDIO_EXCESS_S = 0.5  # motion may be shorter than audio by at most this


def write_clip(corpus_dir: str | Path, clip: Clip) -> Path:
    """Write one clip folder atomically (temp folder, then rename). Returns its path."""
    corpus_dir = Path(corpus_dir)
    corpus_dir.mkdir(parents=True, exist_ok=True)
    final = corpus_dir / clip.clip_id
    tmp = corpus_dir / f".{clip.clip_id}.tmp{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    arrays = {
        "positions": np.asarray(clip.positions, np.float32),
        "fps": np.float32(clip.fps),
        "joint_names": np.asarray(UPPER_BODY.names),
    }
    if clip.confidence is not None:
        arrays["confidence"] = np.asarray(clip.confidence, np.float32)
    np.savez(tmp / "motion.npz", **arrays)
    sf.write(
        tmp / "audio.wav", np.asarray(clip.audio, np.float32), clip.sample_rate, subtype="PCM_16"
    )
    (tmp / "words.tsv").write_text(
        "".join(f"{w.start:.3f}\t{w.end:.3f}\t{w.word}\n" for w in clip.words), "utf-8"
    )
    if clip.labels is not None:
        (tmp / "labels.tsv").write_text(
            "".join(
                f"{iv.group}\t{iv.start:.3f}\t{iv.end:.3f}\t{iv.value}\n" for iv in clip.labels
            ),
            "utf-8",
        )
    meta = {
        "speaker": clip.speaker,
        "corpus": clip.corpus,
        "language": clip.language,
        "annotated": clip.annotated,
        **clip.extra_meta,
    }
    if clip.annotated and clip.annotated_groups is not None:
        meta["annotated_groups"] = list(clip.annotated_groups)
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True), "utf-8")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return final


def write_splits(corpus_dir: str | Path, splits: dict[str, str]) -> None:
    """Write ``splits.json`` atomically. Values must be train/val/test."""
    bad = {k: v for k, v in splits.items() if v not in SPLITS}
    if bad:
        raise ValueError(f"invalid split values: {bad}")
    path = Path(corpus_dir) / "splits.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(dict(sorted(splits.items())), indent=1), "utf-8")
    os.replace(tmp, path)


def read_splits(corpus_dir: str | Path) -> dict[str, str]:
    path = Path(corpus_dir) / "splits.json"
    if not path.is_file():
        raise FileNotFoundError(str(path))
    data = json.loads(path.read_text("utf-8"))
    return {str(k): str(v) for k, v in data.items()}


def list_clips(corpus_dir: str | Path) -> list[str]:
    """Clip ids (folder names) in sorted order; hidden/temporary folders are ignored."""
    root = Path(corpus_dir)
    return sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


class ClipError(UserError, ValueError):
    """A clip that fails validation; the message names the file and the problem (one line).

    A :class:`~gesturegen.errors.UserError` (the command line ends with exit code 2) and a
    ``ValueError`` (what callers have always caught).
    """


MAX_FPS = 10000.0
"""A motion frame rate above this is a corrupt number."""


def _read_lines(path: Path) -> list[str]:
    """The lines of a UTF-8 text file of the clip (a BOM is allowed)."""
    try:
        return path.read_bytes().decode("utf-8-sig").splitlines()
    except UnicodeDecodeError as exc:
        raise ClipError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ClipError(f"{path}: cannot read ({exc.strerror or exc})") from None


def _seconds(path: Path, n: int, parts: list[str]) -> tuple[float, float]:
    try:
        start, end = float(parts[0]), float(parts[1])
    except ValueError:
        raise ClipError(f"{path}:{n}: start/end are not numbers") from None
    if not (np.isfinite(start) and np.isfinite(end)):
        raise ClipError(
            f"{path}:{n}: start/end must be finite seconds, got {parts[0]!r}, {parts[1]!r}"
        )
    return start, end


def read_meta(path: Path) -> dict:
    """A clip's ``meta.json`` as a dict (UTF-8 JSON object).

    Raises:
        ClipError: undecodable, not valid JSON, or not an object (naming the file).
    """
    try:
        meta = json.loads("\n".join(_read_lines(path)))
    except json.JSONDecodeError as exc:
        raise ClipError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    except RecursionError:
        raise ClipError(f"{path}: JSON nested too deeply") from None
    if not isinstance(meta, dict):
        raise ClipError(f"{path}: not a JSON object")
    return meta


def read_words(path: Path) -> list[WordTiming]:
    words = []
    for n, line in enumerate(_read_lines(path), 1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) < 3:
            raise ClipError(f"{path}:{n}: expected start<TAB>end<TAB>word")
        start, end = _seconds(path, n, parts)
        if end < start:
            raise ClipError(f"{path}:{n}: word ends before it starts")
        words.append(WordTiming(start, end, parts[2].strip()))
    return words


def read_label_intervals(path: Path) -> list[LabelInterval]:
    out = []
    for n, line in enumerate(_read_lines(path), 1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) < 4:
            raise ClipError(f"{path}:{n}: expected group<TAB>start<TAB>end<TAB>value")
        start, end = _seconds(path, n, parts[1:3])
        if end < start:
            raise ClipError(f"{path}:{n}: interval ends before it starts")
        if start < -0.05:
            raise ClipError(f"{path}:{n}: interval starts before the clip ({start:.6g} s)")
        out.append(LabelInterval(parts[0].strip(), start, end, parts[3]))
    return out


def motion_arrays(
    path: Path, arrays: dict[str, np.ndarray]
) -> tuple[np.ndarray, float, np.ndarray | None]:
    """``(positions float32, fps, confidence float32 | None)`` from the arrays of a motion
    ``.npz`` (:func:`gesturegen.io.npz.read_npz`), checked: numeric, finite, a plausible fps.

    Raises:
        ClipError: a missing array, a non-numeric or non-finite array, a bad frame rate.
    """
    for key in ("positions", "fps"):
        if key not in arrays:
            raise ClipError(f"{path}: no {key!r} array")
    raw = arrays["positions"]
    if raw.dtype.kind in "biuf" and not np.isfinite(raw).all():
        raise ClipError(f"{path}: positions contain NaN or inf")
    try:
        positions = numbers(path, "positions", raw).astype(np.float32)
        fps = scalar(path, "fps", arrays["fps"], 0.0, MAX_FPS)
        conf = None
        if "confidence" in arrays:
            conf = numbers(path, "confidence", arrays["confidence"]).astype(np.float32)
    except UserError as exc:
        raise ClipError(str(exc)) from None
    if not np.isfinite(positions).all():  # finite float64 that overflows float32
        raise ClipError(f"{path}: positions too large for float32")
    return positions, fps, conf


def read_clip(clip_dir: str | Path, validate: bool = True) -> Clip:
    """Read a clip folder. With ``validate`` raise :class:`ClipError` on any inconsistency."""
    d = Path(clip_dir)
    for name in ("motion.npz", "audio.wav", "words.tsv", "meta.json"):
        if not (d / name).is_file():
            raise ClipError(f"{d / name}: missing")
    meta = read_meta(d / "meta.json")
    try:
        arrays = read_npz(d / "motion.npz", ("positions", "fps"), ("confidence",))
    except UserError as exc:
        raise ClipError(str(exc)) from None
    positions, fps, confidence = motion_arrays(d / "motion.npz", arrays)
    try:
        audio, sr = sf.read(d / "audio.wav", dtype="float32", always_2d=True)
    except Exception as exc:  # soundfile raises its own LibsndfileError
        raise ClipError(f"{d / 'audio.wav'}: unreadable audio ({one_line(exc, 120)})") from None
    audio = audio.mean(axis=1)
    if not np.isfinite(audio).all():
        raise ClipError(f"{d / 'audio.wav'}: audio contains NaN or inf samples")
    words = read_words(d / "words.tsv")
    labels = None
    if (d / "labels.tsv").is_file():
        labels = read_label_intervals(d / "labels.tsv")
    elif meta.get("annotated"):
        raise ClipError(f"{d / 'labels.tsv'}: missing although meta.json says annotated")
    groups = read_annotated_groups(meta, d / "meta.json") if labels is not None else None
    extra = {k: v for k, v in meta.items() if k not in META_KEYS}
    clip = Clip(
        clip_id=d.name,
        positions=positions,
        fps=fps,
        audio=audio,
        sample_rate=int(sr),
        words=words,
        labels=labels,
        speaker=str(meta.get("speaker", "unknown")),
        corpus=str(meta.get("corpus", d.parent.name)),
        language=str(meta.get("language", "en")),
        confidence=confidence,
        extra_meta=extra,
        annotated_groups=groups,
    )
    if validate:
        validate_clip(clip, d)
    return clip


META_KEYS = ("speaker", "corpus", "language", "annotated", "annotated_groups")
"""``meta.json`` keys that are :class:`~gesturegen.records.Clip` fields (not ``extra_meta``)."""


def read_annotated_groups(meta: dict, where: Path) -> tuple[str, ...] | None:
    """``meta.json``'s ``annotated_groups`` as schema group names, or None (all groups)."""
    raw = meta.get("annotated_groups")
    if raw is None:
        return None
    if not isinstance(raw, list) or not all(isinstance(g, str) for g in raw):
        raise ClipError(f"{where}: annotated_groups must be a list of label group names")
    schema = load_schema()
    try:
        names = {schema.group(g).name for g in raw}
    except LabelError as exc:
        raise ClipError(f"{where}: annotated_groups: {exc}") from None
    return tuple(n for n in schema.names if n in names)


def validate_clip(clip: Clip, where: str | Path = "") -> None:
    """Raise :class:`ClipError` naming the file when the clip is inconsistent."""
    d = Path(where) if where else Path(clip.clip_id)
    pos = clip.positions
    if pos.ndim != 3 or pos.shape[1:] != (UPPER_BODY.n_joints, 3):
        raise ClipError(
            f"{d / 'motion.npz'}: positions must be (T, {UPPER_BODY.n_joints}, 3), got {pos.shape}"
        )
    if pos.shape[0] < 2:
        raise ClipError(f"{d / 'motion.npz'}: fewer than 2 frames")
    if not np.isfinite(pos).all():
        raise ClipError(f"{d / 'motion.npz'}: positions contain NaN or inf")
    if not clip.fps > 0:
        raise ClipError(f"{d / 'motion.npz'}: fps must be positive, got {clip.fps}")
    if clip.confidence is not None and clip.confidence.shape != pos.shape[:2]:
        raise ClipError(f"{d / 'motion.npz'}: confidence must be (T, {UPPER_BODY.n_joints})")
    if len(clip.audio) == 0:
        raise ClipError(f"{d / 'audio.wav'}: empty audio")
    motion_s = (pos.shape[0] - 1) / clip.fps
    if clip.duration - motion_s > MAX_AUDIO_EXCESS_S:
        raise ClipError(
            f"{d / 'motion.npz'}: motion ({motion_s:.2f} s) is shorter than audio "
            f"({clip.duration:.2f} s) by more than {MAX_AUDIO_EXCESS_S} s"
        )
    limit = max(clip.duration, motion_s) + 0.05
    for w in clip.words:
        if not (np.isfinite(w.start) and np.isfinite(w.end)):
            raise ClipError(f"{d / 'words.tsv'}: word {w.word!r} has a NaN or inf time")
        if w.start < -0.05 or w.end > limit or w.end < w.start:
            raise ClipError(
                f"{d / 'words.tsv'}: word {w.word[:40]!r} at {w.start:.6g}-{w.end:.6g} s "
                f"is outside the clip (0-{clip.duration:.2f} s)"
            )
    if clip.labels is not None:
        schema = load_schema()
        for iv in clip.labels:
            if not (np.isfinite(iv.start) and np.isfinite(iv.end)):
                raise ClipError(f"{d / 'labels.tsv'}: interval {iv.group} has a NaN or inf time")
            if iv.start < -0.05:
                raise ClipError(
                    f"{d / 'labels.tsv'}: interval {iv.group} starts before the clip "
                    f"({iv.start:.6g} s)"
                )
            try:
                schema.encode(iv.group, iv.value)
            except LabelError as exc:
                raise ClipError(f"{d / 'labels.tsv'}: {exc}") from None
            if iv.end < iv.start:
                raise ClipError(f"{d / 'labels.tsv'}: interval {iv.group} ends before it starts")


def iter_corpus(
    corpus_dir: str | Path, errors: list[str] | None = None
) -> Iterator[tuple[str, Clip]]:
    """Yield ``(split, clip)`` for every valid clip; invalid ones are appended to ``errors``.

    Clips missing from ``splits.json`` are reported as errors too.
    """
    root = Path(corpus_dir)
    splits = read_splits(root)
    for clip_id in list_clips(root):
        try:
            clip = read_clip(root / clip_id)
        except ClipError as exc:
            if errors is not None:
                errors.append(str(exc))
            continue
        split = splits.get(clip_id)
        if split is None:
            if errors is not None:
                errors.append(f"{root / 'splits.json'}: clip {clip_id} has no split")
            continue
        yield split, clip
