"""BEAT2 / SMPL-X motion -> corpus clips (``gesturegen import beat SRC OUT``).

Raw layout: ``SRC`` is one ``.npz`` or a folder searched recursively for ``*.npz``. Each
SMPL-X file holds ``poses`` ``(T, 165)`` (axis-angle, 55 joints in SMPL-X order), optionally
``trans`` ``(T, 3)`` and ``mocap_frame_rate`` (default 30). Other keys (``betas``,
``expressions``, ``gender``) are ignored. Side files are looked up by stem in the file's
folder and in BEAT2's sibling folders ``../wave16k`` and ``../textgrid``:

* audio ``<stem>.wav``, else **silence** of the motion's duration;
* words ``<stem>.TextGrid`` (tier ``words``) / Gentle ``.json`` / ``.tsv`` / ``.vtt``, else none.

Positions come from forward kinematics on the shipped *approximate* SMPL-X skeleton
(:mod:`~gesturegen.corpora.readers.smplx_template`; the licensed body model is not available, so
bone lengths and body shape are approximate, directions follow the data), mapped to our 53
joints (finger tips filled from the template, confidence 0) and resampled to 15 fps.
The speaker is the second ``_`` field of BEAT2 names (``2_scott_0_2_2`` -> ``scott``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from gesturegen.corpora.readers.common import (
    DEFAULT_FPS_OUT,
    ImportReport,
    import_motion_files,
)
from gesturegen.corpora.readers.joint_maps import SMPLX, SMPLX_JOINT_NAMES, map_to_upper_body
from gesturegen.corpora.readers.smplx_template import smplx_forward_kinematics
from gesturegen.errors import UserError
from gesturegen.io.npz import numbers, read_npz, scalar
from gesturegen.skeleton import resample

DEFAULT_MOCAP_FPS = 30.0
MAX_MOCAP_FPS = 10000.0  # a higher mocap_frame_rate is a corrupt number
_BEAT_NAME = re.compile(r"^\d+_([A-Za-z]+)_")


def beat_speaker(stem: str) -> str:
    """Speaker name from a BEAT2 file stem (``2_scott_0_2_2`` -> ``scott``), else the stem."""
    m = _BEAT_NAME.match(stem)
    return m.group(1).lower() if m else stem


def load_smplx_motion(
    path: str | Path, fps_out: float | None = DEFAULT_FPS_OUT, facing: str = "clip"
) -> tuple[np.ndarray, np.ndarray, float]:
    """One SMPL-X ``.npz`` -> ``(positions (T, 53, 3), confidence (T, 53), fps)``.

    Raises:
        UserError: unreadable file, missing ``poses`` or a bad shape.
    """
    path = Path(path)
    arrays = read_npz(path, ("poses",), ("trans", "mocap_frame_rate"))
    poses = numbers(path, "poses", arrays["poses"])
    trans = numbers(path, "trans", arrays["trans"]) if "trans" in arrays else None
    fps = DEFAULT_MOCAP_FPS
    if "mocap_frame_rate" in arrays:
        fps = scalar(path, "mocap_frame_rate", arrays["mocap_frame_rate"], 0.0, MAX_MOCAP_FPS)
    n_joints = len(SMPLX_JOINT_NAMES)
    if poses.ndim != 2 or poses.shape[1] % 3 or poses.shape[1] // 3 > n_joints:
        raise UserError(f"{path}: poses must be (T, 3 * J) with J <= {n_joints}, got {poses.shape}")
    if poses.shape[0] < 2:
        raise UserError(f"{path}: fewer than 2 frames")
    if trans is not None and trans.shape != (poses.shape[0], 3):
        raise UserError(f"{path}: trans must be ({poses.shape[0]}, 3), got {trans.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        positions = smplx_forward_kinematics(poses, trans)
    if not np.isfinite(positions).all():
        raise UserError(f"{path}: poses or trans too large (joint positions overflow)")
    if fps_out:
        positions = resample(positions, fps, fps_out)
        fps = float(fps_out)
    with np.errstate(over="ignore", invalid="ignore"):
        ours, conf = map_to_upper_body(positions, SMPLX_JOINT_NAMES, SMPLX, facing=facing)
    if not np.isfinite(ours).all():
        raise UserError(f"{path}: poses or trans too large (joint positions overflow)")
    return ours, conf, fps


def import_beat2(
    src: str | Path,
    out: str | Path,
    *,
    fps_out: float | None = DEFAULT_FPS_OUT,
    speaker: str | None = None,
    split_seed: int = 0,
    facing: str = "clip",
    corpus: str = "beat2",
    progress: bool = True,
) -> ImportReport:
    """Import BEAT2 / SMPL-X ``.npz`` files under ``src`` into the corpus folder ``out``.

    Args:
        src: an ``.npz`` file or a folder (searched recursively).
        out: corpus folder.
        fps_out: output frame rate (``None`` keeps the source rate).
        speaker: speaker id for every clip (default: from the BEAT2 file name).
        split_seed: seed of the split draw by recording (one file = one recording).
        facing: ``clip`` / ``frame`` / ``none``.
        corpus: the ``corpus`` field of ``meta.json``.
        progress: show a tqdm bar.
    """

    def load(path: Path):
        positions, conf, fps = load_smplx_motion(path, fps_out, facing)
        return (
            positions,
            conf,
            fps,
            {"joint_map": SMPLX.name, "positions": "approximate SMPL-X template skeleton"},
        )

    return import_motion_files(
        src,
        out,
        suffix=".npz",
        desc="import beat",
        load=load,
        side_folders=lambda p: [
            p.parent,
            p.parent.parent / "wave16k",
            p.parent.parent / "textgrid",
        ],
        speaker_of=lambda p: speaker or beat_speaker(p.stem),
        corpus=corpus,
        split_seed=split_seed,
        progress=progress,
    )
