"""Runs of frames in per-frame label tables: where each frame's run starts and ends.

Shapes: B batch, T frames. The finger head's ramp and the arm head's hold and progress read
them (``models/finger_head.py``, ``models/arm_head.py``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def run_bounds(mask: Tensor) -> tuple[Tensor, Tensor]:
    """``(B, T)`` first and last frame of the run of ``True`` in ``mask (B, T)`` that holds
    each frame (meaningless where ``mask`` is False)."""
    b, t = mask.shape
    idx = torch.arange(t, device=mask.device).expand(b, t)
    before = F.pad(mask, (1, 0))[:, :-1]
    after = F.pad(mask, (0, 1))[:, 1:]
    start = torch.where(mask & ~before, idx, -1).cummax(1).values
    end = torch.where(mask & ~after, idx, t).flip(1).cummin(1).values.flip(1)
    return start, end


def equal_runs(ids: Tensor) -> tuple[Tensor, Tensor]:
    """``(B, T)`` first and last frame of the run of equal values in ``ids (B, T)`` that holds
    each frame (every frame belongs to one)."""
    b, t = ids.shape
    idx = torch.arange(t, device=ids.device).expand(b, t)
    first = torch.ones_like(ids, dtype=torch.bool)
    first[:, 1:] = ids[:, 1:] != ids[:, :-1]
    last = torch.ones_like(ids, dtype=torch.bool)
    last[:, :-1] = ids[:, :-1] != ids[:, 1:]
    start = torch.where(first, idx, 0).cummax(1).values
    end = torch.where(last, idx, t - 1).flip(1).cummin(1).values.flip(1)
    return start, end


def run_progress(ids: Tensor) -> Tensor:
    """``(B, T)`` how far into its run of equal values of ``ids (B, T)`` each frame is: 0 at
    the run's first frame, 1 at its last (0 for a one-frame run and where ``ids`` < 0)."""
    start, end = equal_runs(ids)
    idx = torch.arange(ids.shape[1], device=ids.device).expand_as(ids)
    p = (idx - start).float() / (end - start).clamp_min(1).float()
    return torch.where(ids >= 0, p, torch.zeros_like(p))
