"""Corpus readers: raw corpora in, the corpus folder format of :mod:`gesturegen.io.corpus_folder` out.

Every reader is ``reader(src, out, *, fps_out=15.0, speaker=None, split_seed=0, ...) ->
ImportReport`` and writes clips with :func:`~gesturegen.io.corpus_folder.write_clip` plus one
``splits.json`` (by recording, kept when it exists), so ``prepare`` has a single input path.

==========  =================================================================
``saga``    SaGA-style ELAN ``.eaf`` + keypoints + audio (:mod:`.saga`)
``bvh``     BVH motion capture, any hierarchy (:mod:`.bvh_mocap`)
``beat``    BEAT2 / SMPL-X ``.npz`` (:mod:`.beat2`)
``folder``  an existing corpus folder, or generic clip folders (:mod:`.folder`)
==========  =================================================================
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from gesturegen.corpora.readers.common import ImportReport

READERS: dict[str, str] = {
    "saga": "gesturegen.corpora.readers.saga:import_saga",
    "bvh": "gesturegen.corpora.readers.bvh_mocap:import_bvh",
    "beat": "gesturegen.corpora.readers.beat2:import_beat2",
    "folder": "gesturegen.corpora.readers.folder:import_folder",
}
"""Reader name -> ``module:function`` (imported on first use)."""


def get_reader(name: str) -> Callable[..., ImportReport]:
    """The import function registered as ``name``.

    Raises:
        KeyError: unknown reader name (the message lists the known ones).
    """
    try:
        target = READERS[name]
    except KeyError:
        raise KeyError(f"unknown reader {name!r} (known: {', '.join(READERS)})") from None
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


__all__ = ["READERS", "ImportReport", "get_reader"]
