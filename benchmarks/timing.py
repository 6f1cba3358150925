"""Timing random-action steps of an env, shared by the speed benchmarks."""

from __future__ import annotations

import time

import gymnasium as gym


def time_random_steps(env: gym.Env, steps: int, seed: int) -> float:
    """Seconds for ``steps`` random-action steps from ``env.reset(seed=seed)``, resetting when an
    episode ends (the resets are part of the time; drawing the actions is not)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - start
