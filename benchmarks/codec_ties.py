"""How close the audio codec's fast inference encoder comes to flipping a nearest code.

Under ``torch.inference_mode`` the audio codec's encoder runs the closed-form Mish
(:func:`gesturegen.modules.activations.mish`) and trusts its nearest code only where the
relative distance margin (:meth:`VectorQuantizer.encode_with_margin`) is at least
:data:`gesturegen.models.audio_codec.TIE_MARGIN`; below it the chunk is encoded again exactly as
in training. For a trained run's codec on a real recording this prints:

* the largest change of the latents between the fast and the exact encoder (absolute and over
  the largest latent);
* the largest change of a relative margin between the two (the room the threshold needs);
* how many nearest codes differ between the two (flips);
* the share of choices below the threshold, and the share of generator chunks (10 codec chunks
  of the pipeline's 2.3 s window) that would run the exact encoder as well.

Usage::

    python benchmarks/codec_ties.py --run demo_out/run [--audio WAV] [--seconds 60]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from gesturegen.checkpoint import RunDir
from gesturegen.data.features.audio import load_audio
from gesturegen.models.audio_codec import TIE_MARGIN
from gesturegen.models.loaders import load_audio_codec

FIXTURE = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "fixtures"
    / "speech"
    / "2_scott_0_2_2.wav"
)
CHUNKS_PER_CALL = 10  # codec chunks in one generator window (34 frames at 15 fps, 0.25 s each)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", default="demo_out/run")
    parser.add_argument("--audio", default=str(FIXTURE))
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    run = RunDir(args.run)
    cfg, dims = run.config(), run.dims()
    if not cfg.generator.use_audio_codec:
        raise SystemExit(f"{args.run}: the run has no audio codec")
    codec = load_audio_codec(run, cfg, dims)
    wave = load_audio(args.audio, cfg.data)[: int(args.seconds * cfg.data.sample_rate)]
    audio = torch.from_numpy(np.ascontiguousarray(wave, np.float32))[None]
    with torch.inference_mode():
        chunks, _ = codec._chunks(audio)
        exact = codec._encode(chunks)  # as in training
        fast = codec._encode(chunks, exact=False)  # the closed-form Mish
        ids_exact, margin_exact = codec.quantizer.encode_with_margin(exact)
        ids_fast, margin_fast = codec.quantizer.encode_with_margin(fast)
    dz = (fast - exact).abs().max().item()
    per_chunk_below = (margin_fast < TIE_MARGIN).reshape(chunks.shape[1], -1).any(1).numpy()
    calls = np.lib.stride_tricks.sliding_window_view(per_chunk_below, CHUNKS_PER_CALL).any(1)
    print(f"{args.audio}: {chunks.shape[1]} codec chunks, {ids_exact.numel()} nearest-code choices")
    print(
        f"latents: max |fast - exact| {dz:.2e} ({dz / exact.abs().max().item():.2e} of the largest)"
    )
    print(
        f"relative margin: max |fast - exact| {(margin_fast - margin_exact).abs().max().item():.2e}"
    )
    print(f"flips: {int((ids_fast != ids_exact).sum())}")
    below = (margin_fast < TIE_MARGIN).float().mean().item()
    print(
        f"below TIE_MARGIN {TIE_MARGIN:g}: {100 * below:.2f}% of choices; generator windows "
        f"that encode again exactly: {100 * calls.mean():.1f}%"
    )


if __name__ == "__main__":
    main()
