"""What the speed benchmarks share: timing random-action steps, pinning to a core, and their
command-line arguments (with one-line errors)."""

from __future__ import annotations

import argparse
import os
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


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def core(text: str) -> int:
    """An argparse type: a CPU core this process may run on, or -1 for no pinning."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a core number or -1, got {text!r}") from None
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if value != -1 and allowed and value not in allowed:
        raise argparse.ArgumentTypeError(f"core {value} is not one of this machine's {allowed} (or -1)")
    return value


def pin_to(cpu: int) -> None:
    """Run this process on core ``cpu`` only (-1, or a system without affinity: no pinning)."""
    if cpu >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})
