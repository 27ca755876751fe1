"""Pieces every stage shares: optimisers, frozen-module loading, the normaliser as tensors."""

from __future__ import annotations

import logging

import torch
import torch.nn.functional as F

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig, StageConfig
from gesturegen.errors import UserError
from gesturegen.models import builders
from gesturegen.models.builders import ModelDims

log = logging.getLogger(__name__)


def make_optimizer(params, cfg: StageConfig) -> torch.optim.Optimizer:
    """AdamW with the stage's learning rate, betas and weight decay."""
    params = [p for p in params if p.requires_grad]
    return torch.optim.AdamW(
        params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay
    )


def clip_and_step(fabric, optimizer, modules, max_norm: float) -> bool:
    """Clip the gradient norm of each module to ``max_norm`` (0 = off), then step.

    A non-finite gradient (an overflow in some backward) skips the update: the gradients are
    dropped and the weights stay finite. Under DDP the gradients are already all-reduced, so
    every rank takes the same decision.

    Returns:
        True when the optimiser stepped, False when the update was skipped.
    """
    finite = True
    for m in modules:
        if max_norm > 0:
            norm = fabric.clip_gradients(m, optimizer, max_norm=max_norm, error_if_nonfinite=False)
        else:
            grads = [p.grad.detach().norm() for p in m.parameters() if p.grad is not None]
            norm = torch.stack(grads).norm() if grads else torch.zeros(())
        finite = finite and bool(torch.isfinite(norm))
    if not finite:
        optimizer.zero_grad(set_to_none=True)
        _SKIPPED[0] += 1
        n = _SKIPPED[0]
        if n & (n - 1) == 0:  # 1st, 2nd, 4th, 8th, ... skip
            log.warning("non-finite gradient: optimiser step skipped (%d so far)", n)
        return False
    optimizer.step()
    return True


_SKIPPED = [0]  # updates skipped for non-finite gradients in this process


def load_frozen(run: RunDir, cfg: ExperimentConfig, dims: ModelDims, stage: str):
    """Codec, audio codec and label predictor from earlier stages, frozen.

    Returns ``(codec, audio_codec | None, apn | None)`` as needed by ``stage``.
    Raises UserError naming the missing stage output.
    """

    def frozen(name: str, build, hint: str):
        if not run.has_weights(name):
            raise UserError(f"{run.weights_path(name)}: missing; {hint}")
        module = build()
        run.load_weights(name, module)
        module.freeze()
        return module

    codec = frozen(
        "codec",
        lambda: builders.build_codec(cfg, dims),
        f"stage '{stage}' needs the codec stage first "
        "(gesturegen train RUN --data DATA --stage codec)",
    )
    audio_codec = predictor = None
    if stage == "generator" and cfg.generator.use_audio_codec:
        audio_codec = frozen(
            "audio_codec",
            lambda: builders.build_audio_codec(cfg, dims),
            "run the codec stage (or set generator.use_audio_codec=false)",
        )
    if stage == "generator" and cfg.generator.use_apn:
        predictor = frozen(
            "apn",
            lambda: builders.build_apn(cfg, dims, codec),
            "run the apn stage (or set generator.use_apn=false)",
        )
    return codec, audio_codec, predictor


class SafeMish(torch.nn.Module):
    """Mish written as ``x * tanh(softplus(x))``: the values of ``nn.Mish`` (shape-preserving,
    any ``(...)`` tensor), with finite second derivatives for large inputs."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.tanh(F.softplus(x))


def with_safe_mish(module: torch.nn.Module) -> int:
    """Replace every ``nn.Mish`` inside ``module`` by :class:`SafeMish`, in place.

    Workaround for the critic: the double backward of PyTorch's fused Mish returns NaN for
    inputs above about 88 (``exp`` overflows), and the WGAN-div penalty differentiates the
    critic twice. Once the critic's activations grow that large every critic update has a NaN
    gradient (skipped by :func:`clip_and_step`), the critic stops learning and the generator
    drifts against a frozen critic. No parameters change, so weights load either way.

    Returns:
        How many modules were replaced.
    """
    count = 0
    for parent in module.modules():
        for name, child in list(parent.named_children()):
            if isinstance(child, torch.nn.Mish):
                setattr(parent, name, SafeMish())
                count += 1
    return count


class Denormalizer(torch.nn.Module):
    """``x * std + mean`` over ``(..., J, 3)`` with the dataset normaliser as buffers."""

    def __init__(self, mean, std):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32), persistent=False)
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean
