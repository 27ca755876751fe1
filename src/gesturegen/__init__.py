"""gesturegen: controllable co-speech gesture synthesis (AQ-GT-A and beyond).

The public API, importable from the package itself::

    from gesturegen import GesturePipeline, GenerationRequest, load_config, ExperimentConfig

The names are resolved on first use (module ``__getattr__``), so ``import gesturegen`` and the
command line start without importing torch. This module imports nothing from the package at
import time: lower floors read ``gesturegen.__version__`` from it, so a static re-export of the
pipeline here would close an import cycle (``tests/test_architecture.py``).
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gesturegen")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

_EXPORTS = {
    "GesturePipeline": "gesturegen.pipeline",
    "GenerationRequest": "gesturegen.pipeline",
    "load_config": "gesturegen.config",
    "ExperimentConfig": "gesturegen.config",
}
"""Public name -> the module that defines it."""

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gesturegen' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
