"""Inference speed: real-time factor and first-chunk latency on 60 s of audio.

For the tiny config, the paper config *without pretrained encoders* (``paper``: learned word
embeddings and the project's audio features only) and the paper variant *with pretrained
encoders* (``paper_pretrained``: the bundled Whisper tiny.en encoder for wav2vec 2.0 and MiniLM
for BERT; extras ``asr`` and ``text``), with random generator weights (speed does not depend on
training; the encoders are the real bundled models), it prints the pipeline's chunk loop alone
(``GesturePipeline.stream_prepared`` on inputs already computed by ``prepare``: generator, joins,
decoding to positions) and the whole ``generate`` path (audio, pretrained speech and text
features, word and label tables, the same chunk loop), plus the first-chunk latency of the
streaming API and the peak memory of the process. For a config with a speech encoder it also
prints the cost of the speech features of one streaming chunk (``speech_range``: 2 s of frames
from audio 4 s before to 2 s after them). Figures that this script does not measure are printed
under ``quoted``.

    .venv/bin/python benchmarks/inference.py [--seconds 60] [--threads 2] [--configs ...]
"""

from __future__ import annotations

import argparse
import os
import resource
import time

# Before torch loads OpenMP: threads that spin while waiting made the paper config 4-5x slower
# on a shared machine, but not while a CTranslate2 (Whisper) model was loaded in the process,
# so the configs were not measured alike. Passive waiting treats every config the same.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from gesturegen.config import load_config  # noqa: E402
from gesturegen.data.features.audio import feature_dim  # noqa: E402
from gesturegen.data.features.pretrained_cache import (  # noqa: E402
    DEFAULT_TEXT_MODEL,
    SPEECH_FIELD,
    TEXT_FIELD,
    PretrainedFeatures,
)
from gesturegen.data.features.text import Vocabulary  # noqa: E402
from gesturegen.data.motion_space import MotionSpace  # noqa: E402
from gesturegen.data.normalization import Normalizer  # noqa: E402
from gesturegen.dims import ModelDims  # noqa: E402
from gesturegen.models import builders  # noqa: E402
from gesturegen.models.builders import count_parameters  # noqa: E402
from gesturegen.modules import lanes  # noqa: E402
from gesturegen.pipeline import GenerationRequest, GesturePipeline  # noqa: E402
from gesturegen.records import WordTiming  # noqa: E402
from gesturegen.runtime import cpu_threads  # noqa: E402

GENERATOR_THREADS: int | None = None  # --generator-threads (None: the pipeline's rule)
OVERRIDES: list[str] = []  # --set KEY=VALUE, for every config


def speech_like(seconds: float, sr: int = 16000) -> np.ndarray:
    rng = np.random.default_rng(0)
    t = np.arange(int(seconds * sr)) / sr
    env = (np.sin(2 * np.pi * 3.0 * t) > 0).astype(np.float32)
    f0 = 140 + 30 * np.sin(2 * np.pi * 0.5 * t)
    voiced = np.sin(2 * np.pi * np.cumsum(f0) / sr) * env
    return (0.3 * voiced + 0.01 * rng.standard_normal(len(t))).astype(np.float32)


QUOTED = (
    "reference implementation's generator (84.5 M parameters, 14.9 GFLOPs per 2 s chunk, 35 "
    "sequential codec decodes per chunk): 7.6-11x real time, its whole per-chunk pipeline 2.6x "
    "(measured once in an earlier session on this machine, no script here reproduces it)",
)


def encoders_label(pretrained: PretrainedFeatures | None) -> str:
    """``without pretrained encoders`` or ``with pretrained encoders (...)``."""
    if pretrained is None:
        return "without pretrained encoders"
    names = []
    for field in (SPEECH_FIELD, TEXT_FIELD):
        src = pretrained.sources.get(field)
        if src is None:
            continue
        if field == SPEECH_FIELD and src.config_value == "whisper-tiny.en":
            names.append("Whisper tiny.en encoder")
        elif field == TEXT_FIELD and src.config_value == DEFAULT_TEXT_MODEL:
            names.append("MiniLM")
        else:
            names.append(f"{src.backend} {src.path.name}")
    return f"with pretrained encoders ({' + '.join(names)})"


def build(name: str) -> GesturePipeline:
    cfg = load_config(name, OVERRIDES)  # a packaged config: "tiny", "paper", "paper_pretrained"
    words = ("go", "left", "at", "the", "church", "then", "right")
    vocab = Vocabulary(("<pad>", "<unk>", *words))
    pretrained = PretrainedFeatures.from_config(cfg.data, use_cache=False)
    widths = pretrained.dims if pretrained is not None else {}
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
    params = count_parameters(gen)
    print(f"{name}: {encoders_label(pretrained)}")
    print(
        f"{name} generator: {params['trainable'] / 1e6:.1f} M trainable parameters "
        f"({params['total'] / 1e6:.1f} M with the frozen codec, aPN and audio codec)"
    )
    speakers = ["unknown", "spk01", "spk02", "spk03"]
    pipe = GesturePipeline(cfg, gen, space, vocab, speakers, pretrained=pretrained)
    if GENERATOR_THREADS is not None:
        pipe.generator_threads = GENERATOR_THREADS
    return pipe


def words_for(seconds: float) -> list[WordTiming]:
    vocab = ("go", "left", "at", "the", "church", "then", "right")
    return [
        WordTiming(i * 0.4, i * 0.4 + 0.3, vocab[i % len(vocab)]) for i in range(int(seconds / 0.4))
    ]


def best_of(repeats: int, fn) -> tuple[float, object]:
    """The shortest wall time of ``repeats`` calls of ``fn`` and the last result."""
    times, out = [], None
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def bench(name: str, seconds: float, repeats: int = 1) -> None:
    pipe = build(name)
    audio = speech_like(seconds)
    words = words_for(seconds)
    request = GenerationRequest(audio, 16000, words)
    pipe.generate(GenerationRequest(audio[:32000], 16000, words[:5]))  # warm-up
    # whole generate path
    whole, res = best_of(repeats, lambda: pipe.generate(request))
    # the chunk loop alone, on inputs prepared beforehand
    prepared = pipe.prepare(request)
    loop_time, chunks = best_of(repeats, lambda: list(pipe.stream_prepared(prepared)))
    assert sum(len(c.positions) for c in chunks) == len(res.positions)
    latency, first = best_of(repeats, lambda: next(iter(pipe.stream(request))))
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
    if pipe.pretrained is not None and SPEECH_FIELD in pipe.pretrained.sources:
        n = pipe.gen_frames
        a = int(20 * pipe.fps)  # a chunk 20 s into the audio
        cut = audio[: int(((a + n) / pipe.fps + 2.0) * 16000)]
        t = time.perf_counter()
        pipe.pretrained.speech_range(cut, 16000, a, a + n, pipe.fps, past_s=4.0, future_s=2.0)
        chunk = time.perf_counter() - t
        print(
            f"{name} streaming speech features: {1000 * chunk:.0f} ms per {n}-frame chunk "
            f"({n / pipe.fps:.0f} s; audio 4 s before to 2 s after it)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--generator-threads",
        type=int,
        metavar="N",
        help="torch threads of the generator calls (default: the pipeline's own rule, "
        "runtime.cpu_threads: 1 on 2 cores)",
    )
    ap.add_argument("--configs", nargs="+", default=["tiny", "paper", "paper_pretrained"])
    ap.add_argument("--repeats", type=int, default=1, help="best of this many runs per figure")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override for every config (repeat), e.g. data.speech_window_s=10",
    )
    args = ap.parse_args()
    OVERRIDES[:] = args.set
    torch.set_num_threads(args.threads)
    global GENERATOR_THREADS
    GENERATOR_THREADS = args.generator_threads
    generator_threads = GENERATOR_THREADS or cpu_threads()
    print(
        f"torch {torch.__version__}, {args.threads} threads ({generator_threads} in the generator, second lane {'on' if lanes.available(generator_threads) else 'off'} from width {lanes.MIN_WIDTH}), {args.seconds:.0f} s of audio, "
        f"best of {args.repeats}, OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}"
        + (f", overrides {' '.join(args.set)}" if args.set else "")
    )
    for name in args.configs:
        bench(name, args.seconds, args.repeats)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory: {peak:.0f} MB")
    for line in QUOTED:
        print(f"quoted (not measured here): {line}")


if __name__ == "__main__":
    main()
