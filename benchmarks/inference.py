"""Inference speed: real-time factor and first-chunk latency on 60 s of audio.

For the tiny and the paper config (random weights: speed does not depend on training), it
prints the generator alone (features precomputed) and the whole ``generate`` path (audio
feature extraction, word and label tables, chunked generation, blending, rebone), plus the
first-chunk latency of the streaming API and the peak memory of the process.

    .venv/bin/python benchmarks/inference.py [--seconds 60] [--threads 2]
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import numpy as np
import torch

from gesturegen.config import load_config
from gesturegen.data.features.audio import feature_dim
from gesturegen.data.features.text import Vocabulary
from gesturegen.data.normalization import Normalizer
from gesturegen.models import builders
from gesturegen.models.builders import ModelDims, count_parameters
from gesturegen.pipeline import GesturePipeline
from gesturegen.records import WordTiming

ROOT = Path(__file__).resolve().parents[1]


def speech_like(seconds: float, sr: int = 16000) -> np.ndarray:
    rng = np.random.default_rng(0)
    t = np.arange(int(seconds * sr)) / sr
    env = (np.sin(2 * np.pi * 3.0 * t) > 0).astype(np.float32)
    f0 = 140 + 30 * np.sin(2 * np.pi * 0.5 * t)
    voiced = np.sin(2 * np.pi * np.cumsum(f0) / sr) * env
    return (0.3 * voiced + 0.01 * rng.standard_normal(len(t))).astype(np.float32)


def build(name: str) -> GesturePipeline:
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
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
    norm = Normalizer(np.zeros((j, 3), np.float32), np.full((j, 3), 0.05, np.float32))
    params = count_parameters(gen)
    print(
        f"{name} generator: {params['trainable'] / 1e6:.1f} M trainable parameters "
        f"({params['total'] / 1e6:.1f} M with the frozen codec, aPN and audio codec)"
    )
    return GesturePipeline(cfg, gen, norm, vocab, ["unknown", "spk01", "spk02", "spk03"])


def words_for(seconds: float) -> list[WordTiming]:
    vocab = ("go", "left", "at", "the", "church", "then", "right")
    return [
        WordTiming(i * 0.4, i * 0.4 + 0.3, vocab[i % len(vocab)]) for i in range(int(seconds / 0.4))
    ]


def bench(name: str, seconds: float) -> None:
    pipe = build(name)
    audio = speech_like(seconds)
    words = words_for(seconds)
    pipe.generate(audio[:32000], 16000, words[:5])  # warm-up
    # whole generate path
    t = time.perf_counter()
    res = pipe.generate(audio, 16000, words)
    whole = time.perf_counter() - t
    # generator alone: rerun the chunk loop on precomputed inputs
    gen_time = _generator_only(pipe, res.chunk_starts, seconds)
    t = time.perf_counter()
    first = next(iter(pipe.stream(audio, 16000, words)))
    latency = time.perf_counter() - t
    print(
        f"{name} generator: {seconds / gen_time:.1f}x real time "
        f"({1000 * gen_time / len(res.chunk_starts):.0f} ms per {pipe.seed_frames}+"
        f"{pipe.gen_frames}-frame chunk, batch 1)"
    )
    print(
        f"{name} whole generate: {seconds / whole:.1f}x real time ({seconds:.0f} s of audio "
        f"in {whole:.2f} s, features included)"
    )
    print(f"{name} first chunk: {latency:.3f} s ({len(first.positions)} frames)")


@torch.no_grad()
def _generator_only(pipe: GesturePipeline, starts, seconds: float) -> float:
    from gesturegen.models.generator import GeneratorInputs

    d = pipe.cfg.data
    m, n = pipe.seed_frames, pipe.gen_frames
    window, r = m + n, d.audio_frames_per_motion_frame
    j = 53
    s = int(round(window / d.fps * d.sample_rate))
    inputs = GeneratorInputs(
        seed=torch.zeros(1, m, j, 3),
        audio_features=torch.randn(1, window * r, feature_dim(d)),
        words=torch.ones(1, window, dtype=torch.long),
        labels=torch.full((1, 17, window), -1.0),
        speaker=torch.tensor([1]),
        audio=torch.randn(1, s) * 0.1,
    )
    t = time.perf_counter()
    for _ in starts:
        out = pipe.generator(inputs).motion
        inputs.seed = out[:, n : n + m]
    return time.perf_counter() - t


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
