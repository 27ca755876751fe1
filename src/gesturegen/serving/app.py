"""The FastAPI app of ``gesturegen serve``: ``GET /health``, ``POST /generate``, ``WS /stream``.

:func:`create_app` wires one loaded :class:`~gesturegen.pipeline.GesturePipeline` to one
:class:`~gesturegen.serving.scheduler.StreamScheduler` (started and stopped by the app's
lifespan, so run the app under an ASGI server, or enter ``with TestClient(app)``). The routes
only translate: the protocol is in :mod:`~gesturegen.serving.protocol`, a stream's life in
:mod:`~gesturegen.serving.connection`, the upload route in :mod:`~gesturegen.serving.offline`.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import Response

from gesturegen import __version__
from gesturegen.pipeline import GesturePipeline
from gesturegen.serving.connection import serve_stream
from gesturegen.serving.engine import StreamEngine, default_engine
from gesturegen.serving.limits import ServeLimits
from gesturegen.serving.offline import generate_response
from gesturegen.serving.planning import Planner
from gesturegen.serving.scheduler import StreamScheduler


def create_app(
    pipeline: GesturePipeline,
    limits: ServeLimits | None = None,
    *,
    engine: StreamEngine | None = None,
    name: str | None = None,
    planner: Planner | None = None,
) -> FastAPI:
    """The gesture server for ``pipeline``.

    Args:
        pipeline: the loaded model (all requests share it).
        limits: the server's limits (default: :class:`ServeLimits`).
        engine: the incremental engine (default: :mod:`gesturegen.streaming`).
        name: the model name ``/health`` reports (default: the run config's ``name``).
        planner: plans the gestures of a ``POST /generate`` request or a ``WS /stream``
            session without ``labels`` (:mod:`gesturegen.serving.planning`); None: such
            requests are label-free.

    Returns:
        The app; ``app.state.scheduler`` is its scheduler.
    """
    limits = limits or ServeLimits()
    scheduler = StreamScheduler(pipeline, limits, engine or default_engine())
    model_name = name or pipeline.cfg.name

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await scheduler.start()
        try:
            yield
        finally:
            await scheduler.stop()

    app = FastAPI(title="gesturegen", version=__version__, lifespan=lifespan)
    app.state.scheduler = scheduler

    @app.get("/health")
    async def health() -> dict:
        """The model, its motion and audio format, the open sessions and the limits."""
        return {
            "status": "ok",
            "version": __version__,
            "model": model_name,
            "fps": pipeline.fps,
            "sample_rate": pipeline.sample_rate,
            "joints": pipeline.motion_space.n_joints,
            "sessions": scheduler.active,
            "limits": limits.to_json(),
            "engine": scheduler.stats.to_json(),
        }

    @app.post("/generate")
    async def generate(request: Request) -> Response:
        """Multipart audio (+ words or text, labels, speaker, seed, format) -> motion file."""
        return await generate_response(request, scheduler, pipeline, limits, planner)

    @app.websocket("/stream")
    async def stream(ws: WebSocket) -> None:
        """The streaming protocol of :mod:`gesturegen.serving.protocol`."""
        await serve_stream(ws, scheduler, limits, pipeline.schema, planner)

    return app
