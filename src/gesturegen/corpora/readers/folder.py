"""Existing corpus folders and generic clip folders -> a corpus (``gesturegen import folder``).

Two layouts are accepted:

1. **A corpus folder** (``SRC/splits.json`` or clip folders holding ``meta.json`` and
   ``motion.npz``): every clip is read with validation and written again (resampled to
   ``fps_out`` when given); invalid clips are reported and skipped. The source splits are
   kept for the clips that pass (unless ``OUT`` already has a ``splits.json``, which wins).
   Extra transcripts (``words.<lang>.tsv``) are copied.
2. **Generic clips**, either one folder per clip::

       SRC/<clip>/  motion.npz | <any>.npz | <any>.bvh,  <any>.wav (or a video),
                    [words: <any>.TextGrid | .json (Gentle) | .tsv | .vtt],
                    [labels.tsv], [meta.json: speaker, language, recording, ...]

   or flat files sharing a stem: ``SRC/<stem>.npz|.motion.npz|.bvh``, ``<stem>.wav``,
   ``<stem>.TextGrid|.json|.tsv|.vtt``, ``<stem>.labels.tsv``.

   A motion ``.npz`` is either ours (``positions (T, 53, 3)``, ``fps``, [``confidence``]) or
   SMPL-X (``poses (T, 165)``; read as BEAT2); a ``.bvh`` goes through the BVH joint maps.
   Without audio the clip gets silence. A clip with audio but no words file is transcribed
   offline (:mod:`gesturegen.data.transcription`, extra ``asr``; ``meta.json`` then says
   ``"words_from": "transcribed (<model>)"``); without the extra, or with ``transcribe=False``,
   it gets no words. Splits are drawn by ``meta.json`` ``recording`` (else by clip).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gesturegen.corpora.readers.common import (
    AUDIO_EXTS,
    DEFAULT_FPS_OUT,
    SAMPLE_RATE,
    VIDEO_EXTS,
    ImportReport,
    assign_splits,
    clip_words,
    fit_audio,
    load_audio_file,
    sanitize_id,
)
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import (
    META_KEYS,
    ClipError,
    list_clips,
    motion_arrays,
    read_annotated_groups,
    read_clip,
    read_label_intervals,
    read_meta,
    read_splits,
    validate_clip,
    write_clip,
)
from gesturegen.io.npz import read_npz
from gesturegen.records import Clip, WordTiming
from gesturegen.skeleton import UPPER_BODY, resample

_WORD_EXTS = (".textgrid", ".json", ".tsv", ".vtt")


def is_corpus_folder(path: Path) -> bool:
    """True for a corpus folder: ``splits.json`` or a clip folder with meta.json + motion.npz."""
    if (path / "splits.json").is_file():
        return True
    return any(
        (d / "meta.json").is_file() and (d / "motion.npz").is_file()
        for d in path.iterdir()
        if d.is_dir()
    )


def _resample_clip(clip: Clip, fps_out: float | None) -> Clip:
    if not fps_out or abs(clip.fps - fps_out) < 1e-9:
        return clip
    clip.positions = resample(clip.positions, clip.fps, fps_out)
    if clip.confidence is not None:
        clip.confidence = resample(clip.confidence, clip.fps, fps_out)
    clip.fps = float(fps_out)
    return clip


def _import_corpus(src: Path, out: Path, fps_out, split_seed, progress) -> ImportReport:
    report = ImportReport()
    try:
        given = read_splits(src)
    except (FileNotFoundError, ValueError):
        given = {}
        report.note(f"{src / 'splits.json'}: missing or unreadable; splits are drawn anew")
    recordings: dict[str, str] = {}
    for cid in tqdm(list_clips(src), desc="import folder", unit="clip", disable=not progress):
        try:
            clip = _resample_clip(read_clip(src / cid, validate=True), fps_out)
            validate_clip(clip, out / cid)
        except (ClipError, UserError, ValueError) as exc:
            report.skip(cid, str(exc))
            continue
        folder = write_clip(out, clip)
        for extra in (src / cid).glob("words.*.tsv"):
            shutil.copyfile(extra, folder / extra.name)
        report.written.append(cid)
        recordings[cid] = str(clip.extra_meta.get("recording", cid))
    if recordings:
        assign_splits(out, recordings, split_seed, report=report, given=given)
    return report


def _pick(files: list[Path], exts: tuple[str, ...]) -> Path | None:
    for ext in exts:
        for f in files:
            if f.name.lower().endswith(ext):
                return f
    return None


def _generic_items(src: Path) -> list[tuple[str, list[Path]]]:
    """``(clip id, candidate files)`` per clip: subfolders, then flat stems."""
    items = []
    for d in sorted(p for p in src.iterdir() if p.is_dir() and not p.name.startswith(".")):
        items.append((d.name, sorted(f for f in d.iterdir() if f.is_file())))
    flat = sorted(f for f in src.iterdir() if f.is_file())
    motions = [f for f in flat if f.suffix.lower() in (".npz", ".bvh")]
    for m in motions:
        stem = m.name[: -len(".motion.npz")] if m.name.endswith(".motion.npz") else m.stem
        items.append((stem, [f for f in flat if f.name.startswith(stem + ".")]))
    return items


def _load_motion(path: Path, fps_out: float | None):
    if path.suffix.lower() == ".bvh":
        from gesturegen.corpora.readers.bvh_mocap import load_bvh_motion

        positions, conf, fps, _ = load_bvh_motion(path, fps_out)
        return positions, conf, fps
    arrays = read_npz(path, (), ("positions", "fps", "confidence", "poses"))
    if "poses" in arrays and "positions" not in arrays:
        from gesturegen.corpora.readers.beat2 import load_smplx_motion

        return load_smplx_motion(path, fps_out)
    positions, fps, conf = motion_arrays(path, arrays)
    if positions.ndim != 3 or positions.shape[1:] != (UPPER_BODY.n_joints, 3):
        raise UserError(
            f"{path}: positions must be (T, {UPPER_BODY.n_joints}, 3), got {positions.shape}"
        )
    if fps_out and abs(fps - fps_out) > 1e-9:
        positions = resample(positions, fps, fps_out)
        conf = resample(conf, fps, fps_out) if conf is not None else None
        fps = float(fps_out)
    return positions, conf, fps


class _ClipTranscriber:
    """Transcribes clips without a words file, or says once why it cannot (extra missing)."""

    def __init__(self, enabled: bool, model_dir: str | Path | None, report: ImportReport):
        from gesturegen.data.transcription import asr_available, check_model_dir

        self.report = report
        self.model_dir = check_model_dir(model_dir) if enabled and model_dir else None
        self.enabled = enabled and (self.model_dir is not None or asr_available())
        self.missing_said = not enabled
        self.clips = self.words = 0
        self.seconds = 0.0
        self.model = ""

    def __call__(self, audio: np.ndarray) -> list[WordTiming] | None:
        """The words of ``(S,)`` audio at ``SAMPLE_RATE``; ``None`` when not transcribing."""
        if not self.enabled:
            if not self.missing_said:
                from gesturegen.data.transcription import INSTALL_HINT

                self.report.note(
                    "clips without a words file get no words: transcribing them needs the asr "
                    f"extra ({INSTALL_HINT})"
                )
                self.missing_said = True
            return None
        from gesturegen.data.transcription import transcribe

        transcript = transcribe(audio, SAMPLE_RATE, self.model_dir)
        self.clips += 1
        self.words += len(transcript.words)
        self.seconds += transcript.seconds
        self.model = transcript.model_name
        return transcript.words

    def finish(self) -> None:
        if self.clips:
            self.report.note(
                f"transcribed {self.clips} clip(s) without a words file: {self.words} words "
                f"with {self.model} in {self.seconds:.1f} s"
            )


def _import_generic(
    src, out, fps_out, speaker, split_seed, corpus, progress, transcribe, asr_model
) -> ImportReport:
    from gesturegen.io.word_timings import read_word_timings

    report = ImportReport()
    transcriber = _ClipTranscriber(transcribe, asr_model, report)
    recordings: dict[str, str] = {}
    for name, files in tqdm(
        _generic_items(src), desc="import folder", unit="clip", disable=not progress
    ):
        cid = sanitize_id(name)
        labels_file = _pick(files, ("labels.tsv",))
        meta_file = _pick(files, ("meta.json",))
        words_files = [f for f in files if f not in (labels_file, meta_file)]
        motion = _pick(files, (".motion.npz", "motion.npz", ".npz", ".bvh"))
        if motion is None:
            report.skip(name, "no motion file (.npz or .bvh)")
            continue
        try:
            positions, conf, fps = _load_motion(motion, fps_out)
            meta = read_meta(meta_file) if meta_file else {}
            audio_file = _pick(files, AUDIO_EXTS + VIDEO_EXTS)
            audio = load_audio_file(audio_file) if audio_file else None
            audio = fit_audio(audio, len(positions), fps, SAMPLE_RATE, report, cid)
            words_file = _pick(words_files, _WORD_EXTS)
            words = read_word_timings(words_file) if words_file else []
            labels = read_label_intervals(labels_file) if labels_file else None
            groups = read_annotated_groups(meta, meta_file) if labels is not None else None
            heard = transcriber(audio) if words_file is None and audio_file else None  # last
            words = heard if heard is not None else words
            words = clip_words(
                words, max(len(audio) / SAMPLE_RATE, (len(positions) - 1) / fps), report, cid
            )
            extra = {k: v for k, v in meta.items() if k not in META_KEYS}
            extra.update(
                {"source": motion.name, "audio": audio_file.name if audio_file else "silence"}
            )
            if heard is not None:
                extra["words_from"] = f"transcribed ({transcriber.model})"
            clip = Clip(
                clip_id=cid,
                positions=positions,
                fps=fps,
                audio=audio,
                sample_rate=SAMPLE_RATE,
                words=words,
                labels=labels,
                speaker=str(speaker or meta.get("speaker") or src.name or "unknown"),
                corpus=str(meta.get("corpus", corpus)),
                language=str(meta.get("language", "en")),
                confidence=conf,
                extra_meta=extra,
                annotated_groups=groups,
            )
            validate_clip(clip, out / cid)
        except (ClipError, UserError, ValueError, json.JSONDecodeError) as exc:
            report.skip(name, str(exc))
            continue
        write_clip(out, clip)
        report.written.append(cid)
        recordings[cid] = str(meta.get("recording", cid))
        if audio_file is None:
            report.note(f"{cid}: no audio file; wrote silence")
    transcriber.finish()
    if recordings:
        assign_splits(out, recordings, split_seed, report=report)
    return report


def import_folder(
    src: str | Path,
    out: str | Path,
    *,
    fps_out: float | None = DEFAULT_FPS_OUT,
    speaker: str | None = None,
    split_seed: int = 0,
    corpus: str = "folder",
    progress: bool = True,
    transcribe: bool = True,
    asr_model: str | Path | None = None,
) -> ImportReport:
    """Re-validate and copy a corpus folder, or import generic clip folders (see module doc).

    Args:
        src: the source folder.
        out: the corpus folder to write (must differ from ``src``).
        fps_out: output frame rate (``None`` keeps each clip's rate).
        speaker: speaker id for generic clips without one in ``meta.json``.
        split_seed: seed of the split draw for clips without a split.
        corpus: ``corpus`` field for generic clips without one.
        progress: show a tqdm bar.
        transcribe: transcribe generic clips that have audio but no words file (when the
            ``asr`` extra is installed; otherwise one note says it is missing).
        asr_model: a local faster-whisper model folder (default: the bundled Whisper tiny.en).
    """
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise UserError(f"{src}: not a folder")
    if out.exists() and out.resolve() == src.resolve():
        raise UserError(f"{out}: output must differ from the source folder")
    if is_corpus_folder(src):
        return _import_corpus(src, out, fps_out, split_seed, progress)
    return _import_generic(
        src, out, fps_out, speaker, split_seed, corpus, progress, transcribe, asr_model
    )
