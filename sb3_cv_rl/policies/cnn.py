"""The image branches of :class:`~sb3_cv_rl.policies.MultiSensorExtractor`.

Each builder maps a number of input channels to a convolutional body: an ``nn.Module`` from
(N, C, H, W) floats to (N, F) features. The extractor sizes the linear layer after it with a
dummy forward pass, so a body never needs to know the image size.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


class PoolTo(nn.AdaptiveAvgPool2d):
    """``AdaptiveAvgPool2d(size)`` that passes an input already ``size`` x ``size`` through
    unchanged. Averaging each cell on its own gives the same values, but torch's adaptive
    pooling kernel takes its general path for it: at 64 pixels the small branch's
    convolutions end at 6 x 6, where pooling them cost about a tenth of a driving gradient step."""

    def forward(self, input: torch.Tensor) -> torch.Tensor:
        if input.shape[-2:] == (self.output_size,) * 2:
            return input
        return super().forward(input)


def nature_cnn(n_input_channels: int) -> nn.Module:
    """SB3's ``NatureCNN`` layers (Mnih et al. 2015): Conv 8/4 -> 32, 4/2 -> 64, 3/1 -> 64.
    Needs images of at least 36 x 36 pixels."""
    return nn.Sequential(
        nn.Conv2d(n_input_channels, 32, kernel_size=8, stride=4),
        nn.ReLU(),
        nn.Conv2d(32, 64, kernel_size=4, stride=2),
        nn.ReLU(),
        nn.Conv2d(64, 64, kernel_size=3, stride=1),
        nn.ReLU(),
        nn.Flatten(),
    )


def book_cnn(n_input_channels: int) -> nn.Module:
    """The book's driving branch (Conv 8/4 -> 32, 4/2 -> 64, 3/1 -> 128, average pooling) with
    the ReLUs its code leaves out. Adaptive pooling to 4 x 4 makes it take any image from 36
    pixels up (at 64 pixels the convolutions already end at 4 x 4)."""
    return nn.Sequential(
        nn.Conv2d(n_input_channels, 32, kernel_size=8, stride=4),
        nn.ReLU(),
        nn.Conv2d(32, 64, kernel_size=4, stride=2),
        nn.ReLU(),
        nn.Conv2d(64, 128, kernel_size=3, stride=1),
        nn.ReLU(),
        PoolTo(4),
        nn.Flatten(),
    )


def small_cnn(n_input_channels: int) -> nn.Module:
    """A cheap branch for CPU training: Conv 8/4 -> 16, 4/2 -> 32, then adaptive pooling to
    6 x 6 (1,152 features): about a third of NatureCNN's multiply-adds at 64 pixels. Needs
    images of at least 20 x 20 pixels."""
    return nn.Sequential(
        nn.Conv2d(n_input_channels, 16, kernel_size=8, stride=4),
        nn.ReLU(),
        nn.Conv2d(16, 32, kernel_size=4, stride=2),
        nn.ReLU(),
        PoolTo(6),
        nn.Flatten(),
    )


#: ``cnn=`` names and their builders.
CNN_BODIES: dict[str, Callable[[int], nn.Module]] = {
    "nature": nature_cnn,
    "book": book_cnn,
    "small": small_cnn,
}

#: Width of the linear layer after each named body when ``cnn_output_dim`` is not given.
CNN_OUTPUT_DIMS = {"nature": 256, "book": 512, "small": 128}
DEFAULT_CUSTOM_OUTPUT_DIM = 256
