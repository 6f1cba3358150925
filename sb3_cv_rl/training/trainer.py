"""One training run, top to bottom: check the settings, build the env and the learner,
learn, save, evaluate, plot, and write the run folder."""

from __future__ import annotations

import errno
import json
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EveryNTimesteps

import sb3_cv_rl
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training import algorithms, plots, runs
from sb3_cv_rl.training.auxiliary import parse_auxiliary
from sb3_cv_rl.training.callbacks import KeepBestModel, SaveProgress
from sb3_cv_rl.training.checkpoints import (
    BUFFER_FILE,
    SaveCheckpoints,
    TabularCheckpoints,
    checkpoint_folder,
    load_replay_buffer,
    read_progress,
    read_state,
    remove_checkpoint,
    write_checkpoint,
)
from sb3_cv_rl.training.demonstrations import (
    DEMO_SEED_OFFSET,
    build_teacher,
    collect_demonstrations,
    parse_demonstrations,
)
from sb3_cv_rl.training.env_factory import check_env_kwargs, make_env, make_vec_env, resolve_env_id
from sb3_cv_rl.training.episode_log import EpisodeLog, RecordEpisodes
from sb3_cv_rl.training.evaluation import evaluate, figures_text, grid_map
from sb3_cv_rl.training.loading import load_model, load_weights, read_run_config
from sb3_cv_rl.training.presets import TD_SETTINGS, Preset, parse_train_env_kwargs, resolve_preset

#: OS errors that mean "the run folder cannot be written" (a full disk, a read-only place).
WRITE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM}
#: Evaluation episodes are seeded apart from training's, so they are fresh episodes.
EVAL_SEED_OFFSET = 10_000
#: The periodic evaluations that pick the best model play episodes apart from both.
BEST_MODEL_SEED_OFFSET = 20_000
#: The choice between the best and the last model plays episodes apart from all three
#: (the demonstrations take 30,000).
CHOICE_SEED_OFFSET = 40_000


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
    n_envs: int | None = None
    device: str = "auto"
    progress: bool = True
    checkpoint_every: int | None = None
    replay_checkpoint: bool = True
    threads: int | None = None


def check_device(device: str) -> None:
    if device not in ("auto", "cpu", "cuda"):
        raise UsageError(f"--device must be auto, cpu or cuda, got {device!r}")
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise UsageError("--device cuda was asked for but no CUDA GPU is visible; use --device cpu or auto")


def check_replay_memory(learner_kwargs: dict[str, Any], env: Any, demo_steps: int = 0) -> int:
    """Print the replay buffer's memory; refuse one that would not fit in the free memory.

    :param demo_steps: transitions of a teacher's demonstrations, kept in a second buffer of
        the same kind.
    :raises UsageError: the buffer is larger than the memory available now.
    """
    kwargs = algorithms.dqn_kwargs(learner_kwargs, env.observation_space)
    size = int(kwargs.get("buffer_size", 1_000_000)) + demo_steps
    needed, buffer_name = algorithms.replay_memory({**kwargs, "buffer_size": size}, env.observation_space,
                                                   env.action_space)
    available = algorithms.available_memory()
    if available is not None and needed > available:
        raise UsageError(
            f"the replay buffer needs {needed / 1e9:.2f} GB ({size:,} transitions) but only "
            f"{available / 1e9:.2f} GB of memory is available; lower it with --hyperparams buffer_size=N"
        )
    demos = f" ({demo_steps:,} of them demonstrations)" if demo_steps else ""
    print(f"replay buffer: {buffer_name}, {size:,} transitions{demos}, {needed / 1e9:.2f} GB"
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
                                  preset.eval_every_episodes, seed=settings.seed + BEST_MODEL_SEED_OFFSET,
                                  select_by=preset.select_by)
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


def pick_model(best: Any, last: Any, env: Any, episodes: int, seed: int,
               select_by: str = "mean_return") -> dict[str, Any]:
    """Play the best and the last model on the same ``episodes`` deterministic episodes from
    ``seed`` and pick the one with the higher figure ``select_by`` (the mean return or the
    driving score; the best model on a tie): both models' figures and ``kept`` ("best model"
    or "last model")."""
    figures = {name: evaluate(model, env, episodes, seed=seed).summary()
               for name, model in (("best_model", best), ("last_model", last))}
    kept = "last model" if figures["last_model"][select_by] > figures["best_model"][select_by] else "best model"
    return {"episodes": episodes, "seed": seed, "select_by": select_by, **figures, "kept": kept}


def choose_kept_model(model: Any, best_path: Path, best_step: int, settings: TrainSettings,
                      episodes: int, select_by: str = "mean_return") -> dict[str, Any]:
    """:func:`pick_model` between the best model (at ``best_path``, kept at ``best_step``) and
    the last one, on episodes seeded ``seed + CHOICE_SEED_OFFSET``; the last model replaces
    the best one at ``best_path`` where it plays better.

    The best model won one of many noisy periodic evaluations, so its figures there flatter
    it; on fresh episodes both models are judged alike. ``KeyboardInterrupt`` passes through
    with ``best_path`` unchanged.
    """
    env = make_env(settings.env_id, settings.env_kwargs)
    try:
        choice = pick_model(load_model(best_path, env=env, device=settings.device), model, env, episodes,
                            settings.seed + CHOICE_SEED_OFFSET, select_by)
    finally:
        env.close()
    choice["best_model"]["timesteps"], choice["last_model"]["timesteps"] = best_step, int(model.num_timesteps)
    if choice["kept"] == "last model":
        algorithms.save_sb3_model(model, best_path)
    print(f"model choice on {episodes} episodes: best model ({best_step} steps) {figures_text(choice['best_model'])}; "
          f"last model {figures_text(choice['last_model'])}; keeping the {choice['kept']}", file=sys.stderr, flush=True)
    return choice


def summary_line(summary: dict[str, Any]) -> str:
    """The one-line summary ``train.py`` prints last."""
    parts = [f"{summary['env_id']} {summary['algo']} seed {summary['seed']}:"]
    if summary.get("mean_return") is not None:
        parts.append(figures_text(summary))
    parts.append(f"over {summary['eval_episodes']} episodes |")
    parts.append(f"{summary['total_timesteps']} steps in {summary['wall_time_s']:.1f} s |")
    if summary.get("interrupted"):
        parts.append("INTERRUPTED |")
    parts.append(summary["run_dir"])
    return " ".join(parts)


@dataclass
class RunPlan:
    """What the settings and the preset resolve to, before anything is built."""

    settings: TrainSettings
    algo: str
    preset: Preset
    total_timesteps: int
    eval_episodes: int
    checkpoint_every: int
    policy: str | None
    tabular_map: Any
    threads: int = 1
    n_envs: int = 1  # copies of the training env: --n-envs, else the preset's

    @property
    def train_env_kwargs(self) -> dict[str, Any]:
        """The training envs' arguments: the run's env arguments with the preset's
        ``train_env_kwargs`` over them (the evaluations play the run's own)."""
        return {**self.settings.env_kwargs, **self.preset.train_env_kwargs}


def torch_threads(requested: int | None, policy: str | None) -> int:
    """Torch's intra-op threads for a run: as requested, else 1 for MLPs on vectors (their
    matrices are too small to share: more threads only add overhead and make the result depend
    on the machine's load) and every core this process may use for CNNs on images, at most
    ``OMP_NUM_THREADS`` where that is set (the usual way to share a machine between jobs)."""
    if requested is not None:
        return requested
    if policy not in ("CnnPolicy", "MultiInputPolicy"):
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    limit = os.environ.get("OMP_NUM_THREADS", "")
    return min(cores, int(limit)) if limit.isdigit() and int(limit) >= 1 else cores


def check_settings(settings: TrainSettings) -> None:
    """One-line errors for values no run can use."""
    if settings.timesteps is not None and settings.timesteps < 1:
        raise UsageError(f"--timesteps must be a positive integer, got {settings.timesteps}")
    if settings.eval_episodes is not None and settings.eval_episodes < 0:
        raise UsageError(f"--eval-episodes must be >= 0, got {settings.eval_episodes}")
    if settings.n_envs is not None and settings.n_envs < 1:
        raise UsageError(f"--n-envs must be >= 1, got {settings.n_envs}")
    if settings.checkpoint_every is not None and settings.checkpoint_every < 0:
        raise UsageError(f"--checkpoint-every must be >= 0, got {settings.checkpoint_every}")
    if settings.threads is not None and settings.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {settings.threads}")
    check_device(settings.device)
    resolve_env_id(settings.env_id)


def recorded_preset(config: dict[str, Any]) -> Preset:
    """The preset a run was made with, as its ``config.yaml`` recorded it (a resumed run keeps
    its own settings even when the preset file has changed since)."""
    return Preset(config["algo"], config["env_id"], int(config["total_timesteps"]), int(config["eval_episodes"]),
                  config.get("policy"), float(config.get("reward_scale", 1.0)), bool(config.get("double_q", False)),
                  int(config.get("eval_every", 0)), int(config.get("eval_every_episodes", 10)),
                  dict(config.get("hyperparams") or {}), checkpoint_every=int(config.get("checkpoint_every", 0)),
                  demonstrations=parse_demonstrations(config.get("demonstrations")),
                  choice_episodes=int(config.get("choice_episodes", 0)),
                  auxiliary=parse_auxiliary(config.get("auxiliary")),
                  train_env_kwargs=parse_train_env_kwargs(config.get("train_env_kwargs")),
                  n_envs=int(config.get("n_envs") or 1),
                  select_by=str(config.get("select_by") or "mean_return"),
                  td_settings={key: float(config.get(key) or setting.sb3_value)
                               for key, setting in TD_SETTINGS.items()})


def check_train_env(settings: TrainSettings, train_env_kwargs: dict[str, Any], env: Any) -> None:
    """A preset's ``train_env_kwargs`` must make an env (its arguments are the env's) with the
    spaces of ``env``, the one the evaluations play: the model learns on one and acts on both."""
    check_env_kwargs(settings.env_id, train_env_kwargs, "train_env_kwargs key")
    try:
        train_env = make_env(settings.env_id, {**settings.env_kwargs, **train_env_kwargs})
    except UsageError as error:
        raise UsageError(f"train_env_kwargs {train_env_kwargs}: {error}") from None
    try:
        if (train_env.observation_space != env.observation_space
                or train_env.action_space != env.action_space):
            raise UsageError(f"train_env_kwargs {train_env_kwargs} change {settings.env_id}'s observation or action "
                             "space; the evaluations play the env without them, so give them as --env-kwargs instead")
    finally:
        train_env.close()


def check_driving_score(env_id: str, env: Any) -> None:
    """Refuse ``select_by: driving_score`` for an env whose steps do not report both
    ``route_completion`` and ``collision`` in their info (one step of ``env`` tells)."""
    env.reset(seed=0)
    info = env.step(env.action_space.sample())[-1]
    missing = [key for key in ("route_completion", "collision") if key not in info]
    if missing:
        raise UsageError(f"select_by: driving_score needs an env that reports route_completion and collision; "
                         f"{env_id} does not report {' or '.join(missing)}: use select_by: mean_return")


def plan_run(settings: TrainSettings, recorded: dict[str, Any] | None = None) -> RunPlan:
    """Choose the learner and resolve its preset (``recorded``: a resumed run's config.yaml,
    whose settings are used as they are); check that the replay buffer fits.

    The plan's settings hold the env's arguments the run uses: the preset's ``env_kwargs``
    with the user's ``--env-kwargs`` over them (the learner is chosen on the env as the user
    gave it)."""
    check_settings(settings)
    probe = make_env(settings.env_id, settings.env_kwargs)
    try:
        algo = algorithms.choose_algo(settings.algo, probe, settings.env_id)
        if algo == "qlearning" and settings.n_envs not in (None, 1):
            raise UsageError("--n-envs applies to dqn only; the tabular Q-learner uses one env")
        if recorded is not None:
            preset = recorded_preset(recorded)
        else:
            preset = resolve_preset(algo, settings.env_id, settings.hyperparams, algorithms.learner_keys(algo))
        if preset.env_kwargs:
            settings = replace(settings, env_kwargs={**preset.env_kwargs, **settings.env_kwargs})
            probe.close()
            probe = make_env(settings.env_id, settings.env_kwargs)
        if preset.train_env_kwargs:
            check_train_env(settings, preset.train_env_kwargs, probe)
        if preset.select_by == "driving_score":
            check_driving_score(settings.env_id, probe)
        if algo == "dqn":
            algorithms.check_dqn_values(preset.learner_kwargs)
            demonstrations = preset.demonstrations
            if demonstrations is not None:
                build_teacher(demonstrations.teacher, probe)  # a teacher that cannot drive this env fails now
            if preset.auxiliary is not None:
                preset.auxiliary.wrap(probe)  # a label this env cannot give fails now
            check_replay_memory(preset.learner_kwargs, probe, demonstrations.steps if demonstrations else 0)
        policy = algorithms.policy_for(probe, preset.policy) if algo == "dqn" else None
        return RunPlan(
            settings, algo, preset,
            total_timesteps=settings.timesteps or preset.n_timesteps,
            eval_episodes=preset.eval_episodes if settings.eval_episodes is None else settings.eval_episodes,
            checkpoint_every=(preset.checkpoint_every if settings.checkpoint_every is None
                              else settings.checkpoint_every),
            policy=policy,
            tabular_map=grid_map(probe) if algo == "qlearning" else None,
            threads=torch_threads(settings.threads, policy),
            n_envs=preset.n_envs if settings.n_envs is None else settings.n_envs,
        )
    finally:
        probe.close()


def run_config(plan: RunPlan) -> dict[str, Any]:
    """What ``config.yaml`` records: every setting that produced the run."""
    settings, preset = plan.settings, plan.preset
    return {
        **asdict(settings),
        "algo": plan.algo,
        "algo_requested": settings.algo,
        "total_timesteps": plan.total_timesteps,
        "eval_episodes": plan.eval_episodes,
        "n_envs": plan.n_envs,
        "policy": plan.policy,
        "reward_scale": preset.reward_scale,
        "double_q": preset.double_q,
        **preset.td_settings,
        "eval_every": preset.eval_every,
        "eval_every_episodes": preset.eval_every_episodes,
        "choice_episodes": preset.choice_episodes,
        "select_by": preset.select_by,
        "checkpoint_every": plan.checkpoint_every,
        "demonstrations": asdict(preset.demonstrations) if preset.demonstrations is not None else None,
        "auxiliary": preset.auxiliary.recorded() if preset.auxiliary is not None else None,
        "train_env_kwargs": preset.train_env_kwargs or None,
        "torch_threads": plan.threads,
        "hyperparams": preset.learner_kwargs,
        "hyperparams_overrides": settings.hyperparams,
        "sb3_cv_rl_version": sb3_cv_rl.__version__,
        "command": " ".join(sys.argv),
    }


def teach(plan: RunPlan, model: Any, pretrain: bool) -> dict[str, Any]:
    """The preset's demonstrations: the teacher drives (episodes seeded ``seed +
    DEMO_SEED_OFFSET``) into the model's demonstration buffer, then, unless ``pretrain`` is
    False (a resumed run, whose weights have learnt from them already), the model takes its
    pretraining gradient steps on them. Returns the teacher's figures for ``summary.json``."""
    demonstrations, settings = plan.preset.demonstrations, plan.settings
    assert demonstrations is not None
    start = time.perf_counter()
    log = EpisodeLog()  # the teacher's episodes, as a training run logs its own
    demo_env = make_vec_env(settings.env_id, plan.train_env_kwargs, 1, settings.seed + DEMO_SEED_OFFSET, log,
                            reward_scale=plan.preset.reward_scale)
    try:
        collect_demonstrations(model, demo_env, demonstrations)
    finally:
        demo_env.close()
    figures: dict[str, Any] = {"episodes": len(log.rows), "seconds": round(time.perf_counter() - start, 1)}
    for column, key in (("route_completion", "route_completion"), ("collision", "collision_rate")):
        if log.column(column):
            figures[key] = round(float(np.mean(log.column(column))), 4)
    print(f"demonstrations: {demonstrations.steps:,} steps of the {demonstrations.teacher} teacher, "
          f"{len(log.rows)} episodes ended"
          + (f", route completion {figures['route_completion']:.3f}" if "route_completion" in figures else "")
          + (f", collisions {figures['collision_rate']:.2f}" if "collision_rate" in figures else "")
          + f", {figures['seconds']:.0f} s", file=sys.stderr, flush=True)
    figures["steps"] = demonstrations.steps
    if pretrain and demonstrations.pretrain_steps > 0:
        start = time.perf_counter()
        model.pretrain(demonstrations.pretrain_steps)
        figures["pretrain_steps"] = demonstrations.pretrain_steps
        figures["pretrain_seconds"] = round(time.perf_counter() - start, 1)
        print(f"pretraining: {demonstrations.pretrain_steps:,} gradient steps on the demonstrations, "
              f"{figures['pretrain_seconds']:.0f} s", file=sys.stderr, flush=True)
    return figures


def learn(plan: RunPlan, model: Any, folder: runs.RunFolder, log: EpisodeLog,
          checkpoint: dict[str, Any] | None) -> tuple[bool, KeepBestModel | None, float]:
    """Train up to the plan's total steps, checkpointing; Ctrl-C stops learning but keeps what
    was learnt. Returns (interrupted, the best-model keeper, wall time of the whole run, from
    the episode log's clock)."""
    settings, algo = plan.settings, plan.algo
    done_before = int(model.num_timesteps) if checkpoint is not None else 0
    keep_best: KeepBestModel | None = None
    interrupted = False
    try:
        if plan.total_timesteps - done_before <= 0:  # a checkpoint at the last step: nothing to learn
            return interrupted, keep_best, log.elapsed()
        if algo == "dqn":
            callback, keep_best = dqn_callbacks(settings, plan.preset, folder, log, plan.total_timesteps)
            if keep_best is not None and checkpoint is not None:
                restore_best_model_keeper(keep_best, checkpoint["state"], callback, done_before)
            callback.callbacks.append(SaveCheckpoints(folder.path, algo, log, plan.checkpoint_every,
                                                      settings.replay_checkpoint, keep_best, plan.total_timesteps))
            model.learn(total_timesteps=plan.total_timesteps - done_before, progress_bar=settings.progress,
                        callback=callback, reset_num_timesteps=checkpoint is None)
        else:
            saver = TabularCheckpoints(model, folder.path, log, plan.checkpoint_every, plan.total_timesteps)
            model.learn(total_timesteps=plan.total_timesteps - done_before, progress_bar=settings.progress,
                        callback=saver, callback_every=1000, reset_num_timesteps=checkpoint is None)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: saving the model trained so far", file=sys.stderr)
    return interrupted, keep_best, log.elapsed()


def save_and_evaluate(plan: RunPlan, model: Any, folder: runs.RunFolder, log: EpisodeLog, interrupted: bool,
                      keep_best: KeepBestModel | None, wall_time: float) -> dict[str, Any]:
    """Save the model, the progress and the pictures; evaluate (unless interrupted); the summary."""
    settings, algo = plan.settings, plan.algo
    algorithms.save_learner(algo, model, folder.path)
    log.save(folder.file(runs.PROGRESS_FILE))
    if interrupted:  # what --resume continues from
        write_checkpoint(folder.path, algo, model, log, wall_time, settings.replay_checkpoint, keep_best)
    plots.learning_curve(
        log.column("timesteps"), log.column("return"),
        folder.file(runs.CURVE_FILE), f"{settings.env_id} — {algo}, seed {settings.seed}",
        route_completion=log.column("route_completion"), collision=log.column("collision"),
    )
    if plan.tabular_map is not None:
        plots.value_policy_map(model.q_table, plan.tabular_map, folder.file(runs.VALUE_MAP_FILE),
                               f"{settings.env_id}: max Q and greedy policy")
    summary: dict[str, Any] = {
        "env_id": settings.env_id,
        "algo": algo,
        "seed": settings.seed,
        "total_timesteps": int(getattr(model, "num_timesteps", log.timesteps)),
        "wall_time_s": round(wall_time, 3),
        "train_episodes": len(log.rows),
        "interrupted": interrupted,
        "evaluated_model": algorithms.MODEL_FILES[algo],
    }
    evaluated = model
    if keep_best is not None:
        keep_best.env.close()
        summary["best_model_history"] = keep_best.history
        best_step = keep_best.best_step
        if best_step is not None:
            last_step = int(model.num_timesteps)
            if plan.preset.choice_episodes and not interrupted and best_step != last_step:
                try:
                    choice = choose_kept_model(model, folder.file(algorithms.BEST_MODEL_FILE), best_step, settings,
                                               plan.preset.choice_episodes, plan.preset.select_by)
                except KeyboardInterrupt:
                    interrupted = summary["interrupted"] = True
                    print("\ninterrupted: model choice and evaluation skipped", file=sys.stderr)
                else:
                    summary["model_choice"] = choice
                    if choice["kept"] == "last model":
                        best_step = last_step
            # the final evaluation plays the best model, on episodes it was not chosen on
            summary["evaluated_model"] = algorithms.BEST_MODEL_FILE
            summary["best_model_step"] = best_step
            evaluated = load_model(folder.file(algorithms.BEST_MODEL_FILE), device=settings.device)
    evaluation = None if interrupted else final_evaluation(evaluated, settings, plan.eval_episodes, summary)
    if evaluation is None:
        summary.update({"eval_episodes": 0, "mean_return": None, "std_return": None})
    else:
        summary.update(evaluation.summary())
    return summary


def train(settings: TrainSettings, resume_dir: str | Path | None = None) -> dict[str, Any]:
    """Run one training job and return its summary (also written to ``summary.json``).

    :param resume_dir: continue this run folder (or its ``.partial`` folder) from its last
        checkpoint up to its total steps, with the settings of its ``config.yaml``
        (``settings`` then only gives ``progress``, ``device`` and ``threads``); see
        :func:`resume_settings`.
    :raises UsageError: for any setting the user can fix; nothing is written then.
    """
    checkpoint: dict[str, Any] | None = None
    if resume_dir is not None:
        settings, checkpoint = resume_settings(Path(resume_dir), settings.progress, settings.device,
                                               settings.threads)
    # OpenCV's worker threads only add overhead on small sensor images (measured on the
    # driving world); leave the cores to the simulation and torch.
    cv2.setNumThreads(1)
    # 1. Check everything the user gave before anything is written.
    plan = plan_run(settings, checkpoint["config"] if checkpoint is not None else None)
    settings = plan.settings
    import torch

    torch.set_num_threads(plan.threads)

    # 2. Build the learner (from the checkpoint when resuming), then open the run folder.
    log = EpisodeLog()
    if plan.algo == "qlearning":
        train_env = RecordEpisodes(make_env(settings.env_id, plan.train_env_kwargs), log)
    else:
        auxiliary = plan.preset.auxiliary
        train_env = make_vec_env(settings.env_id, plan.train_env_kwargs, plan.n_envs, settings.seed, log,
                                 reward_scale=plan.preset.reward_scale,
                                 wrapper=auxiliary.wrap if auxiliary is not None else None)
    model = algorithms.build_learner(plan.algo, train_env, plan.preset.learner_kwargs, settings.seed,
                                     settings.device, plan.policy, double_q=plan.preset.double_q,
                                     demonstrations=plan.preset.demonstrations, auxiliary=plan.preset.auxiliary,
                                     td_settings=plan.preset.td_settings)
    taught = teach(plan, model, pretrain=checkpoint is None) if plan.preset.demonstrations is not None else None
    if checkpoint is not None:
        model = restore_checkpoint(checkpoint, plan.algo, model, train_env, log, settings.device)
        folder = runs.RunFolder.reopen(checkpoint["run_dir"])
    else:
        try:
            folder = runs.RunFolder(settings.output, settings.env_id, plan.algo, settings.seed)
        except OSError as error:
            train_env.close()
            raise UsageError(f"cannot create a run folder under {settings.output}: {error.strerror or error}; "
                             "choose a writable --output") from None
    try:
        if checkpoint is None:
            folder.write_yaml(runs.CONFIG_FILE, run_config(plan))
        # 3. Learn, checkpointing.
        interrupted, keep_best, wall_time = learn(plan, model, folder, log, checkpoint)
        # 4. Save, evaluate (unless interrupted), plot.
        summary = save_and_evaluate(plan, model, folder, log, interrupted, keep_best, wall_time)
        if taught is not None:
            summary["demonstrations"] = taught
        if checkpoint is not None:
            summary["resumed_from_step"] = int(checkpoint["state"]["step"])
        summary["run_dir"] = str(folder.final_path)
        folder.write_json(runs.SUMMARY_FILE, summary)
        folder.finish()
        if not interrupted:
            remove_checkpoint(folder.path)
    except BaseException as error:
        write_error = isinstance(error, OSError) and error.errno in WRITE_ERRORS
        kept = checkpoint_folder(folder.path) is not None
        if kept:
            print(f"\nthe run stopped; continue it from its last checkpoint with: train.py --resume {folder.path}",
                  file=sys.stderr)
        elif not write_error and folder.file(algorithms.MODEL_FILES[plan.algo]).is_file():
            # e.g. a second Ctrl-C while the first one's model was being saved: keep that model
            print(f"\nthe run stopped; its model so far is in {folder.path}", file=sys.stderr)
            kept = True
        else:
            folder.discard()
        if isinstance(error, OSError) and write_error:
            raise UsageError(f"cannot write the run folder {folder.path}: {error.strerror}"
                             + ("" if kept else "; nothing was kept")) from None
        raise
    finally:
        train_env.close()
    return summary


def resume_settings(run_dir: Path, progress: bool, device: str = "auto",
                    threads: int | None = None) -> tuple[TrainSettings, dict[str, Any]]:
    """The settings of the run in ``run_dir`` (its ``config.yaml``; the torch device and threads
    as given now, since the machine may be another) and its last checkpoint.

    :raises UsageError: no such run, a run that completed, or one without a checkpoint.
    """
    hidden = run_dir.parent / f".{run_dir.name}.partial"
    if not run_dir.is_dir() and hidden.is_dir():  # a resume of this folder was killed
        run_dir = hidden
    if not run_dir.is_dir():
        raise UsageError(f"--resume {run_dir}: no such folder; pass a run folder written by train.py")
    summary_path = run_dir / runs.SUMMARY_FILE
    if summary_path.is_file():
        try:
            finished = not json.loads(summary_path.read_text()).get("interrupted", False)
        except ValueError:
            finished = False
        if finished:
            raise UsageError(f"--resume {run_dir}: that run completed; start a new one with train.py --env ...")
    folder = checkpoint_folder(run_dir)
    if folder is None:
        raise UsageError(f"--resume {run_dir}: the run has no checkpoint to continue from (it stopped before its "
                         "first one); start it again")
    config = read_run_config(run_dir)
    names = {f.name for f in fields(TrainSettings)}
    settings = TrainSettings(**{key: value for key, value in config.items() if key in names and key != "progress"},
                             progress=progress)
    settings.timesteps = int(config.get("total_timesteps") or settings.timesteps or 0) or None
    settings.device, settings.threads = device, threads
    return settings, {"run_dir": run_dir, "folder": folder, "state": read_state(folder), "config": config}


def restore_checkpoint(checkpoint: dict[str, Any], algo: str, model: Any, train_env: Any, log: EpisodeLog,
                       device: str) -> Any:
    """Load the checkpoint's learner, replay buffer and episode log into the freshly built ones."""
    folder: Path = checkpoint["folder"]
    state = checkpoint["state"]
    if algo == "qlearning":
        from sb3_cv_rl.tabular import QLearner

        model = QLearner.load(folder / algorithms.MODEL_FILES[algo], env=train_env)
        # a fresh process: seed the env and the learner from the run's seed and the step, so
        # that resuming the same checkpoint twice gives the same run
        resumed_seed = int(model.seed or 0) + int(state["step"])
        model.rng = np.random.default_rng(resumed_seed)
        train_env.reset(seed=resumed_seed)
    else:
        load_weights(model, folder / algorithms.MODEL_FILES[algo], device)
        if state.get("replay_buffer") and (folder / BUFFER_FILE).is_file():
            load_replay_buffer(model.replay_buffer, folder / BUFFER_FILE)
        else:  # an empty buffer: fill it again before learning from it
            model.learning_starts = int(state["step"]) + int(model.learning_starts)
    best = checkpoint["run_dir"] / algorithms.BEST_MODEL_FILE
    if (folder / algorithms.BEST_MODEL_FILE).is_file():  # the best model as of the checkpoint
        shutil.copy2(folder / algorithms.BEST_MODEL_FILE, best)
    else:
        best.unlink(missing_ok=True)
    model.num_timesteps = int(state["step"])
    log.rows = read_progress(folder)
    log.timesteps = int(state["step"])
    log.start = time.perf_counter() - float(state["wall_time_s"])
    print(f"resuming {checkpoint['run_dir']} from step {state['step']:,}", file=sys.stderr, flush=True)
    return model


def restore_best_model_keeper(keep_best: KeepBestModel, state: dict[str, Any], callbacks: CallbackList,
                              done_before: int) -> None:
    """The best model's figures so far, and the periodic evaluations' schedule, as they were."""
    kept = state.get("best_model") or {}
    keep_best.best_score = kept.get("best_score", kept.get("best_return", keep_best.best_score))
    keep_best.best_step = kept.get("best_step")
    keep_best.history = list(kept.get("history", []))
    for callback in callbacks.callbacks:  # EveryNTimesteps fires at its next multiple, not at once
        if isinstance(callback, EveryNTimesteps):
            callback.last_time_trigger = done_before - done_before % callback.n_steps
