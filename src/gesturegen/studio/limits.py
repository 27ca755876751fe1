"""The limits of one studio server: how large an upload and how long an audio it accepts."""

from __future__ import annotations

import math
from dataclasses import dataclass

from gesturegen.errors import UserError


@dataclass(frozen=True)
class StudioLimits:
    """Limits of ``gesturegen studio``.

    Attributes:
        max_upload_bytes: largest request body (an audio, words or timeline upload).
        max_audio_seconds: longest audio a project may hold (an upload or a corpus clip).
    """

    max_upload_bytes: int = 512 << 20
    max_audio_seconds: float = 3600.0

    def __post_init__(self) -> None:
        v = self.max_upload_bytes
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise UserError(f"max_upload_bytes must be a whole number >= 1, got {v!r}")
        s = self.max_audio_seconds
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0:
            raise UserError(f"max_audio_seconds must be a finite number > 0, got {s!r}")
