"""RandomShift (DrQ's augmentation) and the extractors' image_shift: a shifted copy of each
image in training mode, the images as they are otherwise, and no change to the saved weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from torch.nn import functional as F

from sb3_cv_rl.policies import ImageExtractor, MultiSensorExtractor
from sb3_cv_rl.policies.augmentation import RandomShift

SPACE = spaces.Dict({
    "camera": spaces.Box(0, 255, (32, 32, 3), np.uint8),
    "state": spaces.Box(-1.0, 1.0, (4,), np.float32),
})


def test_each_image_is_its_padded_self_cropped_at_an_offset_within_the_pad():
    torch.manual_seed(0)
    images = torch.rand(64, 3, 12, 10)
    shifted = RandomShift(2)(images)
    assert shifted.shape == images.shape
    padded = F.pad(images, (2, 2, 2, 2), mode="replicate")
    offsets = []
    for padded_image, out in zip(padded, shifted, strict=True):
        matches = [(dy, dx) for dy in range(5) for dx in range(5)
                   if torch.equal(out, padded_image[:, dy:dy + 12, dx:dx + 10])]
        assert matches, "an output that is no crop of the padded image"
        offsets.append(matches[0])
    assert len(set(offsets)) > 10  # every image its own offset, not one for the batch
    assert any(offset != (2, 2) for offset in offsets)  # (2, 2) is the image itself


def test_no_shift_in_eval_mode_or_with_no_pad():
    images = torch.rand(8, 3, 12, 12)
    assert torch.equal(RandomShift(4).eval()(images), images)
    assert torch.equal(RandomShift(0)(images), images)


@pytest.mark.parametrize("pad", [-1, 1.5, True, "4"])
def test_a_bad_pad_is_refused(pad):
    with pytest.raises(ValueError, match="image_shift="):
        RandomShift(pad)


def observations(batch: int = 16) -> dict[str, torch.Tensor]:
    samples = [SPACE.sample() for _ in range(batch)]
    return {"camera": torch.as_tensor(np.stack([s["camera"] for s in samples])).float() / 255,
            "state": torch.as_tensor(np.stack([s["state"] for s in samples]))}


def test_the_extractor_shifts_its_images_in_training_only_and_keeps_the_same_weights():
    torch.manual_seed(0)
    plain = MultiSensorExtractor(SPACE, cnn="small")
    shifting = MultiSensorExtractor(SPACE, cnn="small", image_shift=3)
    shifting.load_state_dict(plain.state_dict())  # the same parameters: zips of either load in the other
    obs = observations()
    with torch.no_grad():
        expected = plain.eval()(obs)
        assert torch.equal(shifting.eval()(obs), expected)
        assert not torch.allclose(shifting.train()(obs), expected)


def test_the_image_extractor_takes_the_shift_too():
    space = spaces.Box(0, 255, (4, 40, 40), np.uint8)
    extractor = ImageExtractor(space, cnn="small", image_shift=2)
    images = torch.as_tensor(np.stack([space.sample() for _ in range(8)])).float() / 255
    with torch.no_grad():
        assert not torch.allclose(extractor.train()(images), extractor.eval()(images))
        assert torch.equal(extractor(images), extractor(images))
