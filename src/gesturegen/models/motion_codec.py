"""MotionCodec (VQ_G): a hierarchical two-level VQ-VAE over windows of motion frames.

A clip ``(B, T, J, 3)`` is cut into ``T // window`` windows that are encoded independently.
Inside a window the frames form a short sequence of ``F = J * 3`` features, which 1-D
convolutions (zero padding at the window edges) process over time:

* frame encoder: ``Conv1d(F -> C, k3)`` + residual stack -> ``h (N, C, window)``;
* top level (whole window): ``Linear(C * window -> C) -> Linear(C -> top_tokens * D)``, giving
  ``top_tokens`` vectors quantised with the top codebook;
* top expander: ``Linear(top_tokens * D -> C * window)`` + residual stack -> ``t (N, C, window)``,
  the top latent spread back over the frames;
* bottom level (per frame, conditioned on the top as in VQ-VAE-2):
  ``Conv1d([h, t] 2C -> bottom_per_frame * D, k1)``, quantised with the bottom codebook;
  ``bottom_per_frame = bottom_tokens // window``, ids are frame-major (id ``k`` belongs to frame
  ``k // bottom_per_frame``);
* decoder: ``t + Conv1d(bottom_per_frame * D -> C, k1)(bottom)`` -> residual stack ->
  ``Conv1d(C -> F, k3)``.

``decode_latents`` runs the top expander and the decoder on continuous latents, so the
temporal aligner can back-propagate through a frozen codec without re-quantising.
"""

from __future__ import annotations

import torch
from einops import rearrange
from torch import nn

from gesturegen.config import CodecConfig
from gesturegen.models.outputs import CodecOutput
from gesturegen.modules.activations import Mish, exact_mish
from gesturegen.modules.conv import ResStack1d
from gesturegen.modules.quantizer import VectorQuantizer


class MotionCodec(nn.Module):
    """Two-level VQ-VAE over ``cfg.window``-frame windows of ``(J, 3)`` direction vectors.

    Args:
        cfg: codec sizes (window, channels, codebook, tokens per window).
        n_joints: joints ``J`` of the skeleton.

    Attributes:
        window: frames per window.
        code_dim: code vector size ``D``.
        top_tokens: top-level ids per window.
        bottom_tokens: bottom-level ids per window.
        codebook_size: codes per codebook (top and bottom have their own codebook).
    """

    def __init__(self, cfg: CodecConfig, n_joints: int) -> None:
        super().__init__()
        if cfg.bottom_tokens % cfg.window:
            raise ValueError("cfg.bottom_tokens must be a multiple of cfg.window")
        self.window = cfg.window
        self.code_dim = cfg.code_dim
        self.top_tokens = cfg.top_tokens
        self.bottom_tokens = cfg.bottom_tokens
        self.codebook_size = cfg.codebook_size
        self.n_joints = n_joints
        self._per_frame = cfg.bottom_tokens // cfg.window
        self._frozen = False
        feat, c, r, w, d = n_joints * 3, cfg.channels, cfg.res_channels, cfg.window, cfg.code_dim

        self.frame_encoder = nn.Sequential(
            nn.Conv1d(feat, c, 3, padding=1), ResStack1d(c, r, cfg.n_res_blocks), Mish()
        )
        self.top_encoder = nn.Sequential(
            nn.Flatten(1),
            nn.Linear(c * w, c),
            Mish(),
            nn.Linear(c, cfg.top_tokens * d),
        )
        self.top_expander = nn.Sequential(
            nn.Flatten(1),
            nn.Linear(cfg.top_tokens * d, c * w),
            nn.Unflatten(1, (c, w)),
            ResStack1d(c, r, cfg.n_res_blocks),
        )
        self.bottom_encoder = nn.Conv1d(2 * c, self._per_frame * d, 1)
        self.bottom_in = nn.Conv1d(self._per_frame * d, c, 1)
        self.decoder = nn.Sequential(
            ResStack1d(c, r, cfg.n_res_blocks), Mish(), nn.Conv1d(c, feat, 3, padding=1)
        )
        q = dict(decay=cfg.ema_decay, dead_threshold=cfg.dead_code_threshold)
        self.top_quantizer = VectorQuantizer(cfg.codebook_size, d, **q)
        self.bottom_quantizer = VectorQuantizer(cfg.codebook_size, d, **q)

    @property
    def latent_dim(self) -> int:
        """Continuous latent size per window, ``(top_tokens + bottom_tokens) * code_dim``."""
        return (self.top_tokens + self.bottom_tokens) * self.code_dim

    @property
    def tokens_per_window(self) -> int:
        return self.top_tokens + self.bottom_tokens

    @property
    def frozen(self) -> bool:
        return self._frozen

    # ----------------------------------------------------------------- freezing
    def freeze(self) -> MotionCodec:
        """Eval mode for good, no gradients, no codebook updates."""
        self._frozen = True
        self.requires_grad_(False)
        for q in (self.top_quantizer, self.bottom_quantizer):
            q.freeze()
        return self.train(False)

    def train(self, mode: bool = True) -> MotionCodec:
        """Like ``nn.Module.train``, but a frozen codec always stays in eval mode."""
        return super().train(mode and not self._frozen)

    # ------------------------------------------------------------------ helpers
    def _windows(self, motion: torch.Tensor) -> torch.Tensor:
        """``(B, T, J, 3) -> (B * T // window, J * 3, window)``."""
        if motion.ndim != 4 or motion.shape[2] != self.n_joints or motion.shape[3] != 3:
            raise ValueError(
                f"expected motion (B, T, {self.n_joints}, 3), got {tuple(motion.shape)}"
            )
        t = motion.shape[1]
        assert t % self.window == 0, (
            f"MotionCodec: T = {t} frames is not a multiple of the codec window {self.window}"
        )
        return rearrange(motion, "b (n w) j c -> (b n) (j c) w", w=self.window)

    def _encode_frames(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Windows ``(N, F, window)`` -> frame features ``h (N, C, window)``, top ``(N, Kt, D)``."""
        h = self.frame_encoder(x)
        top = self.top_encoder(h).reshape(-1, self.top_tokens, self.code_dim)
        return h, top

    def _bottom(self, h: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Bottom pre-quantisation latents ``(N, Kb, D)`` from ``h`` and the top expansion."""
        z = self.bottom_encoder(torch.cat([h, t], dim=1))  # (N, P * D, window)
        return rearrange(z, "n (p d) w -> n (w p) d", p=self._per_frame)

    def _decode(self, t: torch.Tensor, bottom: torch.Tensor) -> torch.Tensor:
        """Top expansion ``(N, C, window)`` + bottom ``(N, Kb, D)`` -> ``(N, window, J, 3)``."""
        b = rearrange(bottom, "n (w p) d -> n (p d) w", w=self.window)
        y = self.decoder(t + self.bottom_in(b))  # (N, F, window)
        return rearrange(y, "n (j c) w -> n w j c", c=3)

    def _unwindow(self, windows: torch.Tensor, batch: int) -> torch.Tensor:
        """``(B * W, window, J, 3) -> (B, W * window, J, 3)``."""
        return rearrange(windows, "(b n) w j c -> b (n w) j c", b=batch)

    # ---------------------------------------------------------------- public API
    def forward(self, motion: torch.Tensor) -> CodecOutput:
        """Encode, quantise and decode.

        Args:
            motion: ``(B, T, J, 3)`` with ``T`` a multiple of ``window``.

        Returns:
            :class:`CodecOutput` with ``recon (B, T, J, 3)``, the summed commitment loss,
            ``top_ids (B, T // window, top_tokens)``, ``bottom_ids (B, T // window,
            bottom_tokens)`` and the per-level perplexities.
        """
        batch = motion.shape[0]
        x = self._windows(motion)
        h, top = self._encode_frames(x)
        q_top, top_ids, c_top = self.top_quantizer(top)
        t = self.top_expander(q_top)
        q_bottom, bottom_ids, c_bottom = self.bottom_quantizer(self._bottom(h, t))
        recon = self._unwindow(self._decode(t, q_bottom), batch)
        n = x.shape[0] // batch
        return CodecOutput(
            recon=recon,
            commit_loss=c_top + c_bottom,
            top_ids=top_ids.reshape(batch, n, self.top_tokens),
            bottom_ids=bottom_ids.reshape(batch, n, self.bottom_tokens),
            perplexity={
                "top": self.top_quantizer.perplexity,
                "bottom": self.bottom_quantizer.perplexity,
            },
        )

    def encode(self, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Code ids of ``motion (B, T, J, 3)``; never updates the codebooks.

        Returns:
            ``top_ids (B, T // window, top_tokens)``, ``bottom_ids (B, T // window,
            bottom_tokens)``, both int64.
        """
        batch = motion.shape[0]
        x = self._windows(motion)
        with exact_mish():  # the latents meet an argmin: computed as in training
            h, top = self._encode_frames(x)
            top_ids = self.top_quantizer.encode(top)
            t = self.top_expander(self.top_quantizer.lookup(top_ids))
            bottom_ids = self.bottom_quantizer.encode(self._bottom(h, t))
        n = x.shape[0] // batch
        return (
            top_ids.reshape(batch, n, self.top_tokens),
            bottom_ids.reshape(batch, n, self.bottom_tokens),
        )

    def decode_ids(self, top_ids: torch.Tensor, bottom_ids: torch.Tensor) -> torch.Tensor:
        """Decode code ids (no gradient to the ids).

        Args:
            top_ids: ``(B, W, top_tokens)`` int64.
            bottom_ids: ``(B, W, bottom_tokens)`` int64.

        Returns:
            ``(B, W * window, J, 3)`` motion.
        """
        batch = top_ids.shape[0]
        top = self.top_quantizer.lookup(top_ids.reshape(-1, self.top_tokens))
        bottom = self.bottom_quantizer.lookup(bottom_ids.reshape(-1, self.bottom_tokens))
        return self._unwindow(self.decode_latents(top, bottom), batch)

    def decode_latents(self, top: torch.Tensor, bottom: torch.Tensor) -> torch.Tensor:
        """Decode continuous latents without re-quantising (differentiable).

        Args:
            top: ``(N, top_tokens, code_dim)``.
            bottom: ``(N, bottom_tokens, code_dim)``.

        Returns:
            ``(N, window, J, 3)`` decoded windows.
        """
        if top.shape[1:] != (self.top_tokens, self.code_dim):
            raise ValueError(f"top latents must be (N, {self.top_tokens}, {self.code_dim})")
        if bottom.shape[1:] != (self.bottom_tokens, self.code_dim):
            raise ValueError(f"bottom latents must be (N, {self.bottom_tokens}, {self.code_dim})")
        return self._decode(self.top_expander(top), bottom)
