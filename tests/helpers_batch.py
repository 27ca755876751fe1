"""A random training batch for the tests of the generator stage's batch rules."""

from __future__ import annotations

import torch

from gesturegen.data.batch import GestureBatch
from gesturegen.labels import load_schema


def random_batch(
    speakers: list[int],
    annotated: list[bool] | None = None,
    t: int = 5,
    labels: torch.Tensor | None = None,
) -> GestureBatch:
    """A random batch of ``len(speakers)`` samples of ``t`` frames; ``labels (B, G, T)``
    (default: random classes 0-2), set to -1 for the samples of unannotated clips."""
    b = len(speakers)
    mask = torch.ones(b, dtype=torch.bool) if annotated is None else torch.tensor(annotated)
    if labels is None:
        labels = torch.randint(0, 3, (b, load_schema().n_groups, t)).float()
    labels = labels.clone()
    labels[~mask] = -1.0
    return GestureBatch(
        motion=torch.randn(b, t, 53, 3),
        audio=torch.randn(b, 100),
        audio_features=torch.randn(b, t, 3),
        onsets=torch.zeros(b, t),
        words=torch.ones(b, t, dtype=torch.long),
        labels=labels,
        speaker=torch.tensor(speakers),
        corpus=torch.zeros(b, dtype=torch.long),
        annotated=mask,
    )
