"""The limits of the gesture server: what one client may ask of it.

Every limit is enforced with one clear error message (``{"type": "error"}`` on the WebSocket,
a JSON ``{"error": ...}`` body over HTTP) and never ends the server.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from gesturegen.errors import UserError


@dataclass(frozen=True)
class ServeLimits:
    """Limits of one server process.

    Attributes:
        max_sessions: sessions open at once, streams and ``POST /generate`` requests together;
            one more is refused ("server busy").
        max_audio_seconds: audio one session may send (a stream) or upload (``/generate``).
        max_message_bytes: largest WebSocket message a client may send (an audio piece or a
            JSON message); 1 MiB holds 32 s of 16 kHz int16 audio.
        max_upload_bytes: largest ``POST /generate`` request body.
        max_queued_messages: ``frames`` messages waiting for one slow client; one more and the
            server closes that stream with an error (frames are never dropped silently).
        idle_seconds: a stream that sends nothing for this long (before its ``end``) is closed
            with an error, so an idle client cannot hold a session slot.
    """

    max_sessions: int = 16
    max_audio_seconds: float = 600.0
    max_message_bytes: int = 1 << 20
    max_upload_bytes: int = 64 << 20
    max_queued_messages: int = 32
    idle_seconds: float = 60.0

    def __post_init__(self) -> None:
        for name in (
            "max_sessions",
            "max_message_bytes",
            "max_upload_bytes",
            "max_queued_messages",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise UserError(f"{name} must be a whole number >= 1, got {value!r}")
        for name in ("max_audio_seconds", "idle_seconds"):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok or not math.isfinite(value) or value <= 0:
                raise UserError(f"{name} must be a finite number > 0, got {value!r}")

    def to_json(self) -> dict[str, float | int]:
        """The limits as a JSON object (``GET /health``)."""
        return asdict(self)
