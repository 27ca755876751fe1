"""Finger head: the fingers' shape predicted in each hand's own frame (``generator.finger_head``).

The codec decodes every joint's direction in the body frame, so a requested hand shape must be
found as a pattern of finger directions that changes with every orientation of the forearm;
at the demo budget the generator never learns it (the hand-frame finger error stays at the
"average hand" level for the whole run; docs/decisions.md, "Hand shape: a finger head"). This
head splits the hand in two:

- the **palm** (hand wrist and the first bone of every finger) keeps the codec's output: it
  sets where the hand is and which way it points;
- the **distal finger bones** (15 per hand: thumb 2-4, and bones 2-4 of the four fingers) are
  predicted by a small MLP as unit directions *in the hand's own frame* (finger axis wrist ->
  middle knuckle, lateral axis pinky -> index knuckle, their normal), from the generator's
  per-frame features, its label embedding and the one-hot hand-shape request of each hand
  (zeros where it is unspecified), then rotated into the body frame by the frame of
  the generated palm, scaled to the template bone lengths and normalised into model space.

With ``palm`` (``generator.finger_head_palm``) the head sets the palm's bones too (the
hand-wrist link and the first bone of every finger: the thumb's abduction and the spread of
the knuckles are there), in the frame the codec's palm spans; the codec then only says which
way the hand points. Where no shape is requested the palm is the template's plus the MLP's
correction, as for the distal bones, or with ``free_palm`` the codec's own: a trade measured
in docs/decisions.md ("The palm carries the hand shape": the template obeys edits better,
the codec's keeps label-free generation varied;
``benchmarks/hand_parts.py`` measures what the judge reads from each part of the hand). With
``turn_groups`` (``generator.hand_turn``) a second MLP turns that frame, from the features and
the one-hot practice, phrase and gesture-position requests.

A hand shape is then one fixed pattern of local directions whatever the arm does. The base of
that pattern is a **shape library** fitted from the data (:meth:`FingerHead.fit`): for every
hand-shape class of each hand, the mean local direction of every distal bone over the annotated
training frames with that class, the other hand's frames mirrored in, leaving out the first and
last :data:`SETTLE_FRAMES` frames of every run of one class (the fingers still move there; class 0, "no hand shape", is the resting hand; a class the
data never shows keeps the template hand). A requested class selects its entry, blended over
:data:`BLEND_FRAMES` frames at a change (a triangular kernel over the one-hot request), so a
requested shape holds from the first training step instead of being learnt from a handful of
examples per class (the MLP alone, fed the one-hot request, reached a fingertip ratio of 1.25
for ``G`` against 1.03 for ``B`` in 300 steps; the ground truth is 2.0 and 1.0). Where the
request leaves the hand shape unspecified the base is the template hand and the MLP adds a
correction to it (its last layer starts at zero); where a shape is requested the library entry
holds as it is (the correction is weighted by the blend weight of "unspecified"). Measured on
the demo model: with the correction applied everywhere, a requested ``G`` came out at a
fingertip ratio of 1.19 (it learnt to pull every hand toward the average), while the library
entry alone gives 2.00. The head holds the motion normaliser
(``direction_mean`` / ``direction_std``) and the library as buffers, saved with the weights.

Shapes: B batch, T frames, J joints, F input features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gesturegen.modules.activations import Mish
from gesturegen.modules.kinematics import axis_angle_matrix, hand_frame
from gesturegen.modules.runs import run_bounds
from gesturegen.skeleton import UPPER_BODY, Skeleton, positions_to_directions, template_pose

SIDES = ("left", "right")
BLEND_FRAMES = 5  # width of the triangular kernel that blends the library entries at a change
SETTLE_FRAMES = 3  # frames at each end of a class run left out of the library (fingers moving)
DISTAL = tuple(
    f"{finger}_{k}" for finger in ("thumb", "index", "middle", "ring", "pinky") for k in (2, 3, 4)
)
# the phases a requested shape forms over / dissolves over (``generator.finger_ramp``)
RAMP_APPROACH = ("prep", "pre.hold")
RAMP_RETRACTION = ("retr",)
# the groups whose requests the hand turn reads, per hand (``generator.hand_turn``)
TURN_GROUPS = ("practice", "phrase", "gesture_position")
# the palm: the hand-wrist link and the first bone of every finger (``palm=True`` sets them too)
PALM = ("hand_wrist",) + tuple(f"{f}_1" for f in ("thumb", "index", "middle", "ring", "pinky"))


def distal_joints(side: str, skeleton: Skeleton = UPPER_BODY) -> list[int]:
    """Indices of ``side``'s 15 distal finger bones (:data:`DISTAL`), the bones the head sets."""
    return [skeleton.index(f"{side}_{name}") for name in DISTAL]


def head_bones(palm: bool) -> tuple[str, ...]:
    """The bones a head sets, per hand: :data:`DISTAL`, then :data:`PALM` with ``palm``."""
    return DISTAL + PALM if palm else DISTAL


def _palm_frame(raw: Tensor, ids: dict[str, int]) -> Tensor:
    """``(..., 3, 3)`` hand frame (:func:`~gesturegen.modules.kinematics.hand_frame`) of raw
    child - parent vectors ``(..., J, 3)``."""
    # index knuckle - pinky knuckle: index_1 hangs off the wrist, pinky_1 off the hand wrist
    lateral = (
        raw[..., ids["index_1"], :] - raw[..., ids["hand_wrist"], :] - raw[..., ids["pinky_1"], :]
    )
    return hand_frame(raw[..., ids["middle_1"], :], lateral)


def _one_hot_request(labels: Tensor | None, row: int, c: int, b: int, t: int, device) -> Tensor:
    """``(B, T, C + 2)`` one-hot request of label ``row`` (``C`` classes): channel 0
    "unspecified" (every frame without labels), channel ``k + 1`` class ``k``."""
    if labels is None:
        ids = torch.full((b, t), -1, dtype=torch.long, device=device)
    else:
        ids = labels[:, row].round().long()
    return F.one_hot((ids + 1).clamp(0, c + 1), c + 2)


@dataclass(frozen=True)
class PhaseRows:
    """Where the ramp of ``FingerHead(phases=...)`` reads the gesture phase: the phase row of
    each hand ``(left, right)`` and the class ids of the phases a shape forms over
    (``approach``: preparation, pre-stroke hold) and dissolves over (``retraction``)."""

    rows: tuple[int, int]
    approach: tuple[int, ...]
    retraction: tuple[int, ...]

    def moving(self, ids: Tensor, phase: Tensor, kinds: tuple[int, ...]) -> Tensor:
        """``(B, T)`` frames with no hand shape (class 0 in ``ids``) whose ``phase`` is one of
        ``kinds`` (:attr:`approach`, :attr:`retraction` or both)."""
        return (ids == 0) & torch.isin(phase, torch.tensor(kinds, device=phase.device))


def _ramped(hot: Tensor, ids: Tensor, phase: Tensor, phases: PhaseRows) -> Tensor:
    """The one-hot request ``hot (B, T, C + 2)`` with a ramp into each shape run: over a run
    of approach frames (no shape there, class 0) just before a shape run, the weight of
    that shape rises linearly toward the run (the rest of the weight stays on "no hand
    shape"); over a run of retraction frames just after one it falls."""
    b, t = ids.shape
    idx = torch.arange(t, device=ids.device).expand(b, t)
    out = hot
    for kinds, forward in ((phases.approach, True), (phases.retraction, False)):
        mask = phases.moving(ids, phase, kinds)
        if not bool(mask.any()):
            continue
        start, end = run_bounds(mask)
        if forward:  # the shape the run leads into, and how far into the run a frame is
            near = end + 1
            w = (idx - start + 1).float() / (end - start + 2).float()
        else:
            near = start - 1
            w = (end - idx + 1).float() / (end - start + 2).float()
        inside = (near >= 0) & (near < t)
        target = ids.gather(1, near.clamp(0, t - 1))
        take = mask & inside & (target > 0)
        if not bool(take.any()):
            continue
        w = torch.where(take, w, torch.zeros_like(w))[..., None]  # (B, T, 1)
        goal = F.one_hot((target + 1).clamp(0, hot.shape[-1] - 1), hot.shape[-1]).float()
        out = (1 - w) * out + w * goal
    return out


def _settled(ids: Tensor, margin: int = SETTLE_FRAMES) -> Tensor:
    """``(N, T)`` class ids with the first and last ``margin`` frames of every run of one class
    set to -1 (the fingers are still moving there), where the run is longer than ``2 margin``."""
    out = ids.clone()
    for n in range(ids.shape[0]):
        row, t = ids[n], 0
        while t < len(row):
            e = t
            while e < len(row) and row[e] == row[t]:
                e += 1
            if e - t > 2 * margin and bool(row[t] >= 0):
                out[n, t : t + margin] = -1
                out[n, e - margin : e] = -1
            t = e
    return out


class FingerHead(nn.Module):
    """Per-frame features -> the distal finger bones of both hands, in model space.

    Args:
        in_dim: width F of the features it reads.
        hidden: MLP width.
        shape_rows: label row of each hand's hand-shape group, ``(left, right)``.
        shape_classes: class count C of each of those groups.
        skeleton: the kinematic tree (the palm joints and bone lengths).
        palm: also set the palm bones (:data:`PALM`) from the library and the MLP, in the
            frame of the palm the codec generated (``generator.finger_head_palm``); off: the
            palm stays the codec's.
        turn_groups: ``(label row, class count)`` of the groups whose one-hot request the
            **turn** reads (``generator.hand_turn``: practice, phrase and gesture position of
            both hands); with ``palm``, a second MLP turns each hand's palm frame by a rotation
            (axis-angle in that frame, starting at none) from the features and those requests,
            so a requested practice can hold the hand the way the data does (the codec's
            lateral palm axis is off by about 24 degrees on the demo model,
            ``benchmarks/hand_parts.py``); empty: no turn.
        phases: with it (``generator.finger_ramp``), a requested hand shape forms over the
            preparation (and pre-stroke hold) run just before its run and dissolves over the
            retraction just after it, as the fingers of the data do, instead of switching at
            the shape's own boundaries; None: no ramp.
        free_palm: with ``palm``, where no hand shape is requested the palm keeps the codec's
            shape (in its own frame, plus the MLP's correction) instead of the template's
            (``generator.free_palm_from_codec``).
    """

    direction_mean: Tensor
    direction_std: Tensor

    def __init__(
        self,
        in_dim: int,
        hidden: int,
        shape_rows: tuple[int, int],
        shape_classes: tuple[int, int],
        skeleton: Skeleton = UPPER_BODY,
        palm: bool = False,
        turn_groups: tuple[tuple[int, int], ...] = (),
        phases: PhaseRows | None = None,
        free_palm: bool = False,
    ) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.palm = palm
        self.bones = head_bones(palm)
        self.shape_rows = tuple(shape_rows)
        self.shape_classes = tuple(shape_classes)
        n = skeleton.n_joints
        self.ids = {
            side: {
                name: skeleton.index(f"{side}_{name}")
                for name in ("hand_wrist", "index_1", "middle_1", "pinky_1")
            }
            for side in SIDES
        }
        # the joints the head sets, per hand (the distal bones first)
        self.joints = {
            side: [skeleton.index(f"{side}_{name}") for name in self.bones] for side in SIDES
        }
        raw = torch.as_tensor(positions_to_directions(template_pose(skeleton)), dtype=torch.float32)
        local = []
        for side in SIDES:
            frame = _palm_frame(raw, self.ids[side])  # (3, 3)
            dirs = F.normalize(raw[self.joints[side]], dim=-1)  # (K, 3)
            local.append(dirs @ frame)  # coordinates in the frame
        self.register_buffer("template_local", torch.stack(local), False)  # (2, K, 3)
        lengths = torch.as_tensor(skeleton.bone_lengths, dtype=torch.float32)
        self.register_buffer(
            "lengths", torch.stack([lengths[self.joints[s]] for s in SIDES]), False
        )  # (2, K)
        self.register_buffer("direction_mean", torch.zeros(n, 3))
        self.register_buffer("direction_std", torch.ones(n, 3))
        rows = max(self.shape_classes) + 1
        library = self.template_local[:, None].expand(2, rows, len(self.bones), 3).clone()
        self.register_buffer("library", library)  # (2, C + 1, K, 3), fitted by fit()
        half = BLEND_FRAMES // 2
        kernel = torch.cat([torch.arange(1, half + 2), torch.arange(half, 0, -1)]).float()
        self.register_buffer("kernel", (kernel / kernel.sum())[None, None], False)  # (1, 1, K)
        width = in_dim + sum(c + 1 for c in self.shape_classes)
        self.net = nn.Sequential(
            nn.Linear(width, hidden), Mish(), nn.Linear(hidden, 2 * len(self.bones) * 3)
        )
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)
        if turn_groups and not palm:
            raise ValueError("the hand turn needs the palm (palm=True): it turns the whole hand")
        self.phases = phases
        if free_palm and not palm:
            raise ValueError("free_palm needs the palm (palm=True)")
        self.free_palm = free_palm
        self.turn_groups = tuple(tuple(g) for g in turn_groups)
        self.turn = None
        if self.turn_groups:
            turn_width = in_dim + sum(c + 1 for _, c in self.turn_groups)
            self.turn = nn.Sequential(nn.Linear(turn_width, hidden), Mish(), nn.Linear(hidden, 6))
            nn.init.zeros_(self.turn[-1].weight)
            nn.init.zeros_(self.turn[-1].bias)

    @torch.no_grad()
    def fit(
        self,
        direction_mean: np.ndarray,
        direction_std: np.ndarray,
        motion: Tensor | None = None,
        labels: Tensor | None = None,
    ) -> FingerHead:
        """Take the motion normaliser and fit the shape library.

        Args:
            direction_mean: ``(J, 3)`` mean of the normaliser the motion was normalised with.
            direction_std: ``(J, 3)`` its scale.
            motion: ``(N, T, J, 3)`` normalised annotated training windows (None: keep the
                library as it is).
            labels: ``(N, G, T)`` their labels.
        """
        self.direction_mean.copy_(torch.as_tensor(direction_mean, dtype=torch.float32))
        self.direction_std.copy_(torch.as_tensor(direction_std, dtype=torch.float32))
        if motion is None or labels is None or len(motion) == 0:
            return self
        motion = motion.to(self.direction_mean.device)
        raw = motion * self.direction_std + self.direction_mean
        local = [self._local(raw, side).flatten(0, 1) for side in SIDES]  # (N * T, K, 3) each
        ids = []
        for s, row in enumerate(self.shape_rows):
            k = _settled(labels[:, row].round().long())
            if self.phases is not None:  # with the ramp, a moving hand is no resting hand
                phase = labels[:, self.phases.rows[s]].round().long()
                both = self.phases.approach + self.phases.retraction
                k = torch.where(self.phases.moving(k, phase, both), -1, k)
            ids.append(k.flatten().to(raw.device))
        flip = torch.tensor([1.0, 1.0, -1.0], device=raw.device)
        for s, c in enumerate(self.shape_classes):
            # the other hand's frames count too, mirrored: a reflection keeps the finger and
            # lateral coordinates and negates the normal one
            pooled = torch.cat([local[s], local[1 - s] * flip])
            pooled_ids = torch.cat([ids[s], ids[1 - s]])
            for k in range(c + 1):
                pick = pooled_ids == k
                if bool(pick.any()):
                    self.library[s, k] = F.normalize(pooled[pick].mean(0), dim=-1)
        return self

    def _local(self, raw: Tensor, side: str, frame: Tensor | None = None) -> Tensor:
        """``(..., K, 3)`` unit directions of the bones ``side``'s head sets in its palm frame
        (``frame``, computed from ``raw`` when not given), of raw child - parent vectors
        ``(..., J, 3)``."""
        if frame is None:
            frame = _palm_frame(raw, self.ids[side])
        dirs = F.normalize(raw[..., self.joints[side], :], dim=-1)
        return torch.einsum("...kc,...cf->...kf", dirs, frame)

    def requests(self, labels: Tensor | None, b: int, t: int) -> list[Tensor]:
        """Per hand ``(B, T, C + 2)`` the one-hot hand-shape request: channel 0 "unspecified",
        channel ``k + 1`` class ``k`` (every frame unspecified without labels)."""
        out = []
        for s, (row, c) in enumerate(zip(self.shape_rows, self.shape_classes)):
            hot = _one_hot_request(labels, row, c, b, t, self.library.device).float()
            if self.phases is not None and labels is not None:
                ids = labels[:, row].round().long()  # (B, T)
                phase = labels[:, self.phases.rows[s]].round().long()
                hot = _ramped(hot, ids, phase, self.phases)
            out.append(hot)
        return out

    def turns(self, features: Tensor, labels: Tensor | None) -> Tensor | None:
        """``(B, T, 2, 3, 3)`` each hand's turn within its palm frame (None without one): the
        rotation of the axis-angle the turn MLP gives for the features and the one-hot requests
        of :attr:`turn_groups` (zeros where a group is unspecified)."""
        if self.turn is None:
            return None
        b, t = features.shape[:2]
        hots = [
            _one_hot_request(labels, row, c, b, t, features.device)[..., 1:].to(features.dtype)
            for row, c in self.turn_groups
        ]
        return axis_angle_matrix(self.turn(torch.cat([features, *hots], -1)).view(b, t, 2, 3))

    def base(self, requests: list[Tensor]) -> tuple[Tensor, Tensor]:
        """``(B, T, 2, K, 3)`` library entries of the :meth:`requests`, blended at changes (the
        template hand where the shape is unspecified), and ``(B, T, 2)`` the weight of
        "unspecified" in that blend (1: no shape requested, 0: a shape requested)."""
        out, free = [], []
        pad = self.kernel.shape[-1] // 2
        for s, hot in enumerate(requests):
            b, t, k = hot.shape
            hot = F.pad(hot.transpose(1, 2).reshape(b * k, 1, t), (pad, pad), mode="replicate")
            w = F.conv1d(hot, self.kernel).reshape(b, k, t).transpose(1, 2)  # (B, T, C + 2)
            table = torch.cat([self.template_local[s][None], self.library[s, : k - 1]])
            out.append(torch.einsum("btk,kjc->btjc", w, table))
            free.append(w[..., 0])
        return torch.stack(out, 2), torch.stack(free, 2)

    def forward(self, motion: Tensor, features: Tensor, labels: Tensor | None = None) -> Tensor:
        """Replace the bones the head sets (:func:`head_bones`: the distal finger bones, and the
        palm with ``palm``) of ``motion``.

        Args:
            motion: ``(B, T, J, 3)`` generated motion (model space).
            features: ``(B, T, F)`` per-frame features.
            labels: ``(B, G, T)`` the label request (-1 unspecified), or None.

        Returns:
            ``(B, T, J, 3)``: ``motion`` with the head's bones (30 distal, 42 with the palm)
            predicted here, in the frame of ``motion``'s own palm.
        """
        if features.shape[:2] != motion.shape[:2] or features.shape[-1] != self.in_dim:
            raise ValueError(
                f"features {tuple(features.shape)} do not match motion {tuple(motion.shape)} "
                f"and width {self.in_dim}"
            )
        b, t = motion.shape[:2]
        raw = motion * self.direction_std + self.direction_mean  # (B, T, J, 3)
        requests = self.requests(labels, b, t)
        shapes = [hot[..., 1:].to(features.dtype) for hot in requests]  # 0 where unspecified
        delta = self.net(torch.cat([features, *shapes], -1)).view(b, t, 2, len(self.bones), 3)
        base, free = self.base(requests)
        frames = [_palm_frame(raw, self.ids[side]) for side in SIDES]  # (B, T, 3, 3) each
        if self.free_palm:  # an unspecified hand keeps the codec's palm, not the template's
            n = len(DISTAL)
            codec = torch.stack(
                [self._local(raw, side, frame)[..., n:, :] for side, frame in zip(SIDES, frames)],
                2,
            )
            template = self.template_local[None, None, :, n:]  # (1, 1, 2, 6, 3)
            base = base.clone()
            base[..., n:, :] = base[..., n:, :] + free[..., None, None] * (codec - template)
        # a requested shape holds as the library has it; the MLP shapes unspecified hands
        local = F.normalize(base + delta * free[..., None, None], dim=-1)  # (B, T, 2, K, 3)
        turns = self.turns(features, labels)
        out = motion.clone()
        for s, (side, frame) in enumerate(zip(SIDES, frames)):
            if turns is not None:  # the frame's axes turned within it
                frame = frame @ turns[:, :, s]
            world = torch.einsum("btkf,btcf->btkc", local[:, :, s], frame)  # (B, T, K, 3)
            world = world * self.lengths[s][:, None]
            idx = self.joints[side]
            out[:, :, idx] = (world - self.direction_mean[idx]) / self.direction_std[idx]
        return out
