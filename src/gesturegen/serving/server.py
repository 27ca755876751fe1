"""Serving the app with uvicorn (what ``gesturegen serve`` and the load benchmark run)."""

from __future__ import annotations

import logging

from gesturegen.pipeline import GesturePipeline
from gesturegen.serving.app import create_app
from gesturegen.serving.engine import StreamEngine
from gesturegen.serving.limits import ServeLimits
from gesturegen.serving.planning import Planner

log = logging.getLogger(__name__)


def uvicorn_config(app, host: str, port: int, limits: ServeLimits, log_level: str = "info"):
    """The uvicorn config of the server.

    uvicorn's own WebSocket message limit is set above ``limits.max_message_bytes``, so an
    oversized message gets the server's clear ``error`` message rather than a bare close
    (only a message over twice the limit is cut off by uvicorn itself, with close code 1009).
    Per-message compression is off: it costs CPU on both sides for little gain on PCM.
    """
    import uvicorn

    return uvicorn.Config(
        app,
        host=host,
        port=port,
        lifespan="on",
        ws_max_size=2 * limits.max_message_bytes + 4096,
        ws_per_message_deflate=False,
        log_level=log_level,
    )


def run_server(
    pipeline: GesturePipeline,
    limits: ServeLimits | None = None,
    host: str = "127.0.0.1",
    port: int = 8765,
    *,
    threads: int | None = None,
    engine: StreamEngine | None = None,
    name: str | None = None,
    log_level: str = "info",
    planner: Planner | None = None,
) -> None:
    """Serve ``pipeline`` until interrupted (Ctrl-C, SIGTERM).

    Args:
        pipeline: the loaded model.
        limits: the server's limits (default: :class:`ServeLimits`).
        host, port: where to listen (default: localhost only).
        threads: torch intra-op threads of the generator (default: the pipeline's
            ``generator_threads``, :func:`gesturegen.runtime.cpu_threads`).
        engine: the incremental engine (default: :mod:`gesturegen.streaming`).
        name: the model name ``/health`` reports.
        log_level: uvicorn's log level.
        planner: plans ``POST /generate`` requests without labels (see :func:`create_app`).
    """
    import uvicorn

    if threads is not None:
        pipeline.generator_threads = threads
    limits = limits or ServeLimits()
    app = create_app(pipeline, limits, engine=engine, name=name, planner=planner)
    log.info(
        "serving %s on http://%s:%d (WS /stream, POST /generate, GET /health), generator "
        "threads %s",
        name or pipeline.cfg.name,
        host,
        port,
        pipeline.generator_threads or "torch's default",
    )
    uvicorn.Server(uvicorn_config(app, host, port, limits, log_level)).run()
