"""Evaluation: how episodes end, counted per end, on an env whose ends the test scripts."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_cv_rl.training.evaluation import EpsilonGreedy, RandomAgent, driving_score, evaluate, figures_text


class ScriptedEnds(gym.Env):
    """Episode k ends after one step the way ``ENDS[k % len(ENDS)]`` says, with the info keys
    of the driving world."""

    ENDS = ("vehicle", "success", "out", "time", "vehicle", "walker", True, "out")

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.episode = -1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.episode += 1
        return np.zeros(1, np.float32), {}

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict]:
        end = self.ENDS[self.episode % len(self.ENDS)]
        collision = end if end in ("vehicle", "walker", True) else False
        info = {"collision": collision, "is_success": end == "success", "route_completion": 0.5}
        return np.zeros(1, np.float32), 1.0, end != "time", end == "time", info


def test_episode_ends_are_counted_per_end_most_frequent_first():
    env = ScriptedEnds()
    result = evaluate(RandomAgent(env.action_space), env, n_episodes=9)
    summary = result.summary()
    assert summary["episode_ends"] == {"collision: vehicle": 3, "collision": 1, "collision: walker": 1,
                                       "success": 1, "terminated": 2, "time limit": 1}
    assert list(summary["episode_ends"])[:2] == ["collision: vehicle", "terminated"]
    assert summary["collision_rate"] == 5 / 9 and summary["success_rate"] == 1 / 9


def test_an_env_without_collisions_ends_by_termination_or_time_limit():
    env = gym.make("CartPole-v1", max_episode_steps=5)
    summary = evaluate(RandomAgent(env.action_space), env, n_episodes=4, seed=0).summary()
    assert sum(summary["episode_ends"].values()) == 4
    assert set(summary["episode_ends"]) <= {"terminated", "time limit"}
    assert "collision_rate" not in summary and "driving_score" not in summary


@pytest.mark.parametrize("collision, score", [(False, 0.8), ("vehicle", 0.48), ("walker", 0.4), ("kerb", 0.52),
                                              ("building", 0.52), (True, 0.52)])
def test_the_driving_score_is_the_route_completion_times_carlas_collision_penalty(collision, score):
    assert driving_score(0.8, collision) == pytest.approx(score)


def test_the_driving_score_of_an_evaluation_is_its_episodes_mean():
    env = ScriptedEnds()
    summary = evaluate(RandomAgent(env.action_space), env, n_episodes=8).summary()
    # route completion 0.5 in every episode: vehicle, success, out, time, vehicle, walker, True, out
    expected = 0.5 * (0.6 + 1 + 1 + 1 + 0.6 + 0.5 + 0.65 + 1) / 8
    assert summary["driving_score"] == pytest.approx(expected)


def test_figures_text_names_the_figures_the_summary_has():
    assert figures_text({"mean_return": 2.0, "std_return": 0.5}) == "mean return 2.000 ± 0.500"
    assert figures_text({"mean_return": 2.0, "std_return": 0.5, "route_completion": 0.25, "collision_rate": 0.1}) \
        == "mean return 2.000 ± 0.500, route 0.250, collisions 0.100"
    assert figures_text({"mean_return": 2.0, "std_return": 0.5, "driving_score": 0.75}) \
        == "mean return 2.000 ± 0.500, driving score 0.750"


class AlwaysZero:
    """A model that always takes action 0, and says whether it was asked deterministically."""

    def __init__(self) -> None:
        self.asked: list[bool] = []

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[int, None]:
        self.asked.append(deterministic)
        return 0, None


def epsilon_actions(epsilon: float, seed: int | None, steps: int = 2000) -> np.ndarray:
    agent = EpsilonGreedy(AlwaysZero(), spaces.Discrete(9), epsilon, seed=seed)
    return np.array([int(agent.predict(None)[0]) for _ in range(steps)])


def test_epsilon_greedy_takes_a_random_action_with_probability_epsilon():
    assert not epsilon_actions(0.0, seed=0).any()
    model = AlwaysZero()
    EpsilonGreedy(model, spaces.Discrete(9), 0.0).predict(None, deterministic=False)
    assert model.asked == [False]
    # a random action is 0 one time in 9: the model's action stands in 1 - 8/9 * epsilon of the steps
    for epsilon in (0.25, 1.0):
        actions = epsilon_actions(epsilon, seed=1, steps=4000)
        assert np.mean(actions != 0) == pytest.approx(8 / 9 * epsilon, abs=0.03)
        assert set(actions[actions != 0]) == set(range(1, 9))


def test_a_seeded_epsilon_greedy_evaluation_repeats_and_seeds_differ():
    np.testing.assert_array_equal(epsilon_actions(0.5, seed=3), epsilon_actions(0.5, seed=3))
    assert (epsilon_actions(0.5, seed=3) != epsilon_actions(0.5, seed=4)).any()


@pytest.mark.parametrize("epsilon", [-0.1, 1.5])
def test_an_epsilon_outside_zero_and_one_is_refused(epsilon):
    with pytest.raises(ValueError, match="epsilon must lie in"):
        EpsilonGreedy(AlwaysZero(), spaces.Discrete(9), epsilon)
