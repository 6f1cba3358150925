"""Presets: every YAML entry is a valid setting, and --hyperparams values parse as YAML."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.algorithms import ALGOS, learner_keys, learning_rate_schedule, policy_for
from sb3_cv_rl.training.presets import ENV_KWARGS_KEY, RUN_KEYS, parse_assignments, preset_table, resolve_preset


@pytest.mark.parametrize("algo", ALGOS)
def test_every_preset_key_is_a_learner_or_run_key(algo):
    valid = set(learner_keys(algo)) | set(RUN_KEYS) | {ENV_KWARGS_KEY}
    table = preset_table(algo)
    assert "default" in table
    for env_id, entry in table.items():
        assert set(entry) <= valid, (env_id, set(entry) - valid)
        if env_id != "default":
            gym.spec(env_id)  # the id exists


def test_env_entry_is_merged_over_default():
    preset = resolve_preset("qlearning", "sb3_cv_rl/FrozenLake-v0", {"gamma": 0.5}, learner_keys("qlearning"))
    assert preset.n_timesteps == 20_000
    assert preset.learner_kwargs["gamma"] == 0.5  # override wins
    assert preset.learner_kwargs["exploration"] == "exponential"  # env entry over default
    assert preset.learner_kwargs["exploration_initial_eps"] == 1.0  # from default
    fallback = resolve_preset("qlearning", "Taxi-v4", {}, learner_keys("qlearning"))
    assert fallback.n_timesteps == preset_table("qlearning")["default"]["n_timesteps"]


def test_env_kwargs_of_an_entry_are_the_envs_not_the_learners(monkeypatch):
    from sb3_cv_rl.training import presets

    table = preset_table("qlearning")
    entry = {"env_kwargs": {"is_slippery": False}, "gamma": 0.5}
    monkeypatch.setattr(presets, "preset_table", lambda algo: {**table, "FrozenLake-v1": entry})
    preset = resolve_preset("qlearning", "FrozenLake-v1", {}, learner_keys("qlearning"))
    assert preset.env_kwargs == {"is_slippery": False}
    assert "env_kwargs" not in preset.learner_kwargs and preset.learner_kwargs["gamma"] == 0.5
    assert resolve_preset("qlearning", "Taxi-v4", {}, learner_keys("qlearning")).env_kwargs == {}
    with pytest.raises(UsageError, match="--hyperparams key"):  # --env-kwargs sets them, not --hyperparams
        resolve_preset("qlearning", "FrozenLake-v1", {"env_kwargs": {}}, learner_keys("qlearning"))
    monkeypatch.setattr(presets, "preset_table", lambda algo: {**table, "FrozenLake-v1": {"env_kwargs": [1]}})
    with pytest.raises(UsageError, match="env_kwargs must be a mapping"):
        resolve_preset("qlearning", "FrozenLake-v1", {}, learner_keys("qlearning"))


def test_an_entrys_n_envs_sets_the_runs_env_count_unless_n_envs_is_given(monkeypatch, tmp_path):
    from sb3_cv_rl.training import presets
    from sb3_cv_rl.training.trainer import TrainSettings, plan_run, run_config

    table = preset_table("dqn")
    monkeypatch.setattr(presets, "preset_table", lambda algo: {**table, "CartPole-v1": {"n_envs": 3}})
    plan = plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path)))
    assert plan.n_envs == 3 and run_config(plan)["n_envs"] == 3  # config.yaml records what ran
    assert "n_envs" not in plan.preset.learner_kwargs  # a run key, not DQN's
    assert plan_run(TrainSettings(env_id="CartPole-v1", n_envs=2, output=str(tmp_path))).n_envs == 2
    monkeypatch.setattr(presets, "preset_table", lambda algo: {**table, "CartPole-v1": {"n_envs": 0}})
    with pytest.raises(UsageError, match="n_envs must be an integer >= 1, got 0"):
        plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path)))


def test_select_by_is_recorded_and_refused_where_the_env_has_no_driving_score(tmp_path):
    from sb3_cv_rl.training.trainer import TrainSettings, plan_run, recorded_preset, run_config

    plan = plan_run(TrainSettings(env_id="sb3_cv_rl/Driving-v0", output=str(tmp_path),
                                  hyperparams={"select_by": "driving_score"}))
    assert plan.preset.select_by == "driving_score" and run_config(plan)["select_by"] == "driving_score"
    assert recorded_preset(run_config(plan)).select_by == "driving_score"  # a resumed run keeps it
    assert "select_by" not in plan.preset.learner_kwargs
    assert plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path))).preset.select_by == "mean_return"
    with pytest.raises(UsageError, match="select_by: driving_score needs an env that reports route_completion "
                                         "and collision; CartPole-v1 does not report route_completion or collision"):
        plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path), hyperparams={"select_by": "driving_score"}))
    with pytest.raises(UsageError, match="select_by must be one of mean_return, driving_score, got 'route'"):
        plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path), hyperparams={"select_by": "route"}))
    assert not any(tmp_path.iterdir())  # nothing written


def test_the_driving_preset_learns_the_cautious_teachers_labels_under_a_wide_huber_threshold(tmp_path):
    from sb3_cv_rl.training.trainer import TrainSettings, plan_run, run_config

    plan = plan_run(TrainSettings(env_id="sb3_cv_rl/Driving-v0", output=str(tmp_path)))
    assert plan.preset.double_q and plan.preset.td_settings["huber_delta"] == 20.0
    assert run_config(plan)["huber_delta"] == 20.0
    assert plan.preset.auxiliary is not None
    assert (plan.preset.auxiliary.label, plan.preset.auxiliary.weight) == ("rules-visible-cautious-action", 1.0)
    assert not any(tmp_path.iterdir())  # planning writes nothing


def test_parse_assignments_uses_yaml_types():
    parsed = parse_assignments(
        ["lr=1e-3", "n=5", "flag=true", "name=abc", "arch=[64, 64]", "kw={net_arch: [32]}", "x=1.5E2"], "--hyperparams"
    )
    assert parsed == {"lr": 1e-3, "n": 5, "flag": True, "name": "abc", "arch": [64, 64],
                      "kw": {"net_arch": [32]}, "x": 150.0}


def test_parse_assignments_never_evaluates_code():
    parsed = parse_assignments(["x=__import__('os').system('echo hi')"], "--hyperparams")
    assert parsed["x"] == "__import__('os').system('echo hi')"


@pytest.mark.parametrize("pair", ["novalue", "=3", "k=[1, 2"])
def test_parse_assignments_errors(pair):
    with pytest.raises(UsageError, match="--env-kwargs"):
        parse_assignments([pair], "--env-kwargs")


def test_policy_follows_the_observation_space():
    class Fake:
        def __init__(self, space):
            self.observation_space = space
    assert policy_for(Fake(gym.spaces.Box(0, 1, (4,), np.float32)), "auto") == "MlpPolicy"
    assert policy_for(Fake(gym.spaces.Box(0, 255, (64, 64, 3), np.uint8)), None) == "CnnPolicy"
    assert policy_for(Fake(gym.spaces.Dict({"a": gym.spaces.Discrete(2)})), "auto") == "MultiInputPolicy"
    assert policy_for(Fake(gym.spaces.Discrete(3)), "auto") == "MlpPolicy"
    assert policy_for(Fake(gym.spaces.Discrete(3)), "CnnPolicy") == "CnnPolicy"


def test_learning_rate_schedules():
    assert learning_rate_schedule(0.01) == 0.01
    schedule = learning_rate_schedule("linear:0.01")
    assert schedule(1.0) == pytest.approx(0.01) and schedule(0.0) == pytest.approx(0.0)
    assert learning_rate_schedule("linear:0.01:0.001")(0.0) == pytest.approx(0.001)
    with pytest.raises(UsageError, match="linear:START"):
        learning_rate_schedule("cosine:0.1")


@pytest.mark.parametrize("key, value, default, other, plain_dqn_error, bad, bad_error, build_error", [
    ("huber_delta", 20.0, 1.0, 3.0,
     "huber_delta=3.0 sets the TD loss of sb3-cv-rl's DQN learners; SB3's own DQN keeps 1: give double_q=true as well",
     0, "huber_delta must be a number > 0, got 0", r"huber_delta=3.0 needs double_q=true \(SB3's own DQN keeps 1\)"),
    ("advantage_learning", 0.9, 0.0, 0.5,
     "advantage_learning=0.5 sets the TD targets of sb3-cv-rl's DQN learners; SB3's own DQN has none: give "
     "double_q=true as well",
     1, r"advantage_learning must be a number in \[0, 1\), got 1",
     r"advantage_learning=0.5 needs double_q=true \(SB3's own DQN has none\)"),
])
def test_a_td_setting_is_recorded_reaches_the_learner_and_is_refused_for_plain_dqn(
        tmp_path, key, value, default, other, plain_dqn_error, bad, bad_error, build_error):
    """``other``: a valid value that is not the default, which plain DQN refuses."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_cv_rl.training.algorithms import build_learner
    from sb3_cv_rl.training.trainer import TrainSettings, plan_run, recorded_preset, run_config

    plan = plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path),
                                  hyperparams={"double_q": True, key: value}))
    assert plan.preset.td_settings[key] == value and run_config(plan)[key] == value
    assert recorded_preset(run_config(plan)).td_settings[key] == value  # a resumed run keeps it
    assert key not in plan.preset.learner_kwargs
    model = build_learner("dqn", make_vec_env("CartPole-v1"), {}, 0, "cpu", None, double_q=True,
                          td_settings=plan.preset.td_settings)
    assert getattr(model, key) == value
    assert plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path))).preset.td_settings[key] == default
    with pytest.raises(UsageError, match=plain_dqn_error):
        plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path), hyperparams={key: other}))
    with pytest.raises(UsageError, match=bad_error):
        plan_run(TrainSettings(env_id="CartPole-v1", output=str(tmp_path), hyperparams={"double_q": True, key: bad}))
    with pytest.raises(UsageError, match=build_error):
        build_learner("dqn", make_vec_env("CartPole-v1"), {}, 0, "cpu", None, td_settings={key: other})
    assert not any(tmp_path.iterdir())  # nothing written
