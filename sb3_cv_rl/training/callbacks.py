"""Callbacks of a training run, each doing its work whenever it is called: the trainer wraps
them in SB3's ``EveryNTimesteps`` to say how often."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_cv_rl.training.algorithms import save_sb3_model
from sb3_cv_rl.training.episode_log import EpisodeLog
from sb3_cv_rl.training.evaluation import DRIVING_FIGURES, evaluate


class SaveProgress(BaseCallback):
    """Writes the episode log to ``path`` (atomically), so a long run can be followed while it
    trains, and prints one line of the recent episodes' figures to stderr.

    :param log: the run's episode log.
    :param path: where ``progress.csv`` goes (inside the run's partial folder).
    :param recent: episodes the printed line averages over.
    """

    def __init__(self, log: EpisodeLog, path: str | Path, recent: int = 20) -> None:
        super().__init__()
        self.log = log
        self.path = Path(path)
        self.recent = recent

    def _on_step(self) -> bool:
        self.log.save(self.path)
        print(self.status_line(), file=sys.stderr, flush=True)
        return True

    def status_line(self) -> str:
        """``steps N | episodes E | last 20: return R, route 0.xx, collisions 0.xx``, then the
        learner's own figures where it gives them (``progress_figures()``)."""
        rows = self.log.rows[-self.recent:]
        parts = [f"steps {self.num_timesteps}", f"episodes {len(self.log.rows)}"]
        if rows:
            figures = [f"return {sum(r['return'] for r in rows) / len(rows):.1f}"]
            for key, label in (("route_completion", "route"), ("collision", "collisions")):
                values = [r[key] for r in rows if key in r]
                if values:
                    figures.append(f"{label} {sum(values) / len(values):.2f}")
            parts.append(f"last {len(rows)}: " + ", ".join(figures))
        learner_figures = getattr(getattr(self, "model", None), "progress_figures", None)  # AuxiliaryDQN
        if callable(learner_figures) and (extra := learner_figures()):
            parts.append(", ".join(f"{label} {value:.2f}" for label, value in extra.items()))
        return " | ".join(parts)


class KeepBestModel(BaseCallback):
    """Plays ``episodes`` deterministic episodes on ``env`` (always from the same seed, so every
    round starts the same episodes) and saves the model to ``path`` (atomically) when its
    figure ``select_by`` (the mean return, as rl-zoo3's ``best_model.zip``, or the driving
    score) is the best so far. ``history`` keeps each round's figures.

    :param env: a single evaluation env, apart from the training envs.
    :param path: where the best model goes.
    :param episodes: episodes per evaluation.
    :param seed: seed of each evaluation's first episode.
    :param select_by: a figure of the evaluation's summary, one of ``SELECTION_FIGURES``.
    """

    def __init__(self, env: Any, path: str | Path, episodes: int, seed: int, select_by: str = "mean_return") -> None:
        super().__init__()
        self.env = env
        self.path = Path(path)
        self.episodes = episodes
        self.seed = seed
        self.select_by = select_by
        self.best_score = -math.inf
        self.best_step: int | None = None
        self.history: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        figures = evaluate(self.model, self.env, self.episodes, seed=self.seed).summary()
        figures["timesteps"] = self.num_timesteps
        self.history.append(figures)
        better = figures[self.select_by] > self.best_score
        if better:
            self.best_score, self.best_step = figures[self.select_by], self.num_timesteps
            save_sb3_model(self.model, self.path)
        extras = [f"{label} {figures[key]:.2f}" for key, label in DRIVING_FIGURES if key in figures]
        print(f"evaluation at {self.num_timesteps} steps: mean return {figures['mean_return']:.1f}"
              + "".join(f", {e}" for e in extras) + (" (best so far, saved)" if better else ""),
              file=sys.stderr, flush=True)
        return True
