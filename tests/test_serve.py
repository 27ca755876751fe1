"""The gesture server: /health, /generate, the WS /stream protocol, limits, the client, the CLI.

Everything runs against the trained tiny run of ``conftest.tiny_run``. Streams are checked
against offline ``generate`` of the same (int16-quantised) audio, words, labels and seed.
"""

from __future__ import annotations

import asyncio
import io
import json
import socket
import threading
import time
import wave

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("fastapi")
pytest.importorskip("httpx")
pytest.importorskip("websockets")

from fastapi.testclient import TestClient  # noqa: E402

from gesturegen.cli import main  # noqa: E402
from gesturegen.client import StreamError, read_wav, stream_audio, stream_wav  # noqa: E402
from gesturegen.io.bvh import (  # noqa: E402
    ROTATION_ORDER,
    local_rotations,
    read_bvh,
    world_rotations,
)
from gesturegen.io.corpus_folder import read_clip, read_splits  # noqa: E402
from gesturegen.io.motion_file import load_motion_npz  # noqa: E402
from gesturegen.io.timeline import load_timeline  # noqa: E402
from gesturegen.pipeline import GenerationRequest, GesturePipeline  # noqa: E402
from gesturegen.records import WordTiming  # noqa: E402
from gesturegen.serving import ServeLimits, create_app  # noqa: E402
from gesturegen.serving.engine import StreamEngine, default_engine  # noqa: E402
from gesturegen.serving.protocol import PCM_SCALE, StartMessage  # noqa: E402
from gesturegen.serving.scheduler import CLOSE, StreamScheduler  # noqa: E402
from gesturegen.serving.server import uvicorn_config  # noqa: E402
from gesturegen.skeleton import UPPER_BODY  # noqa: E402

pytestmark = pytest.mark.xdist_group("tiny_run")

TIMELINE = {
    "intervals": [{"start": 0.5, "end": 1.8, "labels": {"phase_right": "stroke"}}],
    "defaults": {"phrase_right": "iconic"},
}


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def served(tiny_run):
    """``(pipeline, run_dir, clip)`` of a test clip of the tiny run."""
    corpus, _, run = tiny_run
    saga = corpus / "saga"
    test = sorted(c for c, s in read_splits(saga).items() if s == "test")
    return GesturePipeline.from_checkpoint(run), run, read_clip(saga / test[0])


def pcm_of(audio: np.ndarray) -> np.ndarray:
    """``(S,)`` float audio -> int16 PCM (what a stream sends)."""
    return np.clip(np.round(audio * PCM_SCALE), -32768, 32767).astype(np.int16)


def offline(pipe, pcm, sr, words=(), timeline=None, speaker=None, seed=0) -> np.ndarray:
    """Positions of ``generate`` on the int16 audio a stream sends."""
    request = GenerationRequest(
        pcm.astype(np.float32) / PCM_SCALE, sr, list(words), timeline, speaker, seed
    )
    return pipe.generate(request).positions


def wav_bytes(pcm: np.ndarray, sr: int) -> bytes:
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(sr)
        w.writeframes(pcm.tobytes())
    return buf.getvalue()


def unit_bones(positions: np.ndarray) -> np.ndarray:
    """``(T, J - 1, 3)`` unit vectors parent -> child of every non-root joint."""
    child = np.flatnonzero(UPPER_BODY.parents >= 0)
    bones = positions[:, child] - positions[:, UPPER_BODY.parents[child]]
    return bones / np.maximum(np.linalg.norm(bones, axis=-1, keepdims=True), 1e-9)


def word_lists(words) -> list[list]:
    return [[w.start, w.end, w.word] for w in words]


def start_msg(**kw) -> dict:
    return {"type": "start", "sample_rate": 16000, **kw}


def wait_for(predicate, seconds: float = 10.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


class LiveServer:
    """The app under uvicorn on a free localhost port, in a background thread."""

    def __init__(self, app, limits: ServeLimits):
        import uvicorn

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.server = uvicorn.Server(uvicorn_config(app, "127.0.0.1", self.port, limits, "warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> LiveServer:
        self.thread.start()
        assert wait_for(lambda: self.server.started, 30), "uvicorn did not start"
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(15)

    @property
    def ws(self) -> str:
        return f"ws://127.0.0.1:{self.port}/stream"

    def health(self) -> dict:
        import httpx

        return httpx.get(f"http://127.0.0.1:{self.port}/health", timeout=10).json()


# ----------------------------------------------------------------------------- HTTP


def test_health_reports_the_model_sessions_and_limits(served):
    pipe = served[0]
    limits = ServeLimits(max_sessions=3)
    with TestClient(create_app(pipe, limits)) as client:
        h = client.get("/health").json()
    assert h["status"] == "ok" and h["model"] == pipe.cfg.name
    assert (h["fps"], h["sample_rate"], h["joints"]) == (15, 16000, 53)
    assert h["sessions"] == 0
    assert h["limits"]["max_sessions"] == 3 and h["limits"] == limits.to_json()


def test_generate_returns_bvh_npz_and_json_like_the_generate_command(served, tmp_path):
    pipe, _, clip = served
    pcm = pcm_of(clip.audio[: 4 * clip.sample_rate])
    words = [w for w in clip.words if w.end <= 4.0]
    (tmp_path / "tl.json").write_text(json.dumps(TIMELINE))
    want = offline(pipe, pcm, clip.sample_rate, words, load_timeline(tmp_path / "tl.json"))
    n = pipe.n_frames_for(len(pcm) / clip.sample_rate)
    tsv = "".join(f"{w.start}\t{w.end}\t{w.word}\n" for w in words)
    files = {
        "audio": ("speech.wav", wav_bytes(pcm, clip.sample_rate), "audio/wav"),
        "words": ("words.tsv", tsv.encode(), "text/tab-separated-values"),
        "labels": ("tl.json", json.dumps(TIMELINE).encode(), "application/json"),
    }
    with TestClient(create_app(pipe)) as client:
        bvh = client.post("/generate", files=files, data={"format": "bvh"})
        npz = client.post("/generate", files=files, headers={"Accept": "application/x-npz"})
        js = client.post("/generate", files=files, headers={"Accept": "application/json"})
        assert client.get("/health").json()["sessions"] == 0
    assert bvh.status_code == 200, bvh.text
    assert bvh.headers["content-type"].startswith("application/x-bvh")
    (tmp_path / "m.bvh").write_bytes(bvh.content)
    positions, fps, names, _ = read_bvh(tmp_path / "m.bvh")
    assert positions.shape == (n, 53, 3) and fps == pytest.approx(15.0)
    assert sorted(names) == sorted(UPPER_BODY.names)
    # FK of the file puts every bone in the generated direction (lengths: the template's)
    positions = positions[:, [names.index(j) for j in UPPER_BODY.names]]
    assert np.abs(unit_bones(positions) - unit_bones(want)).max() <= 1e-3
    assert npz.status_code == 200, npz.text
    (tmp_path / "m.npz").write_bytes(npz.content)
    motion = load_motion_npz(tmp_path / "m.npz")
    assert np.abs(motion.positions - want).max() <= 1e-4
    assert motion.labels.shape == (17, n)
    assert (motion.labels[pipe.schema.names.index("phrase_right")] > 0).all()
    assert [w.word for w in motion.words] == [w.word for w in words]
    assert motion.extra["words_from"] == "file" and motion.extra["audio"] == "speech.wav"
    doc = js.json()
    assert doc["n_frames"] == n and np.abs(np.asarray(doc["frames"]) - want).max() <= 1e-4


def test_generate_plans_from_the_words_as_the_cli_does(served, tmp_path):
    """Without ``labels`` a server with the planner plans the gestures from the words (the
    same plan ``gesturegen generate`` makes); ``plan=none`` is label-free; a bad value 400."""
    from gesturegen.corpora.speech_plan import planned_timeline_json
    from gesturegen.io.timeline import parse_timeline

    pipe, _, clip = served
    pcm = pcm_of(clip.audio[: 6 * clip.sample_rate])
    words = [w for w in clip.words if w.end <= 6.0]
    tsv = "".join(f"{w.start}\t{w.end}\t{w.word}\n" for w in words)
    files = {
        "audio": ("speech.wav", wav_bytes(pcm, clip.sample_rate), "audio/wav"),
        "words": ("words.tsv", tsv.encode(), "text/tab-separated-values"),
    }
    audio = pcm.astype(np.float32) / PCM_SCALE
    plan = planned_timeline_json(words, len(pcm) / clip.sample_rate, audio, clip.sample_rate)
    assert plan is not None
    want = offline(pipe, pcm, clip.sample_rate, words, parse_timeline(plan, "plan", pipe.schema))
    with TestClient(create_app(pipe, planner=planned_timeline_json)) as client:
        planned = client.post("/generate", files=files)
        free = client.post("/generate", files=files, data={"plan": "none"})
        bad = client.post("/generate", files=files, data={"plan": "maybe"})
    assert planned.status_code == 200 and free.status_code == 200, planned.text
    (tmp_path / "p.npz").write_bytes(planned.content)
    (tmp_path / "f.npz").write_bytes(free.content)
    p, f = load_motion_npz(tmp_path / "p.npz"), load_motion_npz(tmp_path / "f.npz")
    assert np.abs(p.positions - want).max() <= 1e-4
    assert p.extra["labels_from"] == "plan (speech, seed 0)" and f.extra["labels_from"] == "none"
    stroke = pipe.schema.encode("phase_right", "stroke")
    phases = p.labels[[pipe.schema.names.index(f"phase_{h}") for h in ("left", "right")]]
    assert (phases == stroke).any() and (f.labels == -1).all()
    assert bad.status_code == 400 and "plan must be speech or none" in bad.json()["error"]


def test_generate_refuses_bad_input_with_one_line(served):
    pipe, _, clip = served
    audio = ("a.wav", wav_bytes(pcm_of(clip.audio[:16000]), 16000), "audio/wav")
    cases = [
        ({}, {}, 400, "missing file field 'audio'"),
        ({"audio": ("x.wav", b"RIFF-not-audio", "audio/wav")}, {}, 400, "x.wav: unreadable"),
        ({"audio": audio}, {"speaker": "nobody"}, 400, "unknown speaker"),
        ({"audio": audio}, {"seed": "abc"}, 400, "seed must be a whole number"),
        ({"audio": audio}, {"format": "mp3"}, 400, "format must be npz, json or bvh"),
        ({"audio": audio}, {"colour": "red"}, 400, "unknown form field 'colour'"),
        ({"audio": audio, "labels": ("t.json", b'{"defaults": {"phase_right": "x"}}')}, {}, 400,
         "t.json: defaults.phase_right"),
        ({"audio": ("long.wav", wav_bytes(np.zeros(16000 * 3, np.int16), 16000))}, {}, 400,
         "exceeds the limit of 2 s"),
    ]  # fmt: skip
    limits = ServeLimits(max_audio_seconds=2.0, max_upload_bytes=200_000)
    with TestClient(create_app(pipe, limits)) as client:
        for files, data, status, text in cases:
            r = client.post("/generate", files=files or None, data=data)
            assert r.status_code == status, (text, r.text)
            message = r.json()["error"]
            assert text in message and "\n" not in message and "gesturegen-serve-" not in message
        big = {"audio": ("big.wav", b"\0" * 300_000, "audio/wav")}
        r = client.post("/generate", files=big)
        assert r.status_code == 413 and "exceeds the limit" in r.json()["error"]
        assert client.get("/health").json()["sessions"] == 0


# ----------------------------------------------------------------------------- WS /stream


def test_streams_of_four_clients_survive_a_malformed_and_a_vanishing_one(served, tmp_path):
    """Four concurrent streams (one paced at real time, one with words and labels sent as
    updates) finish with round(duration * fps) frames equal to offline generate, while a
    malformed client gets an error and a vanishing client frees its session."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    pipe, _, clip = served
    sr = clip.sample_rate
    pcm = pcm_of(clip.audio)
    (tmp_path / "tl.json").write_text(json.dumps(TIMELINE))
    timeline = load_timeline(tmp_path / "tl.json")
    words = [w for w in clip.words if w.end <= 6.0]
    jobs = [  # (seconds, stream_audio keywords, offline keywords)
        (6.0, {"words": word_lists(words), "labels": TIMELINE, "speaker": clip.speaker},
         {"words": words, "timeline": timeline, "speaker": clip.speaker}),
        (4.3, {"seed": 3}, {"seed": 3}),
        (1.5, {"realtime": True}, {}),
        (5.0, {"updates": [(0.0, {"type": "words", "words": word_lists(words[:4])}),
                           (0.0, {"type": "labels", "labels": TIMELINE})]},
         {"words": words[:4], "timeline": timeline}),
    ]  # fmt: skip
    limits = ServeLimits(max_sessions=8)
    app = create_app(pipe, limits)

    async def malformed(url: str) -> dict:
        async with connect(url, compression=None) as ws:
            await ws.send(json.dumps(start_msg()))
            await ws.send(pcm[:1600].tobytes())
            await ws.send(b"\x01\x02\x03")  # odd length: not int16 PCM
            reply = json.loads(await ws.recv())
            with pytest.raises(ConnectionClosed):
                await ws.recv()
            assert ws.close_code == 1008
            return reply

    async def vanishing(url: str) -> None:
        ws = await connect(url, compression=None)
        await ws.send(json.dumps(start_msg()))
        await ws.send(pcm[: 3 * sr].tobytes())  # more than one chunk
        assert json.loads(await ws.recv())["type"] == "frames"  # mid-stream now
        ws.transport.abort()  # gone without a close

    async def everything(url: str):
        streams = [
            stream_audio(url, pcm[: int(s * sr)], sr, **{"realtime": False, **kw})
            for s, kw, _ in jobs
        ]
        return await asyncio.gather(*[*streams, malformed(url), vanishing(url)])

    with LiveServer(app, limits) as server:
        *results, bad, _ = asyncio.run(everything(server.ws))
        assert wait_for(lambda: server.health()["sessions"] == 0)
        health = server.health()
    assert bad["type"] == "error" and "int16" in bad["message"]
    assert health["status"] == "ok" and health["engine"]["opened"] == 6
    for (seconds, _, kw), got in zip(jobs, results):
        n = pipe.n_frames_for(seconds)
        assert got.positions.shape == (n, 53, 3) and got.fps == 15
        want = offline(pipe, pcm[: int(seconds * sr)], sr, **kw)
        assert np.abs(got.positions - want).max() <= 1e-4
        assert got.chunk_starts[0] == 0 and len(got.latencies) == len(got.chunk_starts)


def test_stream_with_rotations_and_the_wav_client(served, tmp_path):
    """``stream_wav`` writes an npz that loads; the streamed rotations equal those of the
    whole motion (continuous over the chunk joins)."""
    pipe, _, clip = served
    pcm = pcm_of(clip.audio[: int(5.2 * clip.sample_rate)])
    (tmp_path / "s.wav").write_bytes(wav_bytes(pcm, clip.sample_rate))
    assert np.array_equal(read_wav(tmp_path / "s.wav")[0], pcm)
    limits = ServeLimits()
    with LiveServer(create_app(pipe, limits), limits) as server:
        got = stream_wav(
            server.ws, tmp_path / "s.wav", out=tmp_path / "m.npz", rotations=True, realtime=False
        )
    motion = load_motion_npz(tmp_path / "m.npz")
    np.testing.assert_array_equal(motion.positions, got.positions)
    assert motion.fps == 15 and len(got.chunk_starts) >= 2
    want = offline(pipe, pcm, clip.sample_rate)
    assert np.abs(got.positions - want).max() <= 1e-4
    assert got.rotations.shape == want.shape
    # the rotations of the whole motion (as in its BVH), unwrapped across the chunk joins
    angles = got.rotations.reshape(-1, 3).astype(np.float64)
    matrices = Rotation.from_euler(ROTATION_ORDER, angles, degrees=True).as_matrix()
    whole = local_rotations(world_rotations(got.positions))
    err = np.abs(matrices.reshape(whole.shape) - whole)  # the positions came rounded to 1e-5
    assert err.max() <= 2e-2 and np.median(err) <= 1e-3
    assert np.abs(np.diff(got.rotations, axis=0)).max() < 180


def _receive_error(ws) -> str:
    msg = ws.receive_json()
    assert msg["type"] == "error", msg
    assert "\n" not in msg["message"]
    return msg["message"]


def test_malformed_messages_get_one_error_and_a_close(served):
    pipe, _, clip = served
    piece = pcm_of(clip.audio[:1600]).tobytes()
    cases = [  # (messages after connecting, expected text in the error)
        ([piece], "first message must be the JSON start"),
        (["{oops"], "not a JSON message"),
        (["[1, 2]"], "must be a JSON object"),
        ([json.dumps({"type": "words", "words": []})], "first message must be a start"),
        ([json.dumps(start_msg(colour=1))], "unknown key 'colour'"),
        ([json.dumps(start_msg(sample_rate=10))], "sample_rate must be 1000 to 768000"),
        ([json.dumps(start_msg(words=[[2.0, 1.0, "x"]]))], "start.words[0]: needs 0 <= start"),
        ([json.dumps(start_msg(labels={"defaults": {"phase_right": "strok"}}))],
         "start.labels: defaults.phase_right: unknown value 'strok'"),
        ([json.dumps(start_msg(speaker="nobody"))], "unknown speaker"),
        ([json.dumps(start_msg()), json.dumps({"type": "end"})], "end before any audio"),
        ([json.dumps(start_msg()), piece, json.dumps({"type": "dance"})], "unknown message type"),
        ([json.dumps(start_msg()), json.dumps(start_msg())], "start sent twice"),
        ([json.dumps(start_msg()), piece, json.dumps({"type": "end"}), piece], "after end"),
    ]  # fmt: skip
    with TestClient(create_app(pipe)) as client:
        for messages, text in cases:
            with client.websocket_connect("/stream") as ws:
                for m in messages:
                    ws.send_bytes(m) if isinstance(m, bytes) else ws.send_text(m)
                message = _receive_error(ws)
                assert text in message, (text, message)
                assert ws.receive()["type"] == "websocket.close"
        assert wait_for(lambda: client.get("/health").json()["sessions"] == 0)


def test_limits_sessions_audio_message_size_idle_and_slow_clients(served):
    pipe, _, clip = served
    limits = ServeLimits(
        max_sessions=2, max_audio_seconds=2.0, max_message_bytes=4096, idle_seconds=0.5
    )
    piece = pcm_of(clip.audio[:2048]).tobytes()  # 4096 bytes: the largest message allowed
    with TestClient(create_app(pipe, limits)) as client:
        with client.websocket_connect("/stream") as a, client.websocket_connect("/stream") as b:
            a.send_json(start_msg())
            b.send_json(start_msg())
            assert wait_for(lambda: client.get("/health").json()["sessions"] == 2)
            with client.websocket_connect("/stream") as c:
                c.send_json(start_msg())
                assert "server busy: 2 sessions open (limit 2)" in _receive_error(c)
                assert c.receive()["code"] == 1013
            a.send_bytes(piece + b"\0\0")
            assert "message of 4098 bytes exceeds the limit of 4096" in _receive_error(a)
            for _ in range(16):  # 2.05 s in all
                b.send_bytes(piece)
            assert "audio longer than the limit of 2 s" in _receive_error(b)
        assert wait_for(lambda: client.get("/health").json()["sessions"] == 0)
        with client.websocket_connect("/stream") as idle:
            idle.send_json(start_msg())
            assert "no message for 0.5 s" in _receive_error(idle)
        h = client.get("/health").json()
        assert h["status"] == "ok" and h["sessions"] == 0


def test_a_slow_client_is_closed_and_a_failing_session_fails_alone(served):
    """Bounded outboxes: unread frames past ``max_queued_messages`` end that stream with an
    error. An engine failure in a batch fails only the session that caused it."""
    pipe, _, clip = served
    base = default_engine()

    def step_batch(pipeline, sessions):
        if any(getattr(s, "poisoned", False) for s in sessions):
            raise RuntimeError("boom")
        return base.step_batch(pipeline, sessions)

    def open_session(pipeline, **kw):
        session = base.open_session(pipeline, **kw)
        session.poisoned = kw["seed"] == 13
        return session

    limits = ServeLimits(max_queued_messages=2)
    sr = clip.sample_rate
    audio = pcm_of(clip.audio[: 8 * sr]).astype(np.float32) / PCM_SCALE  # 4 chunks

    async def run() -> tuple[list, list, list]:
        scheduler = StreamScheduler(pipe, limits, StreamEngine(open_session, step_batch))
        await scheduler.start()
        try:
            streams = [
                await scheduler.open(StartMessage(sample_rate=sr, seed=s)) for s in (0, 13, 1)
            ]
            readers = [asyncio.create_task(_drain(st.outbox)) for st in streams[1:]]
            for st in streams:
                await scheduler.feed(st, audio)
                scheduler.end(st)
            await asyncio.wait_for(asyncio.gather(*(st.finished.wait() for st in streams)), 60)
            slow = [streams[0].outbox.get_nowait() for _ in range(streams[0].outbox.qsize())]
            return slow, *await asyncio.gather(*readers)
        finally:
            await scheduler.stop()

    slow, poisoned, fine = asyncio.run(run())
    assert slow[-1] is CLOSE and "client reads too slowly" in json.loads(slow[-2])["message"]
    assert json.loads(poisoned[-1])["message"].startswith("internal error")
    kinds = [json.loads(m)["type"] for m in fine]
    assert kinds[-1] == "done" and kinds.count("frames") >= 3 and "error" not in kinds
    assert json.loads(fine[-1])["frames"] == pipe.n_frames_for(8.0)


async def _drain(queue: asyncio.Queue) -> list[str]:
    out = []
    while (item := await queue.get()) is not CLOSE:
        out.append(item)
    return out


# ----------------------------------------------------------------------------- CLI


def test_serve_command_help_and_missing_extra(served, monkeypatch, capsys):
    import gesturegen.commands.serve as serve_cmd

    with pytest.raises(SystemExit) as exc:
        main(["serve", "--help"])
    assert exc.value.code == 0 and "--max-sessions" in capsys.readouterr().out
    monkeypatch.setattr(serve_cmd, "missing_packages", lambda: ["fastapi"])
    assert main(["serve", "--checkpoint", str(served[1])]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install "gesturegen[serve]"' in err


def test_serve_command_serves_a_checkpoint(served, monkeypatch):
    """``gesturegen serve --checkpoint RUN``: /health with the options' limits, one stream,
    exit code 0 when the server stops."""
    import httpx
    import uvicorn

    pipe, run, clip = served
    servers: list[uvicorn.Server] = []
    original = uvicorn.Server.run

    def run_and_record(self, *args, **kwargs):  # to stop the server from the test
        servers.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(uvicorn.Server, "run", run_and_record)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    argv = ["serve", "--checkpoint", str(run), "--port", str(port), "--max-sessions", "3"]
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(main(argv)), daemon=True)
    thread.start()
    try:
        assert wait_for(lambda: bool(servers) and servers[0].started, 60), codes
        health = httpx.get(f"http://127.0.0.1:{port}/health", timeout=10).json()
        assert health["limits"]["max_sessions"] == 3 and health["sessions"] == 0
        pcm = pcm_of(clip.audio[: 3 * clip.sample_rate])
        url = f"ws://127.0.0.1:{port}/stream"
        got = asyncio.run(stream_audio(url, pcm, clip.sample_rate, realtime=False))
        assert np.abs(got.positions - offline(pipe, pcm, clip.sample_rate)).max() <= 1e-4
    finally:
        if servers:
            servers[0].should_exit = True
        thread.join(30)
    assert codes == [0]


def test_client_reports_server_errors(served):
    pipe = served[0]
    limits = ServeLimits()
    with LiveServer(create_app(pipe, limits), limits) as server:
        with pytest.raises(StreamError, match="unknown speaker"):
            asyncio.run(stream_audio(server.ws, np.zeros(1600, np.int16), 16000, speaker="nobody"))


def test_word_timing_records_round_trip_through_the_protocol():
    from gesturegen.serving.protocol import parse_text_message

    msg = parse_text_message(
        json.dumps({"type": "words", "words": [[0.1, 0.4, " go "], [0.4, 0.4, "x"]]}), None
    )
    assert msg.words == (WordTiming(0.1, 0.4, "go"), WordTiming(0.4, 0.4, "x"))


def test_the_client_imports_only_the_standard_library_numpy_and_websockets():
    """Integrators copy ``gesturegen/client.py``: it must not need the rest of the package."""
    import ast
    import sys
    from pathlib import Path

    import gesturegen.client

    tree = ast.parse(Path(gesturegen.client.__file__).read_text("utf-8"))
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            roots.add(node.module.split(".")[0])
    allowed = set(sys.stdlib_module_names) | {"numpy", "websockets", "__future__"}
    assert roots and roots <= allowed, sorted(roots - allowed)


def test_a_stream_without_labels_is_planned_from_its_words(served):
    """With the planner, a stream's start words and each ``words`` message after them are
    planned as :func:`gesturegen.serving.planning.stream_timeline` plans them; ``plan: none``
    stays label-free; the client's ``labels`` end the plan."""
    from gesturegen.corpora.speech_plan import planned_timeline_json
    from gesturegen.io.timeline import parse_timeline as parse
    from gesturegen.serving.planning import stream_timeline

    pipe, _, clip = served
    pcm = pcm_of(clip.audio[: int(6.0 * clip.sample_rate)])
    words = [w for w in clip.words if w.end <= 6.0]
    half = len(words) // 2
    planned = stream_timeline(planned_timeline_json, words, clip.sample_rate, pipe.schema)
    assert planned is not None
    assert planned != stream_timeline(
        planned_timeline_json, words[:half], clip.sample_rate, pipe.schema
    )
    more = (0.0, {"type": "words", "words": word_lists(words[half:])})
    steer = (0.0, {"type": "labels", "labels": TIMELINE})
    limits = ServeLimits()
    app = create_app(pipe, limits, planner=planned_timeline_json)
    with LiveServer(app, limits) as server:

        def run(w, **kw):
            return asyncio.run(
                stream_audio(server.ws, pcm, clip.sample_rate, words=w, realtime=False, **kw)
            ).positions

        whole = run(word_lists(words))
        grown = run(word_lists(words[:half]), updates=[more])  # re-planned on the new words
        free = run(word_lists(words), plan="none")
        steered = run(word_lists(words), updates=[steer])
    want = offline(pipe, pcm, clip.sample_rate, words, planned)
    assert np.abs(whole - want).max() <= 1e-4
    assert np.abs(grown - want).max() <= 1e-4
    assert np.abs(free - offline(pipe, pcm, clip.sample_rate, words)).max() <= 1e-4
    assert np.abs(whole - free).max() > 1e-3
    own = offline(pipe, pcm, clip.sample_rate, words, parse(TIMELINE, "t", pipe.schema))
    assert np.abs(steered - own).max() <= 1e-4
