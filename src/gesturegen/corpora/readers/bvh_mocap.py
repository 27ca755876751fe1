"""BVH motion capture -> corpus clips (``gesturegen import bvh SRC OUT``).

Raw layout: ``SRC`` is a ``.bvh`` file or a folder searched recursively for ``*.bvh``. Beside
each ``<stem>.bvh`` the reader looks for

* audio: ``<stem>.wav`` (or another audio file, or a video whose sound track is extracted);
  without one the clip gets **silence** of the motion's duration, so the clip is valid but
  carries no speech (``meta.json``: ``"audio": "silence"``);
* words: ``<stem>.TextGrid`` (tier ``words``), ``<stem>.json`` (Gentle), ``<stem>.tsv`` or
  ``<stem>.vtt``; without one the word list is empty.

Any hierarchy is read (:func:`gesturegen.io.bvh.read_bvh`); the joint map is picked by joint
names (CMU, Bandai-Namco, Mixamo; :mod:`~gesturegen.corpora.readers.joint_maps`). Joints the
source lacks (e.g. all fingers in Bandai files) get confidence 0 and the template hand turned
with the forearm. Motion is **resampled to 15 fps** at import (``fps_out``; ``None`` keeps the
source rate, and ``prepare`` resamples later): the stored clips are then small and every
corpus has one rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesturegen.corpora.readers.common import (
    DEFAULT_FPS_OUT,
    ImportReport,
    import_motion_files,
)
from gesturegen.corpora.readers.joint_maps import BVH_MAPS, JointMap, choose_map, map_to_upper_body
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
        facing: see :func:`~gesturegen.corpora.readers.joint_maps.map_to_upper_body`.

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

    def load(path: Path):
        positions, conf, fps, jmap = load_bvh_motion(path, fps_out, facing=facing)
        return positions, conf, fps, {"joint_map": jmap.name}

    return import_motion_files(
        src,
        out,
        suffix=".bvh",
        desc="import bvh",
        load=load,
        side_folders=lambda p: [p.parent],
        speaker_of=lambda p: speaker or p.parent.name or "unknown",
        corpus=corpus,
        split_seed=split_seed,
        progress=progress,
    )
