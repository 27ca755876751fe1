"""Temporal aligner: per-frame codec latents -> overlapping decoded windows -> averaged motion.

For every frame ``t`` an MLP predicts continuous VQ_G latents (``top_tokens + bottom_tokens``
vectors of ``code_dim``) from ``[feat_t, feat_{t-1}, z_speaker]`` (zeros replace ``feat_{-1}``).
All ``B * T`` latents are decoded in **one** batched call of the frozen codec decoder (no
re-quantisation; gradients flow through the decoder into the generator), giving a window of
``w`` frames per frame. The window predicted at frame ``s`` covers frames
``s - c, ..., s - c + w - 1`` with ``c = (w - 1) // 2``: for ``w = 4`` its frames 0, 1, 2, 3
land on ``s - 1, s, s + 1, s + 2``. Output frame ``t`` is the mean of every window frame that
lands on ``t`` (fewer at the sequence ends) plus a residual ``tanh(Linear(latent_t))`` (with
``direct_residual``, ``tanh(Linear([latent_t, feat_t]))``: the tiny codec places the wrist
only to about 2.5 cm, docs/decisions.md, "The codec's resolution").

The reference (§2.6) used frames 0..2 of each window (offsets -1, 0, +1) and fed previously
decoded windows back into a Python loop over frames; here all ``w`` frames are used and the
computation is vectorised (an index gather, no loop over frames).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import torch
from torch import Tensor, nn

from gesturegen.modules import lanes
from gesturegen.modules.activations import Mish, mish
from gesturegen.modules.packed_linear import PackedLinear, pack_linear
from gesturegen.modules.weight_cache import WeightCache


def window_offset(window: int) -> int:
    """Index ``c`` of the window frame that lands on the frame the window was predicted at."""
    return (window - 1) // 2


def overlap_average(windows: Tensor) -> Tensor:
    """Average overlapping windows: frame ``k`` of the window at ``s`` lands on ``s + k - c``.

    Args:
        windows: ``(B, T, w, ...)`` one decoded window per frame.

    Returns:
        ``(B, T, ...)`` per-frame mean over all window frames landing on that frame.
    """
    b, t, w = windows.shape[:3]
    c = window_offset(w)
    frame = torch.arange(t, device=windows.device)[:, None]  # (T, 1)
    k = torch.arange(w, device=windows.device)[None, :]  # (1, w)
    source = frame + c - k  # (T, w): window index s whose frame k lands on frame t
    valid = (source >= 0) & (source < t)
    gathered = windows[:, source.clamp(0, t - 1), k]  # (B, T, w, ...)
    mask = valid.to(windows.dtype).reshape(1, t, w, *([1] * (windows.dim() - 3)))
    return (gathered * mask).sum(2) / mask.sum(2)


@dataclass
class AlignerOutput:
    """Result of :class:`TemporalAligner`.

    Attributes:
        motion: ``(B, T, J, 3)`` averaged windows + residual.
        latents: ``(B, T, L)`` predicted continuous codec latents (``L`` = codec latent_dim).
        windows: ``(B, T, w, J, 3)`` decoded window per frame.
        residual: ``(B, T, J, 3)`` residual head output.
    """

    motion: Tensor
    latents: Tensor
    windows: Tensor
    residual: Tensor


class TemporalAligner(nn.Module):
    """Features ``(B, T, H)`` -> :class:`AlignerOutput` through a frozen codec decoder.

    Args:
        in_dim: backbone width H.
        speaker_dim: speaker code width Dz (0 = no speaker input).
        hidden: MLP width.
        top_tokens: top-level latent vectors per window.
        bottom_tokens: bottom-level latent vectors per window.
        code_dim: width of one latent vector.
        n_joints: joints J.
        dropout: dropout between layers.
        direct_residual: the residual head reads the frame's features beside its latents
            (``generator.direct_residual``), so a frame can move by steps finer than the codec
            decoder resolves; off: the latents alone (the reference).
    """

    def __init__(
        self,
        in_dim: int,
        speaker_dim: int,
        hidden: int,
        top_tokens: int,
        bottom_tokens: int,
        code_dim: int,
        n_joints: int,
        dropout: float,
        direct_residual: bool = False,
    ) -> None:
        super().__init__()
        self.direct_residual = direct_residual
        self.in_dim = in_dim
        self.speaker_dim = speaker_dim
        self.top_tokens = top_tokens
        self.bottom_tokens = bottom_tokens
        self.code_dim = code_dim
        self.n_joints = n_joints
        self.latent_dim = (top_tokens + bottom_tokens) * code_dim
        self.latent_net = nn.Sequential(
            Mish(),
            nn.Dropout(dropout),
            nn.Linear(2 * in_dim + speaker_dim, hidden),
            Mish(),
            nn.Dropout(dropout),
            nn.Linear(hidden, hidden),
            Mish(),
            nn.Linear(hidden, self.latent_dim),
        )
        self.residual = nn.Linear(
            self.latent_dim + (in_dim if direct_residual else 0), n_joints * 3
        )
        self._packed: WeightCache[list[PackedLinear]] = WeightCache()

    def _pack(self) -> list[PackedLinear]:
        """The latent MLP's three linears and the residual head, packed."""
        linears = [m for m in self.latent_net if isinstance(m, nn.Linear)] + [self.residual]
        return [pack_linear(m) for m in linears]

    def _latent_input(self, features: Tensor, speaker: Tensor | None) -> Tensor:
        """``(B, T, 2H + Dz)``: each frame's features, the previous frame's (zeros first) and
        the speaker code (when ``speaker_dim > 0``), checked.

        Raises:
            ValueError: features not ``(B, T, H)``, or a missing or misshapen speaker code.
        """
        if features.dim() != 3 or features.shape[-1] != self.in_dim:
            raise ValueError(f"expected (B, T, {self.in_dim}), got {tuple(features.shape)}")
        b, t, _ = features.shape
        previous = torch.cat([torch.zeros_like(features[:, :1]), features[:, :-1]], dim=1)
        parts = [features, previous]
        if self.speaker_dim:
            if speaker is None or speaker.shape != (b, self.speaker_dim):
                raise ValueError(f"speaker code (B, {self.speaker_dim}) required")
            parts.append(speaker[:, None, :].expand(b, t, self.speaker_dim))
        return torch.cat(parts, dim=-1)

    def _residual_input(self, latents: Tensor, features: Tensor) -> Tensor:
        """``(B, T, L [+ H])``: what the residual head reads (the features with
        ``direct_residual``)."""
        return torch.cat([latents, features], dim=-1) if self.direct_residual else latents

    def infer(
        self,
        features: Tensor,
        decode: Callable[[Tensor, Tensor], Tensor],
        speaker: Tensor | None = None,
    ) -> Tensor:
        """Eval-mode :meth:`forward` that returns the motion alone (its linears packed,
        :mod:`~gesturegen.modules.packed_linear`; with a second lane,
        :mod:`~gesturegen.modules.lanes`, each lane decodes half of the windows).

        Args:
            features: ``(B, T, H)`` backbone output.
            decode: as in :meth:`forward`.
            speaker: ``(B, Dz)`` speaker code; required iff ``speaker_dim > 0``.

        Returns:
            ``(B, T, J, 3)`` motion, equal to ``forward(...).motion`` up to float rounding.

        Raises:
            RuntimeError: the aligner is in training mode.
        """
        if self.training:
            raise RuntimeError("TemporalAligner.infer is the eval-mode path; call .eval()")
        x = self._latent_input(features, speaker)  # (B, T, 2H + Dz)
        lin1, lin2, lin3, residual = self._packed.get(self, self._pack)
        latents = lin3(mish(lin2(mish(lin1(mish(x))))))  # (B, T, L)
        b, t, _ = features.shape
        flat = latents.reshape(b * t, self.top_tokens + self.bottom_tokens, self.code_dim)
        top, bottom = flat[:, : self.top_tokens], flat[:, self.top_tokens :]
        if lanes.active() and len(flat) > 1:  # each lane decodes half of the windows
            half = (len(flat) + 1) // 2
            first, second = lanes.run_pair(
                partial(decode, top[:half], bottom[:half]),
                partial(decode, top[half:], bottom[half:]),
            )
            decoded = torch.cat([first, second])
        else:
            decoded = decode(top, bottom)  # (N, w, J, 3)
        windows = decoded.reshape(b, t, *decoded.shape[1:])
        res = torch.tanh(residual(self._residual_input(latents, features)))
        res = res.reshape(b, t, self.n_joints, 3)
        return overlap_average(windows) + res

    def forward(
        self,
        features: Tensor,
        decode: Callable[[Tensor, Tensor], Tensor],
        speaker: Tensor | None = None,
    ) -> AlignerOutput:
        """Predict latents, decode all windows at once, average the overlaps, add the residual.

        Args:
            features: ``(B, T, H)`` backbone output.
            decode: the frozen codec's ``decode_latents(top (N, top_tokens, code_dim), bottom
                (N, bottom_tokens, code_dim)) -> (N, w, J, 3)``, called once with ``N = B * T``.
            speaker: ``(B, Dz)`` speaker code; required iff ``speaker_dim > 0``.

        Returns:
            :class:`AlignerOutput`.
        """
        latents = self.latent_net(self._latent_input(features, speaker))  # (B, T, L)
        b, t, _ = features.shape
        flat = latents.reshape(b * t, self.top_tokens + self.bottom_tokens, self.code_dim)
        decoded = decode(flat[:, : self.top_tokens], flat[:, self.top_tokens :])  # (N, w, J, 3)
        if (
            decoded.dim() != 4
            or decoded.shape[0] != b * t
            or decoded.shape[2:] != (self.n_joints, 3)
        ):
            raise ValueError(f"decoder returned {tuple(decoded.shape)}, expected (N, w, J, 3)")
        windows = decoded.reshape(b, t, *decoded.shape[1:])
        residual = torch.tanh(self.residual(self._residual_input(latents, features)))
        residual = residual.reshape(b, t, self.n_joints, 3)
        motion = overlap_average(windows) + residual
        return AlignerOutput(motion=motion, latents=latents, windows=windows, residual=residual)
