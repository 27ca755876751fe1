"""LabelRecognizer objective: per-group cross-entropy on annotated frames."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F


def recognizer_loss(
    logits: Sequence[torch.Tensor],
    labels: torch.Tensor,
    categorical_index: Sequence[int],
) -> torch.Tensor:
    """Mean over the categorical groups with annotated frames of their cross-entropy.

    Each group's cross-entropy is averaged over its frames with label ``>= 0`` (``-1`` =
    unannotated is ignored). Groups without any annotated frame in the batch are left out of
    the mean; when nothing is annotated the loss is 0, attached to the graph (never NaN).

    Args:
        logits: one ``(B, T, C_g + 1)`` tensor per categorical group (schema order).
        labels: ``(B, G, T)`` float labels (all groups, as in ``GestureBatch.labels``).
        categorical_index: row of ``labels`` for each entry of ``logits``.

    Returns:
        Scalar loss.
    """
    if len(categorical_index) != len(logits):
        raise ValueError("one categorical_index entry per logits tensor is needed")
    if labels.ndim != 3:
        raise ValueError(f"labels must be (B, G, T), got {tuple(labels.shape)}")
    terms: list[torch.Tensor] = []
    present: list[torch.Tensor] = []
    for lg, row in zip(logits, categorical_index):
        target = labels[:, row, :]  # (B, T)
        if lg.shape[:2] != target.shape:
            raise ValueError(
                f"logits {tuple(lg.shape)} do not match labels row {row} {tuple(target.shape)}"
            )
        mask = (target >= 0).reshape(-1)
        ids = target.clamp_min(0).round().long().reshape(-1)
        ce = F.cross_entropy(lg.reshape(-1, lg.shape[-1]), ids, reduction="none")
        n = mask.sum()
        terms.append((ce * mask).sum() / n.clamp_min(1))
        present.append(n > 0)
    t = torch.stack(terms)
    p = torch.stack(present).to(t.dtype)
    return (t * p).sum() / p.sum().clamp_min(1)
