"""Label encoder: 17 form-and-meaning groups per frame -> embedding with a KL term (paper §4.2).

Per group ``g``: a categorical group embeds its ids ``0..C_g`` (``Embedding(C_g + 1, e)``);
the continuous ``entity_occurrence`` group maps its float through ``Linear(1, e)``. A per-group
MLP gives ``mu`` and ``logvar`` and a reparameterised sample (``mu`` in eval mode). Every
entry equal to ``-1`` (unannotated) gives an **exactly zero** vector, the occurrence group
included (the reference left that one non-zero, §7.7). The group vectors are concatenated and
mapped by a bias-free MLP, so a frame without any annotation contributes exactly zero.

The KL term is the mean, over annotated (sample, frame, group) entries only, of the KL
divergence of ``N(mu, exp(logvar))`` from ``N(0, I)`` per latent dimension.

Training-time label drop, two independent draws (both from the RNG passed to ``forward``):

- paper §4.3: with probability ``drop_prob`` a *sample* loses all of its labels (set to ``-1``);
- with probability ``group_drop_prob`` each *group* of a sample is set to ``-1`` over the whole
  window, independently per (sample, group). A timeline leaves every group it does not name at
  ``-1`` while the named ones carry values; without this drop the generator would never see
  such a partial table in training (annotated clips fill every group).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from gesturegen.labels import UNANNOTATED, LabelGroup
from gesturegen.modules.activations import Mish
from gesturegen.modules.gaussian import gaussian_kl, reparameterise
from gesturegen.modules.weight_cache import WeightCache

LOGVAR_INIT = -6.0
"""Initial log-variance of every group's latent (see :class:`_GroupEncoder`)."""


def drop_all_labels(
    labels: Tensor, drop_prob: float, generator: torch.Generator | None = None
) -> Tensor:
    """Set all labels of a random subset of samples to ``-1`` (one draw per sample).

    Args:
        labels: ``(B, G, T)`` float labels.
        drop_prob: probability that a sample loses all of its labels.
        generator: optional torch RNG (default: the global one).

    Returns:
        ``(B, G, T)`` labels (a new tensor; the input is not modified).
    """
    return _drop(labels, drop_prob, 1, generator)


def drop_label_groups(
    labels: Tensor, drop_prob: float, generator: torch.Generator | None = None
) -> Tensor:
    """Set random (sample, group) rows to ``-1`` over all frames (one draw per pair).

    Args:
        labels: ``(B, G, T)`` float labels.
        drop_prob: probability that one group of one sample becomes unspecified.
        generator: optional torch RNG (default: the global one).

    Returns:
        ``(B, G, T)`` labels (a new tensor; the input is not modified).
    """
    return _drop(labels, drop_prob, 2, generator)


def keep_few_groups(
    labels: Tensor, prob: float, generator: torch.Generator | None = None
) -> Tensor:
    """Thin a ``prob`` share of the samples to a timeline that names only a few groups.

    A picked sample keeps ``k`` of its ``G`` groups, ``k`` drawn uniformly from ``1..G``, the
    kept groups a uniformly drawn subset; the others become ``-1`` over all frames. A user's
    timeline names a handful of groups (a stroke, its hand shape) and leaves the rest
    unspecified; the independent per-group drop almost never leaves so few (at 0.15, three of
    17 groups remain with probability ~1e-10), so without this such tables are out of the
    training distribution.

    Args:
        labels: ``(B, G, T)`` float labels.
        prob: share of samples thinned.
        generator: optional torch RNG (default: the global one).

    Returns:
        ``(B, G, T)`` labels (a new tensor, or the input itself when ``prob <= 0``).
    """
    if prob <= 0.0:
        return labels
    b, g = labels.shape[:2]
    device = labels.device
    picked = torch.rand(b, generator=generator, device=device) < prob  # (B,)
    k = torch.randint(1, g + 1, (b,), generator=generator, device=device)  # groups kept
    rank = torch.rand(b, g, generator=generator, device=device).argsort(1).argsort(1)  # (B, G)
    dropped = picked[:, None] & (rank >= k[:, None])
    return torch.where(dropped[..., None], torch.full_like(labels, float(UNANNOTATED)), labels)


def _drop(
    labels: Tensor, drop_prob: float, draw_dims: int, generator: torch.Generator | None
) -> Tensor:
    """Set entries to ``-1`` where one uniform draw per index of the first ``draw_dims`` axes
    of ``(B, G, T)`` labels falls below ``drop_prob`` (the draw covers the remaining axes)."""
    if drop_prob <= 0.0:
        return labels
    u = torch.rand(labels.shape[:draw_dims], generator=generator, device=labels.device)
    dropped = (u < drop_prob).reshape(*u.shape, *([1] * (labels.dim() - draw_dims)))
    return torch.where(dropped, torch.full_like(labels, float(UNANNOTATED)), labels)


@dataclass
class _EvalTables:
    """Eval-mode outputs of the categorical groups for every class id (see
    :meth:`LabelEncoder.infer`).

    Attributes:
        rows: ``(Gc,)`` int64 label-array rows of the categorical groups.
        offsets: ``(Gc,)`` int64 first table row of each categorical group.
        max_ids: ``(Gc,)`` float32 class count ``C_g`` of each categorical group.
        mu: ``(sum(C_g + 1), e)`` ``mu`` of every (group, class id).
        logvar: ``(sum(C_g + 1), e)`` ``logvar`` of every (group, class id).
    """

    rows: Tensor
    offsets: Tensor
    max_ids: Tensor
    mu: Tensor
    logvar: Tensor


@dataclass
class LabelEncoderOutput:
    """Result of :class:`LabelEncoder`.

    Attributes:
        embedding: ``(B, T, Dl)`` fused label embedding (exactly 0 where no group is annotated).
        group_vectors: ``(B, T, G, e)`` per-group samples (exactly 0 where a group is ``-1``).
        annotated: ``(B, T, G)`` bool, True where the (possibly dropped) label is not ``-1``.
        kl: scalar KL term over annotated entries.
        labels: ``(B, G, T)`` the labels actually used (after the training-time drop).
    """

    embedding: Tensor
    group_vectors: Tensor
    annotated: Tensor
    kl: Tensor
    labels: Tensor


class _GroupEncoder(nn.Module):
    """One group: lookup/projection -> MLP -> (mu, logvar)."""

    def __init__(self, n_classes: int, categorical: bool, dim: int, dropout: float) -> None:
        super().__init__()
        self.categorical = categorical
        self.n_classes = n_classes
        self.lookup = (
            nn.Embedding(n_classes + 1, dim)
            if categorical
            else nn.Sequential(nn.Linear(1, dim), Mish())
        )
        self.mlp = nn.Sequential(
            nn.Linear(dim, dim), Mish(), nn.Dropout(dropout), nn.Linear(dim, dim), Mish()
        )
        self.mu = nn.Linear(dim, dim)
        self.logvar = nn.Linear(dim, dim)
        # Start nearly deterministic (sd = exp(LOGVAR_INIT / 2) = 0.05): with the default
        # init (sd ~ 1) the sampling noise buries the groups that move little of the motion.
        nn.init.normal_(self.logvar.weight, std=0.01)
        nn.init.constant_(self.logvar.bias, LOGVAR_INIT)

    def forward(self, values: Tensor, annotated: Tensor) -> tuple[Tensor, Tensor]:
        """``values``/``annotated`` ``(B, T)`` -> ``mu``, ``logvar`` ``(B, T, e)``."""
        if self.categorical:
            ids = torch.where(annotated, values.round().long(), 0)
            h = self.lookup(ids)
        else:
            h = self.lookup(torch.where(annotated, values, 0.0)[..., None])
        h = self.mlp(h)
        return self.mu(h), self.logvar(h)


class LabelEncoder(nn.Module):
    """Labels ``(B, G, T)`` -> :class:`LabelEncoderOutput`.

    Args:
        groups: the schema's label groups, in row order of the label array.
        group_dim: per-group embedding width e.
        out_dim: fused embedding width Dl.
        dropout: dropout inside the group MLPs and before the fusion.
        drop_prob: training-time probability of dropping all labels of a sample.
        group_drop_prob: training-time probability of dropping one group of a sample.
        few_groups_prob: training-time share of samples thinned to a few named groups
            (:func:`keep_few_groups`).
    """

    def __init__(
        self,
        groups: Sequence[LabelGroup],
        group_dim: int,
        out_dim: int,
        dropout: float,
        drop_prob: float,
        group_drop_prob: float = 0.0,
        few_groups_prob: float = 0.0,
    ) -> None:
        super().__init__()
        self.groups = tuple(groups)
        self.group_dim = group_dim
        self.out_dim = out_dim
        self.drop_prob = drop_prob
        self.group_drop_prob = group_drop_prob
        self.few_groups_prob = few_groups_prob
        self.encoders = nn.ModuleList(
            _GroupEncoder(g.n_classes, g.categorical, group_dim, dropout) for g in self.groups
        )
        n_groups = len(self.groups)
        # Bias-free so that a frame without any annotation maps to exactly zero (Mish(0) = 0).
        self.fuse = nn.Sequential(
            nn.Dropout(dropout),
            nn.Linear(n_groups * group_dim, out_dim, bias=False),
            Mish(),
            nn.Linear(out_dim, out_dim, bias=False),
        )
        self._eval_tables: WeightCache[_EvalTables] = WeightCache()

    def forward(
        self,
        labels: Tensor,
        generator: torch.Generator | None = None,
        temperature: float = 0.0,
    ) -> LabelEncoderOutput:
        """Encode per-frame labels.

        Args:
            labels: ``(B, G, T)`` float; ``-1`` unannotated, ``0`` none, ``1..C`` class id
                (the occurrence row holds a float in ``[0, 1]`` or ``-1``).
            generator: optional torch RNG for the training-time label drops, and for the
                latent noise in eval mode.
            temperature: in eval mode, the scale of the sampled latent noise (0: the means,
                deterministic); training always samples at 1.

        Returns:
            :class:`LabelEncoderOutput`.

        Raises:
            ValueError: wrong shape or a class id above the group's class count.
        """
        if labels.dim() != 3 or labels.shape[1] != len(self.groups):
            raise ValueError(
                f"labels must be (B, {len(self.groups)}, T), got {tuple(labels.shape)}"
            )
        if self.training:
            labels = drop_all_labels(labels, self.drop_prob, generator)
            labels = drop_label_groups(labels, self.group_drop_prob, generator)
            labels = keep_few_groups(labels, self.few_groups_prob, generator)
        values = labels.transpose(1, 2)  # (B, T, G)
        annotated = values > UNANNOTATED + 0.5
        mus, logvars = [], []
        for g, (group, encoder) in enumerate(zip(self.groups, self.encoders)):
            v, a = values[..., g], annotated[..., g]
            if group.categorical and bool((torch.where(a, v, 0.0) > group.n_classes + 0.5).any()):
                raise ValueError(f"label group {group.name}: class id above {group.n_classes}")
            mu, logvar = encoder(v, a)
            mus.append(mu)
            logvars.append(logvar)
        mu, logvar = torch.stack(mus, dim=2), torch.stack(logvars, dim=2)  # (B, T, G, e)
        if self.training:  # training samples at temperature 1 from the global RNG
            z = reparameterise(mu, logvar, sample=True)
        else:
            z = reparameterise(mu, logvar, temperature > 0, None, temperature, generator)
        group_vectors = torch.where(annotated[..., None], z, torch.zeros_like(z))
        kl = gaussian_kl(mu, logvar, annotated)
        embedding = self.fuse(group_vectors.flatten(2))
        return LabelEncoderOutput(
            embedding=embedding,
            group_vectors=group_vectors,
            annotated=annotated,
            kl=kl,
            labels=labels,
        )

    # ------------------------------------------------------------ eval-mode fast path
    def _build_tables(self) -> _EvalTables:
        """Run every categorical group's lookup + MLP once on all its class ids."""
        device = self.fuse[1].weight.device
        rows, offsets, max_ids, mus, logvars = [], [], [], [], []
        start = 0
        for g, (group, encoder) in enumerate(zip(self.groups, self.encoders)):
            if not group.categorical:
                continue
            ids = torch.arange(group.n_classes + 1, device=device)
            mu, logvar = encoder(ids.float(), torch.ones_like(ids, dtype=torch.bool))
            rows.append(g)
            offsets.append(start)
            max_ids.append(group.n_classes)
            mus.append(mu)
            logvars.append(logvar)
            start += group.n_classes + 1
        empty = torch.zeros(0, self.group_dim, device=device)
        return _EvalTables(
            rows=torch.tensor(rows, dtype=torch.long, device=device),
            offsets=torch.tensor(offsets, dtype=torch.long, device=device),
            max_ids=torch.tensor(max_ids, dtype=torch.float32, device=device),
            mu=torch.cat(mus) if mus else empty,
            logvar=torch.cat(logvars) if logvars else empty,
        )

    def infer(
        self,
        labels: Tensor,
        generator: torch.Generator | None = None,
        temperature: float = 0.0,
    ) -> Tensor:
        """Eval-mode embedding, equal to ``forward(...).embedding`` up to float rounding.

        The categorical groups' ``mu``/``logvar`` are looked up in tables built once per set of
        weights (an eval-mode group encoder is a function of the class id alone); the
        continuous groups run their encoder. The latent noise at ``temperature > 0`` is drawn
        exactly as :meth:`forward` draws it (same shape, same RNG), so both paths agree.

        Args:
            labels: ``(B, G, T)`` float labels (see :meth:`forward`).
            generator: torch RNG of the latent noise.
            temperature: scale of the latent noise (0: the means).

        Returns:
            ``(B, T, Dl)`` fused label embedding.

        Raises:
            RuntimeError: the encoder is in training mode.
            ValueError: wrong shape or a class id above the group's class count.
        """
        if self.training:
            raise RuntimeError("LabelEncoder.infer is the eval-mode path; call .eval() first")
        if labels.dim() != 3 or labels.shape[1] != len(self.groups):
            raise ValueError(
                f"labels must be (B, {len(self.groups)}, T), got {tuple(labels.shape)}"
            )
        tables = self._eval_tables.get(self, self._build_tables)
        values = labels.transpose(1, 2)  # (B, T, G)
        annotated = values > UNANNOTATED + 0.5
        b, t, n_groups = values.shape
        mu = values.new_empty(b, t, n_groups, self.group_dim)
        logvar = torch.empty_like(mu) if temperature > 0 else None
        if tables.rows.numel():
            v, a = values[..., tables.rows], annotated[..., tables.rows]  # (B, T, Gc)
            too_high = (torch.where(a, v, 0.0) > tables.max_ids + 0.5).flatten(0, 1).any(0)
            if bool(too_high.any()):
                group = self.groups[int(tables.rows[too_high.nonzero()[0, 0]])]
                raise ValueError(f"label group {group.name}: class id above {group.n_classes}")
            index = torch.where(a, v.round().long(), 0) + tables.offsets  # (B, T, Gc)
            mu[:, :, tables.rows] = tables.mu[index]
            if logvar is not None:
                logvar[:, :, tables.rows] = tables.logvar[index]
        for g, (group, encoder) in enumerate(zip(self.groups, self.encoders)):
            if not group.categorical:
                mu_g, logvar_g = encoder(values[..., g], annotated[..., g])
                mu[:, :, g] = mu_g
                if logvar is not None:
                    logvar[:, :, g] = logvar_g
        z = mu if logvar is None else reparameterise(mu, logvar, True, None, temperature, generator)
        group_vectors = torch.where(annotated[..., None], z, torch.zeros_like(z))
        return self.fuse(group_vectors.flatten(2))
