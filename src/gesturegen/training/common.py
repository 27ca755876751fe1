"""Pieces every stage shares: optimisers, frozen-module loading, the normaliser as tensors."""

from __future__ import annotations

import torch

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig, StageConfig
from gesturegen.errors import UserError
from gesturegen.models import builders
from gesturegen.models.builders import ModelDims


def make_optimizer(params, cfg: StageConfig) -> torch.optim.Optimizer:
    """AdamW with the stage's learning rate, betas and weight decay."""
    params = [p for p in params if p.requires_grad]
    return torch.optim.AdamW(
        params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay
    )


def clip_and_step(fabric, optimizer, modules, max_norm: float) -> None:
    if max_norm > 0:
        for m in modules:
            fabric.clip_gradients(m, optimizer, max_norm=max_norm, error_if_nonfinite=False)
    optimizer.step()


def load_frozen(run: RunDir, cfg: ExperimentConfig, dims: ModelDims, stage: str):
    """Codec, audio codec and label predictor from earlier stages, frozen.

    Returns ``(codec, audio_codec | None, label_predictor | None)`` as needed by ``stage``.
    Raises UserError naming the missing stage output.
    """
    if not run.has_weights("codec"):
        raise UserError(f"{run.weights_path('codec')}: missing; stage '{stage}' needs the codec "
                        "stage first (gesturegen train RUN --data DATA --stage codec)")  # fmt: skip
    codec = builders.build_codec(cfg, dims)
    run.load_weights("codec", codec)
    codec.freeze()
    audio_codec = None
    if stage == "generator" and cfg.model.use_audio_codec:
        if not run.has_weights("audio_codec"):
            raise UserError(f"{run.weights_path('audio_codec')}: missing; run the codec stage "
                            "(or set model.use_audio_codec=false)")  # fmt: skip
        audio_codec = builders.build_audio_codec(cfg, dims)
        run.load_weights("audio_codec", audio_codec)
        audio_codec.freeze()
    predictor = None
    if stage == "generator" and cfg.model.use_label_predictor:
        if not run.has_weights("label_predictor"):
            raise UserError(f"{run.weights_path('label_predictor')}: missing; run the apn stage "
                            "(or set model.use_label_predictor=false)")  # fmt: skip
        predictor = builders.build_label_predictor(cfg, dims, codec)
        run.load_weights("label_predictor", predictor)
        predictor.freeze()
    return codec, audio_codec, predictor


class Denormalizer(torch.nn.Module):
    """``x * std + mean`` over ``(..., J, 3)`` with the dataset normaliser as buffers."""

    def __init__(self, mean, std):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32), persistent=False)
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean
