"""The ``prepare`` stage: corpus folders -> a prepared dataset of fixed-length windows.

Layout of ``OUT`` (one ``.npy`` per field, first axis = window)::

    OUT/
      manifest.json      shapes, dtypes, rates, window sizes, corpora, source hashes, version
                         (:class:`gesturegen.io.prepared.DatasetManifest`)
      normalizer.npz     mean/std (J, 3) of the train-split direction vectors
      audio_stats.npz    the loudness rule and mean/std (F,) of the train-split audio features
                         (:class:`gesturegen.data.normalization.AudioStats`)
      vocab.json         {"words": [...], "speakers": [...], "corpora": [...]}
      labels.json        the label schema (``load_schema().to_json()``)
      config.yaml        the resolved experiment config
      clips.json         {split: [{clip_id, corpus, dir, n_frames, first_window, n_windows}]}
      train/ val/ test/  motion.npy audio.npy audio_features.npy onsets.npy words.npy labels.npy
                         speaker.npy corpus.npy annotated.npy clip_index.npy start_frame.npy
                         [text_features.npy speech_features.npy]  (T, D) float16 per window

The optional pretrained fields exist only when ``data.text_encoder_path`` (a local BERT-family
folder, or ``default`` for the MiniLM bundle) / ``data.speech_encoder_path`` (a CTranslate2
Whisper folder, ``whisper-tiny.en`` for the bundled one, or a local wav2vec 2.0 folder) is set: per-frame features at ``data.fps`` computed once per clip
(:mod:`gesturegen.data.features.pretrained_cache`); the manifest then records ``text_feature_dim`` /
``speech_feature_dim`` and, under ``pretrained``, each model's folder and file fingerprint.

The manifest's ``beat_normalisers`` hold, per corpus, the normalisers of the beat-consistency
detectors (EMAGE mean joint speed, HA2G mean angle change;
:func:`gesturegen.metrics.beat_normalisers`), fitted on the training split's ground truth in
the representation ``evaluate`` scores (resampled to ``fps``, neck-centred, template bone
lengths), so the evaluation never takes statistics from the split it scores.

Audio: every clip's waveform is loudness-normalised (``data.loudness``:
:func:`gesturegen.data.features.loudness.normalize_loudness`, the rule inference repeats)
before its features, onset targets and stored waveform windows are computed. The stored
features are the raw :func:`compute_audio_features` output; ``audio_stats.npz`` holds the
statistics the dataset reader standardises them with. Pretrained speech encoders read the
clip's original waveform.

It streams: pass 1 validates every clip, counts its windows and accumulates the normaliser
(train split), word and speaker counts; pass 2 recomputes each clip's streams and appends its
windows to preallocated ``.npy`` files, so memory does not grow with the corpus. Everything is
written to ``OUT.tmp-<pid>`` and renamed to ``OUT`` only when complete.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

import gesturegen
from gesturegen.config import DataConfig, ExperimentConfig, save_config
from gesturegen.data.features.audio import (
    compute_audio_features,
    detect_onsets,
    feature_dim,
    feature_names,
    n_audio_frames,
    resample_audio,
)
from gesturegen.data.features.loudness import LoudnessSettings, normalize_loudness
from gesturegen.data.features.pretrained_cache import (
    SPEECH_FIELD,
    TEXT_FIELD,
    PretrainedFeatures,
    configured_dims,
)
from gesturegen.data.features.text import Vocabulary, count_words, words_to_frames
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.normalization import (
    AUDIO_STATS,
    FeatureStatsAccumulator,
    Normalizer,
    NormalizerAccumulator,
    clip_directions,
)
from gesturegen.data.speakers import speaker_index, speaker_table
from gesturegen.data.windows import (
    gather_windows,
    n_windows,
    sample_offsets,
    window_audio_samples,
    window_starts,
)
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import SPLITS, list_clips, read_clip, read_splits
from gesturegen.io.prepared import (
    MANIFEST,
    BeatNormaliserInfo,
    CorpusInfo,
    DatasetManifest,
    FieldSpec,
    PretrainedModel,
    ShortClip,
    SkippedClip,
    SplitInfo,
    is_prepared_dataset,
    write_manifest,
)
from gesturegen.labels import LabelError, load_schema, rasterise
from gesturegen.metrics import BeatNormalisers, beat_normalisers, merge_beat_normalisers
from gesturegen.records import Clip
from gesturegen.runtime import portable_path
from gesturegen.skeleton import UPPER_BODY, directions_to_positions, resample

log = logging.getLogger(__name__)

_WINDOWS_PER_WRITE = 64  # windows gathered at once (about 5 MB of audio)
# a bad clip: ClipError and LabelError are ValueErrors; unreadable files raise the others
CLIP_ERRORS = (ValueError, OSError, UnicodeDecodeError, KeyError)


@dataclass(frozen=True)
class CorpusSpec:
    """One ``--corpus NAME=DIR`` argument."""

    name: str
    path: Path


@dataclass
class _ClipRecord:
    corpus: int
    clip_id: str
    path: Path
    split: str
    n_frames: int  # at data.fps
    n_windows: int
    speaker: str
    annotated: bool
    duration_s: float


@dataclass
class PrepareResult:
    """What :func:`prepare_dataset` produced."""

    out: Path
    windows: dict[str, int]  # split -> windows
    n_clips: int  # clips with at least one window
    n_seen: int  # clips found (folders + split entries without a folder)
    skipped: list[dict] = field(default_factory=list)  # {corpus, clip, reason}
    too_short: list[dict] = field(default_factory=list)  # valid but shorter than one window
    corpus_seconds: float = 0.0  # duration of the prepared clips


def field_specs(cfg: DataConfig) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-window shape and dtype of every stored field (first axis = window is added)."""
    t = cfg.window_frames
    ta = n_audio_frames(t, cfg)
    return {
        "motion": ((t, UPPER_BODY.n_joints, 3), np.dtype(np.float32)),
        "audio": ((window_audio_samples(cfg),), np.dtype(np.float16)),
        "audio_features": ((ta, feature_dim(cfg)), np.dtype(np.float16)),
        "onsets": ((ta,), np.dtype(np.uint8)),
        "words": ((t,), np.dtype(np.int32)),
        "labels": ((load_schema().n_groups, t), np.dtype(np.float32)),
        "speaker": ((), np.dtype(np.int32)),
        "corpus": ((), np.dtype(np.int16)),
        "annotated": ((), np.dtype(np.bool_)),
        "clip_index": ((), np.dtype(np.int32)),
        "start_frame": ((), np.dtype(np.int32)),
    }


def parse_corpus_arg(text: str) -> CorpusSpec:
    """``NAME=DIR`` -> :class:`CorpusSpec`; :class:`UserError` when malformed."""
    name, eq, path = text.partition("=")
    if not eq or not name.strip() or not path.strip():
        raise UserError(f"--corpus {text!r}: expected NAME=DIR")
    return CorpusSpec(name.strip(), Path(path.strip()))


def check_pretrained_features(cfg: DataConfig) -> dict[str, int]:
    """Validate ``data.text_encoder_path`` / ``data.speech_encoder_path``: field name -> dim.

    Reads only each folder's ``config.json`` (a CTranslate2 Whisper folder: the header of its
    ``model.bin``); no model is loaded. ``{}`` when both are empty.

    Raises:
        UserError: a configured folder that is missing or neither a Hugging Face nor a
            CTranslate2 Whisper model folder; ``whisper-tiny.en`` without the ``asr`` extra.
    """
    return configured_dims(cfg)


class _NpyWriter:
    """Append rows to a ``.npy`` file whose final shape is known up front (flat memory)."""

    def __init__(self, path: Path, n_rows: int, row_shape: tuple[int, ...], dtype: np.dtype):
        self.path, self.n_rows, self.row_shape, self.dtype = path, n_rows, row_shape, dtype
        self.written = 0
        self._f = open(path, "wb")  # noqa: SIM115 - closed in close()
        header = {
            "descr": np.lib.format.dtype_to_descr(dtype),
            "fortran_order": False,
            "shape": (n_rows, *row_shape),
        }
        np.lib.format.write_array_header_1_0(self._f, header)

    def append(self, rows: np.ndarray) -> None:
        rows = np.ascontiguousarray(rows, dtype=self.dtype)
        if rows.shape[1:] != self.row_shape:
            raise ValueError(f"{self.path.name}: rows {rows.shape[1:]} != {self.row_shape}")
        if self.written + rows.shape[0] > self.n_rows:
            raise RuntimeError(f"{self.path}: more rows than counted in pass 1")
        self._f.write(rows.tobytes())
        self.written += rows.shape[0]

    def close(self, check: bool = True) -> None:
        if not self._f.closed:
            self._f.close()
        if check and self.written != self.n_rows:
            raise RuntimeError(f"{self.path}: wrote {self.written} of {self.n_rows} rows")


def _check_out(out: Path) -> None:
    if out.is_file() or out.is_symlink():
        raise UserError(f"{out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not is_prepared_dataset(out):
        raise UserError(
            f"{out}: exists and is not a prepared dataset (no gesturegen "
            "manifest.json); refusing to overwrite it"
        )


def _corpus_hash(root: Path, clip_ids: Sequence[str]) -> str:
    """sha1 of ``splits.json`` and every clip's file names and sizes."""
    h = hashlib.sha1((root / "splits.json").read_bytes())
    for cid in clip_ids:
        h.update(f"\n{cid}".encode())
        for f in sorted((root / cid).iterdir()):
            if f.is_file():
                h.update(f"\t{f.name}:{f.stat().st_size}".encode())
    return h.hexdigest()


def _open_corpus(spec: CorpusSpec) -> tuple[dict[str, str], list[str]]:
    if not spec.path.is_dir():
        raise UserError(f"{spec.path}: corpus {spec.name!r} directory not found")
    try:
        splits = read_splits(spec.path)
    except FileNotFoundError:
        raise UserError(
            f"{spec.path / 'splits.json'}: missing (every corpus needs its "
            "clip -> train/val/test split)"
        ) from None
    except (ValueError, AttributeError) as exc:
        raise UserError(f"{spec.path / 'splits.json'}: not a valid splits file ({exc})") from None
    bad = sorted({v for v in splits.values() if v not in SPLITS})
    if bad:
        raise UserError(
            f"{spec.path / 'splits.json'}: unknown split values {bad} "
            f"(expected {', '.join(SPLITS)})"
        )
    return splits, list_clips(spec.path)


def clip_motion(clip: Clip, cfg: DataConfig) -> np.ndarray:
    """The clip's joint positions ``(K, J, 3)`` float32 resampled to ``cfg.fps``."""
    return resample(np.asarray(clip.positions, np.float32), clip.fps, cfg.fps)


def clip_label_table(clip: Clip, n_frames: int, cfg: DataConfig, schema) -> np.ndarray:
    """The clip's label table ``(G, n_frames)`` at ``cfg.fps`` (groups without a tier stay -1).

    Raises:
        LabelError: a label interval the schema does not accept.
    """
    return rasterise(clip.labels, clip.words, n_frames, cfg.fps, schema, clip.annotated_groups)


def _progress(total: int, desc: str, enabled: bool) -> tqdm:
    return tqdm(total=total, desc=desc, unit="clip", disable=None if enabled else True)


def prepare_dataset(
    out: str | Path,
    corpora: Sequence[CorpusSpec | tuple[str, str | Path]],
    cfg: ExperimentConfig,
    *,
    progress: bool = True,
) -> PrepareResult:
    """Prepare windows from corpus folders into ``out`` (atomically; see module doc).

    Args:
        out: destination folder; replaced only if it already holds a prepared dataset.
        corpora: ``(name, dir)`` pairs, in corpus-id order.
        cfg: the experiment config; ``cfg.data`` drives everything here.
        progress: show tqdm bars (on a terminal).

    Returns:
        Window counts per split, clip counts and the skipped clips.

    Raises:
        UserError: missing corpus folder or ``splits.json``, duplicate corpus names, an
            ``out`` that is not a dataset, no training windows at all.
    """
    data = cfg.data
    check_pretrained_features(data)
    specs = [c if isinstance(c, CorpusSpec) else CorpusSpec(str(c[0]), Path(c[1])) for c in corpora]
    if not specs:
        raise UserError("no corpus given (use --corpus NAME=DIR)")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise UserError(f"corpus names must be unique, got {names}")
    out = Path(os.path.abspath(out))
    _check_out(out)
    opened = [_open_corpus(s) for s in specs]
    features = PretrainedFeatures.from_config(data)  # None unless an encoder path is set
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{out.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        result = _prepare_into(tmp, out, specs, opened, cfg, progress, features)
        _install(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def _install(tmp: Path, out: Path) -> None:
    """Move the finished ``tmp`` to ``out``, replacing an old dataset only now."""
    if out.exists():
        old = out.with_name(f"{out.name}.old-{os.getpid()}")
        os.replace(out, old)
        try:
            os.replace(tmp, out)
        except BaseException:
            os.replace(old, out)  # put the previous dataset back
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


@dataclass
class _Scan:
    """What pass 1 learns about the corpora."""

    records: list[_ClipRecord] = field(default_factory=list)
    skipped: list[dict] = field(default_factory=list)
    too_short: list[dict] = field(default_factory=list)
    hashes: list[str] = field(default_factory=list)
    n_seen: int = 0
    normalizer: NormalizerAccumulator = field(default_factory=NormalizerAccumulator)
    words: Counter = field(default_factory=Counter)
    speakers: Counter = field(default_factory=Counter)
    beat: dict[str, list[BeatNormalisers]] = field(default_factory=dict)  # corpus -> per clip

    def skip(self, corpus: str, clip_id: str, reason: str) -> None:
        log.warning("skipping clip %s/%s: %s", corpus, clip_id, reason)
        self.skipped.append({"corpus": corpus, "clip": clip_id, "reason": reason})

    def scan_clip(
        self, ci: int, spec: CorpusSpec, cid: str, split: str | None, data: DataConfig
    ) -> None:
        """Validate one clip, count its windows, add train statistics."""
        self.n_seen += 1
        if split is None:
            self.skip(spec.name, cid, f"{spec.path / 'splits.json'}: clip {cid} has no split")
            return
        try:
            clip = read_clip(spec.path / cid)
        except CLIP_ERRORS as exc:
            self.skip(spec.name, cid, str(exc))
            return
        pos = clip_motion(clip, data)
        nw = n_windows(len(pos), data.window_frames, data.stride)
        if nw == 0:
            log.warning(
                "clip %s/%s: %d frames at %d fps, shorter than one window (%d); not used",
                spec.name,
                cid,
                len(pos),
                data.fps,
                data.window_frames,
            )
            self.too_short.append({"corpus": spec.name, "clip": cid, "n_frames": len(pos)})
            return
        self.records.append(
            _ClipRecord(
                ci,
                cid,
                spec.path / cid,
                split,
                len(pos),
                nw,
                clip.speaker,
                clip.annotated,
                clip.duration,
            )
        )
        if split == "train":
            self.normalizer.update(clip_directions(pos))
            canonical = directions_to_positions(clip_directions(pos), UPPER_BODY)
            if len(canonical) >= 2:
                part = beat_normalisers([canonical], data.fps)
                self.beat.setdefault(spec.name, []).append(part)
            count_words(clip.words, self.words)
            self.speakers[clip.speaker] += 1


def _scan(
    specs: list[CorpusSpec],
    opened: list[tuple[dict[str, str], list[str]]],
    data: DataConfig,
    progress: bool,
) -> _Scan:
    """Pass 1 over every clip of every corpus."""
    scan = _Scan()
    total = sum(len(ids) for _, ids in opened)
    with _progress(total, "prepare 1/2 scan", progress) as bar:
        for ci, (spec, (splits, clip_ids)) in enumerate(zip(specs, opened)):
            scan.hashes.append(_corpus_hash(spec.path, clip_ids))
            for cid in sorted(set(splits) - set(clip_ids)):
                scan.n_seen += 1
                scan.skip(spec.name, cid, f"{spec.path / cid}: listed in splits.json but missing")
            for cid in clip_ids:
                scan.scan_clip(ci, spec, cid, splits.get(cid), data)
                bar.update(1)
    if scan.skipped:
        log.warning("skipped %d of %d clips", len(scan.skipped), scan.n_seen)
    return scan


def _prepare_into(
    tmp: Path,
    out: Path,
    specs: list[CorpusSpec],
    opened: list[tuple[dict[str, str], list[str]]],
    cfg: ExperimentConfig,
    progress: bool,
    features: PretrainedFeatures | None = None,
) -> PrepareResult:
    data = cfg.data
    schema = load_schema()
    t_win = data.window_frames
    scan = _scan(specs, opened, data, progress)
    records, skipped, too_short, n_seen = scan.records, scan.skipped, scan.too_short, scan.n_seen
    hashes = scan.hashes
    counts = {s: sum(r.n_windows for r in records if r.split == s) for s in SPLITS}
    if counts["train"] == 0:
        raise UserError(
            f"no training windows: none of the {n_seen} clips is a valid train-split "
            f"clip of at least {t_win} frames at {data.fps} fps"
        )
    normalizer = scan.normalizer.finalize()
    vocab = Vocabulary.build(scan.words, data.max_vocab)
    speakers = speaker_table(scan.speakers)  # id 0: every speaker outside the training split

    # -- pass 2: compute every stream per clip and append its windows ------------------------
    specs_by_field = field_specs(data)
    if features is not None:
        specs_by_field.update(features.field_specs(t_win))
    writers: dict[str, dict[str, _NpyWriter]] = {}
    clip_lists: dict[str, list[dict]] = {s: [] for s in SPLITS}
    audio_acc = FeatureStatsAccumulator(feature_dim(data))  # train-split audio features
    try:
        for s in SPLITS:
            (tmp / s).mkdir()
            writers[s] = {
                name: _NpyWriter(tmp / s / f"{name}.npy", counts[s], shape, dtype)
                for name, (shape, dtype) in specs_by_field.items()
            }
        with _progress(len(records), "prepare 2/2 write", progress) as bar:
            for rec in records:
                _write_clip(
                    rec,
                    writers[rec.split],
                    clip_lists[rec.split],
                    specs[rec.corpus],
                    speakers,
                    vocab,
                    normalizer,
                    data,
                    schema,
                    features,
                    audio_acc if rec.split == "train" else None,
                )
                bar.update(1)
    finally:
        for ws in writers.values():
            for w in ws.values():
                w.close(check=False)
    for ws in writers.values():
        for w in ws.values():
            w.close(check=True)

    # -- metadata (manifest last: it marks the dataset complete) -----------------------------
    normalizer.save(tmp / "normalizer.npz")
    audio_acc.finalize(LoudnessSettings.from_config(data)).save(tmp / AUDIO_STATS)
    _write_json(
        tmp / "vocab.json",
        {**vocab.to_json(), "speakers": speakers, "corpora": [s.name for s in specs]},
    )
    _write_json(tmp / "labels.json", schema.to_json())
    # clip folders relative to the dataset folder (tmp is renamed to out, a sibling)
    for entries in clip_lists.values():
        for entry in entries:
            entry["dir"] = portable_path(entry["dir"], out)
    _write_json(tmp / "clips.json", clip_lists)
    save_config(cfg, tmp / "config.yaml")
    pretrained_dims = features.dims if features is not None else {}
    manifest = DatasetManifest(
        version=gesturegen.__version__,
        fps=data.fps,
        window_frames=t_win,
        seed_frames=data.seed_frames,
        gen_frames=data.gen_frames,
        stride=data.stride,
        sample_rate=data.sample_rate,
        audio_fps=data.audio_fps,
        audio_frames_per_motion_frame=data.audio_frames_per_motion_frame,
        audio_samples=window_audio_samples(data),
        audio_feature_dim=feature_dim(data),
        audio_feature_names=tuple(feature_names(data)),
        n_joints=UPPER_BODY.n_joints,
        n_label_groups=schema.n_groups,
        vocab_size=len(vocab),
        n_speakers=len(speakers),
        fields={
            name: FieldSpec(tuple(shape), dtype.str)
            for name, (shape, dtype) in specs_by_field.items()
        },
        splits={s: SplitInfo(counts[s], len(clip_lists[s])) for s in SPLITS},
        corpora=tuple(
            _corpus_info(ci, spec, records, hashes[ci], skipped, out)
            for ci, spec in enumerate(specs)
        ),
        corpus_seconds=round(sum(r.duration_s for r in records), 3),
        skipped=tuple(SkippedClip(**k) for k in skipped),
        too_short=tuple(ShortClip(**k) for k in too_short),
        # absent keys without encoders: unchanged manifests
        text_feature_dim=pretrained_dims.get(TEXT_FIELD, 0),
        speech_feature_dim=pretrained_dims.get(SPEECH_FIELD, 0),
        pretrained=_pretrained_models(features),
        beat_normalisers=_beat_normalisers(scan),
    )
    write_manifest(tmp / MANIFEST, manifest)
    log.info(
        "prepared %s: %s windows from %d clips",
        out,
        ", ".join(f"{s} {counts[s]}" for s in SPLITS),
        len(records),
    )
    return PrepareResult(
        out=out,
        windows=counts,
        n_clips=len(records),
        n_seen=n_seen,
        skipped=skipped,
        too_short=too_short,
        corpus_seconds=manifest.corpus_seconds,
    )


def _beat_normalisers(scan: _Scan) -> dict[str, BeatNormaliserInfo]:
    """Corpus -> beat normalisers of its training-split ground truth (corpora with train clips)."""
    out = {}
    for name, parts in scan.beat.items():
        b = merge_beat_normalisers(parts)
        out[name] = BeatNormaliserInfo(
            split="train",
            mean_speed=tuple(float(x) for x in b.mean_speed),
            mean_angle_change=tuple(float(x) for x in b.mean_angle_change),
            n_frames=b.n_frames,
            n_steps=b.n_steps,
        )
    return out


def _pretrained_models(features: PretrainedFeatures | None) -> dict[str, PretrainedModel] | None:
    """Field -> the encoder that computed it (for the manifest); ``None`` without encoders."""
    if features is None:
        return None
    return {k: PretrainedModel(**v) for k, v in features.manifest_entries()["pretrained"].items()}


def _corpus_info(
    ci: int,
    spec: CorpusSpec,
    records: list[_ClipRecord],
    sha1: str,
    skipped: list[dict],
    root: Path,
) -> CorpusInfo:
    """The manifest entry of corpus ``ci`` (its folder relative to the dataset ``root``)."""
    recs = [r for r in records if r.corpus == ci]
    return CorpusInfo(
        name=spec.name,
        dir=portable_path(spec.path, root),
        annotated=any(r.annotated for r in recs),
        n_clips=len(recs),
        n_windows=sum(r.n_windows for r in recs),
        n_windows_per_split={s: sum(r.n_windows for r in recs if r.split == s) for s in SPLITS},
        source_sha1=sha1,
        n_skipped=sum(1 for k in skipped if k["corpus"] == spec.name),
    )


def _write_clip(
    rec: _ClipRecord,
    writers: dict[str, _NpyWriter],
    clip_list: list[dict],
    spec: CorpusSpec,
    speakers: list[str],
    vocab: Vocabulary,
    normalizer: Normalizer,
    data: DataConfig,
    schema,
    features: PretrainedFeatures | None = None,
    audio_stats: FeatureStatsAccumulator | None = None,
) -> None:
    """Compute one clip's streams at 15 fps / 60 Hz / 16 kHz and append its windows.

    ``audio_stats`` (train clips) accumulates every audio feature frame of the clip.
    """
    try:
        clip = read_clip(rec.path)
    except CLIP_ERRORS as exc:
        raise UserError(f"{rec.path}: changed while preparing ({exc})") from None
    pos = clip_motion(clip, data)
    if len(pos) != rec.n_frames:
        raise UserError(f"{rec.path}: changed while preparing (frame count)")
    a = data.audio_frames_per_motion_frame
    t_win = data.window_frames
    motion = MotionSpace(normalizer).encode(pos)  # (K, J, 3) model space
    audio = resample_audio(clip.audio, clip.sample_rate, data.sample_rate)  # (S,)
    audio = normalize_loudness(audio, data.sample_rate, LoudnessSettings.from_config(data))
    feats = compute_audio_features(audio, data.sample_rate, data, n_frames=rec.n_frames * a)
    if audio_stats is not None:
        audio_stats.update(feats)
    onsets = detect_onsets(audio, data, data.sample_rate, rec.n_frames * a)  # (K * A,)
    words = words_to_frames(clip.words, rec.n_frames, data.fps, vocab)  # (K,)
    try:
        labels = clip_label_table(clip, rec.n_frames, data, schema)  # (G, K)
    except LabelError as exc:
        raise UserError(f"{rec.path / 'labels.tsv'}: {exc}") from None
    extra = (
        {}
        if features is None
        else features.clip_features(
            clip.words, clip.audio, clip.sample_rate, rec.n_frames, data.fps
        )
    )  # {field: (K, D)}
    all_starts = window_starts(rec.n_frames, t_win, data.stride)
    w = len(all_starts)
    first = writers["motion"].written
    for lo in range(0, w, _WINDOWS_PER_WRITE):  # bounded memory for long clips
        starts = all_starts[lo : lo + _WINDOWS_PER_WRITE]
        n = len(starts)
        writers["motion"].append(gather_windows(motion, starts, t_win))
        writers["audio"].append(
            gather_windows(audio, sample_offsets(starts, data), window_audio_samples(data))
        )
        writers["audio_features"].append(gather_windows(feats, starts * a, t_win * a))
        writers["onsets"].append(gather_windows(onsets, starts * a, t_win * a))
        writers["words"].append(gather_windows(words, starts, t_win))
        writers["labels"].append(gather_windows(labels.T, starts, t_win).transpose(0, 2, 1))
        writers["speaker"].append(np.full(n, speaker_index(speakers, clip.speaker)))
        writers["corpus"].append(np.full(n, rec.corpus))
        writers["annotated"].append(np.full(n, clip.annotated))
        writers["clip_index"].append(np.full(n, len(clip_list)))
        writers["start_frame"].append(starts)
        for name, arr in extra.items():
            writers[name].append(gather_windows(arr, starts, t_win))
    clip_list.append(
        {
            "clip_id": rec.clip_id,
            "corpus": spec.name,
            "dir": str(rec.path),  # made relative to the dataset folder when written
            "n_frames": rec.n_frames,
            "first_window": first,
            "n_windows": w,
            "speaker": clip.speaker,
            "annotated": clip.annotated,
        }
    )


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, ensure_ascii=False) + "\n", "utf-8")
    os.replace(tmp, path)
