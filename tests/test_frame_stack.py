"""Frame stacking (``sb3_cv_rl.envs.frame_stack``): order, layout, reset fill, the driving
world's and the highway adapter's ``frame_stack`` setting, and learning on stacked Dicts."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.envs.frame_stack import FrameStack, StackFrames


class CountingEnv(gym.Env):
    """Observations that show the step count t: an image filled with t (channel-last or
    channel-first), a vector [t, -t] and a Discrete key."""

    def __init__(self, channels_first: bool = False) -> None:
        shape = (2, 36, 36) if channels_first else (36, 36, 2)
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, shape, np.uint8),
            "vector": spaces.Box(-100.0, 100.0, (2,), np.float32),
            "mode": spaces.Discrete(3),
        })
        self.action_space = spaces.Discrete(2)
        self._shape = shape
        self._t = 0

    def _observation(self) -> dict[str, Any]:
        return {"image": np.full(self._shape, self._t, np.uint8),
                "vector": np.array([self._t, -self._t], np.float32), "mode": self._t % 3}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 10
        return self._observation(), {}

    def step(self, action: Any):
        self._t += 1
        return self._observation(), 0.0, self._t >= 30, False, {}


@pytest.mark.parametrize("channels_first", [False, True])
def test_stacks_oldest_first_along_the_channel_axis_and_reset_fills(channels_first):
    env = StackFrames(CountingEnv(channels_first), 3, keys=["image", "vector"])
    image_shape = (6, 36, 36) if channels_first else (36, 36, 6)
    assert env.observation_space["image"].shape == image_shape
    assert env.observation_space["vector"].shape == (6,)
    assert env.observation_space["mode"] == spaces.Discrete(3)
    np.testing.assert_array_equal(env.observation_space["vector"].low, [-100.0] * 6)

    def frames(observation):  # the value each stacked frame shows, oldest first
        image = observation["image"]
        per_frame = [image[2 * i] if channels_first else image[..., 2 * i] for i in range(3)]
        return [int(f.mean()) for f in per_frame], observation["vector"].tolist()

    observation, _ = env.reset(seed=0)
    assert frames(observation) == ([10, 10, 10], [10, -10, 10, -10, 10, -10])
    observation, *_ = env.step(0)
    assert frames(observation) == ([10, 10, 11], [10, -10, 10, -10, 11, -11])
    observation, *_ = env.step(0)
    observation, *_ = env.step(0)
    assert frames(observation) == ([11, 12, 13], [11, -11, 12, -12, 13, -13])
    assert observation["mode"] == 13 % 3
    assert env.observation_space.contains(observation)
    observation, _ = env.reset()
    assert frames(observation)[0] == [10, 10, 10]  # no frame of the last episode is left


def test_returned_stacks_are_copies():
    stack = FrameStack(spaces.Box(0, 9, (3,), np.float32), 2)
    first = stack.reset(np.zeros(3, np.float32))
    second = stack.add(np.ones(3, np.float32))
    assert first.tolist() == [0] * 6 and second.tolist() == [0, 0, 0, 1, 1, 1]


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match=r"cannot stack frames of Discrete"):
        StackFrames(CountingEnv(), 2)  # "mode" is not a Box
    with pytest.raises(ValueError, match=r"cannot stack keys \['speed'\]: the observation has"):
        StackFrames(CountingEnv(), 2, keys=["speed"])
    with pytest.raises(ValueError, match=r"n_frames=0: expected an int >= 1"):
        FrameStack(spaces.Box(0, 1, (3,)), 0)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        FrameStack(spaces.Box(0, 1, (2, 3)), 2)
    # 12 frames of 3 channels on 36 px: SB3 would read (36, 36, 36) as channel-first
    with pytest.raises(ValueError, match=r"gives \(36, 36, 36\): as many channels as pixels a side"):
        FrameStack(spaces.Box(0, 255, (36, 36, 3), np.uint8), 12)
    with pytest.raises(ValueError, match=r"as many channels"):
        gym.make("sb3_cv_rl/Driving-v0", obs_size=36, frame_stack=13)


def test_reset_and_add_take_frames_of_another_dtype_alike():
    stack = FrameStack(spaces.Box(0, 255, (36, 36, 1), np.uint8), 2)
    first = stack.reset(np.full((36, 36, 1), 7, np.int64))
    second = stack.add(np.full((36, 36, 1), 9, np.int64))
    assert first.dtype == second.dtype == np.uint8 and second[0, 0].tolist() == [7, 9]


def test_driving_frame_stack_holds_the_unstacked_worlds_last_frames():
    plain = gym.make("sb3_cv_rl/Driving-v0")
    stacked = gym.make("sb3_cv_rl/Driving-v0", frame_stack=3)
    assert stacked.observation_space["camera"].shape == (64, 64, 9)
    assert stacked.observation_space["lidar"].shape == (64, 64, 9)
    assert stacked.observation_space["state"].shape == (12,)
    history = [plain.reset(seed=4)[0]]
    observation, _ = stacked.reset(seed=4)
    for step in range(6):
        action = (step * 5) % 9
        history.append(plain.step(action)[0])
        observation = stacked.step(action)[0]
    last = history[-3:]
    np.testing.assert_array_equal(observation["camera"], np.concatenate([o["camera"] for o in last], axis=2))
    np.testing.assert_array_equal(observation["lidar"], np.concatenate([o["lidar"] for o in last], axis=2))
    np.testing.assert_array_equal(observation["state"], np.concatenate([o["state"] for o in last]))
    assert not np.array_equal(observation["camera"][..., :3], observation["camera"][..., 6:])  # it moved


def test_driving_frame_stack_passes_the_checkers_and_renders():
    env = gym.make("sb3_cv_rl/Driving-v0", frame_stack=2, render_mode="rgb_array").unwrapped
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=True)
    env.reset(seed=0)
    env.step(4)
    assert env.render().shape == (256, 3 * 256, 3)


@pytest.mark.parametrize("value", [0, 17, 2.0, True])
def test_driving_frame_stack_out_of_range_names_the_setting(value):
    with pytest.raises(ValueError, match=r"bad driving setting frame_stack="):
        gym.make("sb3_cv_rl/Driving-v0", frame_stack=value)


def test_highway_frame_stack_holds_the_unstacked_adapters_last_frames():
    kwargs = {"observations": ("lidar", "state"), "config": {"vehicles_count": 5}}
    plain = gym.make("sb3_cv_rl/Highway-v0", **kwargs)
    stacked = gym.make("sb3_cv_rl/Highway-v0", frame_stack=2, **kwargs)
    assert stacked.observation_space["lidar"].shape == (64, 64, 6)
    history = [plain.reset(seed=1)[0]]
    observation, _ = stacked.reset(seed=1)
    for _ in range(3):
        history.append(plain.step(1)[0])
        observation = stacked.step(1)[0]
    np.testing.assert_array_equal(observation["lidar"], np.concatenate([o["lidar"] for o in history[-2:]], axis=2))
    np.testing.assert_array_equal(observation["state"], np.concatenate([o["state"] for o in history[-2:]]))
    with pytest.raises(ValueError, match=r"frame_stack=0 must be an int in \[1, 16\]"):
        gym.make("sb3_cv_rl/Highway-v0", frame_stack=0)


def test_dqn_learns_a_few_hundred_steps_on_stacked_driving_frames():
    from stable_baselines3 import DQN

    from sb3_cv_rl.policies import LeanDictReplayBuffer, MultiSensorExtractor

    env = gym.make("sb3_cv_rl/Driving-v0", frame_stack=2)
    model = DQN("MultiInputPolicy", env, learning_starts=100, buffer_size=500, batch_size=16, train_freq=4,
                replay_buffer_class=LeanDictReplayBuffer, seed=0,
                policy_kwargs={"features_extractor_class": MultiSensorExtractor,
                               "features_extractor_kwargs": {"cnn": "small"}})
    model.learn(300)
    assert model.replay_buffer.pos == 300
    sampled = model.replay_buffer.sample(8)
    assert tuple(sampled.observations["camera"].shape) == (8, 6, 64, 64)  # transposed by SB3, 2 frames
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(int(action))
