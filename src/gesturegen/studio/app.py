"""The FastAPI app of ``gesturegen studio``: the page, its static files and the HTTP API.

:func:`create_studio_app` wires one loaded :class:`~gesturegen.pipeline.GesturePipeline` to
one project folder (:class:`~gesturegen.studio.project.StudioProject`) and, optionally, a
corpus to pick clips from. The routes only translate HTTP; the state is in
:mod:`~gesturegen.studio.project`, generation in :mod:`~gesturegen.studio.generation` and
:mod:`~gesturegen.studio.jobs`, request checks in :mod:`~gesturegen.studio.api_models`. The
API is documented in ``docs/studio.md``. Every error answers ``{"error": "one line"}`` with
status 400 (bad input), 404 (unknown id) or 409 (a generation is running), with the same texts
the command line prints.
"""

from __future__ import annotations

import asyncio
import logging
import mimetypes
import re
import tempfile
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import FileResponse, JSONResponse, Response

from gesturegen import __version__
from gesturegen.config import ConfigError
from gesturegen.errors import UserError, one_line
from gesturegen.labels import LabelError
from gesturegen.pipeline import GesturePipeline
from gesturegen.serving.planning import Planner
from gesturegen.serving.uploads import form_text, save_upload
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, UPPER_BODY
from gesturegen.studio import api_models as api
from gesturegen.studio.corpus import StudioCorpus
from gesturegen.studio.errors import BusyError, NotFoundError, http_status
from gesturegen.studio.generation import check_request, generate_version, generation_request
from gesturegen.studio.jobs import INTERNAL_ERROR, JobRunner
from gesturegen.studio.limits import StudioLimits
from gesturegen.studio.project import GROUND_TRUTH, StudioProject
from gesturegen.studio.versions import MEDIA_TYPES, explain_frame, export_bytes, motion_json

log = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).with_name("static")
"""The page: ``index.html``, its scripts and styles, and the vendored three.js."""

STATIC_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".svg": "image/svg+xml",
    ".png": "image/png",
    ".ico": "image/x-icon",
    ".woff2": "font/woff2",
    ".wasm": "application/wasm",
    ".txt": "text/plain; charset=utf-8",
    ".map": "application/json",
}
LANE_STEMS = (
    "phase",
    "phrase",
    "practice",
    "hand_shape",
    "extent",
    "wrist_distance",
    "gesture_position",
)
"""The order of a hand's lanes on the page (right hand first, then left, then spoken groups)."""

_JSON_LIMIT = 16 << 20  # largest JSON body (a timeline)


def lane_order(pipe: GesturePipeline) -> list[str]:
    """The groups the page shows as lanes: per hand (right, then left) in :data:`LANE_STEMS`
    order, then the categorical groups of no hand (the spoken ones); the continuous
    ``entity_occurrence`` is not a lane."""
    schema = pipe.schema
    rank = {stem: i for i, stem in enumerate(LANE_STEMS)}

    def key(group, hand: str) -> tuple[int, int]:
        stem = group.name.removesuffix(f"_{hand}")
        return (rank.get(stem, len(rank)), group.index)

    lanes = []
    for hand in ("right", "left"):
        hand_groups = [g for g in schema.categorical_groups if g.hand == hand]
        lanes += [g.name for g in sorted(hand_groups, key=lambda g, h=hand: key(g, h))]
    lanes += [g.name for g in schema.categorical_groups if g.hand is None]
    return lanes


def studio_info(pipe: GesturePipeline, project: StudioProject, corpus: StudioCorpus | None) -> dict:
    """``GET /api/info``: the model, the skeleton, the label groups and the lanes."""
    from gesturegen.data.transcription import asr_available

    groups = [
        {
            "name": g.name,
            "title": g.title,
            "kind": "categorical" if g.categorical else "float",
            "side": g.hand,
            "classes": [{"name": c.name, "gloss": c.gloss} for c in g.classes],
            "default": None,
        }
        for g in pipe.schema.groups
    ]
    return {
        "version": __version__,
        "model": pipe.cfg.name,
        "fps": pipe.fps,
        "sample_rate": pipe.sample_rate,
        "joints": list(UPPER_BODY.names),
        "parents": [int(p) for p in UPPER_BODY.parents],
        "hands": {"left_wrist": LEFT_WRIST, "right_wrist": RIGHT_WRIST},
        "groups": groups,
        "lanes": lane_order(pipe),
        "corpus": None
        if corpus is None
        else {"path": str(corpus.root), "clips": len(corpus.summaries())},
        "asr": asr_available(),
        "speakers": list(pipe.speakers),
        "project": str(project.root),
    }


def _error(message: str, status: int) -> JSONResponse:
    return JSONResponse({"error": one_line(message)}, status_code=status)


def _static_file(relative: str) -> FileResponse:
    """A file under :data:`STATIC_DIR` with its media type (``.js`` as ``text/javascript``).

    Raises:
        NotFoundError: no such file (or a path leaving the folder).
    """
    root = STATIC_DIR.resolve()
    path = (root / relative).resolve()
    if not path.is_relative_to(root) or not path.is_file():
        raise NotFoundError(f"no static file {relative[:80]!r}")
    media = STATIC_TYPES.get(path.suffix.lower()) or mimetypes.guess_type(path.name)[0]
    return FileResponse(
        path, media_type=media or "application/octet-stream", headers={"Cache-Control": "no-cache"}
    )


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-._")[:60] or "motion"


def _attachment(body: bytes, media_type: str, filename: str) -> Response:
    return Response(
        body,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


def create_studio_app(
    pipeline: GesturePipeline,
    project_dir: str | Path,
    corpus_dir: str | Path | None = None,
    *,
    limits: StudioLimits | None = None,
    planner: Planner | None = None,
) -> FastAPI:
    """The studio for ``pipeline`` on the project folder ``project_dir``.

    Args:
        pipeline: the loaded model.
        project_dir: the project folder (created when new; reopened otherwise).
        corpus_dir: a corpus folder whose clips can be loaded (``--corpus``), or None.
        limits: upload and audio limits (default: :class:`StudioLimits`).
        planner: the gestures planned from the speech
            (:data:`gesturegen.serving.planning.Planner`; ``gesturegen studio`` passes
            :func:`gesturegen.corpora.speech_plan.planned_timeline_json`) for
            ``POST /api/timeline/plan``; None: that request answers 400.

    Returns:
        The app; ``app.state.project`` is its project, ``app.state.jobs`` its job runner.

    Raises:
        UserError: a corrupt project, a folder that is not a corpus.
    """
    limits = limits or StudioLimits()
    project = StudioProject.open(project_dir, pipeline.schema)
    corpus = StudioCorpus(corpus_dir) if corpus_dir is not None else None
    jobs = JobRunner()
    pipe = pipeline

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        await asyncio.to_thread(jobs.join, 30.0)  # a running generation saves its version

    app = FastAPI(title="gesturegen studio", version=__version__, lifespan=lifespan)
    app.state.project = project
    app.state.jobs = jobs
    app.state.corpus = corpus

    @app.exception_handler(UserError)
    async def user_error(_: Request, exc: UserError) -> JSONResponse:
        return _error(str(exc), http_status(exc))

    @app.exception_handler(LabelError)
    async def label_error(_: Request, exc: LabelError) -> JSONResponse:
        return _error(str(exc), 400)

    @app.exception_handler(ConfigError)
    async def config_error(_: Request, exc: ConfigError) -> JSONResponse:
        return _error(str(exc), 400)

    @app.exception_handler(RequestValidationError)
    async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(x) for x in first.get("loc", ()))
        return _error(f"{where}: {first.get('msg', 'invalid request')}", 400)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(str(exc.detail), exc.status_code)

    @app.exception_handler(Exception)
    async def internal_error(_: Request, exc: Exception) -> JSONResponse:
        log.error("studio request failed", exc_info=exc)
        return _error(INTERNAL_ERROR, 500)

    # -- the page -------------------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        """The page."""
        return _static_file("index.html")

    @app.get("/static/{path:path}", include_in_schema=False)
    def static(path: str) -> FileResponse:
        """The page's scripts, styles and vendored three.js."""
        return _static_file(path)

    # -- model, corpus, project -----------------------------------------------------------
    @app.get("/api/info")
    def info() -> dict:
        """The model, the skeleton, the label groups, the lanes, the corpus."""
        return studio_info(pipe, project, corpus)

    @app.get("/api/clips")
    def clips() -> dict:
        """The clips of ``--corpus`` (empty without one)."""
        return {"clips": [] if corpus is None else [c.to_json() for c in corpus.summaries()]}

    @app.get("/api/project")
    def state() -> dict:
        """The whole project state."""
        return project.state_json()

    @app.post("/api/clip")
    async def load_clip(request: Request) -> dict:
        """Load a corpus clip: its audio, words, labels (as the timeline) and ground truth."""
        data = await api.json_body(request, _JSON_LIMIT)
        api.known_keys(data, ("clip",))
        clip_id = data.get("clip")
        if not isinstance(clip_id, str) or not clip_id:
            raise UserError("missing field 'clip' (a clip id of GET /api/clips)")
        if corpus is None:
            raise NotFoundError("no corpus: start the studio with --corpus DIR to pick clips")

        def load() -> None:
            clip = corpus.load(clip_id, pipe.schema, pipe.sample_rate, pipe.fps)
            seconds = len(clip.audio) / clip.sample_rate
            if seconds > limits.max_audio_seconds:
                raise UserError(
                    f"clip {clip_id}: {seconds:.0f} s of audio exceeds the limit of "
                    f"{limits.max_audio_seconds:g} s"
                )
            project.load_clip(
                clip.audio,
                clip.sample_rate,
                clip.id,
                clip.words,
                clip.timeline,
                (clip.positions, clip.fps, clip.labels),
                # generate as the clip's speaker when the model knows it
                clip.speaker if pipe.knows_speaker(clip.speaker) else None,
            )

        await asyncio.to_thread(load)
        return project.state_json()

    # -- audio and words ------------------------------------------------------------------
    @app.post("/api/audio")
    async def upload_audio(request: Request) -> dict:
        """Multipart ``audio``: the project's new speech (words and ground truth cleared)."""
        from gesturegen.data.features.audio import load_audio

        api.check_length(request, limits.max_upload_bytes)
        with tempfile.TemporaryDirectory(prefix="gesturegen-studio-") as tmp:
            async with request.form(max_files=1, max_fields=4) as form:
                api.known_keys(form, ("audio",), "form")
                upload = await save_upload(form, "audio", Path(tmp), required=True)
            assert upload is not None
            audio = await upload.read(load_audio, pipe.cfg.data)
        seconds = len(audio) / pipe.sample_rate
        if seconds > limits.max_audio_seconds:
            raise UserError(
                f"{upload.name}: {seconds:.0f} s of audio exceeds the limit of "
                f"{limits.max_audio_seconds:g} s"
            )
        await asyncio.to_thread(project.set_audio, audio, pipe.sample_rate, upload.name, "upload")
        return project.state_json()

    @app.get("/api/audio", include_in_schema=False)
    def get_audio() -> FileResponse:
        """The project's audio (``audio/wav``, range requests answered)."""
        if project.audio is None:
            raise NotFoundError("the project has no audio yet")
        return FileResponse(
            project.audio_path, media_type="audio/wav", headers={"Cache-Control": "no-cache"}
        )

    @app.post("/api/words")
    async def set_words(request: Request) -> dict:
        """Multipart: a ``words`` file, a ``text`` to align, or ``transcribe=1``."""
        api.check_length(request, limits.max_upload_bytes)
        with tempfile.TemporaryDirectory(prefix="gesturegen-studio-") as tmp:
            async with request.form(max_files=1, max_fields=4) as form:
                api.known_keys(form, ("words", "text", "transcribe"), "form")
                text = form_text(form, "text")
                flag = (form_text(form, "transcribe") or "").strip().lower()
                transcribe = flag in ("1", "true", "yes", "on")
                if flag and not transcribe and flag not in ("0", "false", "no", "off"):
                    raise UserError(f"transcribe must be 1 or 0, got {flag[:20]!r}")
                given = sum(
                    [form.get("words") is not None, bool(text and text.strip()), transcribe]
                )
                if given != 1:
                    raise UserError("give one of: a words file, a text, or transcribe=1")
                upload = await save_upload(form, "words", Path(tmp), required=False)
            if upload is not None:
                words_and_source = (await upload.read(_some_words), "file")
            else:
                audio, sr = await asyncio.to_thread(project.read_audio)
                if transcribe:
                    words_and_source = await asyncio.to_thread(_transcribe, audio, sr, pipe.device)
                else:
                    words_and_source = await asyncio.to_thread(_align, audio, sr, text or "")
        await asyncio.to_thread(project.set_words, *words_and_source)
        return project.state_json()

    # -- timeline -------------------------------------------------------------------------
    @app.put("/api/timeline")
    async def put_timeline(request: Request) -> dict:
        """``{"timeline": {...}}``: validated, then saved (the page's autosave)."""
        data = await api.json_body(request, _JSON_LIMIT)
        api.known_keys(data, ("timeline",))
        if "timeline" not in data:
            raise UserError("missing field 'timeline'")
        # saved in the event loop (a small file): PUTs are applied in the order they arrive
        return {"revision": project.set_timeline(data["timeline"])}

    @app.post("/api/timeline/import")
    async def import_timeline(request: Request) -> dict:
        """Multipart ``file``: a timeline ``.json``, ``.yaml``/``.yml`` or ELAN ``.eaf``."""
        from gesturegen.io.timeline import load_timeline
        from gesturegen.io.timeline_export import SUFFIXES, timeline_to_json

        api.check_length(request, limits.max_upload_bytes)
        with tempfile.TemporaryDirectory(prefix="gesturegen-studio-") as tmp:
            async with request.form(max_files=1, max_fields=2) as form:
                api.known_keys(form, ("file",), "form")
                upload = await save_upload(form, "file", Path(tmp), required=True)
            assert upload is not None
            if upload.path.suffix.lower() not in SUFFIXES:
                raise UserError(
                    f"{upload.name}: a timeline file ends in .json, .yaml, .yml or .eaf"
                )
            timeline = await upload.read(load_timeline, pipe.schema)
        data = timeline_to_json(timeline, pipe.schema)
        await asyncio.to_thread(project.set_timeline, data, True)
        return project.state_json()

    @app.post("/api/timeline/plan")
    async def plan_score() -> dict:
        """Replace the score by the gestures planned from the project's words and audio (what
        ``gesturegen generate`` does without ``--labels``); the old score is backed up."""
        if planner is None:
            raise UserError("this studio has no gesture planner")
        audio, sr = await asyncio.to_thread(project.read_audio)
        words = project.words
        if not words:
            raise UserError("the project has no words to plan gestures on (add words first)")
        data = await asyncio.to_thread(planner, words, len(audio) / sr, audio, sr)
        if data is None:
            raise UserError("no gesture could be planned on these words")
        await asyncio.to_thread(project.set_timeline, data, True)
        return project.state_json()

    @app.get("/api/timeline/export")
    def export_timeline(format: str = "yaml") -> Response:
        """The timeline as a ``yaml``, ``json`` or ``eaf`` file."""
        from gesturegen.io.timeline_export import MEDIA_TYPES as TIMELINE_TYPES
        from gesturegen.io.timeline_export import export_format, timeline_bytes

        fmt = export_format("", format)
        duration = project.audio.duration if project.audio is not None else None
        body = timeline_bytes(project.timeline_json, fmt, pipe.schema, project.words, duration)
        return _attachment(body, TIMELINE_TYPES[fmt], f"{_slug(project.root.name)}-timeline.{fmt}")

    # -- settings and generation ----------------------------------------------------------
    @app.put("/api/settings")
    async def put_settings(request: Request) -> dict:
        """``{"seed", "temperature", "speaker"}`` (each optional)."""
        data = await api.json_body(request, _JSON_LIMIT)
        settings = api.parse_settings(data, project.settings, pipe)
        await asyncio.to_thread(project.set_settings, settings)
        return project.state_json()

    @app.post("/api/generate")
    async def generate(request: Request) -> dict:
        """Start a generation job (``{"name": optional}``); 409 while one runs."""
        body = await request.body()
        data = await api.json_body(request, _JSON_LIMIT) if body.strip() else {}
        name = api.parse_name(data, required=False)
        if jobs.busy:
            raise BusyError("a generation is running; wait for it to finish")

        def start() -> str:
            inputs = project.snapshot(name)
            req = generation_request(pipe, inputs)
            check_request(pipe, req)
            job = jobs.start(lambda report: generate_version(pipe, project, inputs, req, report))
            return job.id

        return {"job": await asyncio.to_thread(start)}

    @app.get("/api/jobs/{job_id}")
    def job_state(job_id: str) -> dict:
        """``{"state", "progress", "message", "version"}`` of a job."""
        return jobs.get(job_id).to_json()

    # -- versions -------------------------------------------------------------------------
    def _motion(vid: str):
        from gesturegen.io.motion_file import load_motion_npz

        return load_motion_npz(project.version_path(vid))

    @app.get("/api/versions/{vid}/motion")
    def version_motion(vid: str) -> Response:
        """``{"fps", "frames", "positions"}`` of a version (or ``ground_truth``)."""
        import json

        body = json.dumps(motion_json(_motion(vid)), separators=(",", ":"))
        return Response(body, media_type="application/json")

    @app.get("/api/versions/{vid}/explain")
    def version_explain(vid: str, frame: str | None = None) -> dict:
        """What the model received at ``frame``."""
        motion = _motion(vid)
        k = api.parse_frame(frame, motion.n_frames)
        return explain_frame(motion, k, pipe.schema)

    @app.get("/api/versions/{vid}/export")
    def version_export(vid: str, format: str = "npz") -> Response:
        """The version as an ``npz``, ``json``, ``bvh`` or ``mp4`` file."""
        from gesturegen.studio.versions import export_format

        fmt = export_format(format)
        path = project.version_path(vid)
        title = "ground truth" if vid == GROUND_TRUTH else project.version(vid).name
        audio = project.audio_path if project.audio is not None else None
        body = export_bytes(path, fmt, audio, title)
        return _attachment(
            body, MEDIA_TYPES[fmt], f"{_slug(project.root.name)}-{_slug(title)}.{fmt}"
        )

    @app.patch("/api/versions/{vid}")
    async def rename_version(vid: str, request: Request) -> dict:
        """``{"name"}``: rename a version."""
        data = await api.json_body(request, _JSON_LIMIT)
        name = api.parse_name(data, required=True)
        assert name is not None
        await asyncio.to_thread(project.rename_version, vid, name)
        return project.state_json()

    @app.delete("/api/versions/{vid}")
    def delete_version(vid: str) -> dict:
        """Delete a version (its file and its entry)."""
        project.delete_version(vid)
        return project.state_json()

    return app


def _some_words(path: Path) -> list:
    """The word timings of a words file; UserError when it holds none."""
    from gesturegen.io.word_timings import read_word_timings

    words = read_word_timings(path)
    if not words:
        raise UserError(f"{path}: no word timings in the file")
    return words


def _transcribe(audio, sr: int, device: str) -> tuple[list, str]:
    from gesturegen.data.transcription import INSTALL_HINT, asr_available, transcribe

    if not asr_available():
        raise UserError(f"transcription needs the asr extra: {INSTALL_HINT}")
    transcript = transcribe(audio, sr, None, device=device)
    return transcript.words, f"transcribed ({transcript.model_name})"


def _align(audio, sr: int, text: str) -> tuple[list, str]:
    from gesturegen.data.alignment import align_or_spread

    words, method = align_or_spread(audio, sr, text)
    return words, f"text ({method})"
