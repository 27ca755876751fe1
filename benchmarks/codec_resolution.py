"""How much stroke motion a generator can get through the motion codec: an oracle aligner.

The temporal aligner decodes one codec window per frame (the window predicted at frame ``s``
covers frames ``s - c .. s - c + w - 1``) and averages the overlaps
(:mod:`gesturegen.models.aligner`). The best any generator can do through that path is to
predict, at every frame, the codec's own latents of the ground-truth window around it. This
benchmark does exactly that for the annotated clips of a split: every sliding window of the
ground truth is encoded (continuous latents, and quantised to code ids), decoded, and the
windows averaged as the aligner averages them. It prints, per variant, the wrist's speed during
``stroke`` frames over the ground truth's (1: the stroke moves as in the data) and the mean
wrist position error, beside two checks: the ground truth's own windows averaged (must give 1
and 0) and the codec's ordinary reconstruction of back-to-back windows (``forward``), whose
speed includes the jumps at window boundaries.

Usage::

    python benchmarks/codec_resolution.py demo_out/run demo_out/data [--split train]
        [--codec OTHER_RUN]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from gesturegen.checkpoint import RunDir
from gesturegen.data.motion_space import MotionSpace
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import annotated_eval_clips
from gesturegen.labels import load_schema
from gesturegen.models.aligner import overlap_average, window_offset
from gesturegen.models.loaders import load_codec
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, UPPER_BODY

NECK = UPPER_BODY.index("neck")
SIDES = (("left", LEFT_WRIST), ("right", RIGHT_WRIST))


def sliding_windows(x: torch.Tensor, window: int) -> torch.Tensor:
    """``(T, J, 3) -> (T, window, J, 3)``: the window the aligner predicts at every frame
    (frames ``s - c .. s - c + window - 1``, the first and last frame repeated past the ends)."""
    c = window_offset(window)
    pad = torch.cat([x[:1].repeat(c, 1, 1), x, x[-1:].repeat(window, 1, 1)])
    return torch.stack([pad[s : s + window] for s in range(len(x))])


def oracle_variants(codec: MotionCodec, x: torch.Tensor) -> dict[str, torch.Tensor]:
    """Normalised motion ``(T, J, 3)`` through the aligner's path with the codec's own latents
    of every sliding window: ``continuous`` and ``quantised`` latents (windows averaged), the
    ground truth's windows averaged (``identity``) and the codec's back-to-back reconstruction
    (``back_to_back``, the last ``T % window`` frames repeated from the one before)."""
    w, t = codec.window, len(x)
    windows = sliding_windows(x, w)  # (T, w, J, 3)
    with torch.no_grad():
        h, top = codec._encode_frames(windows.permute(0, 2, 3, 1).reshape(t, -1, w))
        bottom = codec._bottom(h, codec.top_expander(top))
        continuous = codec.decode_latents(top, bottom)
        q_top = codec.top_quantizer.lookup(codec.top_quantizer.encode(top))
        q_bottom = codec.bottom_quantizer.encode(codec._bottom(h, codec.top_expander(q_top)))
        quantised = codec.decode_latents(q_top, codec.bottom_quantizer.lookup(q_bottom))
        n = (t // w) * w
        recon = codec(x[None, :n]).recon[0]
    recon = torch.cat([recon, recon[-1:].repeat(t - n, 1, 1)])
    return {
        "continuous": overlap_average(continuous[None])[0],
        "quantised": overlap_average(quantised[None])[0],
        "identity": overlap_average(windows[None])[0],
        "back_to_back": recon,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="trained run (its normaliser and codec)")
    p.add_argument("data", type=Path, help="prepared dataset")
    p.add_argument("--split", default="test")
    p.add_argument("--codec", type=Path, default=None, help="take the codec of this run instead")
    args = p.parse_args(argv)
    try:
        run = RunDir(args.run)
        cfg = run.config()
        space = MotionSpace.load(args.run / "normalizer.npz")
        schema = load_schema()
        source = RunDir(args.codec) if args.codec else run
        codec = load_codec(source, source.config(), source.dims(), "the oracle aligner")
        clips = annotated_eval_clips(args.data, args.split, cfg, space, schema)
    except (UserError, FileNotFoundError) as exc:
        print(exc)
        return 2
    if not clips:
        print(f"{args.data}: no annotated clips in the {args.split} split")
        return 2
    sums: dict[str, list[float]] = {}  # variant -> [stroke speed, truth's, error sum, frames]
    for clip in clips:
        labels = clip.labels
        truth = clip.gt_positions[: labels.shape[1]]
        x = torch.from_numpy(np.ascontiguousarray(space.encode(truth), np.float32))
        hands = []  # per hand: its stroke frames, the true wrist and its stroke path length
        for side, joint in SIDES:
            phase = schema.group(f"phase_{side}")
            stroke = np.rint(labels[phase.index, 1:]) == schema.encode(phase.name, "stroke")
            true = truth[:, joint] - truth[:, NECK]
            true_path = float(np.linalg.norm(np.diff(true, axis=0), axis=1)[stroke].sum())
            hands.append((joint, stroke, true, true_path))
        for name, motion in oracle_variants(codec, x).items():
            pos = space.decode(motion.numpy())
            acc = sums.setdefault(name, [0.0, 0.0, 0.0, 0.0])
            for joint, stroke, true, true_path in hands:
                wrist = pos[:, joint] - pos[:, NECK]
                acc[0] += float(np.linalg.norm(np.diff(wrist, axis=0), axis=1)[stroke].sum())
                acc[1] += true_path
                acc[2] += float(np.linalg.norm(wrist - true, axis=1).sum())
                acc[3] += len(wrist)
    print(f"{len(clips)} {args.split} clips, codec window {codec.window}")
    print(f"{'variant':14s} {'stroke speed / truth':>21s} {'wrist error':>12s}")
    for name, (speed, true, err, frames) in sums.items():
        print(f"{name:14s} {speed / max(true, 1e-12):21.3f} {err / frames:12.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
