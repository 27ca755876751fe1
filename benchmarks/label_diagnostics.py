"""Where a label group's information gets lost on its way to the motion (one trained run).

Prints, for a run:

1. per categorical group, the label encoder's latents of every class: the mean pairwise
   distance of their means ``mu`` and the mean sampling sd ``exp(logvar / 2)``; their ratio is
   the group's signal-to-noise ratio in training (the sample is ``mu + sd * noise``);
2. for a right-hand stroke with hand shape ``G`` vs ``B`` (``steering.shape_table``) on the
   first annotated test clip: the mean absolute difference of the fused label embedding, of the
   right-hand joint positions and of the right-arm positions between the two requests;
3. the fingertip ratio of both requests per hand (``steering.shape_contrast``).

Usage::

    python benchmarks/label_diagnostics.py --run demo_out/run --corpus demo_out/corpus/saga
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from gesturegen.evaluation.steering import shape_contrast, shape_table
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.models.label_encoder import LabelEncoder
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.skeleton import UPPER_BODY


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--corpus", type=Path, required=True, help="annotated corpus folder")
    args = ap.parse_args()
    pipe = GesturePipeline.from_checkpoint(args.run)
    encoder = next(m for m in pipe.generator.modules() if isinstance(m, LabelEncoder))
    print("group: mean pairwise |mu_a - mu_b| / mean sd = signal-to-noise")
    with torch.no_grad():
        for group, enc in zip(encoder.groups, encoder.encoders):
            if not group.categorical:
                continue
            ids = torch.arange(group.n_classes + 1, dtype=torch.float32)[None]
            mu, logvar = enc(ids, torch.ones_like(ids, dtype=torch.bool))
            d = torch.cdist(mu[0], mu[0])
            dist = float(d.sum() / (d.numel() - len(d)))
            sd = float((0.5 * logvar[0]).exp().mean())
            print(f"  {group.name}: {dist:.3f} / {sd:.3f} = {dist / sd:.2f}")
    clips = [c for c, s in sorted(read_splits(args.corpus).items()) if s == "test"]
    clip = next(c for c in (read_clip(args.corpus / c) for c in clips) if c.annotated)
    n = pipe.frames_for_samples(len(clip.audio), clip.sample_rate)
    speaker = clip.speaker if pipe.knows_speaker(clip.speaker) else None
    request = GenerationRequest(clip.audio, clip.sample_rate, clip.words, None, speaker, 0)
    tables = np.stack(
        [shape_table(pipe.schema, n, pipe.fps, "right", 2.0, 4.0, s) for s in ("G", "B")]
    )
    positions = pipe.generate_variants(request, tables)
    span = slice(int(2.0 * pipe.fps), int(4.0 * pipe.fps))
    with torch.no_grad():
        emb = encoder(torch.from_numpy(tables).to(pipe.device)).embedding.cpu().numpy()
    hand, arm = UPPER_BODY.parts["right_hand"], UPPER_BODY.parts["right_arm"]
    print(f"G vs B right-hand stroke on {clip.clip_id}, 2-4 s:")
    print(
        f"  fused label embedding |G - B|: {np.abs(emb[0, span] - emb[1, span]).mean():.4f} "
        f"(mean |embedding| {np.abs(emb[0]).mean():.4f})"
    )
    for name, part in (("right hand", hand), ("right arm", arm)):
        diff = np.abs(positions[0, span, part] - positions[1, span, part]).mean()
        print(f"  {name} positions |G - B|: {diff:.5f}")
    for h in ("right", "left"):
        ratios = shape_contrast(pipe, clip, h)
        print(f"  fingertip ratio {h}: " + ", ".join(f"{k} {v:.2f}" for k, v in ratios.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
