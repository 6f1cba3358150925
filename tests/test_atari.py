"""Pong through the package's wrappers and ale-py's native vector env, on real ALE frames."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import sb3_cv_rl  # noqa: F401  (registers sb3_cv_rl/Pong-v0)
from sb3_cv_rl.envs.atari import (
    PONG_BACKGROUND,
    AtariVecEnvAdapter,
    BookPreprocessing,
    make_atari_env,
    make_atari_vec_env,
    native_atari_vec_env,
)

# Pong's colours after BookPreprocessing: the mean of each RGB
OUR_PADDLE = (92 + 186 + 92) // 3  # green, right
THEIR_PADDLE = (213 + 130 + 74) // 3  # orange, left
BALL = 236  # white; also the walls and the score bar's frame, which the crop removes


def raw_pong(seed: int = 0) -> gym.Env:
    import ale_py

    gym.register_envs(ale_py)
    return gym.make("ALE/Pong-v5")


def frames_after_serve(steps: int = 80, seed: int = 0) -> list[np.ndarray]:
    """Raw RGB frames of a game with NOOPs, from reset to just after the first serve."""
    env = raw_pong()
    frame, _ = env.reset(seed=seed)
    frames = [frame]
    for _ in range(steps):
        frames.append(env.step(0)[0])
    env.close()
    return frames


def test_book_preprocessing_keeps_the_field_and_drops_the_score_bar():
    frames = frames_after_serve()
    wrapper = BookPreprocessing(raw_pong())
    assert wrapper.observation_space == gym.spaces.Box(0, 255, (80, 80), np.uint8)
    # (ALE's frame at reset is drawn before the game's palette is set: skip it)
    processed = [wrapper.observation(frame) for frame in frames[1:]]
    for image in processed:
        assert image.shape == (80, 80) and image.dtype == np.uint8
        assert set(np.unique(image)) <= {0, OUR_PADDLE, THEIR_PADDLE, BALL}
        assert (image == OUR_PADDLE).any()
    assert (processed[-1] == THEIR_PADDLE).any()
    # the ball is in play in some frame after the serve, and not before it
    assert not (processed[0] == BALL).any()
    assert any((image == BALL).any() for image in processed)
    # background pixels of the field (rows 34..193, every second row and column) are 0
    field = frames[-1][34:194:2, ::2]
    background = (field == np.array(PONG_BACKGROUND)).all(axis=2)
    assert background.mean() > 0.9
    assert (processed[-1][background] == 0).all() and (processed[-1][~background] > 0).all()
    # the score bar (rows 0..33) and the bottom wall (rows 194..) leave no mark
    marked = frames[-1].copy()
    marked[:34] = 7
    marked[194:] = 7
    assert np.array_equal(wrapper.observation(marked), processed[-1])


def test_book_preprocessing_maps_any_non_background_colour_to_a_non_zero_grey():
    frame = np.zeros((210, 160, 3), np.uint8)
    frame[...] = PONG_BACKGROUND
    frame[100, 50] = (0, 0, 0)  # black would average to 0
    frame[100, 52] = (30, 60, 90)
    image = BookPreprocessing(raw_pong()).observation(frame)
    assert image[(100 - 34) // 2, 25] == 1
    assert image[(100 - 34) // 2, 26] == 60
    assert (image != 0).sum() == 2


def test_preprocessing_rejects_frames_it_cannot_read():
    grey = gym.make("ALE/Pong-v5", obs_type="grayscale")
    with pytest.raises(ValueError, match="RGB uint8 frames"):
        BookPreprocessing(grey)
    with pytest.raises(ValueError, match="preprocessing must be one of book, nature"):
        make_atari_env(preprocessing="deepmind")
    with pytest.raises(ValueError, match="not an ALE game id"):
        make_atari_vec_env("CartPole-v1", n_envs=1)


def test_the_stack_runs_oldest_to_newest_and_reset_fills_it_with_the_first_frame():
    env = gym.make("sb3_cv_rl/Pong-v0")
    assert env.observation_space == gym.spaces.Box(0, 255, (4, 80, 80), np.uint8)
    first, _ = env.reset(seed=1)
    assert all(np.array_equal(first[0], first[k]) for k in range(1, 4))
    previous = first
    changed = 0
    for _ in range(60):
        obs, *_ = env.step(2)
        assert np.array_equal(obs[:3], previous[1:])  # shifted left by one: the oldest frame leaves
        changed += not np.array_equal(obs[3], obs[2])
        previous = obs
    assert changed > 30  # the paddle moves up, and the ball is served


def test_nature_preprocessing_is_84_by_84_grayscale():
    env = gym.make("sb3_cv_rl/Pong-v0", preprocessing="nature")
    assert env.observation_space == gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == (4, 84, 84)
    # as in ale-py's vector env and SB3's VecFrameStack, the stack starts with zeros
    assert not obs[:3].any() and obs[3].any()
    obs, *_ = env.step(0)
    assert not obs[:2].any() and obs[2].any() and obs[3].any()


@pytest.mark.parametrize("preprocessing", ["book", "nature"])
def test_check_env_and_a_few_hundred_dqn_steps(preprocessing):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_checker import check_env

    env = gym.make("sb3_cv_rl/Pong-v0", preprocessing=preprocessing)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # the checkers see the wrappers themselves (env.unwrapped is ALE's own env, which
        # tests/test_registration.py checks); Gymnasium notes that they are wrappers
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        gym_check_env(env, skip_render_check=True)
        check_env(env, warn=True)
    assert [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)] == []
    model = DQN("CnnPolicy", env, buffer_size=500, learning_starts=100, train_freq=4, seed=0,
                optimize_memory_usage=True, replay_buffer_kwargs=dict(handle_timeout_termination=False))
    model.learn(300)
    assert model.num_timesteps == 300


def test_native_vec_env_matches_the_single_env_pipeline():
    from stable_baselines3.common.utils import check_for_correct_spaces
    from stable_baselines3.common.vec_env import VecCheckNan

    venv = make_atari_vec_env("ALE/Pong-v5", n_envs=3, seed=0, preprocessing="nature")
    assert isinstance(venv, AtariVecEnvAdapter)
    single = make_atari_env(preprocessing="nature")
    check_for_correct_spaces(venv, single.observation_space, single.action_space)
    checked = VecCheckNan(venv, raise_exception=True)  # SB3's check of every observation and reward
    obs = checked.reset()
    assert obs.shape == (3, 4, 84, 84) and obs.dtype == np.uint8
    obs, rewards, dones, infos = checked.step(np.zeros(3, dtype=np.int64))
    assert isinstance(infos, list) and len(infos) == 3 and all(isinstance(info, dict) for info in infos)
    assert rewards.shape == (3,) and dones.shape == (3,) and dones.dtype == bool
    venv.close()


def test_native_vec_env_seeds_reproduce():
    def rollout() -> np.ndarray:
        venv = native_atari_vec_env("ALE/Pong-v5", n_envs=2, seed=5)
        venv.reset()
        rng = np.random.default_rng(0)
        for _ in range(50):
            obs = venv.step(rng.integers(0, 6, 2))[0]
        venv.close()
        return obs

    assert np.array_equal(rollout(), rollout())


def test_native_vec_env_gives_final_observations_and_truncation_flags():
    # 400 frames = 100 agent steps: every episode ends by the time limit, not a game over
    venv = native_atari_vec_env("ALE/Pong-v5", n_envs=2, seed=0, max_num_frames_per_episode=400)
    last = venv.reset()
    ends = []
    for step in range(150):
        obs, _, dones, infos = venv.step(np.full(2, 2, dtype=np.int64))
        for env in np.flatnonzero(dones):
            final = infos[env]["terminal_observation"]
            assert final.shape == (4, 84, 84) and final.dtype == np.uint8
            assert infos[env]["TimeLimit.truncated"] is True
            # the final observation continues the episode; obs is the next episode's first
            assert np.array_equal(final[:3], last[env][1:])
            assert not obs[env][:3].any() and obs[env][3].any()  # the stack starts with zeros
            ends.append(step)
        for env in np.flatnonzero(~dones):
            assert "terminal_observation" not in infos[env]
        last = obs
    assert len(ends) == 2 and all(95 <= step <= 105 for step in ends)


def test_native_vec_env_ends_a_lost_game_as_terminated_not_truncated():
    venv = native_atari_vec_env("ALE/Pong-v5", n_envs=1, seed=0)
    last = venv.reset()
    for _ in range(3000):  # NOOPs lose a game 21-0 in about 800 steps
        obs, _, dones, infos = venv.step(np.zeros(1, dtype=np.int64))
        if dones[0]:
            break
        last = obs
    assert dones[0], "no game over in 3,000 steps"
    assert infos[0]["TimeLimit.truncated"] is False
    final = infos[0]["terminal_observation"]
    assert final.shape == (4, 84, 84) and np.array_equal(final[:3], last[0][1:])
    assert not obs[0][:3].any() and obs[0][3].any()  # the next game's first observation
    venv.close()


def test_without_a_native_vector_env_the_python_wrappers_run(monkeypatch):
    import sys

    from stable_baselines3.common.vec_env import DummyVecEnv

    monkeypatch.setitem(sys.modules, "ale_py.vector_env", None)  # its import now fails
    with pytest.warns(UserWarning, match="native vector env is not available"):
        venv = make_atari_vec_env(n_envs=2, seed=0, preprocessing="nature")
    assert isinstance(venv, DummyVecEnv)
    assert venv.reset().shape == (2, 4, 84, 84)
    venv.close()


def test_the_book_preprocessing_takes_another_games_crop_and_background():
    env = make_atari_env("ALE/Breakout-v5", rows=(32, 196), background=(0, 0, 0))
    assert env.observation_space.shape == (4, 82, 80)
    obs, _ = env.reset(seed=0)
    frame = env.unwrapped.ale.getScreenRGB()[32:196:2, ::2]
    black = (frame == 0).all(axis=2)
    assert black.any() and (~black).any()
    assert np.array_equal(obs[-1] == 0, black)  # black is Breakout's background: 0, all else not
    with pytest.raises(ValueError, match="preprocessing='nature' has neither"):
        make_atari_env("ALE/Breakout-v5", "nature", rows=(32, 196))
    with pytest.raises(ValueError, match="preprocessing='nature' has neither"):
        make_atari_vec_env("ALE/Breakout-v5", n_envs=1, preprocessing="nature", background=(0, 0, 0))


def test_native_vec_env_trains_dqn_and_its_episodes_reach_the_log():
    from stable_baselines3 import DQN

    from sb3_cv_rl.training.env_factory import make_vec_env
    from sb3_cv_rl.training.episode_log import EpisodeLog

    log = EpisodeLog()
    venv = make_vec_env("sb3_cv_rl/Pong-v0", {"preprocessing": "nature"}, 2, seed=0, episode_log=log)
    assert isinstance(venv.venv.venv, AtariVecEnvAdapter)
    model = DQN("CnnPolicy", venv, buffer_size=2000, learning_starts=1000, train_freq=4, seed=0)
    model.learn(2000)
    assert log.timesteps == model.num_timesteps == 2000
    # random play loses a game 21 to 0 or 1 in about 800 steps
    assert len(log.rows) >= 2
    assert all(-21 <= row["return"] <= -15 and row["length"] > 500 for row in log.rows)
    assert len(model.ep_info_buffer) == len(log.rows)


def test_book_vec_env_runs_the_python_wrappers():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = make_atari_vec_env(n_envs=2, seed=0, preprocessing="book", wrapper=Monitor)
    assert isinstance(venv, DummyVecEnv) and venv.env_is_wrapped(Monitor) == [True, True]
    assert venv.reset().shape == (2, 4, 80, 80)
    with pytest.raises(ValueError, match="native=False"):
        make_atari_vec_env(n_envs=1, preprocessing="nature", wrapper=Monitor)
