"""Callbacks of a training run."""

from __future__ import annotations

import sys
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from sb3_cv_rl.training.episode_log import EpisodeLog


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
