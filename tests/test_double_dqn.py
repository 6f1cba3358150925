"""DoubleDQN: the online network picks the next action, the target network values it."""

from __future__ import annotations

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
