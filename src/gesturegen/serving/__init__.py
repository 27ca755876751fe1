"""The gesture server (``gesturegen serve``, extra ``serve``): HTTP and WebSocket over one model.

``create_app(pipeline, limits)`` builds the FastAPI app; ``run_server`` serves it with uvicorn.
The WebSocket protocol is documented in :mod:`gesturegen.serving.protocol` and
``docs/serve.md``; every session of every client goes through one scheduler that batches the
ready ones into one generator forward per step (:mod:`gesturegen.serving.scheduler`).

The names resolve on first use, so the command line (which reads :class:`ServeLimits` for its
option defaults) imports neither FastAPI nor torch, and works without the extra.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "create_app": "gesturegen.serving.app",
    "ServeLimits": "gesturegen.serving.limits",
    "run_server": "gesturegen.serving.server",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gesturegen.serving' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
