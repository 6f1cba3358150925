"""A small Dict-observation env of the tests' own: an image, a vector, a Discrete and a
MultiBinary key. The image shows a bright bar on the side the agent should pick."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class SmallDictEnv(gym.Env):
    """Each step shows a 36x36 image whose left or right half is bright; action 0 (left) or
    1 (right) on the bright side earns 1. Episodes last ``length`` steps (truncated).

    :param channels_first: image as (3, 36, 36) instead of (36, 36, 3).
    :param continuous: ``Box(-1, 1, (1,))`` actions (the sign picks the side), for SAC.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, channels_first: bool = False, continuous: bool = False, length: int = 20) -> None:
        shape = (3, 36, 36) if channels_first else (36, 36, 3)
        self.channels_first = channels_first
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, shape, np.uint8),
            "vector": spaces.Box(-1.0, 1.0, (3,), np.float32),
            "mode": spaces.Discrete(4),
            "flags": spaces.MultiBinary(3),
        })
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32) if continuous else spaces.Discrete(2)
        self.length = length
        self._side = 0
        self._steps = 0

    def _observation(self) -> dict[str, Any]:
        image = np.zeros((36, 36, 3), np.uint8)
        columns = slice(0, 18) if self._side == 0 else slice(18, 36)
        image[:, columns] = 255
        if self.channels_first:
            image = image.transpose(2, 0, 1).copy()
        return {
            "image": image,
            "vector": self.np_random.uniform(-1, 1, 3).astype(np.float32),
            "mode": int(self.np_random.integers(4)),
            "flags": self.np_random.integers(0, 2, 3).astype(np.int8),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._steps = 0
        self._side = int(self.np_random.integers(2))
        return self._observation(), {}

    def step(self, action: Any):
        if isinstance(self.action_space, spaces.Box):
            choice = int(np.asarray(action).reshape(-1)[0] > 0)
        else:
            choice = int(action)
        reward = 1.0 if choice == self._side else 0.0
        self._steps += 1
        self._side = int(self.np_random.integers(2))
        return self._observation(), reward, False, self._steps >= self.length, {}
