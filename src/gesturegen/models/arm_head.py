"""The arm head: a requested stroke's path and a requested hold's stillness, after the codec.

Shapes: B batch, T frames, J joints, F input features, G label groups.

The tiny motion codec draws every practice's stroke as one outward sweep
(``benchmarks/stroke_paths.py``; docs/decisions.md, "Every practice is drawn as one stroke"),
and the recogniser reads a third of the requested strokes as holds. The arm head works on the
decoded motion, as the finger head does on the hands, and runs before it (the finger head
builds the hand in the palm frame the arm head left):

- **turn** (``generator.arm_head``): a small MLP reads the per-frame features, the one-hot
  requests of :data:`ARM_GROUPS` of both hands and, per hand, how far into its current phase
  run the frame is (``p`` from 0 to 1, and ``4 p (1 - p)``), and gives two axis-angle turns per
  hand: one at the shoulder (upper arm, forearm and hand turn with it) and one at the elbow
  (forearm and hand). Its last layer starts at zero, so an untrained head changes nothing; the
  generator's losses train it on each window's ground truth, the control and form terms on
  edited requests.
- **hold** (``generator.hold_still``, a strength ``s`` in [0, 1]): over every run of a
  requested hold (:data:`HOLD_PHASES`) of one hand, each bone of that arm (upper arm, forearm,
  every hand bone) moves the share ``s`` of the way to its mean over the run, keeping its
  length, with a ramp over the first and last :data:`HOLD_RAMP` frames (the stroke before a
  hold ends where the hold is). A hold the user asks for then holds, as the corpus's do.

The head holds the motion normaliser (``direction_mean`` / ``direction_std``) as buffers,
saved with the weights (:meth:`ArmHead.fit` sets them at training).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gesturegen.modules.activations import Mish
from gesturegen.modules.kinematics import axis_angle_matrix
from gesturegen.modules.runs import run_bounds, run_progress
from gesturegen.skeleton import UPPER_BODY, Skeleton

SIDES = ("left", "right")
# the groups whose one-hot requests the turn reads, per hand (``generator.arm_head``)
ARM_GROUPS = ("phase", "practice", "phrase", "extent")
HOLD_PHASES = ("pre.hold", "post.hold")  # the phases ``generator.hold_still`` keeps still
HOLD_RAMP = 2  # frames at each end of a hold run over which its stillness ramps in and out


def arm_chain(side: str, skeleton: Skeleton = UPPER_BODY) -> tuple[int, list[int]]:
    """``side``'s upper-arm bone (the elbow joint) and the bones below the elbow: the forearm
    (the wrist joint) and every bone of the hand."""
    elbow, wrist = skeleton.index(f"{side}_elbow"), skeleton.index(f"{side}_wrist")
    below, todo = [], [wrist]
    while todo:
        j = todo.pop(0)
        below.append(j)
        todo.extend(skeleton.children(j))
    return elbow, below


class ArmHead(nn.Module):
    """Decoded motion -> the same motion with each arm turned (and held) as requested.

    Args:
        in_dim: width F of the features it reads.
        hidden: MLP width.
        phase_rows: label row of each hand's phase group, ``(left, right)``.
        groups: ``(label row, class count)`` of the groups the turn reads (both hands'
            :data:`ARM_GROUPS`); empty: no turn.
        hold_ids: the phase class ids of :data:`HOLD_PHASES`.
        hold_still: strength of the hold (0: off).
        skeleton: the kinematic tree.
    """

    direction_mean: Tensor
    direction_std: Tensor

    def __init__(
        self,
        in_dim: int,
        hidden: int,
        phase_rows: tuple[int, int],
        groups: tuple[tuple[int, int], ...] = (),
        hold_ids: tuple[int, ...] = (),
        hold_still: float = 0.0,
        skeleton: Skeleton = UPPER_BODY,
    ) -> None:
        super().__init__()
        if not 0.0 <= hold_still <= 1.0:
            raise ValueError(f"hold_still must be in [0, 1], got {hold_still}")
        if not groups and hold_still == 0.0:
            raise ValueError("an arm head needs a turn (groups) or a hold (hold_still > 0)")
        self.in_dim = in_dim
        self.phase_rows = tuple(phase_rows)
        self.groups = tuple(tuple(g) for g in groups)
        self.hold_ids = tuple(hold_ids)
        self.hold_still = float(hold_still)
        self.chains = [arm_chain(side, skeleton) for side in SIDES]
        n = skeleton.n_joints
        self.register_buffer("direction_mean", torch.zeros(n, 3))
        self.register_buffer("direction_std", torch.ones(n, 3))
        self.turn = None
        if self.groups:
            width = in_dim + sum(c + 1 for _, c in self.groups) + 2 * len(SIDES)
            self.turn = nn.Sequential(nn.Linear(width, hidden), Mish(), nn.Linear(hidden, 12))
            nn.init.zeros_(self.turn[-1].weight)
            nn.init.zeros_(self.turn[-1].bias)

    @torch.no_grad()
    def fit(self, direction_mean: np.ndarray, direction_std: np.ndarray) -> ArmHead:
        """Take the motion normaliser (``(J, 3)`` mean and scale) the motion is normalised with."""
        self.direction_mean.copy_(torch.as_tensor(direction_mean, dtype=torch.float32))
        self.direction_std.copy_(torch.as_tensor(direction_std, dtype=torch.float32))
        return self

    def turns(self, features: Tensor, labels: Tensor | None) -> Tensor | None:
        """``(B, T, 2, 2, 3, 3)`` per hand the shoulder's and the elbow's turn (None without
        a turn MLP): the rotations of the axis-angles it gives for the features, the one-hot
        requests of :attr:`groups` (zeros where unspecified) and the phase-run progress."""
        if self.turn is None:
            return None
        b, t = features.shape[:2]
        parts = [features]
        for row, c in self.groups:
            if labels is None:
                parts.append(features.new_zeros(b, t, c + 1))
            else:
                ids = labels[:, row].round().long()
                hot = F.one_hot((ids + 1).clamp(0, c + 1), c + 2)[..., 1:]
                parts.append(hot.to(features.dtype))
        for row in self.phase_rows:
            if labels is None:
                parts.append(features.new_zeros(b, t, 2))
            else:
                p = run_progress(labels[:, row].round().long()).to(features.dtype)
                bump = 4 * p * (1 - p) * (labels[:, row] >= 0).to(features.dtype)
                parts.append(torch.stack([p, bump], -1))
        omega = self.turn(torch.cat(parts, -1)).view(b, t, 2, 2, 3)
        return axis_angle_matrix(omega)

    def hold_weights(self, labels: Tensor, row: int) -> Tensor:
        """``(B, T)`` the hold's pull at each frame of hand ``row``'s phase: ``hold_still``
        inside a requested hold run, ramped over its first and last :data:`HOLD_RAMP` frames,
        0 elsewhere."""
        ids = labels[:, row].round().long()
        mask = torch.isin(ids, torch.tensor(self.hold_ids, device=ids.device))
        start, end = run_bounds(mask)
        idx = torch.arange(ids.shape[1], device=ids.device).expand_as(ids)
        edge = torch.minimum(idx - start + 1, end - idx + 1).float()
        w = self.hold_still * (edge / HOLD_RAMP).clamp(max=1.0)
        return torch.where(mask, w, torch.zeros_like(w))

    def forward(self, motion: Tensor, features: Tensor, labels: Tensor | None = None) -> Tensor:
        """Turn and hold the arms of ``motion``.

        Args:
            motion: ``(B, T, J, 3)`` generated motion (model space).
            features: ``(B, T, F)`` per-frame features.
            labels: ``(B, G, T)`` the label request (-1 unspecified), or None (no turn input
                but the features; no hold).

        Returns:
            ``(B, T, J, 3)``: ``motion`` with the arm bones (upper arm, forearm, hand) turned
            and held; every other joint as it was.
        """
        if features.shape[:2] != motion.shape[:2] or features.shape[-1] != self.in_dim:
            raise ValueError(
                f"features {tuple(features.shape)} do not match motion {tuple(motion.shape)} "
                f"and width {self.in_dim}"
            )
        raw = motion * self.direction_std + self.direction_mean  # (B, T, J, 3)
        turns = self.turns(features, labels)
        out = motion.clone()
        for s, (elbow, below) in enumerate(self.chains):
            idx = [elbow, *below]
            vec = raw[:, :, idx]  # (B, T, K, 3): the upper arm first
            if turns is not None:
                shoulder, at_elbow = turns[:, :, s, 0], turns[:, :, s, 1]  # (B, T, 3, 3)
                upper = torch.einsum("btij,btj->bti", shoulder, vec[:, :, 0])
                lower = torch.einsum("btij,btkj->btki", shoulder @ at_elbow, vec[:, :, 1:])
                vec = torch.cat([upper[:, :, None], lower], 2)
            if self.hold_still > 0 and labels is not None:
                vec = self._held(vec, self.hold_weights(labels, self.phase_rows[s]))
            out[:, :, idx] = (vec - self.direction_mean[idx]) / self.direction_std[idx]
        return out

    @staticmethod
    def _held(vec: Tensor, w: Tensor) -> Tensor:
        """``vec (B, T, K, 3)`` pulled by ``w (B, T)`` toward its mean over each run of
        ``w > 0``, each vector keeping its length."""
        mask = w > 0
        if not bool(mask.any()):
            return vec
        first = mask.clone()
        first[:, 1:] = mask[:, 1:] & ~mask[:, :-1]
        segment = torch.where(mask, first.long().cumsum(1), torch.zeros_like(w, dtype=torch.long))
        hot = F.one_hot(segment, int(segment.max()) + 1)[..., 1:].to(vec.dtype)  # (B, T, S)
        sums = torch.einsum("bts,btkc->bskc", hot, vec)
        mean = sums / hot.sum(1).clamp_min(1)[..., None, None]
        target = torch.einsum("bts,bskc->btkc", hot, mean)
        pulled = vec + w[..., None, None] * (target - vec)
        scale = vec.norm(dim=-1, keepdim=True) / pulled.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        return pulled * scale
