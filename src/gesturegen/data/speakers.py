"""The one speaker-id rule, shared by ``prepare`` and inference.

Id 0 is the unknown speaker (:data:`UNKNOWN_SPEAKER`); ids ``1..`` are the training-split
speakers in sorted order. A speaker that the training split does not hold (a validation or
test speaker of a split by recording, or a request with no speaker) gets id 0, both when a
dataset is prepared and when a run generates or is evaluated. The generator learns row 0 as
"any speaker" through its training-time speaker drop (``generator.speaker_drop_prob``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

UNKNOWN_SPEAKER = "unknown"
UNKNOWN_SPEAKER_ID = 0


def speaker_table(training_speakers: Iterable[str]) -> list[str]:
    """Speaker names by id: :data:`UNKNOWN_SPEAKER`, then the training speakers sorted."""
    return [UNKNOWN_SPEAKER] + sorted({s for s in training_speakers if s != UNKNOWN_SPEAKER})


def speaker_index(speakers: Sequence[str], name: str | None) -> int:
    """Id of ``name`` in ``speakers`` (from :func:`speaker_table`); unknown or None: 0."""
    if name is None or name not in speakers:
        return UNKNOWN_SPEAKER_ID
    return list(speakers).index(name)
