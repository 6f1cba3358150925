"""Recording episode returns and lengths during training, written as ``progress.csv``."""

from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from sb3_cv_rl.atomic_write import write_text_atomic

PROGRESS_COLUMNS = ("episode", "timesteps", "return", "length", "wall_time_s")


@dataclass
class EpisodeLog:
    """Episodes finished so far, shared by every copy of a (vectorised) training env.

    ``timesteps`` counts env steps over all copies, so the curve's x-axis is the same
    total that ``learn(total_timesteps)`` counts.
    """

    rows: list[dict[str, float]] = field(default_factory=list)
    timesteps: int = 0
    start: float = field(default_factory=time.perf_counter)

    def add(self, episode_return: float, length: int) -> None:
        self.rows.append(
            {
                "episode": len(self.rows) + 1,
                "timesteps": self.timesteps,
                "return": float(episode_return),
                "length": int(length),
                "wall_time_s": round(time.perf_counter() - self.start, 4),
            }
        )

    def to_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=PROGRESS_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(self.rows)
        return buffer.getvalue()

    def save(self, path: str | Path) -> None:
        write_text_atomic(path, self.to_csv())


class RecordEpisodes(gym.Wrapper):
    """Adds each finished episode (terminated or truncated) to an :class:`EpisodeLog`."""

    def __init__(self, env: gym.Env, log: EpisodeLog) -> None:
        super().__init__(env)
        self.log = log
        self._return = 0.0
        self._length = 0

    def reset(self, **kwargs: Any):
        self._return, self._length = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        self._length += 1
        self.log.timesteps += 1
        if terminated or truncated:
            self.log.add(self._return, self._length)
        return obs, reward, terminated, truncated, info
