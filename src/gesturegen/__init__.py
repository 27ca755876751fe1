"""gesturegen: controllable co-speech gesture synthesis (AQ-GT-A and beyond)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gesturegen")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
