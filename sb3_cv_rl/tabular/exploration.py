"""ε-greedy exploration schedules for the tabular learner.

The book decays ε with ``exp(+decay * episode)``, which keeps ε >= 1 forever; here the
exponent is negative, so ε falls from ``initial`` towards ``final``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ExponentialDecay:
    """``ε = final + (initial - final) * exp(-decay * episode)``.

    :param initial: ε at episode 0.
    :param final: the floor ε approaches.
    :param decay: rate per episode (> 0).
    """

    initial: float = 1.0
    final: float = 0.01
    decay: float = 1e-3

    def __call__(self, episode: int, progress: float) -> float:
        return self.final + (self.initial - self.final) * math.exp(-self.decay * episode)


@dataclass(frozen=True)
class LinearDecay:
    """ε falls linearly from ``initial`` to ``final`` over the first ``fraction`` of training.

    :param initial: ε at the start.
    :param final: ε from ``fraction`` of the total timesteps on.
    :param fraction: share (0, 1] of ``total_timesteps`` over which ε falls.
    """

    initial: float = 1.0
    final: float = 0.01
    fraction: float = 0.5

    def __call__(self, episode: int, progress: float) -> float:
        if progress >= self.fraction:
            return self.final
        return self.initial + (self.final - self.initial) * progress / self.fraction


SCHEDULES = {"exponential": ExponentialDecay, "linear": LinearDecay}


def make_schedule(
    kind: str, initial: float, final: float, decay: float, fraction: float
) -> ExponentialDecay | LinearDecay:
    """Build the schedule named ``kind`` ("exponential" or "linear") and check its values."""
    if kind not in SCHEDULES:
        raise ValueError(f"unknown exploration schedule {kind!r}; use one of {', '.join(SCHEDULES)}")
    for name, value in (("exploration_initial_eps", initial), ("exploration_final_eps", final)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {value}")
    if kind == "exponential":
        if decay <= 0:
            raise ValueError(f"exploration_decay must be > 0, got {decay}")
        return ExponentialDecay(initial, final, decay)
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"exploration_fraction must be in (0, 1], got {fraction}")
    return LinearDecay(initial, final, fraction)
