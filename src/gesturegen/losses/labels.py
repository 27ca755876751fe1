"""Label predictor (aPN) objective: per-group cross-entropy + occurrence regression."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

from gesturegen.models.outputs import LabelPredictorOutput


def label_prediction_loss(
    out: LabelPredictorOutput,
    labels: torch.Tensor,
    categorical_index: Sequence[int],
    occurrence_index: int,
    occurrence_weight: float = 1.0,
) -> torch.Tensor:
    """Mean over the label groups present of their losses on annotated frames.

    Each categorical group contributes the cross-entropy of its logits on the frames whose label
    is ``>= 0`` (``-1`` = unannotated frames are ignored); the occurrence row contributes
    ``occurrence_weight * smooth_l1`` on its frames ``>= 0``. A group with no annotated frame in
    the batch is left out of the mean; with none at all the loss is 0 (attached to the graph,
    never NaN).

    Args:
        out: predictor output, ``logits[i] (B, M, C_i + 1)``, ``occurrence (B, M)``.
        labels: ``(B, G, M)`` float labels of the seed frames.
        categorical_index: row of ``labels`` for each entry of ``out.logits``.
        occurrence_index: row of ``labels`` holding ``entity_occurrence``.
        occurrence_weight: weight of the occurrence term inside the mean.
    """
    if len(categorical_index) != len(out.logits):
        raise ValueError("one categorical_index entry per logits tensor is needed")
    terms: list[torch.Tensor] = []
    present: list[torch.Tensor] = []
    for logits, row in zip(out.logits, categorical_index):
        target = labels[:, row, :]  # (B, M)
        mask = target >= 0
        flat = logits.reshape(-1, logits.shape[-1])
        ce = F.cross_entropy(flat, target.clamp_min(0).round().long().reshape(-1), reduction="none")
        n = mask.sum()
        terms.append((ce * mask.reshape(-1)).sum() / n.clamp_min(1))
        present.append(n > 0)
    occ_t = labels[:, occurrence_index, :]
    occ_mask = occ_t >= 0
    occ = F.smooth_l1_loss(out.occurrence, occ_t.clamp_min(0), reduction="none")
    n_occ = occ_mask.sum()
    terms.append(occurrence_weight * (occ * occ_mask).sum() / n_occ.clamp_min(1))
    present.append(n_occ > 0)
    t = torch.stack(terms)
    p = torch.stack(present).to(t.dtype)
    return (t * p).sum() / p.sum().clamp_min(1)
