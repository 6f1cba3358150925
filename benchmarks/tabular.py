"""Our tabular Q-learner (train.py's presets) beside the book's Q-table loop, same envs and seeds.

For each env: training wall time (median over seeds), env steps, greedy success rate over
evaluation episodes (median over seeds), the exact success probability of the learned greedy
policy under the env's time limit (from the model, no sampling noise), the largest gap to
value iteration's Q* (gamma of the learner), and value iteration's optimum under the limit.

    python benchmarks/tabular.py            # 5 seeds, 1,000 evaluation episodes
    python benchmarks/tabular.py --seeds 2  # quicker
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import sb3_cv_rl  # noqa: F401  (registers the envs)
from sb3_cv_rl.tabular import QLearner, greedy_policy, policy_evaluation, value_iteration
from sb3_cv_rl.training.algorithms import learner_keys
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.presets import resolve_preset


class TableAgent:
    """A bare Q-table with SB3's predict (argmax, ties to the lowest action as np.argmax)."""

    def __init__(self, q_table: np.ndarray) -> None:
        self.q_table = q_table

    def predict(self, obs, deterministic=True):
        return np.asarray(self.q_table[int(obs)].argmax()), None


def book_loop(env: gym.Env, episodes: int, seed: int, alpha=0.1, gamma=0.9, max_steps=50,
              decay_rate=0.005, min_epsilon=0.01, max_epsilon=1.0) -> tuple[np.ndarray, int]:
    """The book's Q-table loop, its defects kept: ε = min + (max - min) * exp(+decay * episode)
    never falls below 1 (so every action is random), ties in argmax always go to action 0,
    and an episode is cut at ``max_steps`` whatever the env's own limit."""
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    q_table = np.zeros((env.observation_space.n, env.action_space.n))
    epsilon, steps = max_epsilon, 0
    state, _ = env.reset(seed=seed)
    for episode in range(episodes):
        if episode:
            state, _ = env.reset()
        for _ in range(max_steps):
            if rng.uniform(0, 1) > epsilon:
                action = int(np.argmax(q_table[state, :]))
            else:
                action = int(env.action_space.sample())
            new_state, reward, terminated, truncated, _ = env.step(action)
            steps += 1
            q_table[state, action] += alpha * (reward + gamma * np.max(q_table[new_state, :]) - q_table[state, action])
            state = new_state
            if terminated or truncated:
                break
        epsilon = min_epsilon + (max_epsilon - min_epsilon) * np.exp(decay_rate * episode)
    return q_table, steps


@dataclass
class Row:
    env_id: str
    learner: str
    seconds: list[float]
    steps: list[int]
    success: list[float]
    exact_success: list[float]
    q_gap: list[float]
    optimum: float


def exact_success(env: gym.Env, q_table: np.ndarray, limit: int) -> float:
    """Probability that the greedy policy reaches the goal within ``limit`` steps."""
    return float(policy_evaluation(env, greedy_policy(q_table), gamma=1.0, tol=0.0, max_iterations=limit)[0])


def measure(env_id: str, book_episodes: int | None, seeds: list[int], eval_episodes: int) -> list[Row]:
    env = gym.make(env_id)
    limit = env.spec.max_episode_steps
    optimum = float(value_iteration(env, gamma=1.0, horizon=limit)[0][0])
    preset = resolve_preset("qlearning", env_id, {}, learner_keys("qlearning"))
    _, Q_star = value_iteration(env, gamma=preset.learner_kwargs["gamma"])
    _, Q_star_book = value_iteration(env, gamma=0.9)
    ours = Row(env_id, "QLearner (train.py preset)", [], [], [], [], [], optimum)
    book = Row(env_id, f"book loop, {book_episodes:,} episodes", [], [], [], [], [], optimum)
    for seed in seeds:
        learner = QLearner(gym.make(env_id), seed=seed, **preset.learner_kwargs)
        start = time.perf_counter()
        learner.learn(preset.n_timesteps)
        ours.seconds.append(time.perf_counter() - start)
        ours.steps.append(learner.num_timesteps)
        result = evaluate(learner, gym.make(env_id), eval_episodes, seed=10_000 + seed)
        ours.success.append(float(np.mean(result.successes)))
        ours.exact_success.append(exact_success(env, learner.q_table, limit))
        ours.q_gap.append(float(np.abs(learner.q_table - Q_star).max()))
        if book_episodes:
            start = time.perf_counter()
            q_table, steps = book_loop(gym.make(env_id), book_episodes, seed)
            book.seconds.append(time.perf_counter() - start)
            book.steps.append(steps)
            result = evaluate(TableAgent(q_table), gym.make(env_id), eval_episodes, seed=10_000 + seed)
            book.success.append(float(np.mean(result.successes)))
            book.exact_success.append(exact_success(env, q_table, limit))
            book.q_gap.append(float(np.abs(q_table - Q_star_book).max()))
    return [ours, book] if book_episodes else [ours]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default 5)")
    parser.add_argument("--eval-episodes", type=int, default=1000, help="greedy evaluation episodes (default 1000)")
    parser.add_argument("--skip-8x8", action="store_true", help="leave out FrozenLake8x8-v1 (the slowest row)")
    args = parser.parse_args()
    seeds = list(range(args.seeds))
    cases = [("sb3_cv_rl/FrozenLake-v0", 1000), ("FrozenLake-v1", 10_000)]
    if not args.skip_8x8:
        cases.append(("FrozenLake8x8-v1", 10_000))
    rows = [row for env_id, episodes in cases for row in measure(env_id, episodes, seeds, args.eval_episodes)]

    median = statistics.median
    print(f"seeds {seeds}, {args.eval_episodes} greedy evaluation episodes per seed; medians over seeds "
          "(min–max in brackets)\n")
    header = ("| env | learner | train time (s) | env steps | greedy success | exact success in time limit "
              "| max abs(Q - Q*) | value-iteration optimum |")
    print(header)
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row.env_id} | {row.learner} | {median(row.seconds):.2f} | {int(median(row.steps)):,} | "
              f"{median(row.success):.3f} [{min(row.success):.3f}–{max(row.success):.3f}] | "
              f"{median(row.exact_success):.3f} | {median(row.q_gap):.1e} | {row.optimum:.3f} |")


if __name__ == "__main__":
    main()
