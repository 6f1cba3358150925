"""Checkpoints of a training run, from which ``train.py --resume RUN_DIR`` continues after a
Ctrl-C, a kill or a crash.

A checkpoint is the folder ``checkpoint/`` inside the run folder:

- ``model.zip`` (SB3, read back through the safe loader: weights only) or ``qtable.npz``;
- ``replay_buffer.npz``: the DQN replay buffer's filled arrays (optional; plain arrays, read
  with ``allow_pickle=False``);
- ``progress.csv``: the episodes finished up to the checkpoint's step;
- ``checkpoint.json``: the step, the wall time so far and the best-model keeper's state.

It is written whole into a temporary folder and then swapped in by renames, so a kill at any
moment leaves the previous checkpoint or the new one, never a mix.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_cv_rl.atomic_write import write_text_atomic
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.episode_log import EpisodeLog

CHECKPOINT_DIR = "checkpoint"
STATE_FILE = "checkpoint.json"
BUFFER_FILE = "replay_buffer.npz"
PROGRESS_FILE = "progress.csv"
#: A checkpoint is also written when this much wall time has passed since the last one.
CHECKPOINT_MINUTES = 10.0

# replay-buffer arrays a checkpoint keeps, where the buffer has them (a dict of arrays for Dict
# observations; None where SB3 stores no next_observations)
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts", "has_final",
                  "labels")


def save_replay_buffer(buffer: Any, path: Path) -> Path:
    """The filled part of an SB3 replay buffer (``ReplayBuffer``, ``DictReplayBuffer`` or
    :class:`~sb3_cv_rl.policies.LeanDictReplayBuffer`) as plain arrays in an ``.npz``."""
    filled = buffer.buffer_size if buffer.full else buffer.pos
    arrays: dict[str, np.ndarray] = {"pos": np.array(buffer.pos), "full": np.array(buffer.full)}
    for name in _BUFFER_ARRAYS:
        value = getattr(buffer, name, None)
        if isinstance(value, dict):
            arrays.update({f"{name}.{key}": store[:filled] for key, store in value.items()})
        elif isinstance(value, np.ndarray):
            arrays[name] = value[:filled]
    finals = getattr(buffer, "final_observations", None)
    if finals is not None:  # LeanDictReplayBuffer: {(slot, env): {key: observation}}
        slots = sorted(finals)
        arrays["final.index"] = np.array(slots, dtype=np.int64).reshape(-1, 2)
        for key in buffer.observations:
            arrays[f"final.{key}"] = np.array([finals[slot][key] for slot in slots]).reshape(
                len(slots), *buffer.obs_shape[key])
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)  # type: ignore[arg-type]
    return path


def load_replay_buffer(buffer: Any, path: Path) -> None:
    """Fill ``buffer`` (built with the same spaces and size) from :func:`save_replay_buffer`'s file."""
    with np.load(path, allow_pickle=False) as data:
        buffer.pos, buffer.full = int(data["pos"]), bool(data["full"])
        for name in _BUFFER_ARRAYS:
            value = getattr(buffer, name, None)
            if isinstance(value, dict):
                for key, store in value.items():
                    saved = data[f"{name}.{key}"]
                    store[:len(saved)] = saved
            elif isinstance(value, np.ndarray) and name in data:
                saved = data[name]
                value[:len(saved)] = saved
        if getattr(buffer, "optimize_memory_usage", False) and (buffer.pos > 0 or buffer.full):
            # the next observation of the last transition would be read from slot ``pos``,
            # which the resumed run's first (reset) observation overwrites: end that
            # transition there instead of bootstrapping from an unrelated state
            last = (buffer.pos - 1) % buffer.buffer_size
            buffer.dones[last] = 1.0
            buffer.timeouts[last] = 0.0
        if "final.index" in data:
            keys = list(buffer.observations)
            finals = {key: data[f"final.{key}"] for key in keys}
            buffer.final_observations = {
                (int(slot), int(env)): {key: finals[key][row] for key in keys}
                for row, (slot, env) in enumerate(data["final.index"])
            }


def write_checkpoint(run_path: Path, algo: str, model: Any, log: EpisodeLog, wall_time_s: float,
                     replay_buffer: bool, keep_best: Any | None = None) -> Path:
    """Write the run's checkpoint at ``model.num_timesteps`` (see the module's docstring)."""
    from sb3_cv_rl.training import algorithms

    target = run_path / CHECKPOINT_DIR
    staging = run_path / f".{CHECKPOINT_DIR}.tmp-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        algorithms.save_learner(algo, model, staging)
        if replay_buffer and getattr(model, "replay_buffer", None) is not None:
            save_replay_buffer(model.replay_buffer, staging / BUFFER_FILE)
        log.save(staging / PROGRESS_FILE)
        best = run_path / algorithms.BEST_MODEL_FILE  # the best model of this timeline
        if best.is_file():
            shutil.copy2(best, staging / algorithms.BEST_MODEL_FILE)
        state: dict[str, Any] = {"step": int(model.num_timesteps), "wall_time_s": round(wall_time_s, 3),
                                 "episodes": len(log.rows), "replay_buffer": (staging / BUFFER_FILE).is_file()}
        if keep_best is not None:
            state["best_model"] = {"best_score": keep_best.best_score, "best_step": keep_best.best_step,
                                   "history": keep_best.history}
        write_text_atomic(staging / STATE_FILE, json.dumps(state, indent=2) + "\n")
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    previous = run_path / f".{CHECKPOINT_DIR}.old"
    if target.exists():  # else the previous complete checkpoint is .old: keep it until the swap
        shutil.rmtree(previous, ignore_errors=True)
        os.replace(target, previous)
    os.replace(staging, target)
    shutil.rmtree(previous, ignore_errors=True)
    return target


def checkpoint_folder(run_dir: Path) -> Path | None:
    """The run's latest complete checkpoint folder (the previous one where a kill came between
    the two renames of :func:`write_checkpoint`), or None."""
    for name in (CHECKPOINT_DIR, f".{CHECKPOINT_DIR}.old"):
        folder = run_dir / name
        if (folder / STATE_FILE).is_file():
            return folder
    return None


def read_state(folder: Path) -> dict[str, Any]:
    try:
        state = json.loads((folder / STATE_FILE).read_text())
    except (OSError, ValueError) as error:
        raise UsageError(f"cannot read the checkpoint {folder / STATE_FILE}: {error}") from None
    return state


def read_progress(folder: Path) -> list[dict[str, float]]:
    """The checkpoint's ``progress.csv`` rows, as :class:`EpisodeLog` keeps them."""
    path = folder / PROGRESS_FILE
    if not path.is_file():
        return []
    with path.open() as handle:
        rows = []
        for row in csv.DictReader(handle):
            parsed: dict[str, float] = {}
            for key, value in row.items():
                if value not in ("", None):
                    number = float(value)
                    parsed[key] = int(number) if key in ("episode", "timesteps", "length", "collision",
                                                         "is_success") else number
            rows.append(parsed)
    return rows


class CheckpointTimer:
    """When a run's next checkpoint is due: every ``every`` steps (0: never by steps) and
    whenever :data:`CHECKPOINT_MINUTES` of wall time have passed since the last one, but not at
    the run's last step (``total_timesteps``), where the completed run needs none."""

    def __init__(self, every: int, total_timesteps: int | None, start_step: int = 0) -> None:
        self.every, self.total_timesteps = every, total_timesteps
        self.last_step, self.last_time = start_step, time.perf_counter()

    def due(self, steps: int) -> bool:
        if self.total_timesteps is not None and steps >= self.total_timesteps:
            return False
        by_steps = self.every > 0 and steps - self.last_step >= self.every
        return by_steps or time.perf_counter() - self.last_time >= CHECKPOINT_MINUTES * 60

    def write(self, steps: int, *checkpoint: Any, **options: Any) -> None:
        """:func:`write_checkpoint` now; a failure (a full disk) warns and training goes on,
        since a checkpoint is insurance."""
        self.last_step, self.last_time = steps, time.perf_counter()
        try:
            write_checkpoint(*checkpoint, **options)
        except OSError as error:
            print(f"checkpoint at {steps} steps failed ({error.strerror or error}); training goes on",
                  file=sys.stderr, flush=True)
            return
        print(f"checkpoint at {steps} steps", file=sys.stderr, flush=True)


class SaveCheckpoints(BaseCallback):
    """Writes the run's checkpoints while SB3 learns, when :class:`CheckpointTimer` says.

    :param run_path: the run folder (its partial folder while it trains).
    :param log: the run's episode log; its clock (which a resumed run continues) gives the
        checkpoint's wall time.
    """

    def __init__(self, run_path: Path, algo: str, log: EpisodeLog, every: int, replay_buffer: bool,
                 keep_best: Any | None = None, total_timesteps: int | None = None) -> None:
        super().__init__()
        self.run_path, self.algo, self.log = run_path, algo, log
        self.replay_buffer, self.keep_best = replay_buffer, keep_best
        self.timer = CheckpointTimer(every, total_timesteps)

    def _on_training_start(self) -> None:
        self.timer.last_step = self.num_timesteps

    def _on_step(self) -> bool:
        if self.timer.due(self.num_timesteps):
            self.timer.write(self.num_timesteps, self.run_path, self.algo, self.model, self.log, self.log.elapsed(),
                             self.replay_buffer, self.keep_best)
        return True


class TabularCheckpoints:
    """:class:`SaveCheckpoints` for the Q-learner, whose ``learn`` calls ``callback(locals,
    globals)``."""

    def __init__(self, learner: Any, run_path: Path, log: EpisodeLog, every: int,
                 total_timesteps: int | None = None) -> None:
        self.learner, self.run_path, self.log = learner, run_path, log
        self.timer = CheckpointTimer(every, total_timesteps, learner.num_timesteps)

    def __call__(self, local_vars: dict[str, Any], global_vars: dict[str, Any]) -> bool:
        steps = self.learner.num_timesteps
        if self.timer.due(steps):
            self.timer.write(steps, self.run_path, "qlearning", self.learner, self.log, self.log.elapsed(),
                             replay_buffer=False)
        return True


def remove_checkpoint(run_path: Path) -> None:
    """A completed run needs no checkpoint (its replay buffer can take gigabytes)."""
    for folder in [run_path / CHECKPOINT_DIR, run_path / f".{CHECKPOINT_DIR}.old",
                   *run_path.glob(f".{CHECKPOINT_DIR}.tmp-*")]:
        shutil.rmtree(folder, ignore_errors=True)
