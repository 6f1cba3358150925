"""One training run, top to bottom: check the settings, build the env and the learner,
learn, save, evaluate, plot, and write the run folder."""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EveryNTimesteps

import sb3_cv_rl
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training import algorithms, plots, runs
from sb3_cv_rl.training.callbacks import KeepBestModel, SaveProgress
from sb3_cv_rl.training.env_factory import make_env, make_vec_env, resolve_env_id
from sb3_cv_rl.training.episode_log import EpisodeLog, RecordEpisodes
from sb3_cv_rl.training.evaluation import evaluate, grid_map
from sb3_cv_rl.training.loading import load_model
from sb3_cv_rl.training.presets import Preset, resolve_preset

#: Evaluation episodes are seeded apart from training's, so they are fresh episodes.
EVAL_SEED_OFFSET = 10_000
#: The periodic evaluations that pick the best model play episodes apart from both.
BEST_MODEL_SEED_OFFSET = 20_000


@dataclass
class TrainSettings:
    """Everything the user chose for a run (``None`` means "from the preset")."""

    env_id: str
    algo: str = "auto"
    timesteps: int | None = None
    seed: int = 0
    output: str = "runs"
    hyperparams: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_episodes: int | None = None
    n_envs: int = 1
    device: str = "auto"
    progress: bool = True


def check_device(device: str) -> None:
    if device not in ("auto", "cpu", "cuda"):
        raise UsageError(f"--device must be auto, cpu or cuda, got {device!r}")
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise UsageError("--device cuda was asked for but no CUDA GPU is visible; use --device cpu or auto")


def check_replay_memory(learner_kwargs: dict[str, Any], env: Any) -> int:
    """Print the replay buffer's memory; refuse one that would not fit in the free memory.

    :raises UsageError: the buffer is larger than the memory available now.
    """
    kwargs = algorithms.dqn_kwargs(learner_kwargs, env.observation_space)
    needed, buffer_name = algorithms.replay_memory(kwargs, env.observation_space, env.action_space)
    available = algorithms.available_memory()
    size = int(kwargs.get("buffer_size", 1_000_000))
    if available is not None and needed > available:
        raise UsageError(
            f"the replay buffer needs {needed / 1e9:.2f} GB ({size:,} transitions) but only "
            f"{available / 1e9:.2f} GB of memory is available; lower it with --hyperparams buffer_size=N"
        )
    print(f"replay buffer: {buffer_name}, {size:,} transitions, {needed / 1e9:.2f} GB"
          + (f" of {available / 1e9:.1f} GB available" if available is not None else ""), file=sys.stderr)
    return needed


def dqn_callbacks(settings: TrainSettings, preset: Preset, folder: runs.RunFolder, log: EpisodeLog,
                  total_timesteps: int) -> tuple[CallbackList, KeepBestModel | None]:
    """What a DQN run does while it learns: rewrite ``progress.csv`` 50 times, and with the
    preset's ``eval_every`` evaluate periodically and keep the best model."""
    callbacks: list[BaseCallback] = [
        EveryNTimesteps(max(1_000, total_timesteps // 50), SaveProgress(log, folder.file(runs.PROGRESS_FILE)))
    ]
    keep_best = None
    if preset.eval_every > 0:
        keep_best = KeepBestModel(make_env(settings.env_id, settings.env_kwargs),
                                  folder.file(algorithms.BEST_MODEL_FILE),
                                  preset.eval_every_episodes, seed=settings.seed + BEST_MODEL_SEED_OFFSET)
        callbacks.append(EveryNTimesteps(preset.eval_every, keep_best))
    return CallbackList(callbacks), keep_best


def final_evaluation(model: Any, settings: TrainSettings, episodes: int, summary: dict[str, Any]) -> Any:
    """Play ``episodes`` deterministic episodes seeded ``seed + EVAL_SEED_OFFSET``; None when
    there are none or Ctrl-C skipped them (then ``summary["interrupted"]`` is set)."""
    if episodes == 0:
        return None
    eval_env = make_env(settings.env_id, settings.env_kwargs)
    try:
        return evaluate(model, eval_env, episodes, seed=settings.seed + EVAL_SEED_OFFSET,
                        progress_bar=settings.progress and episodes >= 50)
    except KeyboardInterrupt:
        summary["interrupted"] = True
        print("\ninterrupted: evaluation skipped", file=sys.stderr)
        return None
    finally:
        eval_env.close()


def summary_line(summary: dict[str, Any]) -> str:
    """The one-line summary ``train.py`` prints last."""
    parts = [f"{summary['env_id']} {summary['algo']} seed {summary['seed']}:"]
    if summary.get("mean_return") is not None:
        parts.append(f"mean return {summary['mean_return']:.3f} ± {summary['std_return']:.3f}")
    for key, label in (("success_rate", "success"), ("route_completion", "route"), ("collision_rate", "collisions")):
        if summary.get(key) is not None:
            parts.append(f"{label} {summary[key]:.3f}")
    parts.append(f"over {summary['eval_episodes']} episodes |")
    parts.append(f"{summary['total_timesteps']} steps in {summary['wall_time_s']:.1f} s |")
    if summary.get("interrupted"):
        parts.append("INTERRUPTED |")
    parts.append(summary["run_dir"])
    return " ".join(parts)


def train(settings: TrainSettings) -> dict[str, Any]:
    """Run one training job and return its summary (also written to ``summary.json``).

    :raises UsageError: for any setting the user can fix; nothing is written then.
    """
    # 1. Check everything the user gave before anything is written.
    if settings.timesteps is not None and settings.timesteps < 1:
        raise UsageError(f"--timesteps must be a positive integer, got {settings.timesteps}")
    if settings.eval_episodes is not None and settings.eval_episodes < 0:
        raise UsageError(f"--eval-episodes must be >= 0, got {settings.eval_episodes}")
    if settings.n_envs < 1:
        raise UsageError(f"--n-envs must be >= 1, got {settings.n_envs}")
    check_device(settings.device)
    resolve_env_id(settings.env_id)
    # OpenCV's worker threads only add overhead on small sensor images (measured on the
    # driving world); leave the cores to the simulation and torch.
    cv2.setNumThreads(1)
    probe = make_env(settings.env_id, settings.env_kwargs)
    algo = algorithms.choose_algo(settings.algo, probe, settings.env_id)
    if algo == "qlearning" and settings.n_envs != 1:
        raise UsageError("--n-envs applies to dqn only; the tabular Q-learner uses one env")
    preset = resolve_preset(algo, settings.env_id, settings.hyperparams, algorithms.learner_keys(algo))
    total_timesteps = settings.timesteps or preset.n_timesteps
    eval_episodes = preset.eval_episodes if settings.eval_episodes is None else settings.eval_episodes
    policy = algorithms.policy_for(probe, preset.policy) if algo == "dqn" else None
    tabular_map = grid_map(probe) if algo == "qlearning" else None
    if algo == "dqn":
        check_replay_memory(preset.learner_kwargs, probe)
    probe.close()

    # 2. Build the learner, then open the run folder.
    log = EpisodeLog()
    if algo == "qlearning":
        train_env = RecordEpisodes(make_env(settings.env_id, settings.env_kwargs), log)
    else:
        train_env = make_vec_env(settings.env_id, settings.env_kwargs, settings.n_envs, settings.seed, log,
                                 reward_scale=preset.reward_scale)
    model = algorithms.build_learner(algo, train_env, preset.learner_kwargs, settings.seed, settings.device, policy,
                                     double_q=preset.double_q)
    folder = runs.RunFolder(settings.output, settings.env_id, algo, settings.seed)
    try:
        config = {
            **asdict(settings),
            "algo": algo,
            "algo_requested": settings.algo,
            "total_timesteps": total_timesteps,
            "eval_episodes": eval_episodes,
            "policy": policy,
            "reward_scale": preset.reward_scale,
            "double_q": preset.double_q,
            "eval_every": preset.eval_every,
            "eval_every_episodes": preset.eval_every_episodes,
            "hyperparams": preset.learner_kwargs,
            "hyperparams_overrides": settings.hyperparams,
            "sb3_cv_rl_version": sb3_cv_rl.__version__,
            "command": " ".join(sys.argv),
        }
        folder.write_yaml(runs.CONFIG_FILE, config)

        # 3. Learn; Ctrl-C stops learning but still saves what was learnt.
        interrupted = False
        keep_best: KeepBestModel | None = None
        start = time.perf_counter()
        try:
            if algo == "dqn":
                callback, keep_best = dqn_callbacks(settings, preset, folder, log, total_timesteps)
                model.learn(total_timesteps=total_timesteps, progress_bar=settings.progress, callback=callback)
            else:
                model.learn(total_timesteps=total_timesteps, progress_bar=settings.progress)
        except KeyboardInterrupt:
            interrupted = True
            print("\ninterrupted: saving the model trained so far", file=sys.stderr)
        wall_time = time.perf_counter() - start

        # 4. Save, evaluate (unless interrupted), plot.
        algorithms.save_learner(algo, model, folder.path)
        log.save(folder.file(runs.PROGRESS_FILE))
        plots.learning_curve(
            log.column("timesteps"), log.column("return"),
            folder.file(runs.CURVE_FILE), f"{settings.env_id} — {algo}, seed {settings.seed}",
            route_completion=log.column("route_completion"), collision=log.column("collision"),
        )
        if tabular_map is not None:
            plots.value_policy_map(model.q_table, tabular_map, folder.file(runs.VALUE_MAP_FILE),
                                   f"{settings.env_id}: max Q and greedy policy")
        summary: dict[str, Any] = {
            "env_id": settings.env_id,
            "algo": algo,
            "seed": settings.seed,
            "total_timesteps": int(getattr(model, "num_timesteps", log.timesteps)),
            "wall_time_s": round(wall_time, 3),
            "train_episodes": len(log.rows),
            "interrupted": interrupted,
        }
        evaluated = model
        summary["evaluated_model"] = algorithms.MODEL_FILES[algo]
        if keep_best is not None:
            keep_best.env.close()
            summary["best_model_history"] = keep_best.history
            if keep_best.best_step is not None:
                # the final evaluation plays the best model, on episodes it was not chosen on
                summary["evaluated_model"] = algorithms.BEST_MODEL_FILE
                summary["best_model_step"] = keep_best.best_step
                evaluated = load_model(folder.file(algorithms.BEST_MODEL_FILE), device=settings.device)
        evaluation = None if interrupted else final_evaluation(evaluated, settings, eval_episodes, summary)
        if evaluation is None:
            summary.update({"eval_episodes": 0, "mean_return": None, "std_return": None})
        else:
            summary.update(evaluation.summary())
        summary["run_dir"] = str(folder.final_path)
        folder.write_json(runs.SUMMARY_FILE, summary)
        folder.finish()
    except BaseException:
        folder.discard()
        raise
    finally:
        train_env.close()
    return summary
