"""Reconstruction losses in model space and in position space (pure functions).

Motion tensors are ``(..., T, J, 3)``: time is the third axis from the end, joints the second.
Every loss is mean-reduced to a scalar; weights live in :class:`gesturegen.config.LossConfig`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F

from gesturegen.modules.kinematics import directions_to_positions_torch, hand_frame_keypoints
from gesturegen.skeleton import Skeleton, hand_length

_TIME = -3


def huber(x: torch.Tensor, y: torch.Tensor, delta: float = 0.1) -> torch.Tensor:
    """``smooth_l1(x / delta, y / delta) * delta``, mean over all elements (the reference Huber).

    Quadratic ``0.5 * d^2 / delta`` for ``|d| < delta``, linear ``|d| - delta / 2`` beyond.
    """
    return F.smooth_l1_loss(x / delta, y / delta) * delta


def joint_huber(
    pred: torch.Tensor,
    target: torch.Tensor,
    parts: dict[str, slice],
    hand_weight: float = 4.0,
    delta: float = 0.1,
) -> torch.Tensor:
    """Body Huber + ``hand_weight`` * (left-hand Huber + right-hand Huber).

    Args:
        pred, target: ``(..., J, 3)``.
        parts: joint slices with keys ``body``, ``left_hand``, ``right_hand``
            (``Skeleton.parts``).
    """

    def part(name: str) -> torch.Tensor:
        s = parts[name]
        return huber(pred[..., s, :], target[..., s, :], delta)

    return part("body") + hand_weight * (part("left_hand") + part("right_hand"))


def velocity_loss(pred: torch.Tensor, target: torch.Tensor, delta: float = 0.1) -> torch.Tensor:
    """Huber between signed first differences over time of ``(..., T, J, 3)`` tensors."""
    return huber(torch.diff(pred, dim=_TIME), torch.diff(target, dim=_TIME), delta)


def acceleration_loss(pred: torch.Tensor, target: torch.Tensor, delta: float = 0.1) -> torch.Tensor:
    """Huber between second differences over time of ``(..., T, J, 3)`` tensors."""
    return huber(torch.diff(pred, n=2, dim=_TIME), torch.diff(target, n=2, dim=_TIME), delta)


def codec_loss(
    recon: torch.Tensor,
    target: torch.Tensor,
    commit: torch.Tensor,
    commitment_weight: float,
    parts: dict[str, slice],
    hand_weight: float = 4.0,
    delta: float = 0.1,
) -> torch.Tensor:
    """Motion-codec objective: :func:`joint_huber` ``+ commitment_weight * commit``.

    Args:
        recon, target: ``(B, T, J, 3)``.
        commit: scalar commitment loss from the quantisers.
    """
    return joint_huber(recon, target, parts, hand_weight, delta) + commitment_weight * commit


def position_losses(
    pred_dirs: torch.Tensor,
    target_dirs: torch.Tensor,
    denorm: Callable[[torch.Tensor], torch.Tensor],
    skeleton: Skeleton,
    delta: float = 0.1,
    bone_reference: str = "template",
) -> dict[str, torch.Tensor]:
    """Losses on positions rebuilt from direction vectors over the skeleton tree.

    Args:
        pred_dirs, target_dirs: ``(..., J, 3)`` model-space (normalised) direction vectors.
        denorm: maps model space back to raw child - parent vectors (e.g. ``x * std + mean``).
        skeleton: the kinematic tree (parents, template bone lengths, part slices).
        delta: Huber threshold.
        bone_reference: ``"template"`` compares predicted bone lengths with
            ``skeleton.bone_lengths``; ``"target"`` with the target's lengths.

    Returns:
        ``position`` (Huber on joint positions), ``bone_length`` (Huber on the lengths of all
        non-root bones), ``lr_distance`` (Huber on the left - right offsets of elbows and
        wrists), ``hand_distance`` (Huber on the left - right offsets of matching hand
        keypoints).
    """
    raw_p, raw_t = denorm(pred_dirs), denorm(target_dirs)
    parents = skeleton.parents
    pos_p = directions_to_positions_torch(raw_p, parents)
    pos_t = directions_to_positions_torch(raw_t, parents)

    bones = torch.as_tensor((parents >= 0).nonzero()[0], device=raw_p.device)
    len_p = raw_p.index_select(-2, bones).norm(dim=-1)
    if bone_reference == "template":
        ref = torch.as_tensor(skeleton.bone_lengths, dtype=len_p.dtype, device=len_p.device)
        len_t = ref[bones].expand_as(len_p)
    elif bone_reference == "target":
        len_t = raw_t.index_select(-2, bones).norm(dim=-1)
    else:
        raise ValueError(f"bone_reference must be 'template' or 'target', got {bone_reference!r}")

    def offsets(pos: torch.Tensor, left: Sequence[int], right: Sequence[int]) -> torch.Tensor:
        return pos[..., list(left), :] - pos[..., list(right), :]

    lr_l = [skeleton.index(f"left_{n}") for n in ("elbow", "wrist")]
    lr_r = [skeleton.index(f"right_{n}") for n in ("elbow", "wrist")]
    lh, rh = skeleton.parts["left_hand"], skeleton.parts["right_hand"]
    hand_l, hand_r = range(lh.start, lh.stop), range(rh.start, rh.stop)
    return {
        "position": huber(pos_p, pos_t, delta),
        "bone_length": huber(len_p, len_t, delta),
        "lr_distance": huber(offsets(pos_p, lr_l, lr_r), offsets(pos_t, lr_l, lr_r), delta),
        "hand_distance": huber(
            offsets(pos_p, hand_l, hand_r), offsets(pos_t, hand_l, hand_r), delta
        ),
    }


def spectral_loss(
    recon: torch.Tensor,
    target: torch.Tensor,
    fft_sizes: Sequence[int] = (128, 512, 2048),
    eps: float = 1e-5,
) -> torch.Tensor:
    """Multi-resolution STFT loss for waveforms ``(B, S)``.

    For each FFT size (hop = size // 4, Hann window): L1 between log magnitudes plus the
    spectral convergence ``||M_t - M_r||_F / ||M_t||_F``; averaged over the sizes. Sizes larger
    than ``S`` are skipped (if all are, 0 is returned with a gradient).
    """
    terms = []
    for n in fft_sizes:
        if n > recon.shape[-1]:
            continue
        win = torch.hann_window(n, device=recon.device, dtype=recon.dtype)
        kw = dict(n_fft=n, hop_length=n // 4, window=win, return_complex=True)
        mr = torch.stft(recon, **kw).abs()
        mt = torch.stft(target, **kw).abs()
        log_l1 = F.l1_loss(torch.log(mr + eps), torch.log(mt + eps))
        sc = torch.linalg.norm(mt - mr) / torch.linalg.norm(mt).clamp_min(eps)
        terms.append(log_l1 + sc)
    if not terms:
        return recon.sum() * 0.0
    return torch.stack(terms).mean()


def hand_shape_loss(
    pred_dirs: torch.Tensor,
    target_dirs: torch.Tensor,
    denorm: Callable[[torch.Tensor], torch.Tensor],
    skeleton: Skeleton,
    delta: float = 0.1,
) -> torch.Tensor:
    """Huber on each hand's keypoints in the hand's own frame, in hand units.

    The direction-space terms compare finger directions in the body frame, so a forearm that
    points elsewhere than the target's makes every finger wrong and drowns what the hand
    shape adds; here both hands are compared in their own frames
    (:func:`~gesturegen.modules.kinematics.hand_frame_keypoints`), i.e. the shape alone.
    Positions are rebuilt with the template bone lengths.

    Args:
        pred_dirs, target_dirs: ``(..., J, 3)`` model-space (normalised) direction vectors.
        denorm: maps model space back to raw child - parent vectors.
        skeleton: the kinematic tree; its parts ``left_hand`` / ``right_hand`` and joints
            ``{side}_wrist``, ``{side}_middle_1``, ``{side}_index_1``, ``{side}_pinky_1``.
        delta: Huber threshold (hand units: template wrist to middle fingertip).

    Returns:
        Scalar: the mean over both hands.
    """
    lengths = torch.as_tensor(skeleton.bone_lengths, dtype=pred_dirs.dtype, device=pred_dirs.device)

    def shapes(dirs: torch.Tensor) -> list[torch.Tensor]:
        raw = denorm(dirs)
        raw = raw * (lengths[:, None] / raw.norm(dim=-1, keepdim=True).clamp_min(1e-8))
        pos = directions_to_positions_torch(raw, skeleton.parents)
        return [hand_frame_keypoints(pos, skeleton, side) for side in ("left", "right")]

    unit = hand_length(skeleton)
    terms = [
        huber(p / unit, t / unit, delta) for p, t in zip(shapes(pred_dirs), shapes(target_dirs))
    ]
    return torch.stack(terms).mean()
