"""Recording episode returns and lengths during training, written as ``progress.csv``."""

from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_cv_rl.atomic_write import write_text_atomic

PROGRESS_COLUMNS = ("episode", "timesteps", "return", "length", "wall_time_s")

#: ``info`` keys of an episode's last step that become columns of ``progress.csv`` where the
#: env reports them (the driving world does): route share driven, collision (0/1), success (0/1).
EPISODE_INFO_COLUMNS = ("route_completion", "collision", "is_success")


@dataclass
class EpisodeLog:
    """Episodes finished so far, shared by every copy of a (vectorised) training env.

    ``timesteps`` counts env steps over all copies, so the curve's x-axis is the same
    total that ``learn(total_timesteps)`` counts.
    """

    rows: list[dict[str, float]] = field(default_factory=list)
    timesteps: int = 0
    start: float = field(default_factory=time.perf_counter)

    def add(self, episode_return: float, length: int, info: dict[str, Any] | None = None) -> None:
        """Record a finished episode; ``info`` is its last step's, for :data:`EPISODE_INFO_COLUMNS`."""
        row = {
            "episode": len(self.rows) + 1,
            "timesteps": self.timesteps,
            "return": float(episode_return),
            "length": int(length),
            "wall_time_s": round(time.perf_counter() - self.start, 4),
        }
        for key in EPISODE_INFO_COLUMNS:
            if info is not None and key in info:
                value = info[key]
                row[key] = float(value) if key == "route_completion" else int(bool(value))
        self.rows.append(row)

    @property
    def columns(self) -> list[str]:
        """The CSV's columns: :data:`PROGRESS_COLUMNS`, then the info columns any row has."""
        present = {key for row in self.rows for key in row}
        return [*PROGRESS_COLUMNS, *(key for key in EPISODE_INFO_COLUMNS if key in present)]

    def elapsed(self) -> float:
        """Seconds since the run started (a resumed run's clock goes on from its checkpoint)."""
        return time.perf_counter() - self.start

    def column(self, key: str) -> list[float]:
        """One column over all rows (rows without it are skipped)."""
        return [row[key] for row in self.rows if key in row]

    def to_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=self.columns, lineterminator="\n")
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
            self.log.add(self._return, self._length, info)
        return obs, reward, terminated, truncated, info


class RecordVecEpisodes(VecEnvWrapper):
    """:class:`RecordEpisodes` for a ``VecEnv`` whose envs can't be wrapped one by one (ale-py's
    native vector env): adds each finished episode of every env to an :class:`EpisodeLog`."""

    def __init__(self, venv: VecEnv, log: EpisodeLog) -> None:
        super().__init__(venv)
        self.log = log
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> Any:
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return self.venv.reset()

    def step_wait(self) -> Any:
        observations, rewards, dones, infos = self.venv.step_wait()
        self._returns += rewards
        self._lengths += 1
        self.log.timesteps += self.num_envs
        for env in np.flatnonzero(dones):
            self.log.add(self._returns[env], int(self._lengths[env]), infos[env])
            self._returns[env], self._lengths[env] = 0.0, 0
        return observations, rewards, dones, infos
