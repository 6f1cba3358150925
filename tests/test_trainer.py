"""The trainer in-process: run folders on several kinds of Discrete env, and atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.trainer import TrainSettings, summary_line, train


def test_taxi_has_no_map_picture_and_no_success_rate(tmp_path):
    summary = train(TrainSettings(env_id="Taxi-v4", timesteps=2000, eval_episodes=2, output=str(tmp_path),
                                  progress=False))
    run_dir = tmp_path / "Taxi-v4" / summary["run_dir"].split("/")[-1]
    files = {p.name for p in run_dir.iterdir()}
    assert files == {"qtable.npz", "config.yaml", "progress.csv", "learning_curve.png", "summary.json"}
    assert "success_rate" not in summary and summary["eval_episodes"] == 2


def test_slippery_lake_with_a_custom_map(tmp_path):
    summary = train(TrainSettings(env_id="FrozenLake-v1", timesteps=3000, eval_episodes=20, output=str(tmp_path),
                                  env_kwargs={"desc": ["SF", "HG"]}, progress=False))
    assert 0.0 <= summary["success_rate"] <= 1.0
    summary_file = next((tmp_path / "FrozenLake-v1").glob("*/summary.json"))
    assert json.loads(summary_file.read_text()) == summary


def test_no_partial_folders_are_left(tmp_path):
    train(TrainSettings(env_id="sb3_cv_rl/GridWorld-v0", eval_episodes=5, output=str(tmp_path), progress=False))
    names = [p.name for p in tmp_path.rglob("*")]
    assert not [n for n in names if "partial" in n or ".tmp-" in n]


def test_same_seed_same_result(tmp_path):
    def run(folder):
        return train(TrainSettings(env_id="FrozenLake-v1", seed=5, timesteps=4000, eval_episodes=50,
                                   output=str(tmp_path / folder), progress=False))

    first, second = run("a"), run("b")
    for key in ("mean_return", "success_rate", "train_episodes", "total_timesteps"):
        assert first[key] == second[key]


def test_n_envs_is_rejected_for_tabular(tmp_path):
    with pytest.raises(UsageError, match="--n-envs applies to dqn only"):
        train(TrainSettings(env_id="sb3_cv_rl/GridWorld-v0", n_envs=2, output=str(tmp_path), progress=False))
    assert not any(tmp_path.iterdir())


def test_summary_line_mentions_every_figure():
    line = summary_line({"env_id": "E", "algo": "dqn", "seed": 1, "mean_return": 2.0, "std_return": 0.5,
                         "success_rate": 0.25, "route_completion": 0.5, "collision_rate": 0.1,
                         "eval_episodes": 4, "total_timesteps": 10, "wall_time_s": 1.0, "run_dir": "runs/x"})
    assert line == ("E dqn seed 1: mean return 2.000 ± 0.500, success 0.250, route 0.500, collisions 0.100 "
                    "over 4 episodes | 10 steps in 1.0 s | runs/x")


def test_periodic_evaluations_keep_the_best_model_and_the_final_evaluation_plays_it(tmp_path):
    from stable_baselines3 import DQN

    from sb3_cv_rl.training.env_factory import make_env
    from sb3_cv_rl.training.evaluation import evaluate
    from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET

    summary = train(TrainSettings(env_id="CartPole-v1", timesteps=3000, eval_episodes=3, output=str(tmp_path),
                                  progress=False, hyperparams={"eval_every": 1000, "eval_every_episodes": 2,
                                                               "learning_starts": 200, "learning_rate": 0.003}))
    history = summary["best_model_history"]
    assert [h["timesteps"] for h in history] == [1000, 2000, 3000]
    best = max(history, key=lambda h: h["mean_return"])  # the first of equals
    assert summary["best_model_step"] == best["timesteps"]
    assert summary["evaluated_model"] == "best_model.zip"
    run_dir = tmp_path / "CartPole-v1" / summary["run_dir"].split("/")[-1]
    assert {"best_model.zip", "model.zip"} <= {p.name for p in run_dir.iterdir()}
    replay = evaluate(DQN.load(run_dir / "best_model.zip"), make_env("CartPole-v1"), 3, seed=EVAL_SEED_OFFSET)
    assert replay.summary()["mean_return"] == summary["mean_return"]


@pytest.mark.parametrize("learning_rate, kept", [(0.003, "best model"), (0.001, "last model")])
def test_the_model_choice_keeps_the_better_of_best_and_last_model_on_fresh_episodes(tmp_path, learning_rate, kept):
    from stable_baselines3 import DQN

    from sb3_cv_rl.training.env_factory import make_env
    from sb3_cv_rl.training.evaluation import evaluate
    from sb3_cv_rl.training.trainer import CHOICE_SEED_OFFSET, EVAL_SEED_OFFSET

    # learning rates chosen so that one run keeps each model (CartPole, seed 0)
    summary = train(TrainSettings(env_id="CartPole-v1", timesteps=3500, eval_episodes=3, output=str(tmp_path),
                                  progress=False, hyperparams={"eval_every": 1000, "eval_every_episodes": 2,
                                                               "choice_episodes": 3, "learning_starts": 200,
                                                               "learning_rate": learning_rate}))
    choice = summary["model_choice"]
    best, last = choice["best_model"], choice["last_model"]
    periodic_best = max(summary["best_model_history"], key=lambda h: h["mean_return"])
    assert best["timesteps"] == periodic_best["timesteps"] != last["timesteps"] == summary["total_timesteps"]
    assert best["eval_episodes"] == last["eval_episodes"] == 3 and choice["seed"] == CHOICE_SEED_OFFSET
    assert choice["kept"] == kept == ("last model" if last["mean_return"] > best["mean_return"] else "best model")
    assert summary["best_model_step"] == choice["best_model" if kept == "best model" else "last_model"]["timesteps"]
    run_dir = tmp_path / "CartPole-v1" / summary["run_dir"].split("/")[-1]
    kept_model = DQN.load(run_dir / "best_model.zip")
    replay = evaluate(kept_model, make_env("CartPole-v1"), 3, seed=CHOICE_SEED_OFFSET).summary()
    assert replay["mean_return"] == choice["best_model" if kept == "best model" else "last_model"]["mean_return"]
    final = evaluate(kept_model, make_env("CartPole-v1"), 3, seed=EVAL_SEED_OFFSET).summary()
    assert final["mean_return"] == summary["mean_return"]  # the final evaluation plays the kept model


class ScriptedSummaries:
    """Stands in for ``evaluate``: each call returns the next of ``summaries``."""

    def __init__(self, summaries):
        self.summaries = iter(summaries)

    def __call__(self, *args, **kwargs):
        summary = dict(next(self.summaries))
        return type("Result", (), {"summary": lambda self: summary})()


@pytest.mark.parametrize("select_by, best_step", [("mean_return", 1000), ("driving_score", 2000)])
def test_the_best_model_is_the_one_of_the_highest_select_by_figure(monkeypatch, tmp_path, select_by, best_step):
    from sb3_cv_rl.training import callbacks

    # a slow driver that runs out of time collects more return than one that completes its route
    rounds = [{"mean_return": 4800.0, "driving_score": 0.60}, {"mean_return": 4300.0, "driving_score": 0.95},
              {"mean_return": 4500.0, "driving_score": 0.80}]
    monkeypatch.setattr(callbacks, "evaluate", ScriptedSummaries(rounds))
    saved = []
    monkeypatch.setattr(callbacks, "save_sb3_model", lambda model, path: saved.append(keep_best.num_timesteps))
    keep_best = callbacks.KeepBestModel(None, tmp_path / "best_model.zip", 10, seed=0, select_by=select_by)
    keep_best.model = object()
    for step in (1000, 2000, 3000):
        keep_best.num_timesteps = step
        keep_best._on_step()
    assert keep_best.best_step == best_step and saved[-1] == best_step
    assert [h["timesteps"] for h in keep_best.history] == [1000, 2000, 3000]


@pytest.mark.parametrize("select_by, kept", [("mean_return", "best model"), ("driving_score", "last model")])
def test_the_model_choice_ranks_the_two_models_by_select_by(monkeypatch, select_by, kept):
    from sb3_cv_rl.training import trainer

    monkeypatch.setattr(trainer, "evaluate", ScriptedSummaries([{"mean_return": 3996.0, "driving_score": 0.55},
                                                                {"mean_return": 3974.0, "driving_score": 0.70}]))
    choice = trainer.pick_model("best", "last", None, 20, 40_000, select_by)
    assert choice["kept"] == kept and choice["select_by"] == select_by


def test_the_learner_sees_scaled_rewards_and_the_log_the_envs_own():
    import numpy as np

    from sb3_cv_rl.training.env_factory import make_vec_env
    from sb3_cv_rl.training.episode_log import EpisodeLog

    log = EpisodeLog()
    env = make_vec_env("CartPole-v1", {}, 1, 0, log, reward_scale=0.25)
    env.reset()
    total = 0.0
    while not log.rows:
        _, reward, _, _ = env.step(np.array([0]))
        total += float(reward[0])
    assert log.rows[0]["return"] == log.rows[0]["length"]  # CartPole's +1 a step
    assert total == 0.25 * log.rows[0]["length"]


def test_sb3_saves_are_deflated_atomic_and_load_with_plain_dqn_load(tmp_path):
    import zipfile

    import torch
    from stable_baselines3 import DQN

    from sb3_cv_rl.training.algorithms import save_sb3_model

    model = DQN("MlpPolicy", "CartPole-v1", learning_starts=10, seed=0)
    model.learn(50)
    path = save_sb3_model(model, tmp_path / "model.zip")
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]  # no temporary left behind
    with zipfile.ZipFile(path) as archive:
        weights = archive.getinfo("policy.pth")
        assert weights.compress_type == zipfile.ZIP_DEFLATED and weights.compress_size < weights.file_size
    loaded = DQN.load(path, device="cpu")
    for name, value in model.policy.state_dict().items():
        assert torch.equal(value, loaded.policy.state_dict()[name])
    assert loaded.policy.optimizer.state_dict()["state"].keys() == model.policy.optimizer.state_dict()["state"].keys()


def test_torch_threads_for_cnns_use_every_core_up_to_omp_num_threads(monkeypatch):
    import os

    from sb3_cv_rl.training.trainer import torch_threads

    cores = len(os.sched_getaffinity(0))
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert torch_threads(None, "CnnPolicy") == torch_threads(None, "MultiInputPolicy") == cores
    assert torch_threads(None, "MlpPolicy") == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert torch_threads(None, "CnnPolicy") == 1
    assert torch_threads(3, "CnnPolicy") == 3  # --threads wins
    monkeypatch.setenv("OMP_NUM_THREADS", str(cores + 5))
    assert torch_threads(None, "MultiInputPolicy") == cores
    monkeypatch.setenv("OMP_NUM_THREADS", "many")
    assert torch_threads(None, "CnnPolicy") == cores


def test_a_presets_env_kwargs_are_used_under_the_users(tmp_path, monkeypatch):
    from sb3_cv_rl.training import presets

    table = presets.preset_table("qlearning")
    entry = {**table.get("FrozenLake-v1", {}), "env_kwargs": {"desc": ["SF", "HG"], "is_slippery": False}}
    monkeypatch.setattr(presets, "preset_table", lambda algo: {**table, "FrozenLake-v1": entry})
    summary = train(TrainSettings(env_id="FrozenLake-v1", timesteps=500, eval_episodes=2, output=str(tmp_path),
                                  env_kwargs={"is_slippery": True}, progress=False))
    run_dir = next((tmp_path / "FrozenLake-v1").iterdir())
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["env_kwargs"] == {"desc": ["SF", "HG"], "is_slippery": True}  # the user's value wins
    assert np.load(run_dir / "qtable.npz")["q_table"].shape[0] == 4  # the preset's 2x2 map was played
    assert summary["eval_episodes"] == 2


def test_a_run_with_demonstrations_records_the_teachers_drives_and_loads_with_dqn(tmp_path):
    from stable_baselines3 import DQN

    # the teacher drives one env of its own; the learner here trains in two
    demonstrations = {"teacher": "rules", "steps": 300, "pretrain_steps": 20, "fraction": 0.5}
    summary = train(TrainSettings(env_id="sb3_cv_rl/Driving-v0", timesteps=320, eval_episodes=1, output=str(tmp_path),
                                  progress=False, threads=1, n_envs=2,
                                  hyperparams={"demonstrations": demonstrations, "auxiliary": None,
                                               "learning_starts": 100, "eval_every": 0, "buffer_size": 1000}))
    run_dir = Path(summary["run_dir"])
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["demonstrations"] == {**demonstrations, "margin": 0.8, "margin_weight": 1.0}
    taught = summary["demonstrations"]
    assert taught["steps"] == 300 and taught["pretrain_steps"] == 20
    assert summary["total_timesteps"] == 320  # the learner's own steps; the teacher's are apart
    model = DQN.load(run_dir / "model.zip")
    assert model.num_timesteps == 320 and model.n_envs == 2


def test_a_resumed_run_reads_its_demonstrations_from_its_config():
    from sb3_cv_rl.training.trainer import plan_run, recorded_preset, run_config

    plan = plan_run(TrainSettings(env_id="sb3_cv_rl/Driving-v0", progress=False,
                                  hyperparams={"demonstrations": {"teacher": "rules", "steps": 50, "margin": 0.3},
                                               "auxiliary": None}))
    config = yaml.safe_load(yaml.safe_dump(run_config(plan)))
    assert recorded_preset(config).demonstrations == plan.preset.demonstrations
    assert plan.preset.demonstrations is not None and plan.preset.demonstrations.margin == 0.3


def test_train_env_kwargs_reach_the_training_envs_only(tmp_path, monkeypatch):
    from sb3_cv_rl.training import trainer

    made: dict[str, list] = {"training": [], "evaluation": []}
    real_make_env, real_make_vec_env = trainer.make_env, trainer.make_vec_env

    def make_vec_env(*args, **kwargs):
        venv = real_make_vec_env(*args, **kwargs)
        made["training"] += [env.unwrapped.config.number_of_vehicles for env in venv.envs]
        return venv

    def make_env(*args, **kwargs):
        env = real_make_env(*args, **kwargs)
        made["evaluation"].append((env.unwrapped.config.number_of_vehicles, env.unwrapped.config.number_of_walkers))
        return env

    monkeypatch.setattr(trainer, "make_vec_env", make_vec_env)
    monkeypatch.setattr(trainer, "make_env", make_env)
    hyperparams = {"train_env_kwargs": {"number_of_vehicles": 20}, "auxiliary": None, "learning_starts": 100,
                   "buffer_size": 1000, "eval_every": 10_000, "eval_every_episodes": 1, "choice_episodes": 0}
    summary = train(TrainSettings(env_id="sb3_cv_rl/Driving-v0", timesteps=200, eval_episodes=1, n_envs=2,
                                  output=str(tmp_path), env_kwargs={"number_of_walkers": 2}, progress=False,
                                  threads=1, hyperparams=hyperparams))
    assert made["training"] == [20, 20]
    # the best-model keeper's env and the final evaluation's (the last two made): the default
    # traffic, with the run's own env_kwargs
    assert made["evaluation"][-2:] == [(10, 2), (10, 2)]
    config = yaml.safe_load((Path(summary["run_dir"]) / "config.yaml").read_text())
    assert config["train_env_kwargs"] == {"number_of_vehicles": 20}
    assert config["env_kwargs"] == {"number_of_walkers": 2}
    assert trainer.recorded_preset(config).train_env_kwargs == {"number_of_vehicles": 20}  # --resume keeps them
