"""Multipart uploads of the HTTP endpoints: text fields and files saved to a temporary folder.

Shared by ``POST /generate`` (:mod:`~gesturegen.serving.offline`) and the studio's upload
routes, so every endpoint names a field, a file and a problem the same way.
"""

from __future__ import annotations

import asyncio
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from starlette.datastructures import FormData, UploadFile

from gesturegen.errors import UserError

_SUFFIX = re.compile(r"^\.[A-Za-z0-9]{1,12}$")
T = TypeVar("T")


@dataclass(frozen=True)
class SavedUpload:
    """An uploaded file saved to a temporary folder.

    Attributes:
        path: where it was saved (the client's suffix kept, so readers pick the format).
        name: the client's file name (for messages).
    """

    path: Path
    name: str

    def rename_in(self, exc: UserError) -> UserError:
        """``exc`` with the temporary path replaced by the client's file name."""
        msg = str(exc).replace(str(self.path), self.name).replace(str(self.path.parent), "<upload>")
        return type(exc)(msg)

    async def read(self, reader: Callable[..., T], *args: object) -> T:
        """``reader(path, *args)`` in a worker thread; its UserError names the client's file.

        Raises:
            UserError: the reader's, with the temporary path replaced (:meth:`rename_in`).
        """
        try:
            return await asyncio.to_thread(reader, self.path, *args)
        except UserError as exc:
            raise self.rename_in(exc) from None


def form_text(form: FormData, key: str) -> str | None:
    """A text field of a multipart form, or None when absent.

    Raises:
        UserError: the field is a file.
    """
    value = form.get(key)
    if value is None:
        return None
    if not isinstance(value, str):
        raise UserError(f"form field {key!r} must be text, not a file")
    return value


async def save_upload(
    form: FormData, key: str, folder: Path, required: bool = False
) -> SavedUpload | None:
    """Save the file field ``key`` of ``form`` into ``folder`` as ``<key><client suffix>``.

    Returns:
        The saved file, or None when the field is absent and not ``required``.

    Raises:
        UserError: a missing field (when ``required``), a text field, an empty file.
    """
    value = form.get(key)
    if value is None:
        if required:
            raise UserError(f"missing file field {key!r}")
        return None
    if not isinstance(value, UploadFile):
        raise UserError(f"form field {key!r} must be a file upload")
    name = Path(value.filename or key).name or key
    suffix = Path(name).suffix
    path = folder / f"{key}{suffix if _SUFFIX.match(suffix) else ''}"
    size = 0
    with path.open("wb") as f:
        while block := await value.read(1 << 20):
            f.write(block)
            size += len(block)
    if size == 0:
        raise UserError(f"{name}: the uploaded file is empty")
    return SavedUpload(path, name)
