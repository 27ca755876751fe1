"""Request parsing of the studio API: JSON bodies and form fields -> checked values.

Every function raises :class:`~gesturegen.errors.UserError` with one line naming the field and
the problem (the app answers it with ``400 {"error": ...}``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping

from starlette.requests import Request

from gesturegen.errors import UserError
from gesturegen.pipeline import GesturePipeline, check_temperature
from gesturegen.studio.project import Settings, check_name, check_seed


async def json_body(request: Request, limit: int) -> dict:
    """The request's JSON object.

    Raises:
        UserError: a body over ``limit`` bytes, not JSON, or not an object.
    """
    body = await request.body()
    if len(body) > limit:
        raise UserError(f"request body of {len(body)} bytes exceeds the limit of {limit} bytes")
    if not body.strip():
        raise UserError("the request needs a JSON object body")
    try:
        data = json.loads(body.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise UserError("the request body is not UTF-8 JSON") from None
    except json.JSONDecodeError as exc:
        raise UserError(
            f"the request body is not valid JSON ({exc.msg}, line {exc.lineno})"
        ) from None
    except RecursionError:
        raise UserError("the request body is nested too deeply") from None
    if not isinstance(data, dict):
        raise UserError("the request body must be a JSON object")
    return data


def known_keys(data: Mapping, known: tuple[str, ...], what: str = "request") -> None:
    """Raise a UserError naming the first key of ``data`` outside ``known``."""
    for key in data:
        if key not in known:
            raise UserError(f"{what}: unknown field {str(key)[:40]!r} (known: {', '.join(known)})")


def check_length(request: Request, limit: int) -> None:
    """Refuse an upload whose ``Content-Length`` is over ``limit`` bytes (before reading it)."""
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit:
        raise UserError(f"upload of {length} bytes exceeds the limit of {limit} bytes")


def parse_settings(data: Mapping, current: Settings, pipe: GesturePipeline) -> Settings:
    """``PUT /api/settings``: ``{"seed", "temperature", "speaker"}`` (each optional) over
    ``current``.

    Raises:
        UserError: an unknown field, a seed that is not a whole number >= 0, a negative or
            non-finite temperature, a speaker the model does not know.
    """
    known_keys(data, ("seed", "temperature", "speaker"), "settings")
    seed = check_seed(data["seed"]) if "seed" in data else current.seed
    temperature = current.temperature
    if "temperature" in data:
        temperature = check_temperature(data["temperature"])
    speaker = current.speaker
    if "speaker" in data:
        raw = data["speaker"]
        if raw is None or raw == "":
            speaker = None
        elif isinstance(raw, str):
            pipe.speaker_id(raw)  # a name the model does not know: UserError
            speaker = raw
        else:
            raise UserError(f"speaker must be a speaker name or null, got {raw!r:.40}")
    return Settings(seed=seed, temperature=float(temperature), speaker=speaker)


def parse_name(data: Mapping, required: bool) -> str | None:
    """The ``name`` field of ``POST /api/generate`` (optional) or ``PATCH`` (required)."""
    known_keys(data, ("name",))
    if "name" not in data or data["name"] is None:
        if required:
            raise UserError("missing field 'name'")
        return None
    return check_name(data["name"])


def parse_frame(raw: str | None, n_frames: int) -> int:
    """The ``frame`` query parameter: a whole number in ``[0, n_frames)``."""
    if raw is None:
        raise UserError("missing query parameter 'frame'")
    try:
        frame = int(raw)
    except ValueError:
        raise UserError(f"frame must be a whole number, got {raw[:40]!r}") from None
    if not 0 <= frame < n_frames:
        raise UserError(f"frame {frame} outside 0..{n_frames - 1}")
    return frame
