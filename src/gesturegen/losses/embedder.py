"""MotionEmbedder objective: reconstruction of the whole window + a small KL term."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from gesturegen.models.motion_embedder import EmbedderOutput
from gesturegen.modules.gaussian import gaussian_kl


def embedder_loss(
    out: EmbedderOutput,
    target_full: torch.Tensor,
    kl_weight: float,
    huber_delta: float = 0.0,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """``recon + kl_weight * KL`` for one batch.

    The reconstruction term is the mean L1 error over all ``M + N`` frames, joints and axes
    (``huber_delta > 0``: the Huber loss ``smooth_l1(x / d, y / d) * d`` instead). The KL is
    :func:`gesturegen.modules.gaussian.gaussian_kl` (mean over batch and latent dims).

    Args:
        out: embedder output, ``recon (B, M + N, J, 3)``, ``mu`` and ``logvar (B, latent)``.
        target_full: ``(B, M + N, J, 3)`` ground-truth seed + generated frames.
        kl_weight: weight of the KL term (0 disables it).
        huber_delta: 0 for L1, else the Huber threshold.

    Returns:
        ``(loss, parts)``: scalar loss with grad, and detached scalars ``recon``, ``kl``,
        ``loss`` for logging.
    """
    if out.recon.shape != target_full.shape:
        raise ValueError(
            f"recon {tuple(out.recon.shape)} and target {tuple(target_full.shape)} differ"
        )
    if huber_delta > 0:
        recon = F.smooth_l1_loss(out.recon / huber_delta, target_full / huber_delta) * huber_delta
    else:
        recon = F.l1_loss(out.recon, target_full)
    kl = gaussian_kl(out.mu, out.logvar)
    loss = recon + kl_weight * kl
    parts = {"recon": recon.detach(), "kl": kl.detach(), "loss": loss.detach()}
    return loss, parts
