"""Typed outputs of the codecs and the label predictor (shared by models and training).

B = batch, T = frames, J = joints, W = codec windows per clip (T // codec window),
S' = samples of the whole chunks (input zero-padded at the end), M = seed frames, C_g = classes of group g.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


@dataclass
class CodecOutput:
    """Result of :meth:`MotionCodec.forward`.

    Attributes:
        recon: ``(B, T, J, 3)`` reconstructed motion (model space).
        commit_loss: scalar, sum of the top and bottom commitment losses.
        top_ids: ``(B, W, top_tokens)`` int64 top-level code ids.
        bottom_ids: ``(B, W, bottom_tokens)`` int64 bottom-level code ids.
        perplexity: ``{"top": scalar, "bottom": scalar}`` code perplexities of this batch.
    """

    recon: torch.Tensor
    commit_loss: torch.Tensor
    top_ids: torch.Tensor
    bottom_ids: torch.Tensor
    perplexity: dict[str, torch.Tensor] = field(default_factory=dict)


@dataclass
class AudioCodecOutput:
    """Result of :meth:`AudioCodec.forward`.

    Attributes:
        recon: ``(B, S')`` reconstructed waveform in the per-chunk normalised scale.
        commit_loss: scalar commitment loss.
        frame_latents: ``(B, T, D)`` chunk latents at the motion frame rate (T = frames the
            audio spans).
        target: ``(B, S')`` the normalised input the reconstruction should match (chunks
            zero-padded at the end, each divided by its own scale).
        ids: ``(B, n_chunks, tokens)`` int64 code ids.
        perplexity: scalar code perplexity of this batch.
    """

    recon: torch.Tensor
    commit_loss: torch.Tensor
    frame_latents: torch.Tensor
    target: torch.Tensor
    ids: torch.Tensor
    perplexity: torch.Tensor


@dataclass
class LabelPredictorOutput:
    """Result of :meth:`LabelPredictor.forward`.

    Attributes:
        logits: one ``(B, M, C_g + 1)`` tensor of logits per categorical group (schema order);
            index 0 is "none", ``1..C_g`` the classes.
        occurrence: ``(B, M)`` regressed ``entity_occurrence`` values.
    """

    logits: list[torch.Tensor]
    occurrence: torch.Tensor
