"""Callbacks of a training run."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_cv_rl.training.episode_log import EpisodeLog
from sb3_cv_rl.training.evaluation import evaluate


def save_sb3_model(model: Any, path: Path) -> Path:
    """``model.save(path)`` atomically: a temporary name in the same folder, then a rename.
    (SB3 appends ".zip" to a name without it, so the temporary name keeps the suffix.)"""
    temporary = path.parent / f".tmp-{os.getpid()}-{path.name}"
    model.save(temporary)
    os.replace(temporary, path)
    return path


class SaveProgress(BaseCallback):
    """Writes the episode log to ``path`` (atomically) every ``every_steps`` env steps, so a
    long run can be followed while it trains, and prints one line of the recent episodes'
    figures to stderr.

    :param log: the run's episode log.
    :param path: where ``progress.csv`` goes (inside the run's partial folder).
    :param every_steps: env steps between writes (over all envs).
    :param recent: episodes the printed line averages over.
    """

    def __init__(self, log: EpisodeLog, path: str | Path, every_steps: int = 10_000, recent: int = 20) -> None:
        super().__init__()
        self.log = log
        self.path = Path(path)
        self.every_steps = every_steps
        self.recent = recent
        self._next = every_steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every_steps
            self.log.save(self.path)
            print(self.status_line(), file=sys.stderr, flush=True)
        return True

    def status_line(self) -> str:
        """``steps N | episodes E | last 20: return R, route 0.xx, collisions 0.xx``."""
        rows = self.log.rows[-self.recent:]
        parts = [f"steps {self.num_timesteps}", f"episodes {len(self.log.rows)}"]
        if rows:
            figures = [f"return {sum(r['return'] for r in rows) / len(rows):.1f}"]
            for key, label in (("route_completion", "route"), ("collision", "collisions")):
                values = [r[key] for r in rows if key in r]
                if values:
                    figures.append(f"{label} {sum(values) / len(values):.2f}")
            parts.append(f"last {len(rows)}: " + ", ".join(figures))
        return " | ".join(parts)


class KeepBestModel(BaseCallback):
    """Every ``every_steps`` env steps, plays ``episodes`` deterministic episodes on ``env``
    (always from the same seed, so every round plays the same episodes) and saves the model to
    ``path`` (atomically) when its mean return is the best so far, as rl-zoo3's
    ``best_model.zip``. ``history`` keeps each round's figures.

    :param env: a single evaluation env, apart from the training envs.
    :param path: where the best model goes.
    :param every_steps: env steps between evaluations (over all envs).
    :param episodes: episodes per evaluation.
    :param seed: seed of each evaluation's first episode.
    """

    def __init__(self, env: Any, path: str | Path, every_steps: int, episodes: int, seed: int) -> None:
        super().__init__()
        self.env = env
        self.path = Path(path)
        self.every_steps = every_steps
        self.episodes = episodes
        self.seed = seed
        self.best_return = -math.inf
        self.best_step: int | None = None
        self.history: list[dict[str, Any]] = []
        self._next = every_steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every_steps
            self.evaluate_now()
        return True

    def evaluate_now(self) -> None:
        figures = evaluate(self.model, self.env, self.episodes, seed=self.seed).summary()
        figures["timesteps"] = self.num_timesteps
        self.history.append(figures)
        better = figures["mean_return"] > self.best_return
        if better:
            self.best_return, self.best_step = figures["mean_return"], self.num_timesteps
            save_sb3_model(self.model, self.path)
        extras = [f"{label} {figures[key]:.2f}" for key, label in
                  (("route_completion", "route"), ("collision_rate", "collisions")) if key in figures]
        print(f"evaluation at {self.num_timesteps} steps: mean return {figures['mean_return']:.1f}"
              + "".join(f", {e}" for e in extras) + (" (best so far, saved)" if better else ""),
              file=sys.stderr, flush=True)
