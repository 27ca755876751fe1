"""MotionEmbedder: the autoencoder whose encoder defines the FGD feature space.

The encoder reads the ``N`` generated frames of a window ``(B, N, J, 3)`` (normalised direction
vectors), runs temporal convolutions (GroupNorm + Mish; the first stage keeps the length, every
later stage halves it), flattens and maps through a small MLP to the posterior mean ``mu`` and
log-variance ``logvar`` of a ``latent``-d Gaussian. **The FGD feature of a clip is ``mu``**, never
a sample (the reference used sampled features of a VAE trained without KL; reference §7.9).

The encoder holds no batch-dependent layer (no BatchNorm) and no dropout, so :meth:`encode` is
a deterministic per-sample function in train and eval mode alike.

The decoder gets ``z`` (reparameterised in training, ``mu`` in eval) and the ``M`` seed frames
as side input and reconstructs all ``M + N`` frames with a bidirectional GRU: every frame gets
the projected latent, a learned frame-index embedding and the projected seed frame (zeros and a
0 flag for the generated frames).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from einops import rearrange
from torch import nn

from gesturegen.config import EmbedderConfig
from gesturegen.modules.activations import Mish
from gesturegen.modules.gaussian import reparameterise

_LOGVAR_CLAMP = 10.0  # |logvar| bound used when sampling (keeps exp() finite)


@dataclass
class EmbedderOutput:
    """Result of :meth:`MotionEmbedder.forward`.

    Attributes:
        recon: ``(B, M + N, J, 3)`` reconstruction of the seed and generated frames.
        mu: ``(B, latent)`` posterior mean (the FGD feature).
        logvar: ``(B, latent)`` posterior log-variance.
    """

    recon: torch.Tensor
    mu: torch.Tensor
    logvar: torch.Tensor


def _conv_length(length: int, kernel: int, stride: int, padding: int) -> int:
    return (length + 2 * padding - kernel) // stride + 1


class MotionEmbedder(nn.Module):
    """Conv encoder ``(B, N, J, 3) -> mu, logvar (B, latent)`` + seed-conditioned GRU decoder.

    Args:
        cfg: layer sizes (``latent``, encoder ``channels``, decoder widths, dropout).
        n_joints: ``J`` joints per frame.
        seed_frames: ``M`` seed frames given to the decoder as side input.
        gen_frames: ``N`` generated frames read by the encoder.

    Attributes:
        feature_dim: ``cfg.latent``, the width of :meth:`encode`.
        window_frames: ``M + N``, frames of the reconstruction.
    """

    def __init__(
        self, cfg: EmbedderConfig, n_joints: int, seed_frames: int, gen_frames: int
    ) -> None:
        super().__init__()
        if n_joints < 1 or seed_frames < 0 or gen_frames < 1:
            raise ValueError("n_joints and gen_frames must be >= 1, seed_frames >= 0")
        self.n_joints = n_joints
        self.seed_frames = seed_frames
        self.gen_frames = gen_frames
        self.window_frames = seed_frames + gen_frames
        self.feature_dim = cfg.latent
        pose_dim = n_joints * 3
        k, pad = cfg.kernel_size, cfg.kernel_size // 2

        layers: list[nn.Module] = []
        length, c_in = gen_frames, pose_dim
        for i, c_out in enumerate(cfg.channels):
            stride = 1 if i == 0 else 2
            layers += [
                nn.Conv1d(c_in, c_out, k, stride=stride, padding=pad),
                nn.GroupNorm(cfg.norm_groups, c_out),
                Mish(),
            ]
            length, c_in = _conv_length(length, k, stride, pad), c_out
        if length < 1:
            raise ValueError(f"gen_frames={gen_frames} is too short for {len(cfg.channels)} stages")
        self.encoder_convs = nn.Sequential(*layers)
        self.encoder_fc = nn.Sequential(
            nn.Linear(c_in * length, cfg.fc_hidden),
            nn.LayerNorm(cfg.fc_hidden),
            Mish(),
        )
        self.to_mu = nn.Linear(cfg.fc_hidden, cfg.latent)
        self.to_logvar = nn.Linear(cfg.fc_hidden, cfg.latent)

        h = cfg.decoder_hidden
        self.latent_proj = nn.Linear(cfg.latent, h)
        self.seed_proj = nn.Linear(pose_dim + 1, h)  # + 1: "this frame is a seed frame" flag
        self.frame_embed = nn.Embedding(self.window_frames, h)
        self.decoder_in = nn.Sequential(nn.LayerNorm(h), Mish(), nn.Dropout(cfg.dropout))
        self.decoder_gru = nn.GRU(
            h,
            h,
            num_layers=cfg.decoder_layers,
            batch_first=True,
            bidirectional=True,
            dropout=cfg.dropout if cfg.decoder_layers > 1 else 0.0,
        )
        self.decoder_out = nn.Linear(2 * h, pose_dim)

    # ------------------------------------------------------------------ checks
    def _check(self, x: torch.Tensor, frames: int, name: str) -> None:
        if x.ndim != 4 or x.shape[1:] != (frames, self.n_joints, 3):
            raise ValueError(
                f"{name} must be (B, {frames}, {self.n_joints}, 3), got {tuple(x.shape)}"
            )

    # ---------------------------------------------------------------- encoder
    def posterior(self, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior parameters of the generated frames.

        Args:
            motion: ``(B, N, J, 3)`` normalised direction vectors.

        Returns:
            ``mu``, ``logvar``: ``(B, latent)`` each.
        """
        self._check(motion, self.gen_frames, "motion")
        x = rearrange(motion, "b t j c -> b (j c) t")
        x = self.encoder_convs(x).flatten(1)
        x = self.encoder_fc(x)
        return self.to_mu(x), self.to_logvar(x)

    def encode(self, motion: torch.Tensor) -> torch.Tensor:
        """FGD features: the latent **mean** ``(B, latent)`` of ``motion (B, N, J, 3)``.

        Deterministic and per sample (no sampling, no dropout, no batch statistics).
        """
        return self.posterior(motion)[0]

    # ---------------------------------------------------------------- decoder
    def decode(self, z: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        """Reconstruct the whole window from a latent and the seed frames.

        Args:
            z: ``(B, latent)`` latent code.
            seed: ``(B, M, J, 3)`` seed frames (side input).

        Returns:
            ``(B, M + N, J, 3)`` reconstructed frames.
        """
        self._check(seed, self.seed_frames, "seed")
        b = seed.shape[0]
        if z.shape != (b, self.feature_dim):
            raise ValueError(f"z must be ({b}, {self.feature_dim}), got {tuple(z.shape)}")
        t = self.window_frames
        side = seed.new_zeros(b, t, self.n_joints * 3 + 1)
        side[:, : self.seed_frames, :-1] = rearrange(seed, "b t j c -> b t (j c)")
        side[:, : self.seed_frames, -1] = 1.0
        frames = torch.arange(t, device=seed.device)
        x = self.seed_proj(side) + self.latent_proj(z)[:, None, :] + self.frame_embed(frames)
        out, _ = self.decoder_gru(self.decoder_in(x))  # (B, T, 2H)
        return rearrange(self.decoder_out(out), "b t (j c) -> b t j c", j=self.n_joints)

    # ---------------------------------------------------------------- forward
    def forward(self, seed: torch.Tensor, motion: torch.Tensor) -> EmbedderOutput:
        """Encode the generated frames, decode the whole window.

        Args:
            seed: ``(B, M, J, 3)`` seed frames.
            motion: ``(B, N, J, 3)`` generated frames.

        Returns:
            :class:`EmbedderOutput` with ``recon (B, M + N, J, 3)``, ``mu`` and ``logvar``
            ``(B, latent)``. In training mode the decoder gets ``mu + eps * std``; in eval
            mode exactly ``mu``.
        """
        mu, logvar = self.posterior(motion)
        z = reparameterise(mu, logvar, sample=self.training, logvar_clamp=_LOGVAR_CLAMP)
        return EmbedderOutput(recon=self.decode(z, seed), mu=mu, logvar=logvar)
