"""``DoubleDQN``: SB3's DQN with Double-DQN targets (van Hasselt et al. 2016).

DQN's target ``r + gamma * max_a Q_target(s', a)`` picks and evaluates the next action with
the same network, which over-estimates; Double DQN picks it with the online network and
evaluates it with the target network: ``r + gamma * Q_target(s', argmax_a Q(s', a))``.

The TD loss is Huber's, as SB3's DQN has it, with a threshold ``huber_delta`` (SB3's is 1):
a TD error within it is squared, one beyond it counts linearly, so its gradient is capped at
``huber_delta``. With the cap at 1, every error beyond 1 pulls alike, however large: a
collision costing five times as much moves the Q-values no more. A threshold above the
largest errors makes the loss the squared error, whose gradient grows with the error.

``advantage_learning=alpha`` (Bellemare et al. 2016, "Increasing the Action Gap") lowers the
target of every action by ``alpha`` times its gap to the best one, on the target network:
``y - alpha * (max_b Q_target(s, b) - Q_target(s, a))``. The greedy action keeps its target
and the others fall away from it, so the ranking of two actions whose values differ little,
e.g. braking and holding the speed for one step of 0.1 s, stands out of the Q-function's
errors. The greedy policy of the operator's fixed point is the optimal one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, ReplayBufferSamples
from torch.nn import functional as F

Batch = DictReplayBufferSamples | ReplayBufferSamples


class DoubleDQN(DQN):
    """SB3's ``DQN`` (same arguments, same saved files: ``DQN.load`` reads them) whose targets
    are Double DQN's.

    :param huber_delta: the TD errors' Huber threshold, > 0 (default 1, as SB3's DQN), in the
        Q-values' units: rewards as the learner sees them.
    :param advantage_learning: the advantage-learning ``alpha``, in [0, 1) (default 0: the
        Double DQN target as it is).
    Every other argument is SB3 ``DQN``'s.
    """

    def __init__(self, *args: Any, huber_delta: float = 1.0, advantage_learning: float = 0.0, **kwargs: Any) -> None:
        if isinstance(huber_delta, bool) or not isinstance(huber_delta, (int, float)) or not huber_delta > 0:
            raise ValueError(f"huber_delta={huber_delta!r}: expected a number > 0")
        if isinstance(advantage_learning, bool) or not isinstance(advantage_learning, (int, float)) \
                or not 0 <= advantage_learning < 1:
            raise ValueError(f"advantage_learning={advantage_learning!r}: expected a number in [0, 1)")
        self.huber_delta = float(huber_delta)
        self.advantage_learning = float(advantage_learning)
        super().__init__(*args, **kwargs)

    def td_targets(self, batch: Batch) -> th.Tensor:
        """``r + gamma * Q_target(s', argmax_a Q(s', a))`` for a sampled batch, (N, 1), less
        ``advantage_learning`` times the taken action's gap ``max_b Q_target(s, b) - Q_target(s, a)``."""
        discounts = batch.discounts if batch.discounts is not None else self.gamma
        with th.no_grad():
            next_actions = self.q_net(batch.next_observations).argmax(dim=1, keepdim=True)
            next_values = th.gather(self.q_net_target(batch.next_observations), dim=1, index=next_actions)
            targets = batch.rewards + (1 - batch.dones) * discounts * next_values
            if self.advantage_learning:
                values = self.q_net_target(batch.observations)
                gaps = values.max(dim=1, keepdim=True).values - th.gather(values, dim=1, index=batch.actions.long())
                targets = targets - self.advantage_learning * gaps
            return targets

    def td_loss(self, batch: Batch, q_values: th.Tensor) -> th.Tensor:
        """Huber's loss (threshold ``huber_delta``) on the TD errors of a sampled batch whose
        Q-values (N, n_actions) are ``q_values``."""
        return F.huber_loss(th.gather(q_values, dim=1, index=batch.actions.long()), self.td_targets(batch),
                            delta=self.huber_delta)

    def batch_loss(self, batch_size: int) -> th.Tensor:
        """The loss of one gradient step: Huber's on the TD errors of a sampled batch."""
        batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
        return self.td_loss(batch, self.q_net(batch.observations))

    def optimizers(self) -> list[th.optim.Optimizer]:
        """The optimisers every gradient step steps (all on the learning-rate schedule): the policy's."""
        return [self.policy.optimizer]

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        optimizers, losses = self.optimizers(), []
        self._update_learning_rate(optimizers)
        for _ in range(gradient_steps):
            loss = self.batch_loss(batch_size)
            losses.append(loss.item())
            for optimizer in optimizers:
                optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            for optimizer in optimizers:
                optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
