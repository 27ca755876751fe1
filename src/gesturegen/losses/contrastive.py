"""Supervised contrastive loss (SupCon, Khosla et al. 2020) for the speaker decision."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def supervised_contrastive_loss(
    embeddings: torch.Tensor, labels: torch.Tensor, temperature: float = 0.1
) -> torch.Tensor:
    """SupCon over a batch: samples with the same label attract, all others repel.

    Embeddings are L2-normalised; for anchor ``i`` with positives ``P(i)`` (same label, not
    ``i``) the loss is ``-1/|P(i)| * sum_{p in P(i)} log(exp(s_ip / t) / sum_{a != i}
    exp(s_ia / t))``. Anchors without a positive are ignored; the result is the mean over the
    remaining anchors, or 0 (still attached to the graph) when no anchor has a positive.

    Args:
        embeddings: ``(B, D)``.
        labels: ``(B,)`` integer class (speaker) ids.
        temperature: softmax temperature ``t``.
    """
    if embeddings.ndim != 2 or labels.shape != embeddings.shape[:1]:
        raise ValueError("expected embeddings (B, D) and labels (B,)")
    z = F.normalize(embeddings, dim=1)
    sim = z @ z.t() / temperature  # (B, B)
    b = sim.shape[0]
    self_mask = torch.eye(b, dtype=torch.bool, device=sim.device)
    sim = sim.masked_fill(self_mask, -1e4)  # finite: exp() underflows to 0, no NaN at B = 1
    log_prob = sim - torch.logsumexp(sim, dim=1, keepdim=True)
    pos = (labels.unsqueeze(0) == labels.unsqueeze(1)) & ~self_mask
    n_pos = pos.sum(dim=1)
    has_pos = n_pos > 0
    pos_log_prob = log_prob.masked_fill(~pos, 0.0).sum(dim=1)
    per_anchor = -pos_log_prob / n_pos.clamp_min(1)
    n_anchors = has_pos.sum()
    return (per_anchor * has_pos).sum() / n_anchors.clamp_min(1)
