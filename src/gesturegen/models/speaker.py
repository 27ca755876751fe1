"""Speaker identity: an embedding with reparameterisation, and the speaker decision network.

:class:`SpeakerEncoder` turns a speaker id into a code ``z`` (with a KL term) that conditions
the generator. Id 0 is the unknown speaker: every speaker outside the training split maps to it
(``data/speakers.py``), and training replaces a sample's id by 0 with probability ``drop_prob``
so that this row is learnt as "any speaker". :class:`SpeakerDecision` embeds *generated* motion into a space where the
supervised contrastive loss (``losses.contrastive``) pulls motions of the same speaker
together; it produces embeddings, never a softmax (the reference fed softmax outputs to a
cross-entropy, §2.5 / §7.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from einops import rearrange
from torch import Tensor, nn

from gesturegen.modules.activations import Mish
from gesturegen.modules.gaussian import gaussian_kl, reparameterise


@dataclass
class SpeakerCode:
    """Result of :class:`SpeakerEncoder`.

    Attributes:
        z: ``(B, Dz)`` sample (``mu`` in eval mode).
        mu: ``(B, Dz)`` mean.
        logvar: ``(B, Dz)`` log variance.
        kl: scalar KL term (mean over the batch).
    """

    z: Tensor
    mu: Tensor
    logvar: Tensor
    kl: Tensor


class SpeakerEncoder(nn.Module):
    """Speaker ids ``(B,)`` -> :class:`SpeakerCode` with ``(B, Dz)`` codes.

    Args:
        n_speakers: size of the speaker vocabulary (id 0 = unknown).
        dim: code width Dz (also the width of the embedding and MLP).
        dropout: dropout inside the MLP.
        drop_prob: training-time probability that a sample's id is replaced by 0.
    """

    def __init__(self, n_speakers: int, dim: int, dropout: float, drop_prob: float = 0.0) -> None:
        super().__init__()
        self.n_speakers = n_speakers
        self.drop_prob = drop_prob
        self.out_dim = dim
        self.embedding = nn.Embedding(n_speakers, dim)
        self.mlp = nn.Sequential(
            nn.Linear(dim, dim), Mish(), nn.Dropout(dropout), nn.Linear(dim, dim)
        )
        self.mu = nn.Linear(dim, dim)
        self.logvar = nn.Linear(dim, dim)

    def forward(
        self,
        speaker: Tensor,
        temperature: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> SpeakerCode:
        """Encode speaker ids.

        Args:
            speaker: ``(B,)`` int64 ids in ``[0, n_speakers)``.
            temperature: in eval mode, the scale of the sampled latent noise (0: the mean);
                training always samples at 1 from the global RNG.
            generator: torch RNG for the training-time speaker drop and for that noise in
                eval mode.

        Returns:
            :class:`SpeakerCode`.
        """
        if speaker.dim() != 1:
            raise ValueError(f"speaker must be (B,), got {tuple(speaker.shape)}")
        if self.training and self.drop_prob > 0.0:
            u = torch.rand(speaker.shape, generator=generator, device=speaker.device)
            speaker = torch.where(u < self.drop_prob, torch.zeros_like(speaker), speaker)
        h = self.mlp(self.embedding(speaker))
        mu, logvar = self.mu(h), self.logvar(h)
        if self.training:
            z = reparameterise(mu, logvar, sample=True)
        else:
            z = reparameterise(mu, logvar, temperature > 0, None, temperature, generator)
        return SpeakerCode(z=z, mu=mu, logvar=logvar, kl=gaussian_kl(mu, logvar))


class SpeakerDecision(nn.Module):
    """Motion ``(B, T, J, 3)`` -> ``(B, Dproj)`` speaker embedding for the contrastive loss.

    Temporal convolutions over the flattened pose, mean+max pooling over time (so any T
    works), then a projection head. The output is not normalised; the contrastive loss
    normalises it.

    Args:
        n_joints: joints J.
        channels: conv channels.
        out_dim: embedding width Dproj.
        dropout: dropout between layers.
    """

    def __init__(self, n_joints: int, channels: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.n_joints = n_joints
        self.out_dim = out_dim
        self.conv = nn.Sequential(
            nn.Dropout(dropout),
            nn.Conv1d(n_joints * 3, channels, 3, padding=1),
            Mish(),
            nn.Dropout(dropout),
            nn.Conv1d(channels, channels, 3, padding=2, dilation=2),
            Mish(),
        )
        self.head = nn.Sequential(
            nn.LayerNorm(2 * channels),
            nn.Linear(2 * channels, out_dim),
            Mish(),
            nn.Linear(out_dim, out_dim),
        )

    def forward(self, motion: Tensor) -> Tensor:
        """Embed motion.

        Args:
            motion: ``(B, T, J, 3)`` normalised direction vectors.

        Returns:
            ``(B, Dproj)`` embeddings.
        """
        if motion.dim() != 4 or motion.shape[2:] != (self.n_joints, 3):
            raise ValueError(f"expected (B, T, {self.n_joints}, 3), got {tuple(motion.shape)}")
        h = self.conv(rearrange(motion, "b t j c -> b (j c) t"))
        pooled = torch.cat([h.mean(-1), h.amax(-1)], dim=-1)
        return self.head(pooled)
