"""``RandomShift``: DrQ's image augmentation (Kostrikov, Yarats and Fergus 2021, "Image
Augmentation Is All You Need: Regularizing Deep Reinforcement Learning from Pixels"), a random
translation of every image of a batch by up to ``pad`` pixels, its border repeated.

An image branch that sees each scene at a few offsets cannot key on where exactly a pixel lies:
it learns what a car looks like, not where one car stood in one transition, and a replay buffer
of the same few hundred intersections goes further. The shift applies in training mode only
(SB3 puts the policy in it for gradient steps and out of it to act, and keeps the target
network out of it), so acting, evaluating and the saved policy see the images as they are.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


class RandomShift(nn.Module):
    """Shift each (C, H, W) image of a float batch by its own random whole number of pixels,
    from ``-pad`` to ``pad`` along each axis, filling the border with its edge pixels; in
    training mode only, and not at all with ``pad=0``."""

    def __init__(self, pad: int) -> None:
        if isinstance(pad, bool) or not isinstance(pad, int) or pad < 0:
            raise ValueError(f"image_shift={pad!r}: expected a whole number of pixels >= 0")
        super().__init__()
        self.pad = pad

    def extra_repr(self) -> str:
        return f"pad={self.pad}"

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if not self.training or self.pad == 0:
            return images
        height, width = images.shape[-2:]
        padded = F.pad(images, (self.pad,) * 4, mode="replicate")
        offsets = torch.randint(0, 2 * self.pad + 1, (len(images), 2)).tolist()
        # one slice per image: a third of the time of one gather over the batch, and contiguous
        return torch.stack([image[:, top:top + height, left:left + width]
                            for image, (top, left) in zip(padded, offsets, strict=True)])
