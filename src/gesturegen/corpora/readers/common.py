"""Shared pieces of the corpus readers: the import report, audio and word side files, splits.

Every reader turns some raw layout into the corpus folder format of
:mod:`gesturegen.io.corpus_folder` (one folder per clip + ``splits.json``) through
:func:`~gesturegen.io.corpus_folder.write_clip` and :func:`assign_splits`, so ``prepare`` has one
input path.

Audio conventions (all readers): audio is stored as 16 kHz mono. A ``.wav`` (or any file
soundfile reads) is resampled; a video (``.mp4``/``.mov``/``.mkv``/``.avi``) has its audio
extracted with the ffmpeg binary that ships with ``imageio_ffmpeg``. Audio longer than the
motion by more than :data:`~gesturegen.io.corpus_folder.MAX_AUDIO_EXCESS_S` is cut to the motion's
duration; a clip without any audio file gets silence of the motion's duration (``T / fps``).
"""

from __future__ import annotations

import logging
import os
import random
import subprocess
import tempfile
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf
from tqdm import tqdm

from gesturegen.data.features.audio import checked_resample, read_audio_file
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import SPLITS, read_splits, validate_clip, write_clip, write_splits
from gesturegen.records import Clip, WordTiming

log = logging.getLogger(__name__)

SAMPLE_RATE = 16000
"""Sample rate of every audio file the readers write."""

DEFAULT_FPS_OUT = 15.0
"""Readers resample motion to the model rate; ``fps_out=None`` keeps the source rate."""

VIDEO_EXTS = (".mp4", ".mov", ".mkv", ".avi", ".m4v", ".webm")
AUDIO_EXTS = (".wav", ".flac", ".ogg", ".mp3")
WORD_EXTS = (".TextGrid", ".textgrid", ".json", ".tsv", ".vtt", ".words.tsv")

DEFAULT_SPLIT_RATIOS = (0.84, 0.08, 0.08)
"""train/val/test shares by recording (the paper's SaGA split: 21/2/2 videos)."""


@dataclass
class ImportReport:
    """What an import did: clips written, clips skipped with a reason, free-form notes.

    ``stats`` holds reader-specific counters (e.g. the SaGA lexicon coverage).
    """

    written: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)

    def skip(self, item: str, reason: str) -> None:
        log.debug("skipped %s: %s", item, reason)
        self.skipped.append((item, reason))

    def note(self, text: str) -> None:
        log.debug("%s", text)
        self.notes.append(text)

    def merge(self, other: ImportReport) -> None:
        self.written += other.written
        self.skipped += other.skipped
        self.notes += other.notes
        for k, v in other.stats.items():
            self.stats[k] = self.stats.get(k, 0.0) + v

    def lines(self) -> list[str]:
        """Human-readable summary, one item per line."""
        out = [f"written {len(self.written)} clip(s)"]
        out += [f"  skipped {item}: {reason}" for item, reason in self.skipped]
        out += [f"  note: {n}" for n in self.notes]
        return out


# ----------------------------------------------------------------------------- audio


def _ffmpeg_audio(path: Path, sample_rate: int) -> np.ndarray:
    try:
        import imageio_ffmpeg
    except ImportError:  # pragma: no cover - a core dependency
        raise UserError(f"{path}: reading audio from video needs imageio-ffmpeg") from None
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    fd, tmp = tempfile.mkstemp(suffix=".wav")
    os.close(fd)
    try:
        cmd = [
            exe,
            "-nostdin",
            "-v",
            "error",
            "-y",
            "-i",
            str(path),
            "-vn",
            "-ac",
            "1",
            "-ar",
            str(sample_rate),
            "-f",
            "wav",
            tmp,
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            msg = (proc.stderr.strip().splitlines() or ["ffmpeg failed"])[-1]
            raise UserError(f"{path}: cannot extract audio ({msg})")
        audio, _ = sf.read(tmp, dtype="float32", always_2d=True)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return audio.mean(axis=1)


def load_audio_file(path: str | Path, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """Mono float32 ``(S,)`` at ``sample_rate`` from an audio file or a video's sound track.

    Raises:
        UserError: missing, unreadable, empty or non-finite audio (message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: audio file not found")
    if path.suffix.lower() in VIDEO_EXTS:
        audio, sr = _ffmpeg_audio(path, sample_rate), sample_rate
        if audio.size == 0:
            raise UserError(f"{path}: empty audio (no samples)")
        if not np.isfinite(audio).all():
            raise UserError(f"{path}: audio contains NaN or inf samples")
    else:
        audio, sr = read_audio_file(path)
    return checked_resample(path, audio, sr, sample_rate)


def fit_audio(
    audio: np.ndarray | None,
    n_frames: int,
    fps: float,
    sample_rate: int = SAMPLE_RATE,
    report: ImportReport | None = None,
    what: str = "",
) -> np.ndarray:
    """Audio ``(S,)`` matched to a motion of ``n_frames`` at ``fps``.

    ``None`` gives silence of ``n_frames / fps`` seconds. Audio longer than the motion by
    more than half a second is cut to ``n_frames / fps`` (a note says so).
    """
    n_motion = int(round(n_frames / fps * sample_rate))
    if audio is None:
        return np.zeros(max(n_motion, 1), np.float32)
    audio = np.asarray(audio, np.float32)
    motion_s = (n_frames - 1) / fps
    if len(audio) / sample_rate - motion_s > 0.5:
        if report is not None:
            report.note(
                f"{what}: audio ({len(audio) / sample_rate:.2f} s) cut to the motion's "
                f"{n_frames / fps:.2f} s"
            )
        audio = audio[:n_motion]
    return audio


def find_side_file(stem: str, folders: Sequence[Path], exts: Sequence[str]) -> Path | None:
    """The first ``folder/stem + ext`` that exists (folders, then extensions, in order)."""
    for folder in folders:
        for ext in exts:
            p = Path(folder) / f"{stem}{ext}"
            if p.is_file():
                return p
    return None


def find_audio(stem: str, folders: Sequence[Path]) -> Path | None:
    """Same-stem audio (``.wav`` first), else a same-stem video, in ``folders``."""
    return find_side_file(stem, folders, AUDIO_EXTS) or find_side_file(
        stem, folders, VIDEO_EXTS + tuple(f".mov{e}" for e in VIDEO_EXTS)
    )


def read_side_words(stem: str, folders: Sequence[Path]) -> tuple[list[WordTiming], Path | None]:
    """Words from a same-stem TextGrid / Gentle JSON / TSV / WebVTT file, else ``[]``."""
    from gesturegen.io.word_timings import read_word_timings

    path = find_side_file(stem, folders, WORD_EXTS)
    if path is None:
        return [], None
    return read_word_timings(path), path


def clip_words(
    words: Iterable[WordTiming], duration: float, report: ImportReport | None = None, what: str = ""
) -> list[WordTiming]:
    """Words inside ``[0, duration]``; words reaching past the end are cut, later ones dropped."""
    out, dropped = [], 0
    for w in words:
        if w.start >= duration:
            dropped += 1
            continue
        out.append(WordTiming(max(0.0, w.start), min(w.end, duration), w.word))
    if dropped and report is not None:
        report.note(f"{what}: {dropped} word(s) after the end of the motion dropped")
    return out


def sanitize_id(name: str) -> str:
    """A clip id usable as a folder name (letters, digits, ``-``, ``_``, ``.``)."""
    out = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._")
    return out or "clip"


# ----------------------------------------------------------------------------- splits


def draw_splits(
    recordings: Sequence[str],
    seed: int = 0,
    ratios: tuple[float, float, float] = DEFAULT_SPLIT_RATIOS,
) -> dict[str, str]:
    """Recording -> split with a seeded shuffle.

    With at least three recordings val and test get ``max(1, round(share * n))`` each; with
    fewer everything is train. The draw depends only on the sorted names and the seed.
    """
    names = sorted(set(recordings))
    rng = random.Random(seed)
    rng.shuffle(names)
    n = len(names)
    if n < 3:
        return {r: "train" for r in names}
    n_val = max(1, int(round(ratios[1] * n)))
    n_test = max(1, int(round(ratios[2] * n)))
    n_val, n_test = min(n_val, n - 2), min(n_test, n - 1 - min(n_val, n - 2))
    out = {}
    for k, r in enumerate(names):
        out[r] = "val" if k < n_val else "test" if k < n_val + n_test else "train"
    return out


def assign_splits(
    out_dir: str | Path,
    clip_recordings: dict[str, str],
    seed: int = 0,
    ratios: tuple[float, float, float] = DEFAULT_SPLIT_RATIOS,
    report: ImportReport | None = None,
    given: dict[str, str] | None = None,
) -> dict[str, str]:
    """Write ``splits.json`` for ``clip id -> recording`` (all clips of a recording together).

    An existing ``splits.json`` in ``out_dir`` is kept: its entries are never re-drawn. Clips
    it lacks take the split of another clip of the same recording if there is one, then the
    split in ``given`` (e.g. a source corpus's own splits), else a split drawn for their
    recording with :func:`draw_splits`.

    Returns:
        The full clip id -> split mapping that was written.
    """
    out_dir = Path(out_dir)
    existing: dict[str, str] = {}
    if (out_dir / "splits.json").is_file():
        existing = read_splits(out_dir)
        bad = {k: v for k, v in existing.items() if v not in SPLITS}
        if bad:
            raise UserError(f"{out_dir / 'splits.json'}: invalid split values {bad}")
    splits = dict(existing)
    by_rec: dict[str, str] = {}
    for cid, rec in clip_recordings.items():
        if cid in existing:
            by_rec.setdefault(rec, existing[cid])
    new = [c for c in clip_recordings if c not in splits]
    undecided = sorted(
        {
            clip_recordings[c]
            for c in new
            if clip_recordings[c] not in by_rec and not (given and c in given)
        }
    )
    drawn = draw_splits(undecided, seed, ratios)
    for cid in new:
        rec = clip_recordings[cid]
        if rec in by_rec:
            splits[cid] = by_rec[rec]
        elif given and cid in given:
            splits[cid] = given[cid]
        else:
            splits[cid] = drawn[rec]
    write_splits(out_dir, splits)
    if report is not None:
        counts = Counter(splits[c] for c in clip_recordings)
        kept = len(clip_recordings) - len(new)
        report.note(
            "splits: "
            + ", ".join(f"{s} {counts.get(s, 0)}" for s in SPLITS)
            + (f" ({kept} kept from the existing splits.json)" if kept else "")
        )
    return splits


def import_motion_files(
    src: str | Path,
    out: str | Path,
    *,
    suffix: str,
    desc: str,
    load: Callable[[Path], tuple[np.ndarray, np.ndarray, float, dict]],
    side_folders: Callable[[Path], Sequence[Path]],
    speaker_of: Callable[[Path], str],
    corpus: str,
    split_seed: int = 0,
    progress: bool = True,
) -> ImportReport:
    """The loop shared by the mocap importers: one motion file = one clip = one recording.

    Finds every ``*suffix`` file under ``src``, loads its motion with ``load(path) ->
    (positions (T,53,3), confidence (T,53), fps, extra meta)``, attaches the same-stem audio
    (silence when there is none) and word file found in ``side_folders(path)``, validates and
    writes each clip atomically, skips bad files with the reason, and draws the splits by
    recording (an existing ``splits.json`` is kept).
    """
    src, out = Path(src), Path(out)
    if not src.exists():
        raise UserError(f"{src}: not found")
    files = [src] if src.is_file() else sorted(src.rglob(f"*{suffix}"))
    if not files:
        raise UserError(f"{src}: no {suffix} files found")
    report = ImportReport()
    recordings: dict[str, str] = {}
    for path in tqdm(files, desc=desc, unit="file", disable=not progress):
        cid = sanitize_id(path.stem)
        if cid in recordings:  # same stem in another folder
            cid = sanitize_id(f"{path.parent.name}_{path.stem}")
        folders = side_folders(path)
        try:
            positions, conf, fps, extra = load(path)
            n_frames = positions.shape[0]
            audio_path = find_audio(path.stem, folders)
            audio = load_audio_file(audio_path) if audio_path else None
            audio = fit_audio(audio, n_frames, fps, SAMPLE_RATE, report, cid)
            words, words_path = read_side_words(path.stem, folders)
            words = clip_words(
                words, max(len(audio) / SAMPLE_RATE, (n_frames - 1) / fps), report, cid
            )
            clip = Clip(
                clip_id=cid,
                positions=positions,
                fps=fps,
                audio=audio,
                sample_rate=SAMPLE_RATE,
                words=words,
                labels=None,
                speaker=speaker_of(path),
                corpus=corpus,
                language="en",
                confidence=conf,
                extra_meta={
                    "source": path.name,
                    "audio": audio_path.name if audio_path else "silence",
                    "words": words_path.name if words_path else None,
                    **extra,
                },
            )
            validate_clip(clip, out / cid)
        except (UserError, ValueError) as exc:
            report.skip(path.name, str(exc))
            continue
        write_clip(out, clip)
        report.written.append(cid)
        recordings[cid] = cid
        if audio_path is None:
            report.note(f"{cid}: no audio found for {path.name}; wrote silence")
    if recordings:
        assign_splits(out, recordings, split_seed, report=report)
    return report
