"""The tabular Q-learner: convergence, bootstrapping rules, exploration, seeds, persistence."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_cv_rl.envs.grid_world import RIGHT
from sb3_cv_rl.tabular import ExponentialDecay, LinearDecay, QLearner, value_iteration


def test_converges_to_value_iteration_on_the_deterministic_map():
    env = gym.make("sb3_cv_rl/FrozenLake-v0")
    learner = QLearner(env, learning_rate=1.0, gamma=0.9, exploration_decay=1e-3, seed=0)
    learner.learn(20_000)
    _, Q_star = value_iteration(env, gamma=0.9)
    assert np.abs(learner.q_table - Q_star).max() < 1e-3
    assert learner.num_timesteps == 20_000


def greedy_learner(env: gym.Env, gamma: float) -> QLearner:
    """No exploration: ε is 0 throughout, so the table alone decides each action."""
    return QLearner(env, learning_rate=1.0, gamma=gamma, exploration="linear",
                    exploration_initial_eps=0.0, exploration_final_eps=0.0, seed=0)


def test_truncated_transition_still_bootstraps():
    env = gym.make("sb3_cv_rl/GridWorld-v0", layout=["SFG"], max_episode_steps=1)
    learner = greedy_learner(env, gamma=0.5)
    learner.q_table[0] = [0, 0, 0.1, 0]  # greedy: right
    learner.q_table[1] = [1, 1, 1, 1]
    learner.learn(1)
    assert learner.q_table[0, RIGHT] == pytest.approx(0.5)  # 0 + 0.5 * max Q[1]


def test_terminated_transition_does_not_bootstrap():
    env = gym.make("sb3_cv_rl/GridWorld-v0", layout=["SG"])
    learner = greedy_learner(env, gamma=0.5)
    learner.q_table[0] = [0, 0, 0.1, 0]
    learner.q_table[1] = [5, 5, 5, 5]
    learner.learn(1)
    assert learner.q_table[0, RIGHT] == pytest.approx(1.0)


def test_ties_are_broken_at_random_during_training():
    env = gym.make("sb3_cv_rl/GridWorld-v0", layout=["FFF", "FSF", "FFF", "GFF"])
    learner = greedy_learner(env, gamma=0.9)
    first_actions = []

    def record(local_vars, global_vars):
        if local_vars["step"] == 0 or local_vars["terminated"] or local_vars["truncated"]:
            first_actions.append(local_vars["action"])

    for _ in range(40):
        learner.q_table[:] = 0.0
        learner.learn(1, callback=record)
    assert len(set(first_actions)) == 4  # all four tied actions get chosen from the start cell


def test_predict_shapes_and_tie_breaking():
    learner = QLearner(gym.make("sb3_cv_rl/GridWorld-v0"), seed=0)
    learner.q_table[3] = [0, 2, 2, 1]
    action, state = learner.predict(3)
    assert action.shape == () and int(action) == 1 and state is None
    actions, _ = learner.predict(np.array([3, 3, 0]))
    assert actions.tolist() == [1, 1, 0]
    sampled = {int(learner.predict(3, deterministic=False)[0]) for _ in range(50)}
    assert sampled == {1, 2}


def test_same_seed_same_table_other_seed_other_table():
    def table(seed):
        learner = QLearner(gym.make("FrozenLake-v1"), seed=seed)
        return learner.learn(3000).q_table

    np.testing.assert_array_equal(table(7), table(7))
    assert not np.array_equal(table(7), table(8))


def test_save_load_round_trip(tmp_path):
    env = gym.make("sb3_cv_rl/FrozenLake-v0")
    learner = QLearner(env, learning_rate=0.5, gamma=0.8, exploration="linear", seed=3).learn(2000)
    path = learner.save(tmp_path / "agent")
    assert path.name == "agent.npz"
    assert not list(tmp_path.glob(".*tmp*"))  # the temporary file was renamed away
    with np.load(path) as data:
        np.testing.assert_array_equal(data["q_table"], learner.q_table)
    loaded = QLearner.load(path, env=env)
    np.testing.assert_array_equal(loaded.q_table, learner.q_table)
    assert loaded.hyperparameters() == learner.hyperparameters()
    assert loaded.num_timesteps == 2000
    observations = np.arange(16)
    np.testing.assert_array_equal(loaded.predict(observations)[0], learner.predict(observations)[0])


def test_load_rejects_foreign_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a Q-table"):
        QLearner.load(bad)


def test_rejects_non_discrete_envs_and_bad_values():
    with pytest.raises(ValueError, match="Discrete observation and action"):
        QLearner(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="learning_rate"):
        QLearner(gym.make("FrozenLake-v1"), learning_rate=0.0)
    with pytest.raises(ValueError, match="exploration schedule"):
        QLearner(gym.make("FrozenLake-v1"), exploration="boltzmann")
    with pytest.raises(ValueError, match="total_timesteps"):
        QLearner(gym.make("FrozenLake-v1")).learn(0)


def test_exponential_decay_falls_not_rises():
    schedule = ExponentialDecay(initial=1.0, final=0.01, decay=0.01)
    values = [schedule(episode, 0.0) for episode in (0, 10, 100, 1000)]
    assert values[0] == pytest.approx(1.0)
    assert all(a > b for a, b in zip(values, values[1:]))
    assert values[-1] == pytest.approx(0.01, abs=1e-4)


def test_linear_decay_reaches_final_at_fraction():
    schedule = LinearDecay(initial=1.0, final=0.1, fraction=0.5)
    assert schedule(0, 0.0) == 1.0
    assert schedule(0, 0.25) == pytest.approx(0.55)
    assert schedule(0, 0.5) == pytest.approx(0.1)
    assert schedule(0, 0.9) == pytest.approx(0.1)


def test_exploration_rate_follows_the_schedule_during_learning():
    learner = QLearner(gym.make("sb3_cv_rl/FrozenLake-v0"), exploration_decay=0.05, seed=0)
    learner.learn(5000)
    expected = learner.schedule(learner.num_episodes, 1.0)
    assert learner.exploration_rate == pytest.approx(expected)
    assert learner.exploration_rate < 0.1
