"""``study serve``: the rater-facing web app of a study folder (FastAPI; page in ``static/``).

The app reads only the public part of the folder (``study.json`` and ``stimuli/``) and writes
answers to ``responses.sqlite``; it never opens ``private/``, so no condition name can reach a
rater. Routes (all relative, so the app also works behind a reverse proxy under a sub-path)::

    GET  /                          the page (consent, instructions, trials, thank-you)
    GET  /static/<file>             its script and style (files of the package's study/static/)
    GET  /stimuli/<id>.mp4          a stimulus video named in study.json (nothing else)
    GET  /api/study                 {"id", "type", "question", "instructions", "scale", ...}
    POST /api/rater                 {} or {"rater": ID} -> {"rater", "trials", "next", "finished"}
    GET  /api/rater/<id>            that rater's progress (same fields)
    GET  /api/rater/<id>/trial      the next unanswered trial, or {"done": true, ...}
    POST /api/rater/<id>/answer     {"trial_id", "value", "rt_ms"} -> progress

A rater gets the sequence ``r mod len(sequences)`` (:func:`~gesturegen.study.layout.add_rater`)
and answers its trials in order; reopening the page with the same rater id continues at the
first unanswered trial. Every answer is one atomic SQLite commit. Bad requests get 400 and
``{"error": "<one line>"}``; unknown raters and paths 404.
"""

from __future__ import annotations

import hashlib
import logging
import math
import re
import secrets
import threading
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from gesturegen.errors import UserError
from gesturegen.study.layout import (
    DB_FILE,
    STUDY_FILE,
    StudyDesign,
    add_rater,
    add_response,
    get_rater,
    mark_finished,
    open_db,
    rater_counts,
    read_design,
)

log = logging.getLogger(__name__)

__all__ = ["create_study_app", "run_study_server", "SCALES", "RATER_ID"]

STATIC_DIR = Path(__file__).with_name("static")
STATIC_FILES = {"study.js": "text/javascript", "study.css": "text/css"}
RATER_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
"""What a rater id may look like (ours are random URL-safe tokens; an external participant id,
e.g. from a recruiting platform's link, is accepted when it has this form)."""

SCALES = {
    "pairwise": {"kind": "choice", "min": -2, "max": 2},
    "match": {"kind": "choice", "min": -2, "max": 2},
    "rating": {"kind": "slider", "min": 0, "max": 100},
}
"""The answer scale of each study type (layout's value semantics)."""

CONTROL_QUESTION = "Which description fits the character's gestures better?"
"""The question of a control trial (one video, two label descriptions)."""

NO_STORE = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff"}
MAX_BODY = 4096  # bytes of a JSON request body


class _BadRequest(Exception):
    """A request the app refuses: ``status`` and a one-line message."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


class _Study:
    """The served study: its design, trial positions and the database (one lock)."""

    def __init__(self, study_dir: Path, completion_code: str | None):
        self.dir = study_dir
        self.design: StudyDesign = read_design(study_dir)
        if self.design.type not in SCALES:
            raise UserError(f"{study_dir / STUDY_FILE}: unknown study type {self.design.type!r}")
        if not self.design.sequences or not all(self.design.sequences):
            raise UserError(f"{study_dir / STUDY_FILE}: has no trials")
        self.id = hashlib.sha256((study_dir / STUDY_FILE).read_bytes()).hexdigest()[:12]
        self.completion_code = completion_code
        self.videos: dict[str, Path] = {}  # file name under stimuli/ -> path
        self.urls: dict[str, str] = {}  # stimulus id -> URL relative to the page
        for sid, rel in self.design.stimuli.items():
            rel_path = Path(rel)
            if rel_path.parts[:1] != ("stimuli",) or len(rel_path.parts) != 2:
                raise UserError(f"{study_dir / STUDY_FILE}: stimulus {sid} file {rel!r}")
            path = study_dir / rel_path
            if not path.is_file():
                raise UserError(f"{path}: stimulus video missing (remake the study)")
            self.videos[rel_path.name] = path
            self.urls[sid] = f"stimuli/{rel_path.name}"
        self.lock = threading.Lock()
        self.conn = open_db(study_dir)

    def close(self) -> None:
        with self.lock:
            self.conn.close()

    # --- raters -------------------------------------------------------------------------

    def sequence_of(self, index: int) -> list[str]:
        return self.design.sequences[index % len(self.design.sequences)]

    def progress(self, rater_id: str) -> dict:
        """``{"rater", "trials", "next", "finished"}``; 404 for an unknown rater."""
        with self.lock:
            state = get_rater(self.conn, rater_id)
        if state is None:
            raise _BadRequest(f"rater {rater_id!r}: unknown (start from the study page)", 404)
        seq = self.sequence_of(state.sequence)
        nxt = next((i for i, t in enumerate(seq) if t not in state.answered), len(seq))
        return {
            "rater": rater_id,
            "trials": len(seq),
            "next": nxt,
            "finished": nxt >= len(seq),
        }

    def register(self, rater_id: str | None) -> dict:
        if rater_id is None:
            rater_id = secrets.token_urlsafe(16)
        with self.lock:
            new = get_rater(self.conn, rater_id) is None
            add_rater(self.conn, rater_id, len(self.design.sequences), "human")
        log.info("rater %s %s", rater_id[:8], "started" if new else "came back")
        return self.progress(rater_id)

    def next_trial(self, rater_id: str) -> dict:
        state = self.progress(rater_id)
        total, index = state["trials"], state["next"]
        if index >= total:
            return {"done": True, "index": total, "total": total, **self._code()}
        with self.lock:
            rater = get_rater(self.conn, rater_id)
        assert rater is not None
        trial = self.design.trials[self.sequence_of(rater.sequence)[index]]
        return {
            "done": False,
            "index": index,
            "total": total,
            "trial_id": trial.id,
            "videos": [self.urls[s] for s in trial.stimuli],
            "question": CONTROL_QUESTION if trial.descriptions else self.design.question,
            "descriptions": list(trial.descriptions),
        }

    def _code(self) -> dict:
        return {} if self.completion_code is None else {"completion_code": self.completion_code}

    def answer(self, rater_id: str, body: dict) -> dict:
        """Validate and store one answer; returns the rater's progress."""
        self.progress(rater_id)  # 404 for an unknown rater
        trial_id = body.get("trial_id")
        if not isinstance(trial_id, str):
            raise _BadRequest("answer: 'trial_id' must be a string")
        value = _number(body.get("value"), "value")
        if value is None:
            raise _BadRequest("answer: 'value' is required")
        scale = SCALES[self.design.type]
        if not scale["min"] <= value <= scale["max"]:
            raise _BadRequest(f"answer: value {value:g} outside {scale['min']}..{scale['max']}")
        if scale["kind"] == "choice" and value != int(value):
            raise _BadRequest(f"answer: value {value:g} must be a whole number")
        rt_ms = _number(body.get("rt_ms"), "rt_ms")
        if rt_ms is not None and rt_ms < 0:
            raise _BadRequest(f"answer: rt_ms {rt_ms:g} must be >= 0")
        with self.lock:
            rater = get_rater(self.conn, rater_id)
            assert rater is not None
            seq = self.sequence_of(rater.sequence)
            if trial_id not in seq:
                raise _BadRequest(f"answer: trial {trial_id!r} is not in this rater's sequence")
            if trial_id in rater.answered:
                if rater.answered[trial_id] == value:  # a repeated request: nothing to do
                    return self._progress_locked(rater_id, seq)
                raise _BadRequest(f"answer: trial {trial_id!r} is already answered")
            position = seq.index(trial_id)
            first_open = next(i for i, t in enumerate(seq) if t not in rater.answered)
            if position != first_open:
                raise _BadRequest(
                    f"answer: trial {trial_id!r} is not the current one (answer {seq[first_open]} "
                    f"first)"
                )
            add_response(self.conn, rater_id, trial_id, position, value, rt_ms)
            if all(t in rater.answered or t == trial_id for t in seq):
                mark_finished(self.conn, rater_id)
                log.info("rater %s finished", rater_id[:8])
            return self._progress_locked(rater_id, seq)

    def _progress_locked(self, rater_id: str, seq: list[str]) -> dict:
        state = get_rater(self.conn, rater_id)
        assert state is not None
        nxt = next((i for i, t in enumerate(seq) if t not in state.answered), len(seq))
        return {"rater": rater_id, "trials": len(seq), "next": nxt, "finished": nxt >= len(seq)}


def _number(value: object, name: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _BadRequest(f"answer: {name!r} must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise _BadRequest(f"answer: {name!r} must be finite")
    return value


async def _json_body(request: Request) -> dict:
    raw = await request.body()
    if len(raw) > MAX_BODY:
        raise _BadRequest(f"request body over {MAX_BODY} bytes")
    if not raw.strip():
        return {}
    import json

    try:
        body = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise _BadRequest("request body is not JSON") from None
    if not isinstance(body, dict):
        raise _BadRequest("request body must be a JSON object")
    return body


def create_study_app(study_dir: str | Path, *, completion_code: str | None = None) -> FastAPI:
    """The rater-facing app of a study folder made by ``study make``.

    Args:
        study_dir: the study folder.
        completion_code: shown on the thank-you page (e.g. for a recruiting platform), or None.

    Returns:
        The FastAPI app (its database connection closes at shutdown).

    Raises:
        UserError: not a study folder, a malformed ``study.json``, a missing stimulus video.
    """
    study = _Study(Path(study_dir), completion_code)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        yield
        study.close()

    app = FastAPI(
        title="gesturegen study", docs_url=None, redoc_url=None, openapi_url=None, lifespan=lifespan
    )
    app.state.study = study

    @app.exception_handler(_BadRequest)
    async def _bad(request: Request, exc: _BadRequest) -> JSONResponse:
        return JSONResponse({"error": str(exc)}, exc.status, headers=NO_STORE)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        message = "not found" if exc.status_code == 404 else str(exc.detail)
        return JSONResponse({"error": message}, exc.status_code, headers=NO_STORE)

    @app.get("/")
    def page() -> FileResponse:
        return FileResponse(
            STATIC_DIR / "index.html",
            media_type="text/html",
            headers={**NO_STORE, "Referrer-Policy": "no-referrer"},
        )

    @app.get("/static/{name}")
    def static(name: str) -> FileResponse:
        if name not in STATIC_FILES:
            raise _BadRequest("not found", 404)
        return FileResponse(STATIC_DIR / name, media_type=STATIC_FILES[name], headers=NO_STORE)

    @app.get("/stimuli/{name}")
    def stimulus(name: str) -> FileResponse:
        path = study.videos.get(name)
        if path is None:
            raise _BadRequest("not found", 404)
        return FileResponse(path, media_type="video/mp4")

    @app.get("/api/study")
    def info() -> JSONResponse:
        d = study.design
        return JSONResponse(
            {
                "id": study.id,
                "type": d.type,
                "question": d.question,
                "instructions": d.instructions,
                "scale": SCALES[d.type],
                "completion_code": study.completion_code is not None,
            },
            headers=NO_STORE,
        )

    @app.post("/api/rater")
    async def new_rater(request: Request) -> JSONResponse:
        body = await _json_body(request)
        rater_id = body.get("rater")
        if rater_id is not None and (not isinstance(rater_id, str) or not RATER_ID.match(rater_id)):
            raise _BadRequest("rater: must be 1 to 64 letters, digits, '-' or '_'")
        return JSONResponse(study.register(rater_id), headers=NO_STORE)

    @app.get("/api/rater/{rater_id}")
    def rater(rater_id: str) -> JSONResponse:
        return JSONResponse(study.progress(rater_id), headers=NO_STORE)

    @app.get("/api/rater/{rater_id}/trial")
    def trial(rater_id: str) -> JSONResponse:
        return JSONResponse(study.next_trial(rater_id), headers=NO_STORE)

    @app.post("/api/rater/{rater_id}/answer")
    async def answer(rater_id: str, request: Request) -> JSONResponse:
        body = await _json_body(request)
        return JSONResponse(study.answer(rater_id, body), headers=NO_STORE)

    return app


def run_study_server(
    study_dir: str | Path,
    host: str = "127.0.0.1",
    port: int = 8780,
    *,
    open_browser: bool = True,
    completion_code: str | None = None,
    log_level: str = "warning",
) -> None:
    """Serve a study until interrupted; prints the URL raters open.

    Raises:
        UserError: not a study folder (see :func:`create_study_app`), a port in use.
    """
    import socket

    import uvicorn

    app = create_study_app(study_dir, completion_code=completion_code)
    study: _Study = app.state.study
    shown_host = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            raise UserError(
                f"--host {host} --port {port}: cannot listen ({exc.strerror})"
            ) from None
        port = s.getsockname()[1]  # port 0: the free port the system picked
    url = f"http://{shown_host}:{port}/"
    counts = rater_counts(study.conn).get("human", (0, 0))
    print(
        f"serving {study_dir} ({study.design.type} study, {len(study.design.sequences)} "
        f"sequences; {counts[0]} raters so far, {counts[1]} finished) at {url}"
    )
    print(f"answers go to {Path(study_dir) / DB_FILE}; stop with Ctrl+C")
    if open_browser:
        import webbrowser

        threading.Timer(1.0, webbrowser.open, (url,)).start()
    config = uvicorn.Config(app, host=host, port=port, log_level=log_level, lifespan="on")
    uvicorn.Server(config).run()
