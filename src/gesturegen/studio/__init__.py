"""The score editor in the browser (``gesturegen studio``, extra ``studio``).

``create_studio_app(pipeline, project_dir, corpus_dir)`` builds the FastAPI app: the page
(``static/``: HTML, JS, CSS and the vendored three.js, nothing from a CDN) and its HTTP API
over one project folder (:mod:`gesturegen.studio.project`); ``run_studio`` serves it with
uvicorn. ``docs/studio.md`` documents the API and the project folder.

The names resolve on first use, so importing the package needs neither FastAPI nor torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "create_studio_app": "gesturegen.studio.app",
    "StudioLimits": "gesturegen.studio.limits",
    "StudioProject": "gesturegen.studio.project",
    "run_studio": "gesturegen.studio.server",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gesturegen.studio' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
