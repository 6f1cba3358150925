"""The last ``n`` observations stacked along each array's channel axis, oldest first.

One frame cannot show motion: whether the car in the intersection ahead is crossing or waiting,
whether the ego is speeding up. A stack of the last few frames can. :class:`FrameStack` does the
stacking for a ``Box`` or a ``Dict`` of them; the driving world and the highway adapter use it
for their ``frame_stack`` setting, and :class:`StackFrames` wraps any other env with it.

Images keep their layout: a channel-last (H, W, C) image becomes (H, W, n*C), a channel-first
(C, H, W) one (n*C, H, W), the layout SB3's ``VecFrameStack`` gives uint8 images; a vector (d,)
becomes (n*d,). ``reset`` fills the stack with the first observation. A stack with as many
channels as the image has pixels a side is refused: SB3 would take it for the other layout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def channel_axis(space: spaces.Box) -> int:
    """The axis that stacking extends: 0 for vectors and channel-first images, 2 for
    channel-last images (the smaller of the first and last sides is taken for the channels,
    as SB3 does)."""
    shape = space.shape
    if len(shape) == 1:
        return 0
    if len(shape) == 3:
        return 0 if shape[0] < shape[-1] else 2
    raise ValueError(f"cannot stack frames of shape {shape}: expected a vector (d,) or an image (H, W, C) "
                     "or (C, H, W)")


def stacked_box(space: spaces.Space, n_frames: int) -> spaces.Box:
    """``space`` with ``n_frames`` copies of its bounds along its channel axis."""
    if not isinstance(space, spaces.Box):
        raise ValueError(f"cannot stack frames of {space}: expected a Box")
    axis = channel_axis(space)
    low = np.concatenate([space.low] * n_frames, axis=axis)
    high = np.concatenate([space.high] * n_frames, axis=axis)
    if low.ndim == 3 and low.shape[axis] >= min(side for i, side in enumerate(low.shape) if i != axis):
        raise ValueError(f"stacking {n_frames} frames of shape {space.shape} gives {low.shape}: as many channels "
                         "as pixels a side, which SB3 would read in the wrong layout; stack fewer frames or "
                         "use larger images")
    return spaces.Box(low, high, dtype=space.dtype)


class FrameStack:
    """The last ``n_frames`` observations of ``space`` (a ``Box``, or a ``Dict`` of them), stacked.

    :param space: the observation space of one frame.
    :param n_frames: frames per stack, at least 1 (1: observations pass through as they are).
    :param keys: for a ``Dict``, the keys to stack (default: all); the others pass through.
    """

    def __init__(self, space: spaces.Space, n_frames: int, keys: Sequence[str] | None = None) -> None:
        if not isinstance(n_frames, int) or isinstance(n_frames, bool) or n_frames < 1:
            raise ValueError(f"n_frames={n_frames!r}: expected an int >= 1")
        self.n_frames = n_frames
        self._is_dict = isinstance(space, spaces.Dict)
        parts = dict(space.spaces) if isinstance(space, spaces.Dict) else {"": space}
        if keys is not None:
            if not self._is_dict:
                raise ValueError("keys= applies to Dict observation spaces only")
            unknown = [k for k in keys if k not in parts]
            if unknown:
                raise ValueError(f"cannot stack keys {unknown}: the observation has {list(parts)}")
        self.keys = list(parts) if keys is None else list(keys)
        boxes = {key: stacked_box(parts[key], n_frames) for key in self.keys}
        self._axes = {key: channel_axis(parts[key]) for key in boxes}  # type: ignore[arg-type]  # Boxes
        stacked = {key: boxes.get(key, part) for key, part in parts.items()}
        self.observation_space: spaces.Space = spaces.Dict(stacked) if self._is_dict else stacked[""]
        self._frames = {key: np.zeros(box.shape, box.dtype) for key, box in boxes.items()}

    def reset(self, observation: Any) -> Any:
        """The first stack of an episode: ``n_frames`` copies of ``observation``."""
        if self.n_frames == 1:
            return observation
        for key, frames in self._frames.items():
            frames[...] = np.concatenate([self._part(observation, key)] * self.n_frames, axis=self._axes[key])
        return self._stacked(observation)

    def add(self, observation: Any) -> Any:
        """The stack after one more frame: the oldest frame dropped, ``observation`` last."""
        if self.n_frames == 1:
            return observation
        for key, frames in self._frames.items():
            axis = self._axes[key]
            frame = np.moveaxis(self._part(observation, key), axis, 0)
            stack = np.moveaxis(frames, axis, 0)  # a view: the channels first
            width = len(frame)
            stack[:-width] = stack[width:]
            stack[-width:] = frame
        return self._stacked(observation)

    def _part(self, observation: Any, key: str) -> np.ndarray:
        return np.asarray(observation[key] if self._is_dict else observation)

    def _stacked(self, observation: Any) -> Any:
        if not self._is_dict:
            return self._frames[""].copy()
        return {key: self._frames[key].copy() if key in self._frames else value
                for key, value in observation.items()}


class StackFrames(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Any env's observations stacked over the last ``n_frames`` steps (see :class:`FrameStack`).

    ``StackFrames(gym.make("sb3_cv_rl/Highway-v0"), 4, keys=["lidar"])`` stacks only the LIDAR
    image; the driving world and the highway adapter also take ``frame_stack=N`` themselves.
    """

    def __init__(self, env: gym.Env, n_frames: int, keys: Sequence[str] | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, n_frames=n_frames, keys=keys)
        gym.Wrapper.__init__(self, env)
        self._stack = FrameStack(env.observation_space, n_frames, keys)
        self.observation_space = self._stack.observation_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        observation, info = self.env.reset(seed=seed, options=options)
        return self._stack.reset(observation), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return self._stack.add(observation), reward, terminated, truncated, info


__all__ = ["FrameStack", "StackFrames", "channel_axis", "stacked_box"]
