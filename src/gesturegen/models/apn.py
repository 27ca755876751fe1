"""LabelPredictor (the paper's aPN): label groups of the seed frames from VQ_G code ids.

The seed frames' code ids (``seed_windows`` codec windows, each ``[top ids, bottom ids]``) are
embedded with **separate** tables for the top and bottom codebooks, plus a learned embedding
of the id's slot inside its window and of the window index. A bidirectional GRU reads the
``seed_windows * tokens_per_window`` long sequence; its last states and mean output form a
summary, a shared MLP trunk follows, and one linear head per categorical group gives logits for
every seed frame ``(B, M, C_g + 1)`` (class 0 = "none"). An occurrence head regresses the
``entity_occurrence`` ramp per seed frame, squashed to ``[0, 1]``.

Heads return logits: the loss applies ``cross_entropy`` once (no softmax before it).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from gesturegen.config import APNConfig
from gesturegen.labels import LabelSchema, load_schema
from gesturegen.models.outputs import LabelPredictorOutput
from gesturegen.modules.activations import Mish
from gesturegen.modules.recurrent import FastGRU


class LabelPredictor(nn.Module):
    """GRU over seed-frame code ids -> per-group class logits and occurrence per seed frame.

    Args:
        cfg: layer sizes.
        codec_vocab: codebook size of the motion codec (ids ``0..codec_vocab-1``).
        tokens_per_window: ``top_tokens + bottom_tokens`` of the codec.
        seed_windows: codec windows covering the seed, ``seed_frames // codec window`` (>= 1).
        seed_frames: ``M``, frames whose labels are predicted.
        class_counts: ``C_g + 1`` for every categorical group, schema order.

    Attributes:
        prob_dim: ``sum(class_counts)``, width of :meth:`probabilities`.
    """

    def __init__(
        self,
        cfg: APNConfig,
        codec_vocab: int,
        tokens_per_window: int,
        seed_windows: int,
        seed_frames: int,
        class_counts: Sequence[int],
    ) -> None:
        super().__init__()
        if seed_windows < 1 or seed_frames < 1:
            raise ValueError("seed_windows and seed_frames must be >= 1")
        if not class_counts or min(class_counts) < 2:
            raise ValueError("class_counts must list C_g + 1 >= 2 per categorical group")
        self.codec_vocab = codec_vocab
        self.tokens_per_window = tokens_per_window
        self.seed_windows = seed_windows
        self.seed_frames = seed_frames
        self.class_counts = tuple(int(c) for c in class_counts)
        self.prob_dim = sum(self.class_counts)
        self._frozen = False
        e, h = cfg.embed_dim, cfg.hidden
        self.top_embed = nn.Embedding(codec_vocab, e)
        self.bottom_embed = nn.Embedding(codec_vocab, e)
        self.slot_embed = nn.Embedding(tokens_per_window, e)
        self.window_embed = nn.Embedding(seed_windows, e)
        self.embed_dropout = nn.Dropout(cfg.dropout)
        self.gru = nn.GRU(
            e,
            h,
            num_layers=cfg.layers,
            batch_first=True,
            bidirectional=True,
            dropout=cfg.dropout if cfg.layers > 1 else 0.0,
        )
        self._fast_gru = FastGRU(self.gru)  # under inference_mode (the generator's infer)
        self.trunk = nn.Sequential(
            nn.LayerNorm(4 * h),
            nn.Dropout(cfg.dropout),
            nn.Linear(4 * h, cfg.head_hidden),
            Mish(),
            nn.LayerNorm(cfg.head_hidden),
            nn.Dropout(cfg.dropout),
        )
        self.heads = nn.ModuleList(
            nn.Linear(cfg.head_hidden, seed_frames * c) for c in self.class_counts
        )
        self.occurrence_head = nn.Linear(cfg.head_hidden, seed_frames)

    # ----------------------------------------------------------------- freezing
    @property
    def frozen(self) -> bool:
        return self._frozen

    def freeze(self) -> LabelPredictor:
        """Eval mode for good (dropout off) and no gradients."""
        self._frozen = True
        self.requires_grad_(False)
        return self.train(False)

    def train(self, mode: bool = True) -> LabelPredictor:
        """Like ``nn.Module.train``, but a frozen predictor always stays in eval mode."""
        return super().train(mode and not self._frozen)

    # ---------------------------------------------------------------- public API
    def forward(self, top_ids: torch.Tensor, bottom_ids: torch.Tensor) -> LabelPredictorOutput:
        """Predict the labels of the seed frames.

        Args:
            top_ids: ``(B, seed_windows, top_tokens)`` int64 codec top ids.
            bottom_ids: ``(B, seed_windows, bottom_tokens)`` int64 codec bottom ids.

        Returns:
            :class:`LabelPredictorOutput`: logits ``(B, M, C_g + 1)`` per categorical group and
            occurrence ``(B, M)`` in ``[0, 1]``.
        """
        if top_ids.ndim != 3 or bottom_ids.ndim != 3:
            raise ValueError("top_ids and bottom_ids must be (B, seed_windows, tokens)")
        b, w, kt = top_ids.shape
        if w != self.seed_windows or bottom_ids.shape[:2] != (b, w):
            raise ValueError(
                f"expected {self.seed_windows} seed windows, got top {tuple(top_ids.shape)} "
                f"and bottom {tuple(bottom_ids.shape)}"
            )
        if kt + bottom_ids.shape[2] != self.tokens_per_window:
            raise ValueError(
                f"top + bottom tokens must be {self.tokens_per_window}, got "
                f"{kt} + {bottom_ids.shape[2]}"
            )
        dev = top_ids.device
        x = torch.cat([self.top_embed(top_ids), self.bottom_embed(bottom_ids)], dim=2)
        x = x + self.slot_embed(torch.arange(self.tokens_per_window, device=dev))
        x = x + self.window_embed(torch.arange(w, device=dev)).unsqueeze(1)
        x = self.embed_dropout(x.flatten(1, 2))  # (B, w * tokens, E)
        run = self._fast_gru if torch.is_inference_mode_enabled() else self.gru
        out, h_n = run(x)  # (B, L, 2H), (layers * 2, B, H)
        summary = torch.cat([h_n[-2], h_n[-1], out.mean(dim=1)], dim=-1)  # (B, 4H)
        z = self.trunk(summary)
        m = self.seed_frames
        logits = [head(z).view(b, m, c) for head, c in zip(self.heads, self.class_counts)]
        occurrence = torch.sigmoid(self.occurrence_head(z))
        return LabelPredictorOutput(logits=logits, occurrence=occurrence)

    def probabilities(self, top_ids: torch.Tensor, bottom_ids: torch.Tensor) -> torch.Tensor:
        """Class probabilities ``(B, M, prob_dim)``: softmax per group, concatenated."""
        out = self(top_ids, bottom_ids)
        return torch.cat([lg.softmax(dim=-1) for lg in out.logits], dim=-1)


def categorical_class_counts(schema: LabelSchema | None = None) -> tuple[int, ...]:
    """``C_g + 1`` per categorical group of the label schema (default: the packaged one)."""
    schema = load_schema() if schema is None else schema
    return tuple(g.n_classes + 1 for g in schema.categorical_groups)
