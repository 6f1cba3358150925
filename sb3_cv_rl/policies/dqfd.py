"""``DQfD``: Double DQN that also learns from a teacher's demonstrations, after Hester et al.
2018, "Deep Q-learning from Demonstrations".

The teacher's transitions are kept apart, in their own replay buffer that is never
overwritten. Before the learner acts, :meth:`DQfD.pretrain` takes gradient steps on them alone;
afterwards every batch mixes the learner's own transitions with a fraction of the teacher's.
The demonstrations add a large-margin loss to the TD loss,

    J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E),    l = margin where a != a_E, else 0,

which pushes the teacher's action ``a_E`` at least ``margin`` above every other action: without
it, actions the teacher never took keep whatever value the network guesses for them, and the
greedy policy picks them. (DQfD's prioritised replay, n-step term and L2 loss are left out.)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import TrainFreq
from stable_baselines3.common.utils import polyak_update

from sb3_cv_rl.policies.double_dqn import Batch, DoubleDQN


def concat_batches(first: Batch, second: Batch) -> Batch:
    """Two sampled batches as one, ``first``'s rows first."""
    def join(a: Any, b: Any) -> Any:
        if a is None:
            return None
        if isinstance(a, dict):
            return {key: th.cat([a[key], b[key]]) for key in a}
        return th.cat([a, b])

    return type(first)(*(join(a, b) for a, b in zip(first, second, strict=True)))


def large_margin_loss(q_values: th.Tensor, teacher_actions: th.Tensor, margin: float,
                      weights: th.Tensor | None = None) -> th.Tensor:
    """DQfD's ``J_E``, averaged over the rows: ``max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)``.

    :param q_values: (N, n_actions).
    :param teacher_actions: (N, 1) integer actions the teacher took.
    :param weights: (N,) each row's weight in the mean (None: 1 each), e.g.
        :func:`~sb3_cv_rl.policies.auxiliary.balanced_weights`.
    """
    margins = th.full_like(q_values, margin).scatter_(1, teacher_actions, 0.0)
    rows = (q_values + margins).max(dim=1).values - q_values.gather(1, teacher_actions).squeeze(1)
    return rows.mean() if weights is None else (weights * rows).mean()


class DQfD(DoubleDQN):
    """Double DQN (:class:`DoubleDQN`) with demonstrations in :attr:`demo_buffer`. Same saved
    files as SB3's ``DQN`` (``DQN.load`` reads them; the demonstrations are not saved).

    :param demo_fraction: the share of every batch drawn from the demonstrations, in [0, 1).
    :param margin: ``l`` of the large-margin loss (the Q-values' units: rewards as the learner
        sees them).
    :param margin_weight: the large-margin loss's weight beside the TD loss.
    Every other argument is :class:`DoubleDQN`'s (SB3 ``DQN``'s, ``huber_delta`` and ``advantage_learning``).
    """

    def __init__(self, *args: Any, demo_fraction: float = 0.25, margin: float = 0.8, margin_weight: float = 1.0,
                 **kwargs: Any) -> None:
        if not 0.0 <= demo_fraction < 1.0:
            raise ValueError(f"demo_fraction={demo_fraction!r}: expected a number in [0, 1)")
        if not margin >= 0.0 or not margin_weight >= 0.0:
            raise ValueError(f"margin={margin!r} and margin_weight={margin_weight!r} must be numbers >= 0")
        self.demo_fraction, self.margin, self.margin_weight = demo_fraction, margin, margin_weight
        self.demo_buffer: ReplayBuffer | None = None
        self._pretraining = False
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demo_buffer", "_pretraining"]

    def batch_loss(self, batch_size: int) -> th.Tensor:
        """TD loss on a batch of the learner's and the teacher's transitions, plus the
        large-margin loss on the teacher's (all of the batch while pretraining)."""
        if self.demo_buffer is None or self.demo_buffer.size() == 0:
            return super().batch_loss(batch_size)
        n_demo = batch_size if self._pretraining else max(1, round(batch_size * self.demo_fraction))
        batch: Batch = self.demo_buffer.sample(n_demo, env=self._vec_normalize_env)
        if n_demo < batch_size:
            own = self.replay_buffer.sample(batch_size - n_demo, env=self._vec_normalize_env)  # type: ignore[union-attr]
            batch = concat_batches(own, batch)
        q_values = self.q_net(batch.observations)
        actions = batch.actions.long()
        return self.td_loss(batch, q_values) + self.margin_weight * large_margin_loss(
            q_values[-n_demo:], actions[-n_demo:], self.margin)

    def target_copy_every(self) -> int:
        """Gradient steps between two copies of the target network while ``learn`` trains: SB3
        copies every ``target_update_interval // n_envs`` VecEnv steps, and trains
        ``gradient_steps`` (-1: one per transition) every ``train_freq`` VecEnv steps."""
        train_every = self.train_freq.frequency if isinstance(self.train_freq, TrainFreq) else 1
        per_train = self.gradient_steps if self.gradient_steps >= 0 else train_every * self.n_envs
        copy_every = max(self.target_update_interval // self.n_envs, 1)  # VecEnv steps
        return max(1, round(copy_every * per_train / max(1, train_every)))

    def pretrain(self, gradient_steps: int, batch_size: int | None = None) -> None:
        """Gradient steps on the demonstrations alone, the target network copied as often (in
        gradient steps) as training copies it; call before ``learn``.

        :raises ValueError: there are no demonstrations.
        """
        if self.demo_buffer is None or self.demo_buffer.size() == 0:
            raise ValueError("pretrain needs demonstrations: fill DQfD.demo_buffer first")
        batch_size = batch_size or self.batch_size
        frequency = self.target_copy_every()
        if not hasattr(self, "_logger"):  # learn() sets one up; the train step records to it
            self._logger = configure(None, [])
        self._pretraining = True
        try:
            done = 0
            while done < gradient_steps:
                steps = min(frequency, gradient_steps - done)
                self.train(steps, batch_size)
                polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), 1.0)
                done += steps
        finally:
            self._pretraining = False


def add_transitions(buffer: ReplayBuffer, obs: Any, new_obs: Any, actions: np.ndarray, rewards: np.ndarray,
                    dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
    """One VecEnv step into ``buffer`` as SB3's off-policy algorithms store it: where an
    episode ended, the next observation is its final one (``terminal_observation``), not the
    next episode's first."""
    next_obs = {key: value.copy() for key, value in new_obs.items()} if isinstance(new_obs, dict) else new_obs.copy()
    for index, done in enumerate(dones):
        final = infos[index].get("terminal_observation") if done else None
        if final is None:
            continue
        if isinstance(next_obs, dict):
            for key in next_obs:
                next_obs[key][index] = final[key]
        else:
            next_obs[index] = final
    buffer.add(obs, next_obs, actions, rewards, dones, infos)  # type: ignore[arg-type]

