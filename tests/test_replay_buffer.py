"""LeanDictReplayBuffer stores the transitions DictReplayBuffer stores, in half the memory."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import DictReplayBuffer, NStepReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.policies import LeanDictReplayBuffer, replay_memory_bytes

SPACE = spaces.Dict({
    "image": spaces.Box(0, 255, (36, 36, 3), np.uint8),
    "vector": spaces.Box(-10.0, 10.0, (2,), np.float32),
    "mode": spaces.Discrete(5),
})


class Counting(gym.Env):
    """Observations encode (episode, step); episodes end by termination or truncation, at
    lengths drawn from the seed, so every transition is recognisable."""

    observation_space = SPACE
    action_space = spaces.Discrete(3)

    def __init__(self, max_steps: int = 7) -> None:
        self.max_steps = max_steps
        self.episode = -1

    def _obs(self):
        image = np.full((36, 36, 3), (self.episode * 31 + self.t) % 256, np.uint8)
        return {"image": image, "vector": np.array([self.episode, self.t], np.float32) / 10,
                "mode": self.t % 5}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        self.ends_at = int(self.np_random.integers(2, self.max_steps + 3))
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        terminated = self.t == self.ends_at
        truncated = self.t >= self.max_steps and not terminated
        return self._obs(), float(self.t + 0.5 * int(action)), terminated, truncated, {}


def fill(buffers, n_envs: int, steps: int, max_steps: int = 7, env_class: type[Counting] = Counting) -> None:
    """Play ``steps`` vec steps and add each transition to every buffer as SB3's off-policy
    loop does (the final observation of a finished episode from ``terminal_observation``)."""
    envs = DummyVecEnv([lambda: gym.wrappers.TimeLimit(env_class(max_steps), max_steps) for _ in range(n_envs)])
    envs.seed(3)
    obs = envs.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = rng.integers(0, 3, n_envs)
        new_obs, rewards, dones, infos = envs.step(actions)
        next_obs = {key: value.copy() for key, value in new_obs.items()}
        for i, done in enumerate(dones):
            if done:
                for key in next_obs:
                    next_obs[key][i] = infos[i]["terminal_observation"][key]
        for buffer in buffers:
            buffer.add({k: v.copy() for k, v in obs.items()}, {k: v.copy() for k, v in next_obs.items()},
                       actions.reshape(n_envs, 1), rewards, dones, infos)
        obs = new_obs


def transition(samples, i: int) -> tuple:
    return (tuple(samples.observations[k][i].numpy().tobytes() for k in sorted(SPACE.spaces)),
            samples.actions[i].item(), samples.rewards[i].item(),
            tuple(samples.next_observations[k][i].numpy().tobytes() for k in sorted(SPACE.spaces)),
            samples.dones[i].item())


@pytest.mark.parametrize("n_envs", [1, 4])
def test_same_samples_as_dict_replay_buffer_before_it_wraps(n_envs):
    size = 400 * n_envs
    plain = DictReplayBuffer(size, SPACE, spaces.Discrete(3), device="cpu", n_envs=n_envs)
    lean = LeanDictReplayBuffer(size, SPACE, spaces.Discrete(3), device="cpu", n_envs=n_envs)
    fill([plain, lean], n_envs, steps=300)
    assert lean.pos == plain.pos == 300
    np.random.seed(7)
    expected = plain.sample(256)
    np.random.seed(7)
    got = lean.sample(256)
    assert [transition(got, i) for i in range(256)] == [transition(expected, i) for i in range(256)]
    dones = expected.dones.numpy().ravel()
    # both kinds of episode end were drawn: terminations (done 1) and truncations (done 0 but
    # the next observation is the episode's final one, not the next episode's first)
    assert dones.sum() > 0
    steps = expected.next_observations["vector"][:, 1] * 10
    truncated = [i for i in range(256) if expected.dones[i] == 0 and round(float(steps[i])) == 7]
    assert truncated, "no time-limit truncation was sampled"


@pytest.mark.parametrize("n_envs", [1, 4])
def test_every_valid_slot_holds_the_dict_buffers_transition_after_wrapping(n_envs):
    size = 50 * n_envs
    plain = DictReplayBuffer(size, SPACE, spaces.Discrete(3), device="cpu", n_envs=n_envs)
    lean = LeanDictReplayBuffer(size, SPACE, spaces.Discrete(3), device="cpu", n_envs=n_envs)
    fill([plain, lean], n_envs, steps=173)
    assert lean.full and lean.pos == plain.pos == 173 % 50
    inds = np.array([i for i in range(50) if i != lean.pos] * 4 * n_envs)  # env indices are drawn at random
    np.random.seed(0)
    got = lean._get_samples(inds)
    np.random.seed(0)
    expected = plain._get_samples(inds)
    assert [transition(got, i) for i in range(len(inds))] == [transition(expected, i) for i in range(len(inds))]
    # the slot at pos is never drawn: its observation is already the next transition's
    np.random.seed(1)
    assert all((lean.sample(64).observations["vector"][:, 1] >= 0).tolist())
    drawn = {int(i) for _ in range(200) for i in (np.random.randint(1, 50, 64) + lean.pos) % 50}
    assert lean.pos not in drawn
    # final observations of overwritten slots were dropped
    assert len(lean.final_observations) == int(lean.has_final.sum())


class VectorKey:
    """Feeds the ``vector`` key alone to a Box buffer (SB3's NStepReplayBuffer, the reference)."""

    def __init__(self, buffer) -> None:
        self.buffer = buffer

    def add(self, obs, next_obs, *rest) -> None:
        self.buffer.add(obs["vector"], next_obs["vector"], *rest)


@pytest.mark.parametrize("n_envs, size, steps", [(1, 400, 300), (4, 1600, 300), (1, 50, 173), (4, 200, 173)])
def test_n_step_returns_equal_sb3s_n_step_buffer(n_envs, size, steps):
    gamma = 0.9
    reference = NStepReplayBuffer(size, SPACE["vector"], spaces.Discrete(3), device="cpu", n_envs=n_envs,
                                  n_steps=3, gamma=gamma)
    lean = LeanDictReplayBuffer(size, SPACE, spaces.Discrete(3), device="cpu", n_envs=n_envs, n_steps=3, gamma=gamma)
    fill([lean, VectorKey(reference)], n_envs, steps)
    slots = lean.buffer_size
    valid = [i for i in range(slots) if i != lean.pos] if lean.full else list(range(lean.pos))
    inds = np.array(valid * 4 * n_envs)  # env indices are drawn at random
    np.random.seed(0)
    got = lean._get_samples(inds)
    np.random.seed(0)
    expected = reference._get_samples(inds)
    np.testing.assert_array_equal(got.observations["vector"].numpy(), expected.observations.numpy())
    np.testing.assert_array_equal(got.next_observations["vector"].numpy(), expected.next_observations.numpy())
    np.testing.assert_array_equal(got.actions.numpy(), expected.actions.numpy())
    np.testing.assert_array_equal(got.dones.numpy(), expected.dones.numpy())
    np.testing.assert_allclose(got.rewards.numpy(), expected.rewards.numpy(), rtol=1e-6)
    np.testing.assert_allclose(got.discounts.numpy(), expected.discounts.numpy(), rtol=1e-6)
    # the other keys come from the same slots: the image encodes the vector's (episode, step)
    episode, step = (np.rint(got.next_observations["vector"].numpy() * 10).T).astype(int)
    np.testing.assert_array_equal(got.next_observations["image"][:, 0, 0, 0].numpy(), (episode * 31 + step) % 256)
    discounts = got.discounts.numpy().ravel()
    assert (np.isclose(discounts, gamma ** 3)).any() and (discounts > gamma ** 3 + 1e-6).any()
    # returns cut by a time-limit truncation bootstrap from the episode's final observation
    assert ((got.dones.numpy().ravel() == 0) & (step == 7) & (discounts > gamma ** 3 + 1e-6)).any()


def test_one_step_samples_carry_no_discounts():
    lean = LeanDictReplayBuffer(100, SPACE, spaces.Discrete(3), device="cpu")
    fill([lean], 1, 30)
    assert lean.sample(8).discounts is None
    with pytest.raises(ValueError, match=r"n_steps=0: expected an int >= 1"):
        LeanDictReplayBuffer(100, SPACE, spaces.Discrete(3), n_steps=0)


def test_dqn_learns_with_n_step_returns_on_dict_observations():
    from sb3_cv_rl.policies import DoubleDQN
    from sb3_cv_rl.training.algorithms import dqn_kwargs

    kwargs = dqn_kwargs({"n_steps": 3, "gamma": 0.9, "learning_starts": 20, "buffer_size": 200, "batch_size": 8},
                        SPACE)
    assert "n_steps" not in kwargs and kwargs["replay_buffer_kwargs"] == {"n_steps": 3, "gamma": 0.9}
    model = DoubleDQN("MultiInputPolicy", DummyVecEnv([Counting, Counting]), seed=0, policy_kwargs=dict(net_arch=[8]),
                      **kwargs)
    model.learn(100)
    assert model.replay_buffer.n_steps == 3 and model.replay_buffer.sample(4).discounts is not None


def test_n_steps_for_box_observations_is_sb3s_and_bad_values_are_clear():
    from sb3_cv_rl.errors import UsageError
    from sb3_cv_rl.training.algorithms import dqn_kwargs, replay_memory

    box = spaces.Box(0, 255, (4, 80, 80), np.uint8)
    kwargs = dqn_kwargs({"n_steps": 3, "buffer_size": 1000}, box)
    assert kwargs["n_steps"] == 3 and "replay_buffer_kwargs" not in kwargs  # SB3 builds NStepReplayBuffer
    assert replay_memory(kwargs, box, spaces.Discrete(6))[1] == "NStepReplayBuffer with 3-step returns"
    with pytest.raises(UsageError, match=r"n_steps=3 with optimize_memory_usage: .* add optimize_memory_usage=false"):
        dqn_kwargs({"n_steps": 3, "optimize_memory_usage": True}, box)
    with pytest.raises(UsageError,
                       match=r"n_steps=3 needs SB3's own buffer, LeanReplayBuffer or LeanDictReplayBuffer; DictReplay"):
        dqn_kwargs({"n_steps": 3, "replay_buffer_class": "DictReplayBuffer"}, SPACE)
    with pytest.raises(UsageError, match=r"n_steps must be a whole number >= 1, got 0"):
        dqn_kwargs({"n_steps": 0}, box)


def test_half_the_memory_of_dict_replay_buffer():
    env = gym.make("sb3_cv_rl/Driving-v0")
    plain = DictReplayBuffer(2000, env.observation_space, env.action_space, device="cpu")
    lean = LeanDictReplayBuffer(2000, env.observation_space, env.action_space, device="cpu")
    plain_bytes = sum(a.nbytes for a in [*plain.observations.values(), *plain.next_observations.values(),
                                         plain.actions, plain.rewards, plain.dones, plain.timeouts])
    ratio = lean.nbytes / plain_bytes
    assert 0.49 < ratio < 0.52, ratio
    assert replay_memory_bytes(env.observation_space, env.action_space, 2000, observations_twice=True) == plain_bytes
    assert abs(replay_memory_bytes(env.observation_space, env.action_space, 2000) - lean.nbytes) <= 2000


def test_dqn_trains_with_it():
    model = DQN("MultiInputPolicy", DummyVecEnv([Counting, Counting]), replay_buffer_class=LeanDictReplayBuffer,
                learning_starts=20, buffer_size=200, batch_size=8, seed=0,
                policy_kwargs=dict(net_arch=[8]))
    model.learn(200)
    assert isinstance(model.replay_buffer, LeanDictReplayBuffer) and model.replay_buffer.full


def test_refuses_a_non_dict_space():
    with pytest.raises(ValueError, match="needs a spaces.Dict"):
        LeanDictReplayBuffer(10, spaces.Box(0, 1, (3,)), spaces.Discrete(2))


class BoxOnly:
    """Feeds one key of the Counting env to a Box buffer."""

    def __init__(self, buffer, key: str) -> None:
        self.buffer, self.key = buffer, key

    def add(self, obs, next_obs, *rest) -> None:
        self.buffer.add(obs[self.key], next_obs[self.key], *rest)


@pytest.mark.parametrize("n_envs, size, steps", [(1, 400, 300), (4, 1600, 300), (1, 50, 173), (4, 200, 173)])
def test_the_box_buffer_samples_what_sb3s_n_step_buffer_samples_in_half_its_memory(n_envs, size, steps):
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    from sb3_cv_rl.policies import LeanReplayBuffer

    gamma, image = 0.9, SPACE["image"]
    reference = NStepReplayBuffer(size, image, spaces.Discrete(3), device="cpu", n_envs=n_envs, n_steps=3, gamma=gamma)
    lean = LeanReplayBuffer(size, image, spaces.Discrete(3), device="cpu", n_envs=n_envs, n_steps=3, gamma=gamma)
    fill([BoxOnly(lean, "image"), BoxOnly(reference, "image")], n_envs, steps)
    valid = [i for i in range(lean.buffer_size) if i != lean.pos] if lean.full else list(range(lean.pos))
    inds = np.array(valid * 4 * n_envs)
    np.random.seed(0)
    got = lean._get_samples(inds)
    np.random.seed(0)
    expected = reference._get_samples(inds)
    assert isinstance(got, ReplayBufferSamples) and got.observations.shape == (len(inds), *image.shape)
    for name in ("observations", "next_observations", "actions", "dones"):
        np.testing.assert_array_equal(getattr(got, name).numpy(), getattr(expected, name).numpy(), err_msg=name)
    np.testing.assert_allclose(got.rewards.numpy(), expected.rewards.numpy(), rtol=1e-6)
    np.testing.assert_allclose(got.discounts.numpy(), expected.discounts.numpy(), rtol=1e-6)
    stored = reference.observations.nbytes + reference.next_observations.nbytes
    assert lean.observations[LeanReplayBuffer.KEY].nbytes == stored // 2


def test_dqn_trains_on_images_with_the_box_buffer_and_refuses_the_wrong_space():
    from stable_baselines3.common.vec_env import VecTransposeImage

    from sb3_cv_rl.errors import UsageError
    from sb3_cv_rl.policies import LeanReplayBuffer
    from sb3_cv_rl.training.algorithms import dqn_kwargs, replay_memory

    class ImageOnly(gym.ObservationWrapper):
        observation_space = SPACE["image"]

        def observation(self, observation):
            return observation["image"]

    box = spaces.Box(0, 255, (3, 36, 36), np.uint8)
    kwargs = dqn_kwargs({"n_steps": 3, "gamma": 0.9, "learning_starts": 20, "buffer_size": 100, "batch_size": 8,
                         "replay_buffer_class": "LeanReplayBuffer"}, box)
    assert kwargs["replay_buffer_kwargs"] == {"n_steps": 3, "gamma": 0.9}
    assert replay_memory(kwargs, box, spaces.Discrete(3)) == (100 * (3 * 36 * 36 + 8 + 12),
                                                              "LeanReplayBuffer with 3-step returns")
    env = VecTransposeImage(DummyVecEnv([lambda: ImageOnly(Counting())]))
    model = DQN("CnnPolicy", env, seed=0, policy_kwargs={"normalize_images": True}, **kwargs)
    model.learn(150)
    assert isinstance(model.replay_buffer, LeanReplayBuffer) and model.replay_buffer.full
    with pytest.raises(UsageError, match="LeanReplayBuffer cannot store a Dict observation space; use LeanDict"):
        dqn_kwargs({"replay_buffer_class": "LeanReplayBuffer"}, SPACE)
    with pytest.raises(UsageError, match="LeanDictReplayBuffer cannot store a Box observation space; use LeanReplay"):
        dqn_kwargs({"replay_buffer_class": "LeanDictReplayBuffer"}, box)
    with pytest.raises(ValueError, match="needs a spaces.Box"):
        LeanReplayBuffer(10, SPACE, spaces.Discrete(2))
