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
- otherwise every hand group of the sample that is not sequential is edited with probability
  :data:`GROUP_PROB`: its classes ``1..C`` are exchanged by a random permutation (each run of
  one class becomes a run of another, the same class throughout the window), so classes keep
  their timing and share while the group no longer agrees with the others. Gesture phase is
  sequential (:attr:`~gesturegen.labels.LabelGroup.sequential`): its classes are the order of
  one movement, and a permuted phase row asks for a retraction from rest or a hold with no
  stroke, which no motion shows;
- and, independently, each hand of such a sample is *retimed* with probability
  :data:`RETIME_PROB`: all of that hand's rows move by ``1..max_shift`` frames, earlier or later
  (the frames they vacate are asked for nothing, or stay "not given"), so the phases keep their
  order while the stroke moves off the word it was planned on. This is how phase is edited.

"Nothing" (0) and "not given" (-1) stay as they are under a permutation, so it never invents a
gesture where the table has none. Tensor shapes: B samples, G groups, T frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from gesturegen.labels import LabelSchema

SWAP_PROB = 1.0 / 3.0  # share of the edited samples whose hands swap rows
GROUP_PROB = 0.5  # otherwise: chance that each hand group has its classes exchanged
RETIME_PROB = 0.5  # otherwise: chance that each hand's rows move in time
RETIME_S = 0.5  # the most a retimed hand moves (seconds)


@dataclass(frozen=True)
class LabelEditor:
    """The hand groups of a schema, and how to edit their rows.

    Attributes:
        rows: label row of every categorical hand group (``*_left`` / ``*_right``).
        classes: class count ``C`` of each of those groups (ids ``1..C``).
        sequential: whether each of those groups is sequential (never permuted).
        hands: the rows of each hand's groups (left, right), which a retime moves together.
        mirror_order: ``(G,)`` the row each row takes when the hands swap.
        max_shift: the most frames a retime moves a hand (0: no retimes).
    """

    rows: tuple[int, ...]
    classes: tuple[int, ...]
    sequential: tuple[bool, ...]
    hands: tuple[tuple[int, ...], ...]
    mirror_order: tuple[int, ...]
    max_shift: int = 0

    @classmethod
    def from_schema(cls, schema: LabelSchema, fps: float = 0.0) -> LabelEditor:
        """The editor of ``schema``'s hand groups; ``fps`` (frames per second) sets how far a
        retime may move a hand (:data:`RETIME_S`; 0: no retimes)."""
        groups = [g for g in schema.categorical_groups if g.hand is not None]
        return cls(
            rows=tuple(g.index for g in groups),
            classes=tuple(g.n_classes for g in groups),
            sequential=tuple(g.sequential for g in groups),
            hands=tuple(
                tuple(g.index for g in groups if g.hand == hand) for hand in ("left", "right")
            ),
            mirror_order=tuple(int(i) for i in schema.mirror_order),
            max_shift=round(RETIME_S * fps),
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
        for row, c, sequential in zip(self.rows, self.classes, self.sequential):
            chosen = (~swap) & (uniform(b) < GROUP_PROB)  # (B,)
            if sequential or c < 2 or not bool(chosen.any()):
                continue
            # per sample a permutation of 1..C; -1 and 0 map to themselves
            perm = torch.argsort(uniform(b, c), dim=1) + 1  # (B, C)
            fixed = torch.tensor([-1.0, 0.0], device=device).expand(b, 2)
            table = torch.cat([fixed, perm.float()], 1)  # (B, C + 2): id + 1 -> new id
            ids = out[:, row].round().long()  # (B, T)
            known = (ids >= -1) & (ids <= c)
            remapped = torch.gather(table, 1, ids.clamp(-1, c) + 1)
            out[:, row] = torch.where(chosen[:, None] & known, remapped, out[:, row])
        if self.max_shift > 0:
            for hand in self.hands:
                rows = list(hand)
                chosen = (~swap) & (uniform(b) < RETIME_PROB)  # (B,)
                size = 1 + (uniform(b) * self.max_shift).long().clamp(max=self.max_shift - 1)
                sign = torch.where(uniform(b) < 0.5, -1, 1).to(device)
                shifted = retime(out[:, rows], sign * size)  # (B, H, T)
                out[:, rows] = torch.where(chosen[:, None, None], shifted, out[:, rows])
        return out


def retime(rows: Tensor, shift: Tensor) -> Tensor:
    """``rows (B, H, T)`` moved ``shift (B,)`` frames later (earlier when negative).

    A vacated frame is asked for nothing (0), or stays "not given" (-1) where the row's edge
    frame is not given.
    """
    b, _, t = rows.shape
    src = torch.arange(t, device=rows.device)[None, :] - shift[:, None]  # (B, T)
    inside = (src >= 0) & (src < t)
    moved = torch.gather(rows, 2, src.clamp(0, t - 1)[:, None, :].expand_as(rows))
    edge = torch.where((shift > 0)[:, None], rows[..., 0], rows[..., -1])  # (B, H)
    fill = torch.where(edge < 0, -1.0, 0.0)[..., None].expand_as(rows)
    return torch.where(inside[:, None, :], moved, fill)
