"""Load of the gesture server: N concurrent real-time streams, then 200 sessions with faults.

For each config (``tiny``, ``paper``) a server process is started on localhost with a generator
of random weights built from the packaged config through the same builders as training (speed
does not depend on training) and served by the code of ``gesturegen serve``
(:func:`gesturegen.serving.run_server`). Then, all on localhost and bounded in count and time:

* for N = 1, 2, 4, 8, 16: N WebSocket streams of ``--seconds`` of speech-like audio (with
  words), paced at real time in 0.1 s pieces, starting at random offsets within one second. A
  stream *keeps real time* when every ``frames`` message arrives within ``--budget`` seconds
  (default: one chunk, 2 s) of the moment the audio of its last frame was sent. Printed per N:
  how many streams kept real time, the frame latency p50/p99 pooled over the streams (from the
  audio of a chunk's last frame to its frames: it includes the engine's look-ahead), the server's
  RSS, and the mean batch of the scheduler's steps;
* ``--faults`` sessions (default 200), ``--fault-concurrency`` at a time: well-formed short
  streams (sent as fast as possible), clients that vanish mid-stream (the socket is dropped
  without a close), malformed messages (bad JSON, odd-length audio, unknown types) and oversized
  messages. Printed: the server's RSS before and after (target: growth <= 10%), and that every
  well-formed stream completed with ``round(duration * fps)`` frames and every faulty one got
  its error.

    .venv/bin/python benchmarks/serve_load.py [--configs tiny paper] [--streams 1 2 4 8 16]
        [--seconds 10] [--faults 200] [--threads 1]

Target: >= 8 concurrent real-time streams of the paper-size model on 2 cores. The load clients
run in this process, on the same cores as the server.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as benchmarks/inference.py

import numpy as np  # noqa: E402

from gesturegen.client import StreamError, stream_audio  # noqa: E402

WORDS = ("go", "left", "at", "the", "church", "then", "right")
SAMPLE_RATE = 16000


# ----------------------------------------------------------------------------- server side


def build_pipeline(name: str):
    """A pipeline of the packaged config ``name`` with random weights (no pretrained encoders)."""
    import torch

    from gesturegen.config import load_config
    from gesturegen.data.features.audio import feature_dim
    from gesturegen.data.features.text import Vocabulary
    from gesturegen.data.motion_space import MotionSpace
    from gesturegen.data.normalization import Normalizer
    from gesturegen.dims import ModelDims
    from gesturegen.models import builders
    from gesturegen.pipeline import GesturePipeline

    cfg = load_config(name)
    vocab = Vocabulary(("<pad>", "<unk>", *WORDS))
    dims = ModelDims.from_config(
        cfg, audio_feature_dim=feature_dim(cfg.data), vocab_size=len(vocab), n_speakers=4
    )
    torch.manual_seed(0)
    gen = builders.build_fresh_generator(cfg, dims)
    j = dims.n_joints
    space = MotionSpace(Normalizer(np.zeros((j, 3)), np.full((j, 3), 0.05)))
    speakers = ["unknown", "spk01", "spk02", "spk03"]
    return GesturePipeline(cfg, gen, space, vocab, speakers)


def serve(name: str, port: int, threads: int, max_sessions: int) -> None:
    """The server process: ``gesturegen serve`` on a freshly built pipeline."""
    import logging

    from gesturegen.models.builders import count_parameters
    from gesturegen.serving import ServeLimits, run_server

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    pipe = build_pipeline(name)
    params = count_parameters(pipe.generator)["trainable"] / 1e6
    print(f"{name} generator: {params:.1f} M trainable parameters", flush=True)
    limits = ServeLimits(max_sessions=max_sessions, max_message_bytes=64 << 10, idle_seconds=30)
    run_server(pipe, limits, "127.0.0.1", port, threads=threads, name=name, log_level="warning")


# ----------------------------------------------------------------------------- client side


def speech_like(seconds: float, seed: int) -> np.ndarray:
    """``(S,)`` int16 speech-like audio: voiced bursts at a few Hz with a moving pitch."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * SAMPLE_RATE)) / SAMPLE_RATE
    env = (np.sin(2 * np.pi * (2.5 + rng.random()) * t) > 0).astype(np.float32)
    f0 = 120 + 40 * rng.random() + 30 * np.sin(2 * np.pi * 0.5 * t)
    voiced = np.sin(2 * np.pi * np.cumsum(f0) / SAMPLE_RATE) * env
    x = 0.3 * voiced + 0.01 * rng.standard_normal(len(t))
    return np.round(np.clip(x, -1, 1) * 32767).astype(np.int16)


def words_for(seconds: float) -> list[list]:
    return [[i * 0.4, i * 0.4 + 0.3, WORDS[i % len(WORDS)]] for i in range(int(seconds / 0.4))]


class Server:
    """A server subprocess on a free localhost port."""

    def __init__(self, name: str, threads: int, max_sessions: int, log_dir: Path):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.log = log_dir / f"server-{name}.log"
        cmd = [sys.executable, __file__, "--serve", name, "--port", str(self.port)]
        cmd += ["--threads", str(threads), "--max-sessions", str(max_sessions)]
        env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
        self.proc = subprocess.Popen(
            cmd, stdout=self.log.open("w"), stderr=subprocess.STDOUT, env=env
        )

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/stream"

    def health(self) -> dict:
        with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/health", timeout=10) as r:
            return json.loads(r.read())

    def wait_ready(self, seconds: float = 300) -> dict:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise SystemExit(f"server exited ({self.proc.returncode}); see {self.log}")
            try:
                return self.health()
            except OSError:
                time.sleep(0.5)
        raise SystemExit(f"server not up after {seconds:.0f} s; see {self.log}")

    def rss_mib(self) -> float:
        """Resident memory of the server process now."""
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def wait_idle(self, seconds: float = 30) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.health()["sessions"] == 0:
                return True
            time.sleep(0.1)
        return False

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()


async def _one_stream(url: str, seconds: float, seed: int, delay: float):
    await asyncio.sleep(delay)
    pcm = speech_like(seconds, seed)
    return await stream_audio(url, pcm, SAMPLE_RATE, words=words_for(seconds), seed=seed)


def load_phase(server: Server, n: int, seconds: float, budget: float, timeout: float) -> dict:
    """``n`` concurrent real-time streams; their latencies and whether each kept real time."""
    rng = np.random.default_rng(n)
    before = server.health()["engine"]

    async def run():
        jobs = [_one_stream(server.url, seconds, i, float(rng.random())) for i in range(n)]
        return await asyncio.wait_for(asyncio.gather(*jobs, return_exceptions=True), timeout)

    try:
        results = asyncio.run(run())
    except asyncio.TimeoutError:
        results = [TimeoutError(f"phase over {timeout:.0f} s")] * n
    rss = server.rss_mib()
    after = server.health()["engine"]
    ok, lat, errors = 0, [], []
    for r in results:
        if isinstance(r, BaseException):
            errors.append(str(r))
            continue
        lat += r.latencies
        ok += max(r.latencies) <= budget
    steps = after["steps"] - before["steps"]
    stepped = after["stepped"] - before["stepped"]
    step_s = after["step_seconds"] - before["step_seconds"]
    return {
        "n": n,
        "kept": ok,
        "p50": float(np.percentile(lat, 50)) if lat else float("nan"),
        "p99": float(np.percentile(lat, 99)) if lat else float("nan"),
        "rss": rss,
        "mean_batch": stepped / steps if steps else 0.0,
        "step_ms": step_s / steps * 1000 if steps else 0.0,
        "load": os.getloadavg()[0],
        "errors": errors,
    }


async def _fault(url: str, kind: str, i: int, fps: float) -> bool:
    """One session of ``kind``; True when it ended as it should."""
    from websockets.asyncio.client import connect

    if kind == "ok":
        seconds = 1.0 + (i % 5) * 0.37
        pcm = speech_like(seconds, i)
        try:
            got = await stream_audio(url, pcm, SAMPLE_RATE, realtime=False, piece_seconds=0.5)
        except StreamError:
            return False
        return len(got.positions) == max(1, round(seconds * fps))
    ws = await connect(url, compression=None, max_size=None)
    try:
        await ws.send(json.dumps({"type": "start", "sample_rate": SAMPLE_RATE}))
        if kind == "vanish":  # 3 s of audio (a chunk in the works), then gone without a close
            pcm = speech_like(3.0, i)
            for k in range(0, len(pcm), SAMPLE_RATE // 2):
                await ws.send(pcm[k : k + SAMPLE_RATE // 2].tobytes())
            await asyncio.sleep(0.05 * (i % 4))
            ws.transport.abort()
            return True
        await ws.send(speech_like(0.5, i).tobytes())
        if kind == "malformed":
            bad = ["{not json", json.dumps({"type": "dance"}), b"\x00\x01\x02"][i % 3]
            await ws.send(bad)
        else:  # oversized: one message past the server's 64 KiB limit
            await ws.send(b"\x00" * (70 << 10))
        while True:
            msg = json.loads(await ws.recv())
            if msg["type"] == "error":
                return True
    except Exception:
        return False
    finally:
        if kind != "vanish":
            await ws.close()


def fault_phase(server: Server, total: int, concurrency: int, fps: float, timeout: float) -> dict:
    kinds = ["ok", "vanish", "ok", "malformed", "ok", "oversized"]
    plan = [kinds[i % len(kinds)] for i in range(total)]

    async def run():
        sem = asyncio.Semaphore(concurrency)

        async def guarded(i: int, kind: str) -> bool:
            async with sem:
                try:
                    return await _fault(server.url, kind, i, fps)
                except Exception:
                    return False

        return await asyncio.wait_for(
            asyncio.gather(*(guarded(i, k) for i, k in enumerate(plan))), timeout
        )

    rss_before = server.rss_mib()
    try:
        results = asyncio.run(run())
    except asyncio.TimeoutError:
        results = [False] * total
    idle = server.wait_idle()
    rss_after = server.rss_mib()
    counts = {k: plan.count(k) for k in kinds}
    good = {k: sum(r for r, p in zip(results, plan) if p == k) for k in kinds}
    return {
        "counts": counts,
        "good": good,
        "rss_before": rss_before,
        "rss_after": rss_after,
        "idle": idle,
    }


def bench(name: str, args, log_dir: Path) -> int | None:
    """Run every phase for one config; returns the most streams that all kept real time."""
    server = Server(name, args.threads, max(args.streams) + args.fault_concurrency, log_dir)
    try:
        health = server.wait_ready()
        fps = float(health["fps"])
        first = server.log.read_text().splitlines()[:1]
        print(f"{first[0] if first else name}; server pid {server.proc.pid}, "
              f"{args.threads} torch threads, start RSS {server.rss_mib():.0f} MiB")  # fmt: skip
        best = None
        timeout = args.seconds * 3 + 60
        for n in args.streams:
            r = load_phase(server, n, args.seconds, args.budget, timeout)
            all_kept = r["kept"] == n
            print(
                f"  N={n:2d}: real time {'yes' if all_kept else 'NO '} ({r['kept']}/{n} streams), "
                f"frame latency p50 {r['p50'] * 1000:4.0f} ms p99 {r['p99'] * 1000:4.0f} ms, "
                f"server RSS {r['rss']:.0f} MiB, mean batch {r['mean_batch']:.2f} "
                f"({r['step_ms']:.0f} ms per step), machine load {r['load']:.1f}"
            )
            for e in r["errors"][:3]:
                print(f"        error: {e}")
            if all_kept:
                best = n
            server.wait_idle()
        f = fault_phase(server, args.faults, args.fault_concurrency, fps, args.faults * 2 + 120)
        c, g = f["counts"], f["good"]
        growth = (f["rss_after"] / f["rss_before"] - 1) * 100
        print(
            f"  faults: {args.faults} sessions ({c['ok']} well-formed, {c['vanish']} vanished, "
            f"{c['malformed']} malformed, {c['oversized']} oversized)"
        )
        print(
            f"    well-formed completed with the right frame count: {g['ok']}/{c['ok']}; errors "
            f"answered: malformed {g['malformed']}/{c['malformed']}, oversized "
            f"{g['oversized']}/{c['oversized']}; sessions freed: {'yes' if f['idle'] else 'NO'}"
        )
        print(
            f"    server RSS before {f['rss_before']:.0f} MiB, after {f['rss_after']:.0f} MiB "
            f"({growth:+.1f}%, target <= +10%); server alive: "
            f"{'yes' if server.proc.poll() is None else 'NO'}"
        )
        return best
    finally:
        server.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+", default=["tiny", "paper"])
    ap.add_argument("--streams", nargs="+", type=int, default=[1, 2, 4, 8, 16])
    ap.add_argument("--seconds", type=float, default=10.0, help="audio per load stream")
    ap.add_argument("--budget", type=float, default=2.0, help="latency that still is real time")
    ap.add_argument("--faults", type=int, default=200)
    ap.add_argument("--fault-concurrency", type=int, default=8)
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of the server (default 1: the "
        "other core serves the sockets and the load clients)",
    )
    ap.add_argument("--serve", metavar="CONFIG", help=argparse.SUPPRESS)
    ap.add_argument("--port", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--max-sessions", type=int, default=32, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.serve, args.port, args.threads, args.max_sessions)
        return
    if max(args.streams) > 64 or args.faults > 1000:
        raise SystemExit("bounded: at most 64 streams and 1000 fault sessions")
    print(
        f"{os.cpu_count()} CPU cores (shared machine: other processes may run), streams of "
        f"{args.seconds:g} s paced at real time, latency budget {args.budget:g} s"
    )
    with tempfile.TemporaryDirectory(prefix="serve-load-") as tmp:
        for name in args.configs:
            best = bench(name, args, Path(tmp))
            if name == "paper":
                met = best is not None and best >= 8
                print(
                    f"  target >= 8 concurrent real-time streams of the paper-size model: "
                    f"{'met' if met else 'NOT met'} (most: {best or 0})"
                )


if __name__ == "__main__":
    main()
