"""BVH motion capture -> corpus clips (``gesturegen import bvh SRC OUT``).

Raw layout: ``SRC`` is a ``.bvh`` file or a folder searched recursively for ``*.bvh``. Beside
each ``<stem>.bvh`` the reader looks for

* audio: ``<stem>.wav`` (or another audio file, or a video whose sound track is extracted);
  without one the clip gets **silence** of the motion's duration, so the clip is valid but
  carries no speech (``meta.json``: ``"audio": "silence"``);
* words: ``<stem>.TextGrid`` (tier ``words``), ``<stem>.json`` (Gentle), ``<stem>.tsv`` or
  ``<stem>.vtt``; without one the word list is empty.

Any hierarchy is read (:func:`gesturegen.io.bvh.read_bvh`); the joint map is picked by joint
names (CMU, Bandai-Namco, Mixamo; :mod:`~gesturegen.data.readers.joint_maps`). Joints the
source lacks (e.g. all fingers in Bandai files) get confidence 0 and the template hand turned
with the forearm. Motion is **resampled to 15 fps** at import (``fps_out``; ``None`` keeps the
source rate, and ``prepare`` resamples later): the stored clips are then small and every
corpus has one rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from gesturegen.data.corpus import Clip, validate_clip, write_clip
from gesturegen.data.readers.common import (
    DEFAULT_FPS_OUT,
    SAMPLE_RATE,
    ImportReport,
    assign_splits,
    clip_words,
    find_audio,
    fit_audio,
    load_audio_file,
    read_side_words,
    sanitize_id,
)
from gesturegen.data.readers.joint_maps import BVH_MAPS, JointMap, choose_map, map_to_upper_body
from gesturegen.errors import UserError
from gesturegen.skeleton import resample


def load_bvh_motion(
    path: str | Path,
    fps_out: float | None = DEFAULT_FPS_OUT,
    jmap: JointMap | None = None,
    facing: str = "clip",
) -> tuple[np.ndarray, np.ndarray, float, JointMap]:
    """One BVH file -> our 53-joint motion.

    Args:
        path: the ``.bvh`` file.
        fps_out: output frame rate (``None``: the file's rate).
        jmap: joint map (default: chosen from the joint names).
        facing: see :func:`~gesturegen.data.readers.joint_maps.map_to_upper_body`.

    Returns:
        ``(positions (T, 53, 3) float32, confidence (T, 53) float32, fps, joint map)``.
    """
    from gesturegen.io.bvh import read_bvh

    path = Path(path)
    positions, fps, names, _ = read_bvh(path)
    if positions.shape[0] < 2:
        raise UserError(f"{path}: fewer than 2 frames")
    try:
        jmap = jmap or choose_map(names, BVH_MAPS)
    except UserError as exc:
        raise UserError(f"{path}: {exc}") from None
    if fps_out:
        positions = resample(positions, fps, fps_out)
        fps = float(fps_out)
    ours, conf = map_to_upper_body(positions, names, jmap, facing=facing)
    return ours, conf, float(fps), jmap


def import_bvh(
    src: str | Path,
    out: str | Path,
    *,
    fps_out: float | None = DEFAULT_FPS_OUT,
    speaker: str | None = None,
    split_seed: int = 0,
    facing: str = "clip",
    corpus: str = "bvh",
    progress: bool = True,
) -> ImportReport:
    """Import every BVH under ``src`` into the corpus folder ``out``.

    Args:
        src: a ``.bvh`` file or a folder (searched recursively).
        out: corpus folder (created; existing clips of the same id are replaced).
        fps_out: output frame rate (``None`` keeps the source rate).
        speaker: speaker id of every clip (default: the name of the file's folder).
        split_seed: seed of the split draw by recording (one file = one recording).
        facing: ``clip`` / ``frame`` / ``none`` (see ``map_to_upper_body``).
        corpus: the ``corpus`` field of ``meta.json``.
        progress: show a tqdm bar.

    Returns:
        The :class:`ImportReport` (clips written, files skipped with the reason).
    """
    src, out = Path(src), Path(out)
    if not src.exists():
        raise UserError(f"{src}: not found")
    files = [src] if src.is_file() else sorted(src.rglob("*.bvh"))
    if not files:
        raise UserError(f"{src}: no .bvh files found")
    report = ImportReport()
    recordings: dict[str, str] = {}
    for path in tqdm(files, desc="import bvh", unit="file", disable=not progress):
        cid = sanitize_id(path.stem)
        if cid in recordings:  # same stem in another folder
            cid = sanitize_id(f"{path.parent.name}_{path.stem}")
        try:
            positions, conf, fps, jmap = load_bvh_motion(path, fps_out, facing=facing)
            n_frames = positions.shape[0]
            audio_path = find_audio(path.stem, [path.parent])
            audio = load_audio_file(audio_path) if audio_path else None
            audio = fit_audio(audio, n_frames, fps, SAMPLE_RATE, report, cid)
            words, words_path = read_side_words(path.stem, [path.parent])
            words = clip_words(words, max(len(audio) / SAMPLE_RATE, (n_frames - 1) / fps),
                               report, cid)  # fmt: skip
            clip = Clip(
                clip_id=cid, positions=positions, fps=fps, audio=audio, sample_rate=SAMPLE_RATE,
                words=words, labels=None, speaker=speaker or path.parent.name or "unknown",
                corpus=corpus, language="en", confidence=conf,
                extra_meta={"source": path.name, "joint_map": jmap.name,
                            "audio": audio_path.name if audio_path else "silence",
                            "words": words_path.name if words_path else None},
            )  # fmt: skip
            validate_clip(clip, out / cid)
        except (UserError, ValueError) as exc:
            report.skip(path.name, str(exc))
            continue
        write_clip(out, clip)
        report.written.append(cid)
        recordings[cid] = cid
        if audio_path is None:
            report.note(f"{cid}: no audio beside {path.name}; wrote silence")
    if recordings:
        assign_splits(out, recordings, split_seed, report=report)
    return report
