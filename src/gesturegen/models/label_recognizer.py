"""LabelRecognizer: motion -> per-frame class of every categorical label group.

Used for **control accuracy**: trained on ground-truth motion of the annotated training split,
then applied to generated motion and compared with the requested labels
(:mod:`gesturegen.metrics.control`).

Every frame's input is its normalised direction vectors and their velocity (first difference
over time, computed here; the first frame repeats the second frame's velocity) and, with
``cfg.features``, the per-hand **gesture features** of :class:`GestureFeatures` (finger
keypoints in the hand's own frame, the wrist relative to the body centre, wrist and fingertip
speed, the wrist's range of movement over three window lengths, and their velocities). A 1x1
projection, a stack of dilated residual temporal convolutions (no normalisation across the
batch; dilations 1, 2, 4, ...; "same" padding, non-causal), a per-frame LayerNorm and one
linear head per categorical group give logits ``(B, T, C_g + 1)`` (class 0 = "none").
Heads return logits: the loss applies ``cross_entropy`` once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from einops import rearrange
from torch import nn

from gesturegen.config import RecognizerConfig
from gesturegen.modules.activations import Mish
from gesturegen.modules.conv import ResStack1d
from gesturegen.modules.kinematics import hand_frame_keypoints
from gesturegen.skeleton import UPPER_BODY, Skeleton, hand_length

SIDES = ("left", "right")
RANGE_WINDOWS = (9, 17, 33)  # frames of the centred windows of the wrist's range feature
SCALE_FLOOR = 0.1  # smallest feature std used to standardise (in hand / arm units)


def frame_velocity(motion: torch.Tensor) -> torch.Tensor:
    """First differences over time (axis 1), same length as the input.

    Args:
        motion: ``(B, T, ...)``, e.g. ``(B, T, J, 3)``.

    Returns:
        Same shape: ``v[t] = x[t] - x[t - 1]`` for ``t >= 1``; ``v[0] = v[1]``
        (zeros when ``T == 1``).
    """
    if motion.shape[1] < 2:
        return torch.zeros_like(motion)
    v = torch.diff(motion, dim=1)
    return torch.cat([v[:, :1], v], dim=1)


def _ancestor_matrix(skeleton: Skeleton) -> np.ndarray:
    """``(J, J)``: ``A[j, k] = 1`` where ``k`` is ``j`` or one of its ancestors, so that
    positions are ``A @ directions`` (root absolute)."""
    n = skeleton.n_joints
    out = np.zeros((n, n), np.float32)
    for j in range(n):
        k = j
        while k >= 0:
            out[j, k] = 1.0
            k = int(skeleton.parents[k])
    return out


class GestureFeatures(nn.Module):
    """Per-hand features of the gesture form, computed from normalised direction vectors.

    For each hand, per frame: the 21 hand keypoints relative to the (body) wrist in the hand's
    own frame (finger axis wrist -> middle knuckle, lateral axis pinky -> index knuckle, and
    their normal), so hand shape does not depend on where the hand points; the wrist relative
    to the body centre (midway between neck and spine) and its distance from it; the wrist
    speed and the index fingertip's speed relative to the wrist; the per-axis range of the
    wrist over centred windows of :data:`RANGE_WINDOWS` frames (the size of the movement around
    the frame). Then the first difference of all of them. Lengths are in hand units (template
    wrist to middle fingertip) and arm units (template upper arm).

    The module holds the motion normaliser (to rebuild directions) and the mean and std of its
    output (to standardise it) as buffers, so a trained recogniser carries both; until
    :meth:`fit` sets them they are the identity.

    Args:
        skeleton: the kinematic tree (joint names of both hands are looked up in it).
    """

    direction_mean: torch.Tensor
    direction_std: torch.Tensor
    feature_mean: torch.Tensor
    feature_std: torch.Tensor

    def __init__(self, skeleton: Skeleton = UPPER_BODY) -> None:
        super().__init__()
        n = skeleton.n_joints
        idx = skeleton.index
        self.hand_unit = hand_length(skeleton)
        self.arm_unit = float(skeleton.bone_lengths[idx("right_elbow")])
        rel = _ancestor_matrix(skeleton)
        rel = rel - rel[idx("neck")][None]  # positions relative to the neck
        self.register_buffer("positions_from_directions", torch.from_numpy(rel), False)
        self.register_buffer(
            "bone_lengths", torch.as_tensor(skeleton.bone_lengths, dtype=torch.float32), False
        )
        self.neck, self.spine = idx("neck"), idx("spine")
        self.skeleton = skeleton
        self.joints = {
            side: {"wrist": idx(f"{side}_wrist"), "tip": idx(f"{side}_index_4")} for side in SIDES
        }
        n_hand = len(np.arange(n)[skeleton.parts["right_hand"]])
        self.per_hand = 3 * n_hand + 4 + 2 + 3 * len(RANGE_WINDOWS)
        self.dim = 2 * 2 * self.per_hand  # both hands, values and their velocities
        self.register_buffer("direction_mean", torch.zeros(n, 3))
        self.register_buffer("direction_std", torch.ones(n, 3))
        self.register_buffer("feature_mean", torch.zeros(self.dim))
        self.register_buffer("feature_std", torch.ones(self.dim))

    def positions(self, motion: torch.Tensor) -> torch.Tensor:
        """Normalised directions ``(B, T, J, 3)`` -> neck-relative positions ``(B, T, J, 3)``
        with template bone lengths."""
        raw = motion * self.direction_std + self.direction_mean
        norm = raw.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        raw = raw * (self.bone_lengths[:, None] / norm)
        return torch.einsum("jk,btkc->btjc", self.positions_from_directions, raw)

    def raw_features(self, motion: torch.Tensor) -> torch.Tensor:
        """Unstandardised features ``(B, T, dim)`` of normalised directions ``(B, T, J, 3)``."""
        pos = self.positions(motion)
        centre = 0.5 * (pos[:, :, self.neck] + pos[:, :, self.spine])  # (B, T, 3)
        values = []
        for side in SIDES:
            j = self.joints[side]
            wrist = pos[:, :, j["wrist"]]  # (B, T, 3)
            local = hand_frame_keypoints(pos, self.skeleton, side)  # (B, T, 21, 3)
            local = local.flatten(2) / self.hand_unit
            offset = (wrist - centre) / self.arm_unit
            tip = pos[:, :, j["tip"]] - wrist
            speed = torch.stack(
                [
                    frame_velocity(wrist).norm(dim=-1) / self.arm_unit,
                    frame_velocity(tip).norm(dim=-1) / self.hand_unit,
                ],
                -1,
            )
            track = rearrange(wrist, "b t c -> b c t") / self.arm_unit
            ranges = [
                F.max_pool1d(track, k, 1, k // 2) + F.max_pool1d(-track, k, 1, k // 2)
                for k in RANGE_WINDOWS
            ]
            values += [
                local,
                offset,
                offset.norm(dim=-1, keepdim=True),
                speed,
                rearrange(torch.cat(ranges, 1), "b c t -> b t c"),
            ]
        x = torch.cat(values, -1)  # (B, T, dim / 2)
        return torch.cat([x, frame_velocity(x)], -1)

    @torch.no_grad()
    def set_normalizer(self, direction_mean: np.ndarray, direction_std: np.ndarray) -> None:
        """Take the motion normaliser (``(J, 3)`` mean and scale) that :meth:`positions`
        undoes; the feature statistics are left as they are."""
        self.direction_mean.copy_(torch.as_tensor(direction_mean, dtype=torch.float32))
        self.direction_std.copy_(torch.as_tensor(direction_std, dtype=torch.float32))

    @torch.no_grad()
    def fit(
        self,
        direction_mean: np.ndarray,
        direction_std: np.ndarray,
        motion: torch.Tensor,
        batch_size: int = 256,
    ) -> None:
        """Take the motion normaliser and standardise the features on training windows.

        Args:
            direction_mean: ``(J, 3)`` mean of the normaliser the motion was normalised with.
            direction_std: ``(J, 3)`` its scale.
            motion: ``(N, T, J, 3)`` normalised training windows.
            batch_size: windows per feature pass.
        """
        self.set_normalizer(direction_mean, direction_std)
        motion = motion.to(self.direction_mean.device)
        parts = [
            self.raw_features(motion[i : i + batch_size]) for i in range(0, len(motion), batch_size)
        ]
        x = torch.cat(parts).flatten(0, 1)  # (N * T, dim)
        self.feature_mean.copy_(x.mean(0))
        # a floor, so nearly constant features (the knuckles in the hand frame) are not blown up
        self.feature_std.copy_(x.std(0).clamp_min(SCALE_FLOOR))

    def forward(self, motion: torch.Tensor) -> torch.Tensor:
        """Standardised features ``(B, T, dim)`` of normalised directions ``(B, T, J, 3)``."""
        return (self.raw_features(motion) - self.feature_mean) / self.feature_std


class LabelRecognizer(nn.Module):
    """Dilated temporal convs over directions, velocities and gesture features -> logits per
    categorical group.

    Args:
        cfg: layer sizes and whether the gesture features are used.
        n_joints: ``J`` joints per frame (the skeleton's, when ``cfg.features``).
        class_counts: ``C_g + 1`` for every categorical group, schema order (see
            :func:`gesturegen.models.apn.categorical_class_counts`).
        skeleton: the kinematic tree of the gesture features.
    """

    def __init__(
        self,
        cfg: RecognizerConfig,
        n_joints: int,
        class_counts: Sequence[int],
        skeleton: Skeleton = UPPER_BODY,
    ) -> None:
        super().__init__()
        if n_joints < 1:
            raise ValueError("n_joints must be >= 1")
        if not class_counts or min(class_counts) < 2:
            raise ValueError("class_counts must list C_g + 1 >= 2 per categorical group")
        if cfg.features and n_joints != skeleton.n_joints:
            raise ValueError(f"gesture features need the {skeleton.n_joints}-joint skeleton")
        self.n_joints = n_joints
        self.class_counts = tuple(int(c) for c in class_counts)
        self.features = GestureFeatures(skeleton) if cfg.features else None
        c = cfg.channels
        extra = self.features.dim if self.features is not None else 0
        self.input_proj = nn.Conv1d(2 * n_joints * 3 + extra, c, 1)
        self.blocks = ResStack1d(
            c,
            cfg.res_channels,
            cfg.n_blocks,
            kernel_size=cfg.kernel_size,
            dilation_growth=2,
            dropout=cfg.dropout,
        )
        self.out_norm = nn.Sequential(nn.LayerNorm(c), Mish(), nn.Dropout(cfg.dropout))
        self.heads = nn.ModuleList(nn.Linear(c, n) for n in self.class_counts)

    def forward(self, motion: torch.Tensor) -> list[torch.Tensor]:
        """Per-frame logits.

        Args:
            motion: ``(B, T, J, 3)`` normalised direction vectors.

        Returns:
            One ``(B, T, C_g + 1)`` logits tensor per categorical group (schema order).
        """
        if motion.ndim != 4 or motion.shape[2:] != (self.n_joints, 3):
            raise ValueError(
                f"motion must be (B, T, {self.n_joints}, 3), got {tuple(motion.shape)}"
            )
        x = torch.cat([motion, frame_velocity(motion)], dim=-1)  # (B, T, J, 6)
        x = rearrange(x, "b t j c -> b t (j c)")
        if self.features is not None:
            x = torch.cat([x, self.features(motion)], dim=-1)  # (B, T, 6J + dim)
        x = self.blocks(self.input_proj(rearrange(x, "b t f -> b f t")))
        x = self.out_norm(rearrange(x, "b c t -> b t c"))
        return [head(x) for head in self.heads]

    @torch.no_grad()
    def predict(self, motion: torch.Tensor) -> torch.Tensor:
        """Most likely class per group and frame (call ``eval()`` first for dropout-free output).

        Args:
            motion: ``(B, T, J, 3)``.

        Returns:
            ``(B, G_cat, T)`` int64 class ids ``0..C_g`` (``G_cat = len(class_counts)``).
        """
        return torch.stack([lg.argmax(dim=-1) for lg in self(motion)], dim=1)
