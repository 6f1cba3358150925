"""``MultiSensorExtractor``: one branch per observation key of a Dict, fused by concatenation
or by a sum, for any SB3 algorithm (``MultiInputPolicy``); ``ImageExtractor``: one such image
branch for a plain image observation (``CnnPolicy``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import (
    get_flattened_obs_dim,
    is_image_space,
    is_image_space_channels_first,
)
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_cv_rl.policies.augmentation import RandomShift
from sb3_cv_rl.policies.cnn import CNN_BODIES, CNN_OUTPUT_DIMS, DEFAULT_CUSTOM_OUTPUT_DIM

FUSIONS = ("concat", "sum")
VECTOR_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)

CnnChoice = str | type[nn.Module]


class ImageBranch(nn.Module):
    """A CNN body, then ``Linear`` + ReLU to ``output_dim`` features; channel-last images are
    turned channel-first on the way in, and in training mode shifted by up to ``shift`` pixels
    (:class:`~sb3_cv_rl.policies.augmentation.RandomShift`)."""

    def __init__(self, body: nn.Module, space: spaces.Box, output_dim: int, channels_first: bool,
                 shift: int = 0) -> None:
        super().__init__()
        self.channels_first = channels_first
        self.shift = RandomShift(shift)
        self.body = body
        with torch.no_grad():
            sample = torch.as_tensor(space.sample()[None]).float()
            n_flatten = self.body(self._to_channels_first(sample)).reshape(1, -1).shape[1]
        self.head = nn.Sequential(nn.Linear(n_flatten, output_dim), nn.ReLU())

    def _to_channels_first(self, images: torch.Tensor) -> torch.Tensor:
        return images if self.channels_first else images.permute(0, 3, 1, 2)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        features = self.body(self.shift(self._to_channels_first(images)))
        return self.head(features.reshape(features.shape[0], -1))


class VectorBranch(nn.Sequential):
    """An MLP over a flattened vector key (one-hot for Discrete, as SB3's ``preprocess_obs``
    gives it): ``Linear`` + ReLU per hidden width, then ``Linear`` + ReLU to ``output_dim``."""

    def __init__(self, input_dim: int, hidden: Sequence[int], output_dim: int) -> None:
        layers: list[nn.Module] = [nn.Flatten()]
        width = input_dim
        for size in [*hidden, output_dim]:
            layers += [nn.Linear(width, size), nn.ReLU()]
            width = size
        super().__init__(*layers)


class MultiSensorExtractor(BaseFeaturesExtractor):
    """Features of a Dict observation: a CNN branch per image key, an MLP branch per vector key.

    An image key is one that SB3's ``is_image_space`` accepts (uint8 Box of 3 dims, channel
    first or last, any number of channels, so frame stacks too); a vector key is a Box of one
    or two dims, ``Discrete``, ``MultiDiscrete`` or ``MultiBinary``. With ``fusion="concat"``
    the branches' outputs are concatenated (``features_dim`` is the sum of their widths); with
    ``fusion="sum"``, the book's design, every branch ends at the same width ``fusion_dim``
    and the outputs are added.

    Plug it in the SB3 way::

        DQN("MultiInputPolicy", env, policy_kwargs=dict(
            features_extractor_class=MultiSensorExtractor,
            features_extractor_kwargs=dict(cnn={"camera": "nature", "lidar": "small"})))

    :param observation_space: a ``spaces.Dict``.
    :param cnn: the image branch, for all image keys or per key (a dict; image keys it does
        not name get ``"nature"``): ``"nature"`` (SB3's
        NatureCNN layers), ``"book"`` (the book's branch, with ReLUs and adaptive pooling),
        ``"small"`` (cheap, for CPU training), or an ``nn.Module`` subclass whose constructor
        takes the number of input channels and maps (N, C, H, W) floats to (N, ...) features.
    :param cnn_output_dim: width of each image branch (an int, or a dict per key); default per
        CNN: nature 256, book 512, small 128, a custom class 256. Ignored by ``fusion="sum"``.
    :param mlp_hidden: hidden widths of each vector branch's MLP.
    :param mlp_output_dim: width of each vector branch. Ignored by ``fusion="sum"``.
    :param fusion: ``"concat"`` (default) or ``"sum"``.
    :param fusion_dim: width of every branch, and of the features, with ``fusion="sum"``.
    :param keys: the observation keys to use (default all); the others are ignored.
    :param normalized_image: whether images are already floats in [0, 1] (as SB3's
        ``CombinedExtractor``); then a float Box of 3 dims counts as an image too.
    :param image_shift: DrQ's augmentation: in training mode every image is shifted by up to
        this many pixels, its border repeated
        (:class:`~sb3_cv_rl.policies.augmentation.RandomShift`); 0 (default): none.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        cnn: CnnChoice | Mapping[str, CnnChoice] = "nature",
        cnn_output_dim: int | Mapping[str, int] | None = None,
        mlp_hidden: Sequence[int] = (64,),
        mlp_output_dim: int = 64,
        fusion: str = "concat",
        fusion_dim: int = 256,
        keys: Sequence[str] | None = None,
        normalized_image: bool = False,
        image_shift: int = 0,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(
                f"MultiSensorExtractor needs a spaces.Dict observation, got {observation_space}; "
                "for a single image use SB3's CnnPolicy (NatureCNN), for a vector its MlpPolicy"
            )
        if fusion not in FUSIONS:
            raise ValueError(f"fusion={fusion!r}: expected one of {list(FUSIONS)}")
        keys = list(observation_space.spaces) if keys is None else list(keys)
        unknown = [key for key in keys if key not in observation_space.spaces]
        if unknown or not keys:
            raise ValueError(f"keys={keys!r}: expected a non-empty list of the observation's keys "
                             f"{list(observation_space.spaces)}")
        for name, choice in (("cnn", cnn), ("cnn_output_dim", cnn_output_dim)):
            if isinstance(choice, Mapping) and (extra := sorted(set(choice) - set(keys))):
                raise ValueError(f"{name} names key(s) {extra} that are not among the keys used {keys}")

        branches: dict[str, nn.Module] = {}
        widths: dict[str, int] = {}
        for key in keys:
            space = observation_space.spaces[key]
            if is_image_space(space, check_channels=False, normalized_image=normalized_image):
                assert isinstance(space, spaces.Box)
                choice = cnn.get(key, "nature") if isinstance(cnn, Mapping) else cnn
                if fusion == "sum":
                    width = fusion_dim
                elif isinstance(cnn_output_dim, Mapping):
                    width = cnn_output_dim.get(key) or _default_cnn_width(choice)
                else:
                    width = cnn_output_dim or _default_cnn_width(choice)
                branches[key] = _image_branch(f"key {key!r}", space, choice, width, image_shift)
            elif _is_vector_space(space):
                width = fusion_dim if fusion == "sum" else mlp_output_dim
                branches[key] = VectorBranch(get_flattened_obs_dim(space), mlp_hidden, width)
            else:
                raise ValueError(
                    f"observation key {key!r} is {space}, neither an image nor a vector (an image is a "
                    "uint8 Box of 3 dims, values 0-255; a vector a Box of 1 or 2 dims, Discrete, "
                    f"MultiDiscrete or MultiBinary); leave it out with keys={[k for k in keys if k != key]}"
                    + (", or pass normalized_image=True for images already in [0, 1]"
                       if isinstance(space, spaces.Box) and len(space.shape) == 3 else "")
                )
            widths[key] = width

        features_dim = fusion_dim if fusion == "sum" else sum(widths.values())
        super().__init__(observation_space, features_dim=features_dim)
        self.fusion = fusion
        self.keys = keys
        self.branches = nn.ModuleDict(branches)
        self.branch_dims = widths

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        outputs = [branch(observations[key]) for key, branch in self.branches.items()]
        if self.fusion == "sum":
            return torch.stack(outputs).sum(dim=0)
        return torch.cat(outputs, dim=1)


class ImageExtractor(BaseFeaturesExtractor):
    """One image branch of :class:`MultiSensorExtractor` for an observation that is a single
    image (``CnnPolicy``), so an Atari agent can take a cheaper CNN than SB3's ``NatureCNN``.

    :param observation_space: an image ``Box`` as SB3's ``is_image_space`` decides
        (channel-first or channel-last, stacked frames as channels).
    :param cnn: ``"nature"``, ``"book"``, ``"small"`` or an ``nn.Module`` subclass whose
        constructor takes the number of input channels.
    :param features_dim: width of the ``Linear`` + ReLU after the CNN; default per CNN as in
        :class:`MultiSensorExtractor` (nature 256, book 512, small 128, a custom class 256).
    :param normalized_image: whether images are already floats in [0, 1].
    :param image_shift: as :class:`MultiSensorExtractor`'s: DrQ's random shift in training mode.

    SB3's DQN puts ``net_arch`` hidden layers (``[64, 64]`` by default with any extractor but
    ``NatureCNN``) between the features and the Q-values; ``net_arch=[]`` maps the features
    straight to them, as with ``NatureCNN``.
    """

    def __init__(self, observation_space: spaces.Space, cnn: CnnChoice = "small",
                 features_dim: int | None = None, normalized_image: bool = False, image_shift: int = 0) -> None:
        if not (isinstance(observation_space, spaces.Box)
                and is_image_space(observation_space, check_channels=False, normalized_image=normalized_image)):
            raise ValueError(f"ImageExtractor takes an image Box (3 dimensions, channel-first or channel-last, "
                             f"uint8 from 0 to 255, or floats in [0, 1] with normalized_image=True), got "
                             f"{observation_space}; for a Dict use MultiSensorExtractor")
        width = _default_cnn_width(cnn) if features_dim is None else features_dim
        super().__init__(observation_space, width)
        self.branch = _image_branch("observation", observation_space, cnn, width, image_shift)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.branch(observations)


def _is_vector_space(space: spaces.Space) -> bool:
    if isinstance(space, spaces.Box):
        return len(space.shape) in (1, 2)
    return isinstance(space, VECTOR_SPACES)


def _default_cnn_width(choice: CnnChoice) -> int:
    if isinstance(choice, str):
        return CNN_OUTPUT_DIMS.get(choice, DEFAULT_CUSTOM_OUTPUT_DIM)
    return DEFAULT_CUSTOM_OUTPUT_DIM


def _image_branch(where: str, space: spaces.Box, choice: Any, width: int, shift: int = 0) -> ImageBranch:
    """The branch for one image; ``where`` names it in errors ("key 'camera'", "observation")."""
    channels_first = is_image_space_channels_first(space)
    n_channels = space.shape[0] if channels_first else space.shape[-1]
    if isinstance(choice, str):
        if choice not in CNN_BODIES:
            raise ValueError(f"cnn={choice!r} for {where}: expected one of {list(CNN_BODIES)} "
                             "or an nn.Module subclass")
        body = CNN_BODIES[choice](n_channels)
    elif isinstance(choice, type) and issubclass(choice, nn.Module):
        body = choice(n_channels)
    else:
        raise ValueError(f"cnn={choice!r} for {where}: expected one of {list(CNN_BODIES)} "
                         "or an nn.Module subclass")
    try:
        return ImageBranch(body, space, width, channels_first, shift)
    except RuntimeError as error:
        height, width_px = space.shape[1:] if channels_first else space.shape[:2]
        name = choice if isinstance(choice, str) else choice.__name__
        raise ValueError(
            f"image {where} of {height}x{width_px} pixels is too small for cnn={name!r} "
            f"({str(error).splitlines()[0]}); use a CNN that takes it or larger images: 'small' "
            "takes 20x20 and up, 'nature' and 'book' 36x36 and up"
        ) from None
