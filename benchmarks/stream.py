"""Streaming engine: chunk latency and memory against the stream length; per-chunk inputs
against the whole-clip ones.

1. For the ``tiny`` and ``paper`` configs (random generator weights: speed does not depend on
   training; the run's loudness rule and feature standardisation are in place), a
   :class:`~gesturegen.streaming.StreamSession` is fed 20, 60 and 600 s of speech-like audio in
   0.1 s pieces as fast as it takes them, polling after every piece, keeping no motion. A
   chunk's latency runs from just before the piece holding its last needed sample is fed to
   the moment its frames come out of ``poll``. Printed: the first chunk's latency (the best
   of 5 fresh sessions, words of the whole stream given at the start; and the median and the
   last chunk's over the whole stream), the peak of the memory traced by ``tracemalloc`` (numpy and
   Python objects; torch tensors are not traced, the generator's are per chunk) in a second
   pass, the process RSS growth, and the largest rolling buffer.
2. Per-chunk inputs (what the engine feeds the generator) against the whole-clip inputs
   (``PreparedRequest`` reference: what ``prepare`` computes for training): audio features in
   units of each channel's spread, the waveform level (the causal loudness rule against the
   whole-clip gain), and with ``paper_pretrained`` (the bundled Whisper tiny.en and MiniLM) the
   pretrained speech and text features; on the real-speech fixture when it is there.
3. With ``--checkpoint RUN`` (a trained run): what the input difference does to the motion,
   ``generate`` against the same chunk loop fed the whole-clip inputs.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/stream.py [--threads 2]
        [--seconds 20 60 600] [--configs tiny paper] [--checkpoint RUN] [--no-pretrained]
        [--latency-only]
"""

from __future__ import annotations

import argparse
import gc
import os
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # see benchmarks/inference.py

import numpy as np  # noqa: E402
import torch  # noqa: E402

from gesturegen.config import load_config  # noqa: E402
from gesturegen.data.chunk_inputs import ChunkFeatures  # noqa: E402
from gesturegen.data.features.audio import feature_dim, load_audio  # noqa: E402
from gesturegen.data.features.loudness import LoudnessSettings  # noqa: E402
from gesturegen.data.features.pretrained_cache import (  # noqa: E402
    SPEECH_FIELD,
    TEXT_FIELD,
    PretrainedFeatures,
)
from gesturegen.data.features.text import Vocabulary  # noqa: E402
from gesturegen.data.motion_space import MotionSpace  # noqa: E402
from gesturegen.data.normalization import AudioStats, Normalizer  # noqa: E402
from gesturegen.dims import ModelDims  # noqa: E402
from gesturegen.models import builders  # noqa: E402
from gesturegen.modules import lanes  # noqa: E402
from gesturegen.pipeline import GenerationRequest, GesturePipeline  # noqa: E402
from gesturegen.records import WordTiming  # noqa: E402
from gesturegen.runtime import cpu_threads  # noqa: E402
from gesturegen.streaming import StreamSession  # noqa: E402

GENERATOR_THREADS: int | None = None  # --generator-threads (None: the pipeline's rule)

SR = 16000
SPEECH = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "speech"
WORDS = ("go", "left", "at", "the", "church", "then", "right")


def speech_like(seconds: float, seed: int = 0) -> np.ndarray:
    """Voiced bursts at 3 Hz with a drifting pitch, a noise floor and a slow level change."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * SR)) / SR
    env = (np.sin(2 * np.pi * 3.0 * t) > 0).astype(np.float32)
    f0 = 140 + 30 * np.sin(2 * np.pi * 0.5 * t)
    voiced = np.sin(2 * np.pi * np.cumsum(f0) / SR) * env
    level = 0.3 * (1 + 0.5 * np.sin(2 * np.pi * t / 7.0))
    return (level * voiced + 0.01 * rng.standard_normal(len(t))).astype(np.float32)


def words_for(seconds: float) -> list[WordTiming]:
    return [
        WordTiming(i * 0.4, i * 0.4 + 0.3, WORDS[i % len(WORDS)]) for i in range(int(seconds / 0.4))
    ]


def build(name: str, pretrained: bool = False) -> GesturePipeline:
    """An untrained pipeline of a packaged config, with the config's loudness rule."""
    cfg = load_config(name)
    vocab = Vocabulary(("<pad>", "<unk>", *WORDS))
    extractors = PretrainedFeatures.from_config(cfg.data, use_cache=False) if pretrained else None
    widths = extractors.dims if extractors is not None else {}
    dims = ModelDims.from_config(
        cfg,
        audio_feature_dim=feature_dim(cfg.data),
        vocab_size=len(vocab),
        n_speakers=4,
        text_feature_dim=widths.get(TEXT_FIELD, 0),
        speech_feature_dim=widths.get(SPEECH_FIELD, 0),
    )
    torch.manual_seed(0)
    gen = builders.build_fresh_generator(cfg, dims)
    j = dims.n_joints
    space = MotionSpace(Normalizer(np.zeros((j, 3)), np.full((j, 3), 0.05)))
    f = feature_dim(cfg.data)
    stats = AudioStats(LoudnessSettings.from_config(cfg.data), np.zeros(f), np.ones(f))
    speakers = ["unknown", "spk01", "spk02", "spk03"]
    pipe = GesturePipeline(
        cfg, gen, space, vocab, speakers, pretrained=extractors, audio_stats=stats
    )
    if GENERATOR_THREADS is not None:
        pipe.generator_threads = GENERATOR_THREADS
    return pipe


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def run_stream(pipe: GesturePipeline, seconds: float, trace: bool = False) -> dict:
    """Stream ``seconds`` of a looped 20 s speech-like signal in 0.1 s pieces (module doc)."""
    loop = speech_like(20.0)
    piece = SR // 10
    n = int(seconds * SR)
    gc.collect()
    if trace:
        tracemalloc.start()
        tracemalloc.reset_peak()
        traced0 = tracemalloc.get_traced_memory()[0]
    rss0 = rss_bytes()
    rss_peak = rss0
    session = StreamSession(pipe, sample_rate=SR, words=words_for(seconds))
    latencies: list[float] = []
    held = 0
    frames = 0
    for lo in range(0, n, piece):
        x = loop[np.arange(lo, min(n, lo + piece)) % len(loop)]
        t0 = time.perf_counter()
        session.feed(x)
        chunks = session.poll()
        if chunks:
            latencies.append(time.perf_counter() - t0)
            frames += sum(len(c.positions) for c in chunks)
        held = max(held, session.buffered_samples)
        rss_peak = max(rss_peak, rss_bytes())
    session.end()
    frames += sum(len(c.positions) for c in session.poll())
    assert session.done and frames == session.n_frames
    out = {
        "first": latencies[0],
        "median": float(np.median(latencies)),
        "last": latencies[-1],
        "rss": rss_peak - rss0,
        "held_s": held / SR,
        "frames": frames,
    }
    if trace:
        out["traced"] = tracemalloc.get_traced_memory()[1] - traced0
        tracemalloc.stop()
    return out


def first_chunk(pipe: GesturePipeline, seconds: float, repeats: int = 5) -> float:
    """The shortest first-chunk latency of ``repeats`` fresh sessions of a ``seconds`` stream
    (its words given at the start), fed 0.1 s pieces up to the first chunk."""
    audio = speech_like(4.0)
    piece = SR // 10
    best = float("inf")
    for _ in range(repeats):
        session = StreamSession(pipe, sample_rate=SR, words=words_for(seconds))
        for lo in range(0, len(audio), piece):
            t0 = time.perf_counter()
            session.feed(audio[lo : lo + piece])
            if session.poll():
                best = min(best, time.perf_counter() - t0)
                break
    return best


def first_chunks(pipe: GesturePipeline, durations: list[float], rounds: int = 5) -> dict:
    """The best first-chunk latency per stream length, the lengths taken in turn (so that a
    change of the machine's load hits all of them alike)."""
    best = {d: float("inf") for d in durations}
    for _ in range(rounds):
        for d in durations:
            best[d] = min(best[d], first_chunk(pipe, d, repeats=1))
    return best


def bench_latency(name: str, durations: list[float]) -> None:
    """Only the first-chunk latencies and their ratio (``--latency-only``)."""
    pipe = build(name)
    run_stream(pipe, 5.0)  # warm-up
    best = first_chunks(pipe, durations)
    for d in durations:
        print(f"{name} {d:.0f} s: first chunk {1000 * best[d]:.1f} ms (best of 5, in turn)")
    lo, hi = min(durations), max(durations)
    print(f"{name} latency ratio {hi:.0f}s/{lo:.0f}s: {best[hi] / best[lo]:.2f}")


def bench_stream(name: str, durations: list[float]) -> None:
    pipe = build(name)
    run_stream(pipe, 5.0)  # warm-up
    rows = {}
    for d in durations:
        timing = run_stream(pipe, d)
        timing["traced"] = run_stream(pipe, d, trace=True)["traced"]
        rows[d] = timing
    for d, first in first_chunks(pipe, durations).items():
        rows[d]["first"] = first
        print(
            f"{name} {d:.0f} s: first chunk {1000 * timing['first']:.1f} ms (best of 5, in turn; over "
            f"the whole stream: median {1000 * timing['median']:.1f} ms, last "
            f"{1000 * timing['last']:.1f} ms), traced "
            f"peak {timing['traced'] / 2**20:.2f} MB, RSS growth {timing['rss'] / 2**20:.1f} MB, "
            f"largest buffer {timing['held_s']:.2f} s, {timing['frames']} frames"
        )
    lo, mid, hi = min(durations), sorted(durations)[len(durations) // 2], max(durations)
    ratio_t = rows[hi]["first"] / rows[lo]["first"]
    ratio_m = rows[hi]["traced"] / rows[mid]["traced"]
    print(f"{name} latency ratio {hi:.0f}s/{lo:.0f}s: {ratio_t:.2f}")
    print(f"{name} memory ratio {hi:.0f}s/{mid:.0f}s: {ratio_m:.2f}")


def _rel_cos(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Mean relative error ``|x - y| / |y|`` and mean cosine over rows with ``|y| > 0``."""
    nx, ny = np.linalg.norm(x, axis=1), np.linalg.norm(y, axis=1)
    ok = ny > 1e-6
    rel = np.linalg.norm(x - y, axis=1)[ok] / ny[ok]
    cos = (x * y).sum(1)[ok] / np.maximum(nx[ok] * ny[ok], 1e-12)
    return float(rel.mean()), float(cos.mean())


def reference_chunks(pipe: GesturePipeline, prepared) -> list[ChunkFeatures]:
    """The whole-clip inputs cut into chunks (what the engine before the per-chunk rule fed)."""
    lay = pipe.layout
    t, a = lay.window_frames, lay.audio_frames_per_motion_frame
    out = []
    for c in prepared.chunks:
        s = c.start
        out.append(
            ChunkFeatures(
                index=c.index,
                start=s,
                audio_features=prepared.audio_features[s * a : (s + t) * a],
                word_ids=prepared.word_ids[s : s + t],
                audio=prepared.chunk_audio[c.index],
                pretrained={f: v[s : s + t] for f, v in prepared.pretrained.items()},
                labels=c.labels,
            )
        )
    return out


def feature_gap(pipe: GesturePipeline, request: GenerationRequest, label: str) -> tuple:
    """Print how far the per-chunk inputs are from the whole-clip reference; returns the
    prepared request and the reference chunks."""
    prepared = pipe.prepare(request)
    ref = reference_chunks(pipe, prepared)
    lay = pipe.layout
    a, m, n = lay.audio_frames_per_motion_frame, lay.seed_frames, lay.gen_frames
    spread = prepared.audio_features.std(axis=0) + 1e-6
    head, tail, db = [], [], []
    for c, r in zip(prepared.chunks, ref):
        d = np.abs(c.audio_features - r.audio_features) / spread  # (T * A, F)
        head.append(d[: n * a].mean())
        tail.append(d[n * a :].mean())
        rc, rr = np.sqrt(np.mean(c.audio**2)), np.sqrt(np.mean(r.audio**2))
        if rr > 1e-4:
            db.append(20 * np.log10(max(rc, 1e-9) / rr))
    db = np.abs(np.asarray(db))
    print(
        f"{label}: audio features per chunk vs whole clip, mean |diff| / channel std: "
        f"{np.mean(head):.3f} over a chunk's first {n} frames, {np.mean(tail):.3f} over its "
        f"last {m} (the lookahead edge); waveform level |dB| mean {db.mean():.2f}, max "
        f"{db.max():.2f} (causal loudness vs whole-clip gain), {len(ref)} chunks"
    )
    for field in (SPEECH_FIELD, TEXT_FIELD):
        if field not in prepared.chunks[0].pretrained:
            continue
        x = np.concatenate([c.pretrained[field] for c in prepared.chunks])
        y = np.concatenate([r.pretrained[field] for r in ref])
        rel, cos = _rel_cos(x, y)
        xh = np.concatenate([c.pretrained[field][:n] for c in prepared.chunks])
        yh = np.concatenate([r.pretrained[field][:n] for r in ref])
        rel_h, cos_h = _rel_cos(xh, yh)
        print(
            f"{label}: {field} per chunk vs whole clip: rel error {rel:.3f}, cosine {cos:.3f} "
            f"(over the emitted first {n} frames of each chunk: {rel_h:.3f} / {cos_h:.3f})"
        )
    return prepared, ref


def motion_gap(pipe: GesturePipeline, request: GenerationRequest) -> None:
    """Print what the per-chunk inputs do to a trained run's motion."""
    prepared, ref = feature_gap(pipe, request, "checkpoint")
    new = pipe.generate(request).positions
    loop = pipe._chunk_loop(ref, prepared.plan, prepared.speaker_id, 0.0, 0)
    old = np.concatenate([pipe.motion_chunk(s, d[0]).positions for s, d in loop])
    diff = np.linalg.norm(new - old, axis=-1)  # (T, J)
    spread = np.linalg.norm(old - old.mean(axis=0), axis=-1).mean()
    print(
        f"checkpoint motion, per-chunk vs whole-clip inputs: mean joint distance "
        f"{diff.mean():.4f} (max {diff.max():.4f}); the motion's own mean distance from its "
        f"mean pose {spread:.4f} (ratio {diff.mean() / spread:.2f})"
    )


def speech_request(seconds: float) -> tuple[GenerationRequest, str]:
    wav = SPEECH / "2_scott_0_2_2.wav"
    if wav.is_file():
        audio = load_audio(wav, load_config("tiny").data)[: int(seconds * SR)]
        return GenerationRequest(audio, SR, words_for(len(audio) / SR)), f"real speech {wav.name}"
    return GenerationRequest(speech_like(seconds), SR, words_for(seconds)), "speech-like audio"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--generator-threads",
        type=int,
        metavar="N",
        help="torch threads of the generator calls (default: the pipeline's own rule, "
        "runtime.cpu_threads: 1 on 2 cores)",
    )
    ap.add_argument("--seconds", type=float, nargs="+", default=[20.0, 60.0, 600.0])
    ap.add_argument("--configs", nargs="+", default=["tiny", "paper"])
    ap.add_argument("--checkpoint", type=Path, default=None, help="a trained run (motion gap)")
    ap.add_argument("--no-pretrained", action="store_true", help="skip paper_pretrained")
    ap.add_argument("--latency-only", action="store_true", help="first-chunk latencies only")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    global GENERATOR_THREADS
    GENERATOR_THREADS = args.generator_threads
    generator_threads = GENERATOR_THREADS or cpu_threads()
    print(
        f"torch {torch.__version__}, {args.threads} threads ({generator_threads} in the generator, second lane {'on' if lanes.available(generator_threads) else 'off'} from width {lanes.MIN_WIDTH}), pieces of 0.1 s"
    )
    if args.latency_only:
        for name in args.configs:
            bench_latency(name, sorted(args.seconds))
        return
    for name in args.configs:
        bench_stream(name, sorted(args.seconds))
    request, what = speech_request(50.0)
    print(f"per-chunk inputs measured on {what}, {len(request.audio) / SR:.0f} s")
    feature_gap(build("tiny"), request, "tiny")
    if not args.no_pretrained:
        feature_gap(build("paper_pretrained", pretrained=True), request, "paper_pretrained")
    if args.checkpoint is not None:
        motion_gap(GesturePipeline.from_checkpoint(args.checkpoint), request)


if __name__ == "__main__":
    main()
