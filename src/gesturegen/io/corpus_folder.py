"""The corpus folder format: one folder per clip, plus ``splits.json``.

Layout of a corpus directory::

    CORPUS/
      splits.json                 {clip_id: "train" | "val" | "test"}
      <clip_id>/
        motion.npz                positions (T,53,3) float32, fps, joint_names, [confidence (T,53)]
        audio.wav                 16 kHz mono
        words.tsv                 start<TAB>end<TAB>word   (seconds)
        labels.tsv                group<TAB>start<TAB>end<TAB>value   (annotated clips only)
        meta.json                 {"speaker", "corpus", "language", "annotated", ...}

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


class ClipError(ValueError):
    """A clip that fails validation; the message names the file and the problem."""


def read_words(path: Path) -> list[WordTiming]:
    words = []
    for n, line in enumerate(path.read_text("utf-8").splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) < 3:
            raise ClipError(f"{path}:{n}: expected start<TAB>end<TAB>word")
        try:
            words.append(WordTiming(float(parts[0]), float(parts[1]), parts[2].strip()))
        except ValueError:
            raise ClipError(f"{path}:{n}: start/end are not numbers") from None
    return words


def read_label_intervals(path: Path) -> list[LabelInterval]:
    out = []
    for n, line in enumerate(path.read_text("utf-8").splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) < 4:
            raise ClipError(f"{path}:{n}: expected group<TAB>start<TAB>end<TAB>value")
        try:
            out.append(LabelInterval(parts[0].strip(), float(parts[1]), float(parts[2]), parts[3]))
        except ValueError:
            raise ClipError(f"{path}:{n}: start/end are not numbers") from None
    return out


def read_clip(clip_dir: str | Path, validate: bool = True) -> Clip:
    """Read a clip folder. With ``validate`` raise :class:`ClipError` on any inconsistency."""
    d = Path(clip_dir)
    for name in ("motion.npz", "audio.wav", "words.tsv", "meta.json"):
        if not (d / name).is_file():
            raise ClipError(f"{d / name}: missing")
    try:
        meta = json.loads((d / "meta.json").read_text("utf-8"))
    except json.JSONDecodeError as exc:
        raise ClipError(f"{d / 'meta.json'}: not valid JSON ({exc.msg})") from None
    try:
        with np.load(d / "motion.npz", allow_pickle=False) as z:
            positions = np.asarray(z["positions"], np.float32)
            fps = float(z["fps"])
            confidence = np.asarray(z["confidence"], np.float32) if "confidence" in z else None
    except (KeyError, ValueError, OSError) as exc:
        raise ClipError(f"{d / 'motion.npz'}: unreadable ({exc})") from None
    try:
        audio, sr = sf.read(d / "audio.wav", dtype="float32", always_2d=True)
    except Exception as exc:  # soundfile raises its own LibsndfileError
        raise ClipError(f"{d / 'audio.wav'}: unreadable audio ({exc})") from None
    audio = audio.mean(axis=1)
    words = read_words(d / "words.tsv")
    labels = None
    if (d / "labels.tsv").is_file():
        labels = read_label_intervals(d / "labels.tsv")
    elif meta.get("annotated"):
        raise ClipError(f"{d / 'labels.tsv'}: missing although meta.json says annotated")
    extra = {
        k: v for k, v in meta.items() if k not in ("speaker", "corpus", "language", "annotated")
    }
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
    )
    if validate:
        validate_clip(clip, d)
    return clip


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
        if w.start < -0.05 or w.end > limit or w.end < w.start:
            raise ClipError(
                f"{d / 'words.tsv'}: word {w.word!r} at {w.start:.2f}-{w.end:.2f} s "
                f"is outside the clip (0-{clip.duration:.2f} s)"
            )
    if clip.labels is not None:
        schema = load_schema()
        for iv in clip.labels:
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
