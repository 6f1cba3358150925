"""DoubleDQN: the online network picks the next action, the target network values it."""

from __future__ import annotations

import pytest
import torch
from stable_baselines3 import DQN

from sb3_cv_rl.policies import DoubleDQN


def test_targets_value_the_online_networks_choice_with_the_target_network(tmp_path):
    model = DoubleDQN("MlpPolicy", "CartPole-v1", learning_starts=50, buffer_size=500, batch_size=64,
                      target_update_interval=10_000, train_freq=1, seed=0, policy_kwargs=dict(net_arch=[16]))
    model.learn(200)
    torch.manual_seed(0)
    with torch.no_grad():  # a target network that disagrees with the online one about the best action
        for parameter in model.q_net_target.parameters():
            parameter.normal_()
    batch = model.replay_buffer.sample(64)
    online = model.q_net(batch.next_observations)
    target = model.q_net_target(batch.next_observations)
    chosen = online.argmax(dim=1, keepdim=True)
    expected = batch.rewards + (1 - batch.dones) * model.gamma * torch.gather(target, 1, chosen)
    got = model.td_targets(batch)
    torch.testing.assert_close(got, expected)
    dqn_targets = batch.rewards + (1 - batch.dones) * model.gamma * target.max(dim=1, keepdim=True).values
    assert (got < dqn_targets - 1e-6).any()  # where the two networks disagree, Double DQN's is lower
    model.save(tmp_path / "model.zip")
    loaded = DQN.load(tmp_path / "model.zip")
    obs = batch.observations[:8].numpy()
    assert (loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]).all()


def test_advantage_learning_lowers_each_target_by_alpha_times_its_actions_gap():
    model = DoubleDQN("MlpPolicy", "CartPole-v1", learning_starts=50, buffer_size=500, batch_size=64,
                      train_freq=1, seed=0, advantage_learning=0.5, policy_kwargs=dict(net_arch=[16]))
    model.learn(200)
    batch = model.replay_buffer.sample(64)
    values = model.q_net_target(batch.observations).detach()
    gaps = values.max(dim=1, keepdim=True).values - torch.gather(values, 1, batch.actions.long())
    got = model.td_targets(batch)
    model.advantage_learning = 0.0
    plain = model.td_targets(batch)
    torch.testing.assert_close(got, plain - 0.5 * gaps)
    assert (gaps > 1e-4).any() and (gaps == 0).any()  # greedy rows keep their target, the others fall
    for bad in (1.0, -0.1, True, "0.9"):
        with pytest.raises(ValueError, match=r"advantage_learning=.*: expected a number in \[0, 1\)"):
            DoubleDQN("MlpPolicy", "CartPole-v1", advantage_learning=bad)


def test_huber_delta_sets_how_hard_a_large_td_error_pulls():
    """With SB3's threshold of 1, a TD error of 10 and one of 18 give the same gradient (a
    collision's penalty at 200 or 1000 after reward_scale 0.01); with 20 both are squared."""
    model = DoubleDQN("MlpPolicy", "CartPole-v1", learning_starts=50, buffer_size=500, batch_size=16,
                      train_freq=1, seed=0, policy_kwargs=dict(net_arch=[16]))
    model.learn(100)
    batch = model.replay_buffer.sample(16)
    targets = model.td_targets(batch)

    def q_gradient(delta, shift):
        """The TD loss's gradient on the Q-values of a batch whose first row's TD error is ``shift``."""
        model.huber_delta = delta
        q_values = model.q_net(batch.observations).detach()
        q_values = q_values.scatter(1, batch.actions.long(), targets)  # every TD error 0 ...
        q_values[0, batch.actions[0, 0]] += shift  # ... but the first row's
        q_values.requires_grad_()
        model.td_loss(batch, q_values).backward()
        return q_values.grad[0, batch.actions[0, 0]].item()

    assert q_gradient(1.0, 10.0) == q_gradient(1.0, 18.0) == pytest.approx(1 / 16)
    assert q_gradient(20.0, 10.0) == pytest.approx(10 / 16) and q_gradient(20.0, 18.0) == pytest.approx(18 / 16)
    model.huber_delta = 1.0  # SB3's loss exactly
    q_values = model.q_net(batch.observations)
    chosen = torch.gather(q_values, 1, batch.actions.long())
    assert torch.equal(model.td_loss(batch, q_values), torch.nn.functional.smooth_l1_loss(chosen, targets))
    for bad in (0, -1.0, True, "2"):
        with pytest.raises(ValueError, match="huber_delta=.*: expected a number > 0"):
            DoubleDQN("MlpPolicy", "CartPole-v1", huber_delta=bad)
