"""``gesturegen studio``: the score editor in the browser over a trained run (extra studio)."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from gesturegen.errors import UserError

NAME = "studio"
HELP = "the score editor in the browser: edit a label timeline, generate, compare (extra studio)"

INSTALL_HINT = 'pip install "gesturegen[studio]"'
DEFAULT_PROJECT = "gesturegen-studio"
# import name -> distribution, of what the studio needs at run time (the serve extra)
REQUIRED = {
    "fastapi": "fastapi",
    "uvicorn": "uvicorn",
    "python_multipart": "python-multipart",
}


def missing_packages() -> list[str]:
    """Distributions of the ``studio`` extra that are not installed."""
    return [dist for mod, dist in REQUIRED.items() if importlib.util.find_spec(mod) is None]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, metavar="RUN", help="trained run directory")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: localhost)")
    p.add_argument("--port", type=int, default=8770, help="port (default 8770; 0: any free port)")
    p.add_argument(
        "--no-browser", action="store_true", help="do not open the page in the default browser"
    )
    p.add_argument(
        "--project",
        default=DEFAULT_PROJECT,
        metavar="DIR",
        help=f"project folder (default ./{DEFAULT_PROJECT}; created if missing, restored if not)",
    )
    p.add_argument("--corpus", metavar="DIR", help="a corpus folder whose clips can be loaded")
    p.add_argument("--device", default="cpu", help="cpu or cuda")


def run(args: argparse.Namespace) -> int:
    missing = missing_packages()
    if missing:
        raise UserError(
            f"the studio extra is not installed (missing {', '.join(missing)}): {INSTALL_HINT}"
        )
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be 0 to 65535, got {args.port}")
    project = Path(args.project)
    if project.exists() and not project.is_dir():
        raise UserError(f"{project}: --project must be a folder, this is a file")
    if args.corpus is not None and not Path(args.corpus).is_dir():
        raise UserError(f"{args.corpus}: --corpus must be a corpus folder")
    from gesturegen.corpora.speech_plan import planned_timeline_json
    from gesturegen.pipeline import GesturePipeline
    from gesturegen.studio import app as studio_app
    from gesturegen.studio import server

    pipe = GesturePipeline.from_checkpoint(args.checkpoint, device=args.device)
    app = studio_app.create_studio_app(pipe, project, args.corpus, planner=planned_timeline_json)
    print(f"gesturegen studio: project {project}, model {pipe.cfg.name}")
    server.run_studio(app, args.host, args.port, open_browser=not args.no_browser)
    return 0
