"""``LeanDictReplayBuffer``: SB3's ``DictReplayBuffer`` with each observation stored once;
``LeanReplayBuffer``: the same for a Box observation (Atari's frame stacks), with n-step returns.

SB3's ``DictReplayBuffer`` keeps ``observations`` and ``next_observations``, so a Dict of
images takes twice its size (it cannot use ``optimize_memory_usage``). Here the next
observation of slot ``i`` is read from slot ``i + 1``, as ``optimize_memory_usage`` does for
plain Boxes. At an episode end the following slot will hold the next episode's first
observation, so the final observation (``terminal_observation``, which SB3 bootstraps from
after a time-limit truncation) is kept aside until its slot is overwritten.

With ``n_steps > 1`` it samples n-step returns, as SB3's ``NStepReplayBuffer`` does for plain
Boxes (SB3 has none for Dict observations): the reward summed over the next ``n_steps``
transitions, discounted, up to the first episode end or the newest transition, and the
observation after the last of them with the discount ``gamma ** k`` for its value.

With ``label_key`` it also keeps, per transition, an integer label that the env gives in
``info[label_key]`` for the observation it returns (e.g. the driving world's
:class:`~sb3_cv_rl.envs.driving.labels.IntersectionLabel`), and samples
:class:`LabelledSamples`: the label of each sampled observation, -1 where it is unknown (an
episode's first observation, whose label came with ``reset``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize


class LabelledSamples(NamedTuple):
    """SB3's ``DictReplayBufferSamples`` with the label of each sampled observation."""

    observations: dict[str, th.Tensor]
    actions: th.Tensor
    next_observations: dict[str, th.Tensor]
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor | None
    labels: th.Tensor  # (N,) int64, -1: unknown


def replay_memory_bytes(observation_space: spaces.Space, action_space: spaces.Space, buffer_size: int,
                        observations_twice: bool = False) -> int:
    """Bytes a replay buffer of ``buffer_size`` transitions allocates: its observations (twice
    when it keeps ``next_observations`` apart, as SB3's ``DictReplayBuffer`` and its plain
    ``ReplayBuffer`` without ``optimize_memory_usage`` do), actions, rewards, dones, timeouts.
    The final observations of episodes that :class:`LeanDictReplayBuffer` keeps aside (one per
    episode) are not counted."""
    parts = observation_space.spaces.values() if isinstance(observation_space, spaces.Dict) else [observation_space]
    obs_bytes = sum(int(np.prod(space.shape or (1,))) * np.dtype(space.dtype).itemsize for space in parts)
    action_dim = int(np.prod(action_space.shape or (1,)))
    # SB3 stores float64 actions as float32
    action_itemsize = 4 if np.dtype(action_space.dtype) == np.float64 else np.dtype(action_space.dtype).itemsize
    per_transition = obs_bytes * (2 if observations_twice else 1) + action_dim * action_itemsize + 3 * 4
    return buffer_size * per_transition


class LeanDictReplayBuffer(ReplayBuffer):
    """A replay buffer for Dict observations that stores each observation once.

    Once full, the slot at ``pos`` is never drawn (its observation has been overwritten by the
    latest next observation), as with SB3's ``optimize_memory_usage``. Otherwise it samples
    the same transitions (obs, action, reward, next_obs, done) as SB3's
    ``DictReplayBuffer`` in about half its memory. Pass it as ``replay_buffer_class`` of any
    off-policy algorithm::

        DQN("MultiInputPolicy", env, replay_buffer_class=LeanDictReplayBuffer)

    :param buffer_size: transitions kept, over all envs.
    :param observation_space: a ``spaces.Dict``.
    :param action_space: the action space.
    :param device: where sampled tensors go.
    :param n_envs: parallel envs.
    :param optimize_memory_usage: accepted for SB3's signature; the buffer is always lean.
    :param handle_timeout_termination: bootstrap after time-limit truncations (SB3's default).
    :param n_steps: transitions summed into each sampled return (1: one-step returns).
    :param gamma: the discount of the n-step returns (the algorithm's ``gamma``; unused with
        ``n_steps=1``).
    :param label_key: keep ``info[label_key]`` (an int >= 0) as the label of the observation
        returned with it, and sample :class:`LabelledSamples`; None: no labels.
    """

    observation_space: spaces.Dict
    obs_shape: dict[str, tuple[int, ...]]  # type: ignore[assignment]
    observations: dict[str, np.ndarray]  # type: ignore[assignment]

    def __init__(self, buffer_size: int, observation_space: spaces.Dict, action_space: spaces.Space,
                 device: th.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, n_steps: int = 1, gamma: float = 0.99,
                 label_key: str | None = None) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"LeanDictReplayBuffer needs a spaces.Dict observation space, got "
                             f"{observation_space}; use SB3's ReplayBuffer(optimize_memory_usage=True)")
        if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
            raise ValueError(f"n_steps={n_steps!r}: expected an int >= 1")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma={gamma!r}: expected a number in [0, 1]")
        self.n_steps, self.gamma, self.label_key = n_steps, float(gamma), label_key
        # ReplayBuffer.__init__ would allocate Box-shaped arrays: skip to BaseBuffer's
        super(ReplayBuffer, self).__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        if self.buffer_size < 2:
            raise ValueError(f"buffer_size={buffer_size} with {n_envs} env(s): a lean buffer needs at "
                             "least 2 slots per env")
        self.optimize_memory_usage = True
        self.handle_timeout_termination = handle_timeout_termination
        self.observations = {
            key: np.zeros((self.buffer_size, self.n_envs, *shape), dtype=observation_space[key].dtype)
            for key, shape in self.obs_shape.items()
        }
        self.actions = np.zeros((self.buffer_size, self.n_envs, self.action_dim),
                                dtype=self._maybe_cast_dtype(action_space.dtype))
        self.rewards = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.dones = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.timeouts = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        # final observations of episodes that ended at (slot, env)
        self.has_final = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        self.final_observations: dict[tuple[int, int], dict[str, np.ndarray]] = {}
        # with label_key: the label of the observation in (slot, env); -1: unknown
        self.labels = None if label_key is None else np.full((self.buffer_size, self.n_envs), -1, dtype=np.int16)

    @property
    def nbytes(self) -> int:
        """Bytes held now, final observations included."""
        arrays = [*self.observations.values(), self.actions, self.rewards, self.dones, self.timeouts,
                  self.has_final, *([] if self.labels is None else [self.labels])]
        kept = sum(obs.nbytes for final in self.final_observations.values() for obs in final.values())
        return sum(array.nbytes for array in arrays) + kept

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        pos, following = self.pos, (self.pos + 1) % self.buffer_size
        if self.labels is not None:
            labels = self._labels_of(infos)  # refused before anything is written
            # slot pos kept the label of the previous step's next observation, which obs is,
            # unless that step ended its episode: obs is then the next episode's first
            self.labels[pos][self.dones[(pos - 1) % self.buffer_size] > 0] = -1
            self.labels[following] = labels  # the next observations' labels go with their slot
        for env in map(int, np.flatnonzero(self.has_final[pos])):
            del self.final_observations[(pos, env)]
        self.has_final[pos] = False
        next_rows = {}
        for key, store in self.observations.items():
            shape = (self.n_envs, *self.obs_shape[key])  # Discrete keys come as (n_envs,)
            store[pos] = np.asarray(obs[key]).reshape(shape)
            store[following] = next_rows[key] = np.asarray(next_obs[key]).reshape(shape)
        for env in map(int, np.flatnonzero(done)):
            self.has_final[pos, env] = True
            self.final_observations[(pos, env)] = {key: rows[env].copy() for key, rows in next_rows.items()}
        self.actions[pos] = np.asarray(action).reshape((self.n_envs, self.action_dim))
        self.rewards[pos] = np.asarray(reward)
        self.dones[pos] = np.asarray(done)
        if self.handle_timeout_termination:
            self.timeouts[pos] = np.array([info.get("TimeLimit.truncated", False) for info in infos])
        self.pos = following
        if self.pos == 0:
            self.full = True

    def _labels_of(self, infos: list[dict[str, Any]]) -> list[int]:
        """``info[label_key]`` of every env, checked: an int from -1 (unknown) to 32767."""
        key = str(self.label_key)
        if any(key not in info for info in infos):
            raise ValueError(f"the env's info has no {key!r}: LeanDictReplayBuffer(label_key={key!r}) needs an env "
                             f"that labels its observations (e.g. the driving world's IntersectionLabel)")
        labels = [info[key] for info in infos]
        if any(isinstance(label, bool) or not isinstance(label, (int, np.integer)) or not -1 <= label < 2 ** 15
               for label in labels):
            raise ValueError(f"info[{key!r}] must be an int from 0 to 32767 (or -1: unknown), got {labels}")
        return labels

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        last, rewards, discounts = self._returns(batch_inds, env_indices, env)
        following = (last + 1) % self.buffer_size
        obs = {key: store[batch_inds, env_indices] for key, store in self.observations.items()}
        next_obs = {key: store[following, env_indices] for key, store in self.observations.items()}
        for i in np.flatnonzero(self.has_final[last, env_indices]):
            final = self.final_observations[(int(last[i]), int(env_indices[i]))]
            for key in next_obs:
                next_obs[key][i] = final[key]
        obs_, next_obs_ = self._normalize_obs(obs, env), self._normalize_obs(next_obs, env)
        assert isinstance(obs_, dict) and isinstance(next_obs_, dict)
        dones = self.dones[last, env_indices] * (1 - self.timeouts[last, env_indices])
        samples = DictReplayBufferSamples(
            observations={key: self.to_torch(value) for key, value in obs_.items()},
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={key: self.to_torch(value) for key, value in next_obs_.items()},
            dones=self.to_torch(dones).reshape(-1, 1),
            rewards=self.to_torch(rewards),
            discounts=None if discounts is None else self.to_torch(discounts),
        )
        if self.labels is None:
            return samples
        labels = th.as_tensor(self.labels[batch_inds, env_indices].astype(np.int64), device=self.device)
        return LabelledSamples(**samples._asdict(), labels=labels)  # type: ignore[return-value]

    def _returns(self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """For each sampled transition: the slot of the last transition its return sums, the
        return (N, 1), and the discount of the value after it (N, 1; None for one-step returns).

        A return stops at the first episode end (termination or truncation) and at the newest
        transition (``pos - 1``), whose successor is the oldest one once the buffer is full."""
        steps = np.arange(self.n_steps)
        slots = (batch_inds[:, None] + steps) % self.buffer_size  # (N, n_steps)
        envs = env_indices[:, None]
        newest = (self.pos - 1) % self.buffer_size
        ends = (self.dones[slots, envs] > 0) | (self.timeouts[slots, envs] > 0) | (slots == newest)
        length = np.where(ends.any(axis=1), ends.argmax(axis=1) + 1, self.n_steps)  # transitions summed
        summed = steps[None, :] < length[:, None]
        weights = self.gamma ** steps.astype(np.float32) * summed
        rewards = (self._normalize_reward(self.rewards[slots, envs], env) * weights).sum(axis=1, keepdims=True)
        discounts = (self.gamma ** length.astype(np.float32)).reshape(-1, 1) if self.n_steps > 1 else None
        return slots[np.arange(len(batch_inds)), length - 1], rewards, discounts


class LeanReplayBuffer(LeanDictReplayBuffer):
    """:class:`LeanDictReplayBuffer` for a Box observation space: each observation stored once,
    final observations kept aside, n-step returns (``n_steps``), labels (``label_key``).

    SB3's ``NStepReplayBuffer`` cannot use ``optimize_memory_usage`` and keeps every next
    observation apart: for Pong's (4, 80, 80) uint8 frame stacks, 51.2 KB a transition where
    this buffer takes 25.6 KB, with the same samples (the slot at ``pos`` of a full buffer
    aside)::

        DQN("CnnPolicy", env, replay_buffer_class=LeanReplayBuffer, replay_buffer_kwargs={"n_steps": 3})

    It samples SB3's ``ReplayBufferSamples`` (or :class:`LabelledSamples` with
    ``label_key``), whose observations are tensors.
    """

    #: the one key under which the Box observations are stored
    KEY = "observation"

    def __init__(self, buffer_size: int, observation_space: spaces.Box, action_space: spaces.Space,
                 device: th.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, n_steps: int = 1, gamma: float = 0.99,
                 label_key: str | None = None) -> None:
        if not isinstance(observation_space, spaces.Box):
            raise ValueError(f"LeanReplayBuffer needs a spaces.Box observation space, got {observation_space}; "
                             "use LeanDictReplayBuffer for a spaces.Dict")
        super().__init__(buffer_size, spaces.Dict({self.KEY: observation_space}), action_space, device, n_envs,
                         optimize_memory_usage, handle_timeout_termination, n_steps, gamma, label_key)

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray,  # type: ignore[override]
            reward: np.ndarray, done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        super().add({self.KEY: obs}, {self.KEY: next_obs}, action, reward, done, infos)

    def _normalize_obs(self, obs: Any, env: VecNormalize | None = None) -> Any:  # type: ignore[override]
        return obs if env is None else {self.KEY: env.normalize_obs(obs[self.KEY])}

    def _get_samples(self, batch_inds: np.ndarray,  # type: ignore[override]
                     env: VecNormalize | None = None) -> ReplayBufferSamples:
        samples = super()._get_samples(batch_inds, env)
        fields = {**samples._asdict(), "observations": samples.observations[self.KEY],
                  "next_observations": samples.next_observations[self.KEY]}
        if isinstance(samples, LabelledSamples):
            return LabelledSamples(**fields)
        return ReplayBufferSamples(**fields)
