"""EMA vector quantiser with usage statistics and dead-code restart.

The codebook is not trained by gradients: in training mode every forward moves each code
towards the mean of the encoder outputs assigned to it (exponential moving averages of the
assignment counts and sums, with Laplace smoothing). Codes whose running usage share falls
below ``dead_threshold`` are re-initialised from random encoder outputs of the batch. The
codebook is initialised from encoder outputs on the first training batch.

Nothing changes the buffers unless ``self.training and self.ema_enabled``: a frozen or eval-mode
quantiser is a pure function of its input. Updates need no host synchronisation (no ``.item()``).
Under DDP, buffers are broadcast from rank 0 before every forward (PyTorch's default), so the
ranks share rank 0's codebook.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class VectorQuantizer(nn.Module):
    """Nearest-neighbour quantisation of ``(..., dim)`` vectors against ``codebook_size`` codes.

    Args:
        codebook_size: number of codes ``K``.
        dim: code dimension ``D``.
        decay: EMA decay of the codebook statistics and of the usage share.
        eps: Laplace smoothing of the EMA cluster sizes.
        dead_threshold: a code whose running usage share (fraction of assigned vectors, an EMA)
            drops below this is restarted from a random batch vector. 0 disables restarts.

    Attributes:
        codebook: buffer ``(K, D)``.
        usage: buffer ``(K,)``, EMA of each code's share of assignments (sums to about 1).
        ema_enabled: codebook updates happen only while this is True (and in training mode).
    """

    def __init__(
        self,
        codebook_size: int,
        dim: int,
        decay: float = 0.99,
        eps: float = 1e-5,
        dead_threshold: float = 1e-3,
    ) -> None:
        super().__init__()
        if codebook_size < 1 or dim < 1:
            raise ValueError("codebook_size and dim must be positive")
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay}")
        self.codebook_size = codebook_size
        self.dim = dim
        self.decay = decay
        self.eps = eps
        self.dead_threshold = dead_threshold
        self.ema_enabled = True
        codebook = torch.randn(codebook_size, dim)
        self.register_buffer("codebook", codebook)
        self.register_buffer("ema_count", torch.ones(codebook_size))
        self.register_buffer("ema_sum", codebook.clone())
        self.register_buffer("usage", torch.full((codebook_size,), 1.0 / codebook_size))
        self.register_buffer("initialized", torch.zeros((), dtype=torch.bool))
        self._perplexity = torch.ones(())

    @property
    def perplexity(self) -> torch.Tensor:
        """``exp(entropy)`` of the code assignments of the last forward (scalar, detached)."""
        return self._perplexity

    def freeze(self) -> None:
        """Stop all codebook updates (EMA, initialisation, restarts) for good."""
        self.ema_enabled = False

    def extra_repr(self) -> str:
        return f"codebook_size={self.codebook_size}, dim={self.dim}, decay={self.decay}"

    def _distances(self, flat: torch.Tensor) -> torch.Tensor:
        """Squared L2 distances ``(N, K)`` of the rows of ``flat (N, D)`` to every code."""
        cb = self.codebook
        return (
            flat.pow(2).sum(1, keepdim=True) - 2.0 * flat @ cb.t() + cb.pow(2).sum(1).unsqueeze(0)
        )

    def _nearest(self, flat: torch.Tensor) -> torch.Tensor:
        """Ids ``(N,)`` of the nearest code (squared L2) for each row of ``flat (N, D)``."""
        return self._distances(flat).argmin(dim=1)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Code ids ``(...)`` for ``x (..., D)``; never updates the codebook."""
        self._check(x)
        flat = x.detach().reshape(-1, self.dim).float()
        return self._nearest(flat).reshape(x.shape[:-1])

    def encode_with_margin(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`encode` and how far each choice is from a tie.

        Returns:
            ``ids (...)`` as :meth:`encode` gives them, and ``margin (...)``: the second-nearest
            code's squared distance minus the nearest's, over ``|x|^2 + |c_id|^2`` (0 at a
            tie; a relative figure, so it does not depend on the latents' scale).
        """
        self._check(x)
        flat = x.detach().reshape(-1, self.dim).float()
        dist = self._distances(flat)  # (N, K)
        ids = dist.argmin(dim=1)
        if dist.shape[1] < 2:
            margin = torch.full_like(ids, float("inf"), dtype=flat.dtype)
        else:
            two = dist.topk(2, dim=1, largest=False).values
            scale = flat.pow(2).sum(1) + self.codebook[ids].pow(2).sum(1) + 1e-12
            margin = (two[:, 1] - two[:, 0]) / scale
        return ids.reshape(x.shape[:-1]), margin.reshape(x.shape[:-1])

    def lookup(self, ids: torch.Tensor) -> torch.Tensor:
        """Code vectors ``(..., D)`` for integer ids ``(...)``."""
        return F.embedding(ids, self.codebook)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Quantise ``x``.

        Args:
            x: ``(..., D)`` encoder outputs.

        Returns:
            ``(quantized, ids, commit_loss)``: ``quantized (..., D)`` with the straight-through
            estimator (its gradient is passed to ``x`` unchanged), ``ids (...)`` int64, and the
            commitment loss ``mean((x - sg(q))^2)`` as a scalar.
        """
        self._check(x)
        flat = x.detach().reshape(-1, self.dim).float()
        update = self.training and self.ema_enabled
        if update:
            self._maybe_initialize(flat)
        ids = self._nearest(flat)
        onehot = F.one_hot(ids, self.codebook_size).type(flat.dtype)  # (N, K)
        counts = onehot.sum(0)
        probs = counts / counts.sum().clamp_min(1.0)
        self._perplexity = torch.exp(-(probs * torch.log(probs.clamp_min(1e-12))).sum()).detach()
        quant = self.lookup(ids).reshape(x.shape).to(x.dtype)
        if update:
            self._ema_update(flat, onehot, counts, probs)
        commit = F.mse_loss(x, quant.detach())
        quantized = x + (quant - x).detach()
        return quantized, ids.reshape(x.shape[:-1]), commit

    def _check(self, x: torch.Tensor) -> None:
        if x.shape[-1] != self.dim:
            raise ValueError(f"expected (..., {self.dim}) inputs, got {tuple(x.shape)}")

    @torch.no_grad()
    def _maybe_initialize(self, flat: torch.Tensor) -> None:
        """Copy random batch vectors into the codebook on the first training batch."""
        if flat.shape[0] == 0:
            return
        pick = flat[torch.randint(flat.shape[0], (self.codebook_size,), device=flat.device)]
        init = self.initialized
        self.codebook.copy_(torch.where(init, self.codebook, pick))
        self.ema_sum.copy_(torch.where(init, self.ema_sum, pick))
        self.ema_count.copy_(torch.where(init, self.ema_count, torch.ones_like(self.ema_count)))
        self.initialized.fill_(True)

    @torch.no_grad()
    def _ema_update(
        self, flat: torch.Tensor, onehot: torch.Tensor, counts: torch.Tensor, probs: torch.Tensor
    ) -> None:
        d = self.decay
        self.ema_count.mul_(d).add_(counts, alpha=1 - d)
        self.ema_sum.mul_(d).add_(onehot.t() @ flat, alpha=1 - d)
        self.usage.mul_(d).add_(probs, alpha=1 - d)
        total = self.ema_count.sum()
        smoothed = (self.ema_count + self.eps) / (total + self.codebook_size * self.eps) * total
        self.codebook.copy_(self.ema_sum / smoothed.unsqueeze(1))
        if self.dead_threshold > 0 and flat.shape[0] > 0:
            dead = (self.usage < self.dead_threshold).unsqueeze(1)  # (K, 1)
            pick = flat[torch.randint(flat.shape[0], (self.codebook_size,), device=flat.device)]
            self.codebook.copy_(torch.where(dead, pick, self.codebook))
            self.ema_sum.copy_(torch.where(dead, pick, self.ema_sum))
            self.ema_count.copy_(torch.where(dead[:, 0], 1.0, self.ema_count))
            fresh = torch.full_like(self.usage, 1.0 / self.codebook_size)
            self.usage.copy_(torch.where(dead[:, 0], fresh, self.usage))
