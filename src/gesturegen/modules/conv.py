"""Residual 1-D convolution blocks (no normalisation layers, safe for double backward).

Shapes follow ``nn.Conv1d``: ``(N, C, L)``. Every block keeps the length ``L`` ("same"
padding) and the channel count ``C``.
"""

from __future__ import annotations

import torch
from torch import nn

from gesturegen.modules.activations import ActivationFactory, Mish


class ResBlock1d(nn.Module):
    """Pre-activation residual block ``x + conv1x1(act(conv_k(act(x))))``.

    The VQ-VAE-2 residual layout in one dimension; optionally dilated. It holds no norm layer,
    so it works inside a WGAN critic whose penalty needs a double backward.

    Args:
        channels: input and output channels ``C``.
        hidden: channels of the inner convolution.
        kernel_size: odd kernel of the inner convolution.
        dilation: dilation of the inner convolution.
        dropout: dropout applied to the inner activation.
        activation: factory of the two activations (:class:`~gesturegen.modules.activations.Mish`; the critic passes
            :class:`~gesturegen.modules.activations.StableMish`).
    """

    def __init__(
        self,
        channels: int,
        hidden: int,
        kernel_size: int = 3,
        dilation: int = 1,
        dropout: float = 0.0,
        activation: ActivationFactory = Mish,
    ) -> None:
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd, got {kernel_size}")
        pad = dilation * (kernel_size - 1) // 2
        self.net = nn.Sequential(
            activation(),
            nn.Conv1d(channels, hidden, kernel_size, padding=pad, dilation=dilation),
            activation(),
            nn.Dropout(dropout),
            nn.Conv1d(hidden, channels, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, C, L) -> (N, C, L)``."""
        return x + self.net(x)


class ResStack1d(nn.Sequential):
    """``n_blocks`` :class:`ResBlock1d` in a row, dilations ``dilation_growth ** i``.

    Args:
        channels: channels ``C`` kept through the stack.
        hidden: inner channels of each block.
        n_blocks: number of blocks (0 gives the identity).
        kernel_size: odd kernel size.
        dilation_growth: 1 for plain blocks, 2 for a doubling receptive field.
        dropout: inner dropout of every block.
        activation: factory of every block's activations (default :class:`~gesturegen.modules.activations.Mish`).
    """

    def __init__(
        self,
        channels: int,
        hidden: int,
        n_blocks: int,
        kernel_size: int = 3,
        dilation_growth: int = 1,
        dropout: float = 0.0,
        activation: ActivationFactory = Mish,
    ) -> None:
        super().__init__(
            *[
                ResBlock1d(channels, hidden, kernel_size, dilation_growth**i, dropout, activation)
                for i in range(n_blocks)
            ]
        )
