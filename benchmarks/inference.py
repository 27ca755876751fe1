"""Inference speed: real-time factor and first-chunk latency on 60 s of audio.

For the tiny and the paper config (random weights: speed does not depend on training), it
prints the pipeline's chunk loop alone (``GesturePipeline.stream_prepared`` on inputs already
computed by ``prepare``: generator, joins, decoding to positions) and the whole ``generate``
path (audio feature extraction, word and label tables, the same chunk loop), plus the
first-chunk latency of the streaming API and the peak memory of the process.

    .venv/bin/python benchmarks/inference.py [--seconds 60] [--threads 2]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch

from gesturegen.config import load_config
from gesturegen.data.features.audio import feature_dim
from gesturegen.data.features.text import Vocabulary
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.normalization import Normalizer
from gesturegen.dims import ModelDims
from gesturegen.models import builders
from gesturegen.models.builders import count_parameters
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.records import WordTiming


def speech_like(seconds: float, sr: int = 16000) -> np.ndarray:
    rng = np.random.default_rng(0)
    t = np.arange(int(seconds * sr)) / sr
    env = (np.sin(2 * np.pi * 3.0 * t) > 0).astype(np.float32)
    f0 = 140 + 30 * np.sin(2 * np.pi * 0.5 * t)
    voiced = np.sin(2 * np.pi * np.cumsum(f0) / sr) * env
    return (0.3 * voiced + 0.01 * rng.standard_normal(len(t))).astype(np.float32)


def build(name: str) -> GesturePipeline:
    cfg = load_config(name)  # a packaged config: "tiny" or "paper"
    words = ("go", "left", "at", "the", "church", "then", "right")
    vocab = Vocabulary(("<pad>", "<unk>", *words))
    dims = ModelDims.from_config(
        cfg, audio_feature_dim=feature_dim(cfg.data), vocab_size=len(vocab), n_speakers=4
    )
    torch.manual_seed(0)
    codec = builders.build_codec(cfg, dims)
    audio_codec = builders.build_audio_codec(cfg, dims) if cfg.generator.use_audio_codec else None
    predictor = builders.build_apn(cfg, dims, codec) if cfg.generator.use_apn else None
    gen = builders.build_generator(cfg, dims, codec, predictor, audio_codec)
    j = dims.n_joints
    space = MotionSpace(Normalizer(np.zeros((j, 3)), np.full((j, 3), 0.05)))
    params = count_parameters(gen)
    print(
        f"{name} generator: {params['trainable'] / 1e6:.1f} M trainable parameters "
        f"({params['total'] / 1e6:.1f} M with the frozen codec, aPN and audio codec)"
    )
    return GesturePipeline(cfg, gen, space, vocab, ["unknown", "spk01", "spk02", "spk03"])


def words_for(seconds: float) -> list[WordTiming]:
    vocab = ("go", "left", "at", "the", "church", "then", "right")
    return [
        WordTiming(i * 0.4, i * 0.4 + 0.3, vocab[i % len(vocab)]) for i in range(int(seconds / 0.4))
    ]


def bench(name: str, seconds: float) -> None:
    pipe = build(name)
    audio = speech_like(seconds)
    words = words_for(seconds)
    request = GenerationRequest(audio, 16000, words)
    pipe.generate(GenerationRequest(audio[:32000], 16000, words[:5]))  # warm-up
    # whole generate path
    t = time.perf_counter()
    res = pipe.generate(request)
    whole = time.perf_counter() - t
    # the chunk loop alone, on inputs prepared beforehand
    prepared = pipe.prepare(request)
    t = time.perf_counter()
    chunks = list(pipe.stream_prepared(prepared))
    loop_time = time.perf_counter() - t
    assert sum(len(c.positions) for c in chunks) == len(res.positions)
    t = time.perf_counter()
    first = next(iter(pipe.stream(request)))
    latency = time.perf_counter() - t
    print(
        f"{name} chunk loop: {seconds / loop_time:.1f}x real time "
        f"({1000 * loop_time / len(res.chunk_starts):.0f} ms per {pipe.seed_frames}+"
        f"{pipe.gen_frames}-frame chunk, batch 1)"
    )
    print(
        f"{name} whole generate: {seconds / whole:.1f}x real time ({seconds:.0f} s of audio "
        f"in {whole:.2f} s, features included)"
    )
    print(f"{name} first chunk: {latency:.3f} s ({len(first.positions)} frames)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--configs", nargs="+", default=["tiny", "paper"])
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, {args.seconds:.0f} s of audio")
    for name in args.configs:
        bench(name, args.seconds)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory: {peak:.0f} MB")


if __name__ == "__main__":
    main()
