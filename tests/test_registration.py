"""Registration: every id of the package is registered, idempotently, and passes both checkers."""

from __future__ import annotations

import importlib
import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_cv_rl
from sb3_cv_rl.registration import ENV_SPECS, registered_ids


def test_every_id_is_namespaced_and_registered():
    assert registered_ids() == list(ENV_SPECS)
    for env_id in registered_ids():
        assert env_id.startswith("sb3_cv_rl/")
        assert env_id in gym.registry


def test_registration_is_idempotent():
    before = {env_id: gym.spec(env_id) for env_id in registered_ids()}
    importlib.reload(sb3_cv_rl)
    sb3_cv_rl.register_envs()
    for env_id, spec in before.items():
        assert gym.spec(env_id) is spec


def test_register_envs_and_module_prefix_work():
    gym.register_envs(sb3_cv_rl)
    env = gym.make("sb3_cv_rl:sb3_cv_rl/GridWorld-v0")
    assert env.observation_space == gym.spaces.Discrete(6)
    env.close()


@pytest.mark.parametrize("env_id", registered_ids())
def test_check_env_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    messages = [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)]
    assert messages == []
    env.close()


@pytest.mark.parametrize("env_id", ["sb3_cv_rl/GridWorld-v0"])
def test_check_env_with_render_modes(env_id):
    for mode in ("ansi", "rgb_array"):
        env = gym.make(env_id, render_mode=mode)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_check_env(env.unwrapped)
        assert [str(w.message) for w in caught] == []
        env.close()
