"""AudioCodec (VQ_A): a small VQ-VAE over 0.25 s chunks of raw 16 kHz audio.

A window ``(B, S)`` is zero-padded at the end to whole chunks of ``chunk = sample_rate //
chunks_per_second`` samples. Each chunk is divided by its own peak (floored at
``norm_floor``, so silence is not amplified), then:

* encoder: ``Conv1d(1 -> C, k=s0, stride=s0)``, then per further stride ``s``: residual block,
  Mish, ``Conv1d(C -> C, k=s, stride=s)``; a final residual block and ``Conv1d(C -> D, k1)``.
  Non-overlapping strided convolutions make the length arithmetic exact: a chunk (padded to a
  multiple of ``prod(strides)``) becomes ``tokens`` positions, each quantised to one code;
* decoder: the mirror image with transposed convolutions, cropped back to the chunk length.

Frame features (:meth:`AudioCodec.frame_latents`) are the quantised chunk latents
(``tokens * D`` values) plus one loudness channel ``log(scale / floor) / log(1 / floor)``,
linearly interpolated from chunk centres to the motion frame times ``k / fps``.
"""

from __future__ import annotations

import math
from contextlib import nullcontext

import torch
from einops import rearrange
from torch import nn

from gesturegen.config import AudioCodecConfig
from gesturegen.models.outputs import AudioCodecOutput
from gesturegen.modules.activations import Mish, exact_mish
from gesturegen.modules.conv import ResStack1d
from gesturegen.modules.quantizer import VectorQuantizer

# Relative distance margin (VectorQuantizer.encode_with_margin) below which the fast encoder's
# nearest code is not trusted. On 60 s of the real-speech fixture through the demo's codec
# (benchmarks/codec_ties.py: 1920 choices, none flipped) the closed-form Mish moved the latents
# by up to 3.6e-7 (2.4e-7 of the largest) and a margin by up to 1.5e-6: 1e-4 leaves 67x room.
# 0.16% of the choices fall below it, so 13% of generator windows encode again exactly.
TIE_MARGIN = 1e-4


class AudioCodec(nn.Module):
    """VQ-VAE over fixed-length audio chunks with per-frame latents for the generator.

    Args:
        cfg: codec sizes (chunking, channels, strides, codebook).
        sample_rate: audio sample rate (Hz).
        fps: motion frame rate the frame latents are aligned to.

    Attributes:
        chunk: samples per chunk.
        tokens: codes per chunk.
        out_dim: per-frame latent size ``D_out = tokens * code_dim + 1``.
    """

    def __init__(self, cfg: AudioCodecConfig, sample_rate: int, fps: int) -> None:
        super().__init__()
        self.sample_rate = sample_rate
        self.fps = fps
        self.chunk = sample_rate // cfg.chunks_per_second
        if self.chunk < 1:
            raise ValueError("sample_rate // chunks_per_second must be >= 1")
        hop = math.prod(cfg.strides)
        self._padded_chunk = math.ceil(self.chunk / hop) * hop
        self.tokens = self._padded_chunk // hop
        self.code_dim = cfg.code_dim
        self.norm_floor = cfg.norm_floor
        self.out_dim = self.tokens * cfg.code_dim + 1
        self._frozen = False
        c, r, nb = cfg.channels, cfg.res_channels, cfg.n_res_blocks
        first, *rest = cfg.strides

        enc: list[nn.Module] = [nn.Conv1d(1, c, first, stride=first)]
        for s in rest:
            enc += [ResStack1d(c, r, nb), Mish(), nn.Conv1d(c, c, s, stride=s)]
        enc += [ResStack1d(c, r, nb), Mish(), nn.Conv1d(c, cfg.code_dim, 1)]
        self.encoder = nn.Sequential(*enc)

        dec: list[nn.Module] = [nn.Conv1d(cfg.code_dim, c, 1), ResStack1d(c, r, nb)]
        for s in reversed(rest):
            dec += [Mish(), nn.ConvTranspose1d(c, c, s, stride=s), ResStack1d(c, r, nb)]
        dec += [Mish(), nn.ConvTranspose1d(c, 1, first, stride=first)]
        self.decoder = nn.Sequential(*dec)
        self.quantizer = VectorQuantizer(
            cfg.codebook_size, cfg.code_dim, cfg.ema_decay, dead_threshold=cfg.dead_code_threshold
        )

    # ----------------------------------------------------------------- freezing
    @property
    def frozen(self) -> bool:
        return self._frozen

    def freeze(self) -> AudioCodec:
        """Eval mode for good, no gradients, no codebook updates."""
        self._frozen = True
        self.requires_grad_(False)
        self.quantizer.freeze()
        return self.train(False)

    def train(self, mode: bool = True) -> AudioCodec:
        """Like ``nn.Module.train``, but a frozen codec always stays in eval mode."""
        return super().train(mode and not self._frozen)

    # ------------------------------------------------------------------ helpers
    def _chunks(self, audio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B, S)`` -> normalised chunks ``(B, n, chunk)`` and their scales ``(B, n)``."""
        if audio.ndim != 2:
            raise ValueError(f"expected audio (B, S), got {tuple(audio.shape)}")
        n = max(1, math.ceil(audio.shape[1] / self.chunk))
        audio = nn.functional.pad(audio, (0, n * self.chunk - audio.shape[1]))
        chunks = audio.reshape(audio.shape[0], n, self.chunk)
        scale = chunks.abs().amax(dim=-1).clamp_min(self.norm_floor)
        return chunks / scale.unsqueeze(-1), scale

    def _encode(self, chunks: torch.Tensor, exact: bool = True) -> torch.Tensor:
        """Normalised chunks ``(B, n, chunk)`` -> latents ``(B, n, tokens, D)``.

        ``exact``: Mish as in training (:func:`~gesturegen.modules.activations.exact_mish`);
        False lets inference mode use the closed form (see :meth:`frame_latents`).
        """
        b = chunks.shape[0]
        x = rearrange(chunks, "b n s -> (b n) 1 s")
        x = nn.functional.pad(x, (0, self._padded_chunk - self.chunk))
        with exact_mish() if exact else nullcontext():
            z = self.encoder(x)  # (B * n, D, tokens)
        return rearrange(z, "(b n) d k -> b n k d", b=b)

    def _loudness(self, scale: torch.Tensor) -> torch.Tensor:
        """Chunk scales ``(B, n)`` -> loudness ``(B, n)``, 0 at the floor, 1 at full scale."""
        return torch.log(scale / self.norm_floor) / math.log(1.0 / self.norm_floor)

    def _chunk_features(self, latents: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """``(B, n, tokens, D)`` latents + ``(B, n)`` scales -> ``(B, n, out_dim)``."""
        flat = latents.flatten(2)
        return torch.cat([flat, self._loudness(scale).unsqueeze(-1).to(flat.dtype)], dim=-1)

    def _to_frames(self, feats: torch.Tensor, n_frames: int) -> torch.Tensor:
        """Chunk features ``(B, n, D)`` -> ``(B, n_frames, D)`` by linear interpolation.

        Frame ``k`` sits at ``k / fps`` seconds; chunk ``i`` is centred at ``(i + 0.5) * chunk /
        sample_rate``. Frames before the first or after the last centre take the end chunk.
        """
        n = feats.shape[1]
        t = torch.arange(n_frames, device=feats.device, dtype=torch.float64) / self.fps
        u = (t * self.sample_rate / self.chunk - 0.5).clamp(0.0, n - 1)
        i0 = u.floor().long()
        i1 = (i0 + 1).clamp_max(n - 1)
        w = (u - i0.to(u.dtype)).to(feats.dtype).view(1, -1, 1)
        return feats[:, i0] * (1 - w) + feats[:, i1] * w

    # ---------------------------------------------------------------- public API
    def forward(self, audio: torch.Tensor, n_frames: int | None = None) -> AudioCodecOutput:
        """Encode, quantise and decode a batch of windows.

        Args:
            audio: ``(B, S)`` waveform.
            n_frames: frames for ``frame_latents``; default ``round(S / sample_rate * fps)``.

        Returns:
            :class:`AudioCodecOutput`: ``recon`` and ``target`` ``(B, S')`` with
            ``S' = n_chunks * chunk`` in the per-chunk normalised scale, the commitment loss,
            ``frame_latents (B, n_frames, out_dim)``, ``ids (B, n_chunks, tokens)`` and the
            perplexity.
        """
        chunks, scale = self._chunks(audio)
        q, ids, commit = self.quantizer(self._encode(chunks))
        b, n = chunks.shape[:2]
        y = self.decoder(rearrange(q, "b n k d -> (b n) d k"))[..., : self.chunk]
        recon = rearrange(y, "(b n) 1 s -> b (n s)", b=b)
        if n_frames is None:
            n_frames = round(audio.shape[1] / self.sample_rate * self.fps)
        frames = self._to_frames(self._chunk_features(q, scale), n_frames)
        return AudioCodecOutput(
            recon=recon,
            commit_loss=commit,
            frame_latents=frames,
            target=chunks.reshape(b, n * self.chunk),
            ids=ids,
            perplexity=self.quantizer.perplexity,
        )

    def frame_latents(self, audio: torch.Tensor, n_frames: int) -> torch.Tensor:
        """Quantised chunk latents aligned to motion frames; never updates the codebook.

        Args:
            audio: ``(B, S)`` waveform (any length; the end is zero-padded to whole chunks).
            n_frames: number of frames ``T`` at ``fps``, starting at time 0.

        Returns:
            ``(B, n_frames, out_dim)``.
        """
        chunks, scale = self._chunks(audio)
        if torch.is_inference_mode_enabled():  # the fast encoder, checked for near ties
            z = self._encode(chunks, exact=False)
            ids, margin = self.quantizer.encode_with_margin(z)
            if bool((margin < TIE_MARGIN).any()):  # a choice rounding could flip: as trained
                z = self._encode(chunks)
                ids = self.quantizer.encode(z)
        else:
            z = self._encode(chunks)
            ids = self.quantizer.encode(z)
        q = self.quantizer.lookup(ids)
        q = z + (q - z).detach()  # straight-through, so an unfrozen codec still gets gradients
        return self._to_frames(self._chunk_features(q, scale), n_frames)
