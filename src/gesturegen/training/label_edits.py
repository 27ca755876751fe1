"""Edited label tables for the generator's control term (``loss.control``).

A model trained only to reconstruct its targets sees label tables whose groups agree with each
other and with the words (a phrase comes with its practice, hand shape and extent), so it can
follow the majority of its inputs and ignore one group; asked for a table where one group
disagrees, it does not obey (docs/decisions.md, "One group edited alone barely moves the
motion"). The control term generates annotated windows a second time under an edited table and
asks the guide recogniser to read the edit back from the motion. The edits, one draw per
sample (from the RNG passed in):

- with probability :data:`SWAP_PROB`, the hands exchange their rows (every ``*_left`` group
  takes the ``*_right`` row and vice versa: a right-hand stroke becomes a left-hand one, the
  right hand is asked for nothing);
- otherwise every hand group of the sample is edited with probability :data:`GROUP_PROB`: its
  classes ``1..C`` are exchanged by a random permutation (each run of one class becomes a run
  of another, the same class throughout the window), so classes keep their timing and share
  while the group no longer agrees with the others.

"Nothing" (0) and "not given" (-1) stay as they are, so an edit never invents a gesture where
the table has none. Tensor shapes: B samples, G groups, T frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from gesturegen.labels import LabelSchema

SWAP_PROB = 1.0 / 3.0  # share of the edited samples whose hands swap rows
GROUP_PROB = 0.5  # otherwise: chance that each hand group has its classes exchanged


@dataclass(frozen=True)
class LabelEditor:
    """The hand groups of a schema, and how to edit their rows.

    Attributes:
        rows: label row of every categorical hand group (``*_left`` / ``*_right``).
        classes: class count ``C`` of each of those groups (ids ``1..C``).
        mirror_order: ``(G,)`` the row each row takes when the hands swap.
    """

    rows: tuple[int, ...]
    classes: tuple[int, ...]
    mirror_order: tuple[int, ...]

    @classmethod
    def from_schema(cls, schema: LabelSchema) -> LabelEditor:
        groups = [g for g in schema.categorical_groups if g.hand is not None]
        return cls(
            rows=tuple(g.index for g in groups),
            classes=tuple(g.n_classes for g in groups),
            mirror_order=tuple(int(i) for i in schema.mirror_order),
        )

    def edit(self, labels: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Edited copies of ``labels (B, G, T)`` (a new tensor; the input is not modified)."""
        b = labels.shape[0]
        device = labels.device

        def uniform(*shape: int) -> Tensor:
            return torch.rand(*shape, generator=generator).to(device)

        swap = uniform(b) < SWAP_PROB  # (B,)
        order = torch.as_tensor(self.mirror_order, device=device)
        out = torch.where(swap[:, None, None], labels[:, order], labels)
        for row, c in zip(self.rows, self.classes):
            chosen = (~swap) & (uniform(b) < GROUP_PROB)  # (B,)
            if c < 2 or not bool(chosen.any()):
                continue
            # per sample a permutation of 1..C; -1 and 0 map to themselves
            perm = torch.argsort(uniform(b, c), dim=1) + 1  # (B, C)
            fixed = torch.tensor([-1.0, 0.0], device=device).expand(b, 2)
            table = torch.cat([fixed, perm.float()], 1)  # (B, C + 2): id + 1 -> new id
            ids = out[:, row].round().long()  # (B, T)
            known = (ids >= -1) & (ids <= c)
            remapped = torch.gather(table, 1, ids.clamp(-1, c) + 1)
            out[:, row] = torch.where(chosen[:, None] & known, remapped, out[:, row])
        return out
