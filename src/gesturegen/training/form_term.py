"""The form term (``loss.form``): an edited stroke takes the size and the place its labels name.

Two hand groups name a measurable property of the arm: ``extent`` the size of the wrist's
path, ``wrist_distance`` how far from the body the hand works. The guide recogniser's gradient
can be met by changes too small to move the arm (docs/decisions.md, "The arm follows extent
and wrist distance: a form term"), so this term asks for the property itself. For every window,
hand, group and class, the frames requesting that class give one statistic of the generated
motion:

- ``extent``: the size of the wrist's path over those frames (the diagonal of its bounding box);
- ``wrist_distance``: the wrist's mean distance from the body centre (midway between neck and
  spine) over those frames;

both in arm units (template upper arm). The velocity term (``loss.form_velocity``, a second
:class:`FormTargets` over :data:`VELOCITY_GROUPS`) asks for how the wrist moves instead:

- ``phase``, ``phrase``, ``practice``: the wrist's mean absolute velocity along each body
  axis (x across, y up, z forward; arm units per second) over those frames, so a counting
  stroke taps up and down, an indexing one pushes forward, a hold stays still. It was aimed
  at every practice being drawn as one outward sweep (``benchmarks/stroke_paths.py``) and,
  measured, did not change that (docs/decisions.md, "Every practice is drawn as one stroke").

The place term (``loss.form_place``, :data:`PLACE_GROUPS`) asks where the hand works:

- ``gesture_position``: the wrist's mean offset from the body centre (x, y, z; arm units)
  over those frames, so a gesture placed "on top" is made higher and one "in front" further
  forward than the corpus's other gestures.

Its target is the mean of the same statistic over the
annotated training windows' ground truth for that class (:meth:`FormTargets.fit`), so the
targets are the corpus's own reading of its labels, not numbers of ours. The term is the mean
absolute difference over every (window, group, class) with at least :data:`MIN_FRAMES`
requested frames. It is computed on the control term's edited generations
(:class:`~gesturegen.training.control_term.ControlTerm`), where no target motion exists.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from gesturegen.labels import LabelSchema
from gesturegen.models.label_recognizer import SIDES, GestureFeatures
from gesturegen.skeleton import UPPER_BODY, Skeleton

FORM_GROUPS = ("extent", "wrist_distance")  # size of the path, distance from the body
VELOCITY_GROUPS = ("phase", "phrase", "practice")  # how the wrist moves along each axis
PLACE_GROUPS = ("gesture_position",)  # where the wrist is, relative to the body
# the terms by their loss key (``loss.form``, ``loss.form_velocity``, ``loss.form_place``) and
# the groups each scores
FORM_TERMS = {"form": FORM_GROUPS, "form_velocity": VELOCITY_GROUPS, "form_place": PLACE_GROUPS}
VECTOR_GROUPS = VELOCITY_GROUPS + PLACE_GROUPS  # groups whose statistic has 3 components
MIN_FRAMES = 3  # frames of one class in a window for its statistic to count


def _class_mean(mask: Tensor, values: Tensor) -> Tensor:
    """``(B, C + 1, K)`` mean of ``values (B, T, K)`` over each class's frames of ``mask (B, T,
    C + 1)`` (0 for a class without frames)."""
    m = mask.to(values.dtype)
    return torch.einsum("btc,btk->bck", m, values) / m.sum(1).clamp_min(1)[..., None]


class FormTargets:
    """Per-class targets of the arm statistics and the term that compares motion with them.

    Args:
        features: a :class:`GestureFeatures` holding the motion normaliser (rebuilds positions).
        rows: ``{(group, side): label row}`` for its groups (of :data:`FORM_GROUPS`,
            :data:`VELOCITY_GROUPS` or :data:`PLACE_GROUPS`).
        targets: ``{(group, side): (C_g + 1, K)}`` target statistic per class (``K`` 1, or 3
            for a velocity or a place; NaN: no class data, never scored; index 0, "none",
            never scored).
        fps: frames per second (the velocity statistic's time unit).
    """

    def __init__(
        self,
        features: GestureFeatures,
        rows: dict[tuple[str, str], int],
        targets: dict[tuple[str, str], Tensor],
        fps: float = 1.0,
    ) -> None:
        self.features = features
        self.rows = rows
        self.targets = targets
        self.fps = fps

    @classmethod
    def fit(
        cls,
        direction_mean: np.ndarray,
        direction_std: np.ndarray,
        motion: Tensor,
        labels: Tensor,
        schema: LabelSchema,
        skeleton: Skeleton = UPPER_BODY,
        groups: tuple[str, ...] = FORM_GROUPS,
        fps: float = 1.0,
    ) -> FormTargets:
        """Targets from ground-truth windows.

        Args:
            direction_mean: ``(J, 3)`` mean of the normaliser the motion was normalised with.
            direction_std: ``(J, 3)`` its scale.
            motion: ``(N, T, J, 3)`` normalised annotated training windows.
            labels: ``(N, G, T)`` their labels.
            schema: the label schema.
            groups: :data:`FORM_GROUPS` (``loss.form``), :data:`VELOCITY_GROUPS`
                (``loss.form_velocity``) or :data:`PLACE_GROUPS` (``loss.form_place``).
            fps: frames per second of the motion.
        """
        features = GestureFeatures(skeleton)
        features.set_normalizer(direction_mean, direction_std)
        rows = {(g, s): schema.group(f"{g}_{s}").index for g in groups for s in SIDES}
        counts = {key: schema.group(f"{key[0]}_{key[1]}").n_classes + 1 for key in rows}
        empty = {
            key: torch.full((n, 3 if key[0] in VECTOR_GROUPS else 1), float("nan"))
            for key, n in counts.items()
        }
        out = cls(features, rows, empty, fps)
        if len(motion) == 0:
            return out
        with torch.no_grad():
            stats = out.statistics(motion, labels)
        for key, (value, valid) in stats.items():
            total = (value * valid[..., None]).sum(0)  # (C + 1, K)
            n = valid.sum(0)[:, None]
            target = torch.where(n > 0, total / n.clamp_min(1), torch.full_like(total, np.nan))
            target[0] = float("nan")  # "none" asks for no stroke: nothing to measure
            out.targets[key] = target
        return out

    def to(self, device: torch.device | str) -> FormTargets:
        self.features = self.features.to(device)
        self.targets = {k: v.to(device) for k, v in self.targets.items()}
        return self

    def statistics(self, motion: Tensor, labels: Tensor) -> dict[tuple[str, str], tuple]:
        """``{(group, side): (value (B, C + 1, K), valid (B, C + 1))}``: the statistic of each
        class's requested frames per window, and whether it has :data:`MIN_FRAMES` of them.

        Args:
            motion: ``(B, T, J, 3)`` normalised directions.
            labels: ``(B, G, T)`` requested labels (``-1`` frames belong to no class).
        """
        f = self.features
        pos = f.positions(motion)
        centre = 0.5 * (pos[:, :, f.neck] + pos[:, :, f.spine]) / f.arm_unit  # (B, T, 3)
        out = {}
        for (group, side), row in self.rows.items():
            wrist = pos[:, :, f.joints[side]["wrist"]] / f.arm_unit  # (B, T, 3)
            n_classes = self.targets[(group, side)].shape[0]
            ids = labels[:, row].round().long()  # (B, T)
            mask = ids[..., None] == torch.arange(n_classes, device=ids.device)  # (B, T, C + 1)
            n = mask.sum(1)  # (B, C + 1)
            if group in VELOCITY_GROUPS:  # mean |velocity| per axis over the class's frames
                speed = (wrist[:, 1:] - wrist[:, :-1]).abs() * self.fps  # (B, T - 1, 3)
                mask = mask[:, 1:]  # a frame's velocity from the frame before it
                n = mask.sum(1)
                value = _class_mean(mask, speed)
            elif group in PLACE_GROUPS:  # mean offset of the wrist from the body centre
                value = _class_mean(mask, wrist - centre)
            elif group == "wrist_distance":
                value = _class_mean(mask, (wrist - centre).norm(dim=-1, keepdim=True))
            else:  # extent: the bounding box of the wrist over the class's frames
                w = wrist[:, :, None, :]  # (B, T, 1, 3)
                m = mask[..., None]
                big = torch.finfo(wrist.dtype).max
                top = torch.where(m, w, torch.full_like(w, -big)).amax(1)  # (B, C + 1, 3)
                low = torch.where(m, w, torch.full_like(w, big)).amin(1)
                value = torch.where((n >= 1)[..., None], top - low, torch.zeros_like(top)).norm(
                    dim=-1, keepdim=True
                )
            out[(group, side)] = (value, (n >= MIN_FRAMES).to(value.dtype))
        return out

    def loss(self, motion: Tensor, labels: Tensor) -> Tensor:
        """Mean absolute difference between the statistics of ``motion (B, T, J, 3)`` under
        ``labels (B, G, T)`` and their targets, over every scored (window, group, class);
        a zero attached to the graph when none is scored."""
        terms, counts = [], []
        for key, (value, valid) in self.statistics(motion, labels).items():
            target = self.targets[key]  # (C + 1, K)
            scored = valid * torch.isfinite(target[:, 0]).to(valid.dtype)[None]
            diff = (value - torch.nan_to_num(target)[None]).abs().sum(-1)  # L1 over K
            terms.append((diff * scored).sum())
            counts.append(scored.sum())
        return torch.stack(terms).sum() / torch.stack(counts).sum().clamp_min(1)
