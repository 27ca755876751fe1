"""Benchmark: the project's LabelRecognizer on the UCI Gesture Phase Segmentation data.

Protocol (written down in ``docs/uci_phase.md``):

* data: the recordings in ``--data`` (the fixture holds A1, A2, B1, C1), read with
  :func:`gesturegen.corpora.readers.uci_phase.read_recording`; ground truth is the va3 phase label
  (D rest, P preparation, S stroke, H hold, R retraction) of every frame;
* joints: the 6 Kinect points are mapped onto the 53-joint skeleton (:func:`skeleton_positions`):
  spine -> ``spine``, head -> ``nose``, wrists -> the body wrists, hands -> the
  ``*_hand_wrist`` joints; the neck sits on the spine-head line, the shoulders at a fixed offset
  from the neck, the elbows come from a two-bone IK, every other joint from the template pose;
* model space: reboned direction vectors standardised with a :class:`Normalizer` fitted on the
  training recordings of the fold; every joint outside :data:`OBSERVED_JOINTS` is set to 0
  (the normaliser mean), so it carries no information;
* frame rate: resampled to 15 fps (the project's rate) for training and inference; scores are
  per **original** frame (each takes the prediction of the nearest 15 fps frame);
* model: ``LabelRecognizer`` from ``build_recognizer(cfg, 53, schema)`` (``--config tiny`` or
  ``paper``), trained with ``recognizer_loss`` (no class weights) on the ``phase_right`` and
  ``phase_left`` heads, both given the (person-level) UCI label; every other group is -1;
  prediction: argmax of the mean of the two heads' probabilities, pre/post holds merged;
* evaluation: leave-one-recording-out; per phase the binary one-vs-rest F-score of the 5-class
  prediction and the 5-class macro-F1, each fold and the mean over folds.

Fixed seeds, CPU only. Prints one line per figure, e.g.::

    uci phase stroke F1: 61.2 (published SVM 78.4)

Usage: ``python benchmarks/uci_phase.py [--data DIR] [--config tiny|paper] [--steps 300]
[--baseline]`` (``--baseline`` also runs the older raw-coordinate conv net, :class:`PhaseTCN`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gesturegen.config import ExperimentConfig, load_config
from gesturegen.corpora.readers.uci_phase import (
    COORDINATES,
    PHASE_NAMES,
    PHASES,
    PhaseRecording,
    list_recordings,
    read_recording,
)
from gesturegen.data.normalization import Normalizer, NormalizerAccumulator, clip_directions
from gesturegen.labels import LabelSchema, load_schema
from gesturegen.losses.recognizer import recognizer_loss
from gesturegen.models.builders import build_recognizer
from gesturegen.models.label_recognizer import LabelRecognizer
from gesturegen.modules.motion_space import MotionMirror, MotionSpaceModule
from gesturegen.skeleton import (
    UPPER_BODY,
    positions_to_directions,
    resample,
    template_pose,
)

PUBLISHED = {"H": 65.3, "S": 78.4, "P": 89.4, "R": 77.6}
"""Madeo, Lima, Peres 2013, Table 8: frame-level binary SVM F-scores (percent)."""

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gesture_phase"

MODEL_FPS = 15.0
"""The project's frame rate; recordings are resampled to it."""

KINECT_POINTS: tuple[str, ...] = tuple(c[:-1] for c in COORDINATES[::3])
"""The 6 Kinect points in file order: ``lh, rh, h, s, lw, rw``."""

POINT_TO_JOINT: dict[str, str] = {
    "s": "spine",
    "h": "nose",
    "lw": "left_wrist",
    "rw": "right_wrist",
    "lh": "left_hand_wrist",
    "rh": "right_hand_wrist",
}
"""Kinect point -> the skeleton joint placed at it."""

KINECT_Z_SCALE = 6.4
"""x/y units per z unit of the raw files (z looks metric, x/y are not): the factor that makes the
hand-wrist distance most constant, median over the four fixture recordings (6.5, 8.2, 6.4, 3.8)."""

# Anthropometry in units of the recording's median spine-head distance D (Kinect v1 spine to
# head centre, about 0.47 m): the joints the Kinect files do not give are placed with these.
NECK_FRACTION = 0.64  # neck on the spine -> head line (shoulder centre ~0.30 m above the spine)
SHOULDER_HALF_WIDTH = 0.36  # ~0.17 m lateral, neck to shoulder
SHOULDER_DROP = 0.03  # shoulders slightly below the neck
UPPER_ARM = 0.60  # ~0.28 m shoulder -> elbow
FOREARM = 0.53  # ~0.25 m elbow -> wrist

OBSERVED_JOINTS: tuple[str, ...] = (
    "neck",
    "nose",
    "left_wrist",
    "right_wrist",
    "left_hand_wrist",
    "right_hand_wrist",
)
"""Joints whose direction vector (joint - parent) comes from Kinect points: the neck (spine ->
head line), the nose (neck -> Kinect head), the wrists (IK elbow -> Kinect wrist) and the hand
wrists (Kinect wrist -> Kinect hand). All others (pelvis, spine, head top, shoulders, elbows,
fingers) are masked: 0 in model space."""

PHASE_HEADS: tuple[str, ...] = ("phase_right", "phase_left")
"""Label groups trained; both get the UCI (person-level) phase of the frame."""

UCI_TO_SCHEMA: dict[str, str] = {
    "D": "",
    "P": "prep",
    "S": "stroke",
    "H": "post.hold",
    "R": "retr",
}
"""UCI phase code -> schema class name of the phase groups (``""`` is class 0, "none")."""


def body_frame(rec: PhaseRecording) -> np.ndarray:
    """The Kinect points ``(T, 6, 3)`` float64 in the skeleton's frame, in units of D.

    Raw files: x grows to the subject's right, y grows downward, z is the (metric) distance from
    the sensor. Skeleton: x lateral with the left side positive, y up, z forward (toward the
    sensor); z is scaled by :data:`KINECT_Z_SCALE`; everything is divided by the recording's
    median spine-head distance D.
    """
    pts = rec.positions.reshape(rec.num_frames, len(KINECT_POINTS), 3).astype(np.float64)
    pts = pts * np.array([-1.0, -1.0, -KINECT_Z_SCALE])
    head, spine = pts[:, KINECT_POINTS.index("h")], pts[:, KINECT_POINTS.index("s")]
    return pts / float(np.median(np.linalg.norm(head - spine, axis=-1)))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def two_bone_elbow(
    shoulder: np.ndarray, wrist: np.ndarray, upper: float, fore: float, pole: np.ndarray
) -> np.ndarray:
    """Elbow positions ``(T, 3)`` of a two-bone arm reaching from ``shoulder`` to ``wrist``.

    The shoulder-wrist distance is clamped to the reachable range; the elbow bends toward
    ``pole`` (a ``(3,)`` direction, e.g. down and out), i.e. lies in the plane of the
    shoulder-wrist line and the pole.
    """
    reach = wrist - shoulder
    dist = np.linalg.norm(reach, axis=-1, keepdims=True)
    dist_c = np.clip(dist, abs(upper - fore) + 1e-6, upper + fore - 1e-6)
    u = _unit(reach)
    v = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    fallback = np.array([0.0, 0.0, -1.0]) - u[..., 2:3] * u  # pole parallel to the arm
    v = _unit(np.where(np.linalg.norm(v, axis=-1, keepdims=True) > 1e-6, v, fallback))
    cos_a = np.clip((upper**2 + dist_c**2 - fore**2) / (2 * upper * dist_c), -1.0, 1.0)
    return shoulder + upper * (cos_a * u + np.sqrt(1.0 - cos_a**2) * v)


def skeleton_positions(points: np.ndarray) -> np.ndarray:
    """53-joint positions ``(T, 53, 3)`` float32 from body-frame Kinect points ``(T, 6, 3)``.

    Observed joints sit at their Kinect points (:data:`POINT_TO_JOINT`); the neck on the
    spine-head line; the shoulders at the neck plus a lateral offset (perpendicular to the
    spine-head line); the elbows from :func:`two_bone_elbow` (bending down, out and back);
    every other joint at its parent plus the template pose's bone vector.
    """
    sk = UPPER_BODY
    get = {k: points[:, i] for i, k in enumerate(KINECT_POINTS)}
    placed: dict[int, np.ndarray] = {sk.index(j): get[p] for p, j in POINT_TO_JOINT.items()}
    up = _unit(get["h"] - get["s"])
    neck = get["s"] + NECK_FRACTION * (get["h"] - get["s"])
    placed[sk.index("neck")] = neck
    lateral = _unit(np.array([1.0, 0.0, 0.0]) - up[:, :1] * up)  # body x, orthogonal to up
    for side, sx in (("left", 1.0), ("right", -1.0)):
        shoulder = neck + sx * SHOULDER_HALF_WIDTH * lateral - SHOULDER_DROP * up
        placed[sk.index(f"{side}_shoulder")] = shoulder
        pole = np.array([0.5 * sx, -1.0, -0.3])
        wrist = placed[sk.index(f"{side}_wrist")]
        elbow = two_bone_elbow(shoulder, wrist, UPPER_ARM, FOREARM, pole)
        placed[sk.index(f"{side}_elbow")] = elbow
    template = positions_to_directions(template_pose(sk), sk).astype(np.float64)
    template = template / np.maximum(sk.bone_lengths[:, None], 1e-9) * 0.1  # D-scale bones
    out = np.zeros((points.shape[0], sk.n_joints, 3))
    spine = sk.index("spine")
    out[:, sk.parents[spine]] = placed[spine] - template[spine]  # pelvis under the spine
    for j in sk.order:
        p = sk.parents[j]
        if p < 0:
            continue
        out[:, j] = placed[j] if j in placed else out[:, p] + template[j]
    return out.astype(np.float32)


def observed_mask() -> np.ndarray:
    """``(53,)`` bool: True for :data:`OBSERVED_JOINTS`."""
    mask = np.zeros(UPPER_BODY.n_joints, bool)
    mask[[UPPER_BODY.index(n) for n in OBSERVED_JOINTS]] = True
    return mask


def recording_directions(rec: PhaseRecording, fps: float = MODEL_FPS) -> np.ndarray:
    """Raw (reboned, unnormalised) direction vectors ``(T', 53, 3)`` at ``fps``."""
    points = resample(body_frame(rec), rec.fps, fps)
    return clip_directions(skeleton_positions(points), UPPER_BODY)


def fit_normalizer(directions: list[np.ndarray], observed: np.ndarray) -> Normalizer:
    """Mean per coordinate; one angular scale pooled over the **observed** joints only.

    Same rule as :meth:`NormalizerAccumulator.finalize` (scale of bone j = s * length_j), but the
    masked joints, constant by construction, do not shrink ``s``.
    """
    acc = NormalizerAccumulator(UPPER_BODY.n_joints)
    for d in directions:
        acc.update(d)
    lengths = UPPER_BODY.bone_lengths.astype(np.float64)[:, None]
    unit_var = (acc.m2 / acc.count) / np.maximum(lengths, 1e-12) ** 2
    scale = float(np.sqrt(max(unit_var[observed].mean(), 1e-12)))
    return Normalizer(acc.mean, np.broadcast_to(scale * lengths, acc.mean.shape).copy())


def model_input(directions: np.ndarray, normalizer: Normalizer, observed: np.ndarray) -> np.ndarray:
    """Model-space input ``(T, 53, 3)`` float32: normalised, masked joints set to 0."""
    x = np.asarray(normalizer.normalize(directions), np.float32)
    return x * observed[:, None].astype(np.float32)


def resampled_labels(phases: np.ndarray, src_fps: float, n_frames: int) -> np.ndarray:
    """Phase of the nearest original frame for each of ``n_frames`` frames at 15 fps."""
    idx = np.rint(np.arange(n_frames) / MODEL_FPS * src_fps).astype(np.int64)
    return phases[np.clip(idx, 0, len(phases) - 1)]


def to_original_frames(pred: np.ndarray, dst_fps: float, n_frames: int) -> np.ndarray:
    """Predictions at 15 fps ``(T',)`` -> each original frame's nearest one ``(n_frames,)``."""
    idx = np.rint(np.arange(n_frames) / dst_fps * MODEL_FPS).astype(np.int64)
    return pred[np.clip(idx, 0, len(pred) - 1)]


def schema_targets(phases: np.ndarray, schema: LabelSchema) -> np.ndarray:
    """UCI phase ids ``(T,)`` -> label array ``(G, T)`` float32: the phase heads get
    :data:`UCI_TO_SCHEMA`'s class, every other group -1 (ignored by the loss)."""
    out = np.full((schema.n_groups, len(phases)), -1.0, np.float32)
    ids = np.asarray([schema.encode(PHASE_HEADS[0], UCI_TO_SCHEMA[p]) for p in PHASES])
    for name in PHASE_HEADS:
        out[schema.group(name).index] = ids[phases]
    return out


def schema_to_uci(schema: LabelSchema) -> np.ndarray:
    """``(C + 1,)`` map from a phase group's class id to the UCI phase id (both holds -> H)."""
    group = schema.group(PHASE_HEADS[0])
    names = [""] + [c.name for c in group.classes]
    back = {"": "D", "prep": "P", "stroke": "S", "retr": "R", "post.hold": "H", "pre.hold": "H"}
    return np.asarray([PHASES.index(back[n]) for n in names], np.int64)


def train_recognizer(
    xs: list[np.ndarray],
    ys: list[np.ndarray],
    cfg: ExperimentConfig,
    schema: LabelSchema,
    normalizer: Normalizer,
    steps: int,
    seed: int,
    crop: int = 96,
    batch_size: int = 16,
) -> LabelRecognizer:
    """Train ``build_recognizer(cfg, 53, schema)`` on model-space inputs and label arrays.

    Args:
        xs: per recording ``(T_i, 53, 3)`` model-space input (masked joints 0).
        ys: per recording ``(G, T_i)`` label arrays (:func:`schema_targets`).
        normalizer: the fold's normaliser (for the left-right mirror, ``recognizer.mirror``).
        steps: optimiser steps; batches of ``batch_size`` random ``crop``-frame windows.

    Returns:
        The trained recogniser in eval mode.
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = build_recognizer(cfg, UPPER_BODY.n_joints, schema)
    lengths = np.array([x.shape[0] for x in xs], np.float64)
    crop = int(min(crop, lengths.min()))
    if model.features is not None:  # standardise the gesture features on training crops
        fit = [
            xs[i][s : s + crop]
            for i in range(len(xs))
            for s in range(0, xs[i].shape[0] - crop + 1, crop)
        ][:256]
        model.features.fit(normalizer.mean, normalizer.std, torch.from_numpy(np.stack(fit)))
    rows = [g.index for g in schema.categorical_groups]
    opt_cfg = cfg.train.recognizer
    opt = torch.optim.AdamW(
        model.parameters(),
        lr=opt_cfg.lr,
        betas=tuple(opt_cfg.betas),
        weight_decay=opt_cfg.weight_decay,
    )
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    mirror = None
    if cfg.recognizer.mirror:
        space = MotionSpaceModule(normalizer.mean, normalizer.std, UPPER_BODY)
        mirror = MotionMirror(space, schema.mirror_order)
    keep = torch.from_numpy(observed_mask()[:, None].astype(np.float32))
    model.train()
    for _ in range(steps):
        bx, by = [], []
        for _ in range(batch_size):
            i = int(rng.choice(len(xs), p=lengths / lengths.sum()))
            start = int(rng.integers(0, xs[i].shape[0] - crop + 1))
            bx.append(xs[i][start : start + crop])
            by.append(ys[i][:, start : start + crop])
        motion, labels = torch.from_numpy(np.stack(bx)), torch.from_numpy(np.stack(by))
        if mirror is not None:
            m_motion, m_labels = mirror(motion, labels)
            motion = torch.cat([motion, m_motion * keep])  # masked joints stay 0
            labels = torch.cat([labels, m_labels])
        loss = recognizer_loss(model(motion), labels, rows)
        opt.zero_grad()
        loss.backward()
        if opt_cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(model.parameters(), opt_cfg.grad_clip)
        opt.step()
        sched.step()
    model.eval()
    return model


@torch.no_grad()
def predict_phases(model: LabelRecognizer, x: np.ndarray, schema: LabelSchema) -> np.ndarray:
    """UCI phase id per frame ``(T,)`` of model-space input ``(T, 53, 3)``: the two phase
    heads' probabilities averaged, holds merged (pre.hold + post.hold), then argmax."""
    logits = model(torch.from_numpy(x)[None])
    cats = [g.name for g in schema.categorical_groups]
    probs = sum(logits[cats.index(n)][0].softmax(-1) for n in PHASE_HEADS) / len(PHASE_HEADS)
    to_uci = torch.from_numpy(schema_to_uci(schema))
    merged = torch.zeros(probs.shape[0], len(PHASES)).index_add_(1, to_uci, probs)
    return merged.argmax(-1).numpy()


def frame_features(rec: PhaseRecording) -> np.ndarray:
    """Baseline input: normalised raw positions and velocities ``(T, 36)`` float32."""
    pos = rec.positions.reshape(rec.num_frames, -1, 3)  # (T, 6 points, xyz)
    spine, head = pos[:, KINECT_POINTS.index("s")], pos[:, KINECT_POINTS.index("h")]
    scale = float(np.median(np.linalg.norm(head - spine, axis=-1)))
    rel = ((pos - spine[:, None]) / scale).reshape(rec.num_frames, -1)
    vel = np.diff(rel, axis=0, prepend=rel[:1])
    return np.concatenate([rel, vel], axis=1).astype(np.float32)


class PhaseTCN(nn.Module):
    """Baseline: dilated temporal conv net ``(B, C_in, T)`` -> logits ``(B, n_classes, T)``."""

    def __init__(self, c_in: int, n_classes: int, width: int = 64, dilations=(1, 2, 4, 8)):
        super().__init__()
        self.inp = nn.Conv1d(c_in, width, 1)
        self.blocks = nn.ModuleList(
            nn.Sequential(
                nn.Conv1d(width, width, 3, padding=d, dilation=d),
                nn.GroupNorm(1, width),
                nn.ReLU(),
                nn.Dropout(0.2),
            )
            for d in dilations
        )
        self.out = nn.Conv1d(width, n_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits per frame."""
        h = self.inp(x)
        for block in self.blocks:
            h = h + block(h)
        return self.out(h)


def train_baseline(
    xs: list[np.ndarray], ys: list[np.ndarray], steps: int, seed: int, crop: int = 256
) -> PhaseTCN:
    """Baseline: class-weighted :class:`PhaseTCN` on ``(T_i, 36)`` inputs, ``(T_i,)`` labels."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    counts = np.bincount(np.concatenate(ys), minlength=len(PHASES)).astype(np.float64)
    weights = counts.sum() / np.maximum(counts, 1.0) / len(PHASES)
    model = PhaseTCN(xs[0].shape[1], len(PHASES))
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    loss_fn = nn.CrossEntropyLoss(weight=torch.tensor(weights, dtype=torch.float32))
    lengths = np.array([len(y) for y in ys], dtype=np.float64)
    model.train()
    for _ in range(steps):
        bx, by = [], []
        for _ in range(16):
            i = int(rng.choice(len(xs), p=lengths / lengths.sum()))
            start = int(rng.integers(0, len(ys[i]) - crop + 1))
            bx.append(xs[i][start : start + crop])
            by.append(ys[i][start : start + crop])
        x = torch.from_numpy(np.stack(bx)).transpose(1, 2)
        loss = loss_fn(model(x + 0.05 * torch.randn_like(x)), torch.from_numpy(np.stack(by)))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    model.eval()
    return model


def f1_scores(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Binary one-vs-rest F1 (percent) of every phase ``(n_classes,)``; 0 when undefined."""
    out = np.zeros(len(PHASES))
    for c in range(len(PHASES)):
        tp = np.sum((pred == c) & (true == c))
        denom = np.sum(pred == c) + np.sum(true == c)
        out[c] = 100.0 * 2 * tp / denom if denom else 0.0
    return out


def recognizer_fold(
    recs: list[PhaseRecording],
    dirs: list[np.ndarray],
    test: int,
    cfg: ExperimentConfig,
    schema: LabelSchema,
    steps: int,
    seed: int,
) -> np.ndarray:
    """Train on every recording but ``test``; predicted UCI phase per original test frame."""
    train = [i for i in range(len(recs)) if i != test]
    observed = observed_mask()
    norm = fit_normalizer([dirs[i] for i in train], observed)
    xs = [model_input(dirs[i], norm, observed) for i in train]
    ys = [
        schema_targets(resampled_labels(recs[i].phases, recs[i].fps, len(dirs[i])), schema)
        for i in train
    ]
    model = train_recognizer(xs, ys, cfg, schema, norm, steps, seed)
    pred = predict_phases(model, model_input(dirs[test], norm, observed), schema)
    return to_original_frames(pred, recs[test].fps, recs[test].num_frames)


def baseline_fold(recs: list[PhaseRecording], test: int, steps: int, seed: int) -> np.ndarray:
    """The :class:`PhaseTCN` baseline's predicted phase per original test frame (30 fps)."""
    train = [i for i in range(len(recs)) if i != test]
    feats = [frame_features(r) for r in recs]
    cat = np.concatenate([feats[i] for i in train])
    mean, std = cat.mean(0), cat.std(0) + 1e-6
    xs = [(feats[i] - mean) / std for i in train]
    model = train_baseline(xs, [recs[i].phases for i in train], steps, seed)
    with torch.no_grad():
        x = torch.from_numpy((feats[test] - mean) / std).T[None]
        return model(x)[0].argmax(0).numpy()


def report(label: str, recs: list[PhaseRecording], preds: list[np.ndarray]) -> None:
    """Print each fold's scores, then one line per mean figure."""
    names = [r.name for r in recs]
    f1s, accs = [], []
    for k, (rec, pred) in enumerate(zip(recs, preds, strict=True)):
        f1 = f1_scores(pred, rec.phases)
        acc = 100.0 * float(np.mean(pred == rec.phases))
        f1s.append(f1)
        accs.append(acc)
        cells = " ".join(f"{p}={v:.1f}" for p, v in zip(PHASES, f1, strict=True))
        train = "+".join(n for i, n in enumerate(names) if i != k)
        print(
            f"{label} fold test={rec.name} train={train}: {cells} macro={f1.mean():.1f} "
            f"acc={acc:.1f}"
        )
    mean_f1 = np.mean(f1s, axis=0)
    for c, p in enumerate(PHASES):
        ref = f" (published SVM {PUBLISHED[p]:.1f})" if p in PUBLISHED else " (not published)"
        print(f"{label} uci phase {PHASE_NAMES[p]} F1: {mean_f1[c]:.1f}{ref}")
    print(f"{label} uci phase 5-class macro F1: {mean_f1.mean():.1f}")
    print(f"{label} uci phase frame accuracy: {np.mean(accs):.1f}")


def main(argv: list[str] | None = None) -> int:
    """Run the leave-one-recording-out benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--config", default="tiny", help="packaged config (tiny, paper) or a YAML")
    ap.add_argument("--steps", type=int, default=300, help="training steps per fold")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--baseline", action="store_true", help="also run the PhaseTCN baseline")
    ap.add_argument("--baseline-steps", type=int, default=200)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    names = list_recordings(args.data)
    if len(names) < 2:
        print(f"uci_phase: need >= 2 recordings in {args.data}, found {names}", file=sys.stderr)
        return 2
    cfg, schema = load_config(args.config), load_schema()
    recs = [read_recording(args.data, n) for n in names]
    dirs = [recording_directions(r) for r in recs]
    t0 = time.perf_counter()
    preds = [
        recognizer_fold(recs, dirs, k, cfg, schema, args.steps, args.seed + k)
        for k in range(len(recs))
    ]
    report(f"recognizer[{args.config}]", recs, preds)
    print(f"recognizer time: {time.perf_counter() - t0:.1f} s on {args.threads} threads")
    if args.baseline:
        t0 = time.perf_counter()
        preds = [
            baseline_fold(recs, k, args.baseline_steps, args.seed + k) for k in range(len(recs))
        ]
        report("baseline", recs, preds)
        print(f"baseline time: {time.perf_counter() - t0:.1f} s on {args.threads} threads")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
