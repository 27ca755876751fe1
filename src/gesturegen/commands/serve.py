"""``gesturegen serve``: the gesture server (HTTP + WebSocket) over a trained run (extra serve)."""

from __future__ import annotations

import argparse
import importlib.util

from gesturegen.errors import UserError

NAME = "serve"
HELP = "serve a trained run: WS /stream (live audio -> motion), POST /generate, GET /health"

INSTALL_HINT = 'pip install "gesturegen[serve]"'
# import name -> distribution, of what the server needs at run time
REQUIRED = {
    "fastapi": "fastapi",
    "uvicorn": "uvicorn",
    "websockets": "websockets",
    "python_multipart": "python-multipart",
}


def missing_packages() -> list[str]:
    """Distributions of the ``serve`` extra that are not installed."""
    return [dist for mod, dist in REQUIRED.items() if importlib.util.find_spec(mod) is None]


def add_arguments(p: argparse.ArgumentParser) -> None:
    defaults = _defaults()
    p.add_argument("--checkpoint", required=True, metavar="RUN", help="trained run directory")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: localhost)")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    p.add_argument(
        "--max-sessions",
        type=int,
        default=defaults["max_sessions"],
        metavar="N",
        help="sessions open at once, streams and /generate together (default %(default)s)",
    )
    p.add_argument(
        "--max-audio-seconds",
        type=float,
        default=defaults["max_audio_seconds"],
        metavar="S",
        help="audio per session (default %(default)s)",
    )
    p.add_argument(
        "--max-message-bytes",
        type=int,
        default=defaults["max_message_bytes"],
        metavar="B",
        help="largest WebSocket message a client may send (default %(default)s)",
    )
    p.add_argument(
        "--max-upload-bytes",
        type=int,
        default=defaults["max_upload_bytes"],
        metavar="B",
        help="largest POST /generate body (default %(default)s)",
    )
    p.add_argument(
        "--max-queued-messages",
        type=int,
        default=defaults["max_queued_messages"],
        metavar="N",
        help="frames messages waiting for a slow client before its stream is closed "
        "(default %(default)s)",
    )
    p.add_argument(
        "--idle-seconds",
        type=float,
        default=defaults["idle_seconds"],
        metavar="S",
        help="close a stream that sends nothing for this long (default %(default)s)",
    )
    p.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="torch threads of every generator call (default: 1 on machines with 2 or fewer "
        "cores, else all; GESTUREGEN_THREADS overrides)",
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")


def _defaults() -> dict:
    import dataclasses

    from gesturegen.serving.limits import ServeLimits

    return {f.name: f.default for f in dataclasses.fields(ServeLimits)}


def run(args: argparse.Namespace) -> int:
    missing = missing_packages()
    if missing:
        raise UserError(
            f"the serve extra is not installed (missing {', '.join(missing)}): {INSTALL_HINT}"
        )
    from gesturegen.pipeline import GesturePipeline
    from gesturegen.serving import ServeLimits, run_server

    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be 0 to 65535, got {args.port}")
    if args.threads is not None and args.threads < 1:
        raise UserError(f"--threads must be >= 1, got {args.threads}")
    limits = ServeLimits(
        max_sessions=args.max_sessions,
        max_audio_seconds=args.max_audio_seconds,
        max_message_bytes=args.max_message_bytes,
        max_upload_bytes=args.max_upload_bytes,
        max_queued_messages=args.max_queued_messages,
        idle_seconds=args.idle_seconds,
    )
    from gesturegen.corpora.speech_plan import planned_timeline_json

    pipe = GesturePipeline.from_checkpoint(args.checkpoint, device=args.device)
    run_server(
        pipe, limits, args.host, args.port, threads=args.threads, planner=planned_timeline_json
    )
    return 0
