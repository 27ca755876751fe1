"""Benchmark: frame-level gesture-phase recognition on the UCI Gesture Phase Segmentation data.

Protocol (written down in ``docs/uci_phase.md``):

* data: the recordings in ``--data`` (the fixture holds A1, A2, B1, C1), read with
  :func:`gesturegen.corpora.readers.uci_phase.read_recording`; ground truth is the va3 phase label
  (D rest, P preparation, S stroke, H hold, R retraction) of every frame;
* input per frame: the 18 raw coordinates made relative to the spine and divided by the
  recording's median head-spine distance, plus their frame-to-frame velocity (36 channels),
  standardised with the training folds' mean and std;
* model: a small non-causal temporal conv net (receptive field ~1 s at 30 fps) with one 5-way
  softmax per frame, trained with class-weighted cross-entropy on random 256-frame crops;
* evaluation: leave-one-recording-out: train on all other recordings, test on the held-out one
  (every frame); per phase, the binary one-vs-rest F-score of the 5-class prediction, and the
  5-class macro-F1; each fold and the mean over folds are printed.

Fixed seeds, CPU only; about two minutes on 2 busy cores. Prints one line per figure, e.g.::

    uci phase stroke F1: 61.2 (published SVM 78.4)

Usage: ``python benchmarks/uci_phase.py [--data ../shared/fixtures/gesture_phase] [--steps 200]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gesturegen.corpora.readers.uci_phase import (
    COORDINATES,
    PHASE_NAMES,
    PHASES,
    PhaseRecording,
    list_recordings,
    read_recording,
)

PUBLISHED = {"H": 65.3, "S": 78.4, "P": 89.4, "R": 77.6}
"""Madeo, Lima, Peres 2013, Table 8: frame-level binary SVM F-scores (percent)."""

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gesture_phase"


def frame_features(rec: PhaseRecording) -> np.ndarray:
    """Normalised positions and velocities ``(T, 36)`` float32 of one recording."""
    pos = rec.positions.reshape(rec.num_frames, -1, 3)  # (T, 6 points, xyz)
    names = [c[:-1] for c in COORDINATES[::3]]
    spine, head = pos[:, names.index("s")], pos[:, names.index("h")]
    scale = float(np.median(np.linalg.norm(head - spine, axis=-1)))
    rel = ((pos - spine[:, None]) / scale).reshape(rec.num_frames, -1)
    vel = np.diff(rel, axis=0, prepend=rel[:1])
    return np.concatenate([rel, vel], axis=1).astype(np.float32)


class PhaseTCN(nn.Module):
    """Non-causal dilated temporal conv net: ``(B, C_in, T)`` -> logits ``(B, n_classes, T)``."""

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


def train_fold(
    xs: list[np.ndarray], ys: list[np.ndarray], steps: int, seed: int, crop: int = 256
) -> PhaseTCN:
    """Train on standardised ``(T_i, C)`` inputs and ``(T_i,)`` labels; returns the model."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    counts = np.bincount(np.concatenate(ys), minlength=len(PHASES)).astype(np.float64)
    weights = counts.sum() / np.maximum(counts, 1.0) / len(PHASES)
    model = PhaseTCN(xs[0].shape[1], len(PHASES))
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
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
        noise = 0.05 * torch.randn_like(x)
        loss = loss_fn(model(x + noise), torch.from_numpy(np.stack(by)))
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


def main(argv: list[str] | None = None) -> int:
    """Run the leave-one-recording-out benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--steps", type=int, default=200, help="training steps per fold")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    names = list_recordings(args.data)
    if len(names) < 2:
        print(f"uci_phase: need >= 2 recordings in {args.data}, found {names}", file=sys.stderr)
        return 2
    recs = [read_recording(args.data, n) for n in names]
    feats = [frame_features(r) for r in recs]
    t0 = time.perf_counter()
    per_fold = []
    for k, test in enumerate(recs):
        train_idx = [i for i in range(len(recs)) if i != k]
        cat = np.concatenate([feats[i] for i in train_idx])
        mean, std = cat.mean(0), cat.std(0) + 1e-6
        xs = [(feats[i] - mean) / std for i in train_idx]
        model = train_fold(xs, [recs[i].phases for i in train_idx], args.steps, args.seed + k)
        with torch.no_grad():
            x = torch.from_numpy((feats[k] - mean) / std).T[None]
            pred = model(x)[0].argmax(0).numpy()
        f1 = f1_scores(pred, test.phases)
        acc = 100.0 * float(np.mean(pred == test.phases))
        per_fold.append((f1, acc))
        cells = " ".join(f"{p}={v:.1f}" for p, v in zip(PHASES, f1, strict=True))
        print(
            f"fold test={test.name} train={'+'.join(names[i] for i in train_idx)}: {cells} "
            f"macro={f1.mean():.1f} acc={acc:.1f}"
        )
    mean_f1 = np.mean([f for f, _ in per_fold], axis=0)
    for c, p in enumerate(PHASES):
        ref = f" (published SVM {PUBLISHED[p]:.1f})" if p in PUBLISHED else " (not published)"
        print(f"uci phase {PHASE_NAMES[p]} F1: {mean_f1[c]:.1f}{ref}")
    print(f"uci phase 5-class macro F1: {mean_f1.mean():.1f}")
    print(f"uci phase frame accuracy: {np.mean([a for _, a in per_fold]):.1f}")
    print(f"uci phase time: {time.perf_counter() - t0:.1f} s on {args.threads} threads")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
