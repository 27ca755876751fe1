"""The studio's error kinds: each is a one-line :class:`~gesturegen.errors.UserError` with its
HTTP status (400 bad input, 404 unknown id, 409 busy)."""

from __future__ import annotations

from gesturegen.errors import UserError


class NotFoundError(UserError):
    """An unknown clip, version or job id (HTTP 404)."""

    status = 404


class BusyError(UserError):
    """Another generation job is still running (HTTP 409)."""

    status = 409


def http_status(exc: UserError) -> int:
    """The HTTP status of a user error: its ``status`` attribute, else 400."""
    return int(getattr(exc, "status", 400))
