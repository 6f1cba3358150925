"""The grid value world: the book's map, moves, masks, slips, rewards, rendering, config."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_cv_rl.envs.grid_world import DOWN, LEFT, RIGHT, UP, GridWorldEnv


def make(**kwargs) -> gym.Env:
    return gym.make("sb3_cv_rl/GridWorld-v0", **kwargs)


def test_book_map_layout_and_spaces():
    env = make()
    assert env.observation_space == gym.spaces.Discrete(6)
    assert env.action_space == gym.spaces.Discrete(4)
    obs, info = env.reset(seed=0)
    assert obs == 0
    assert info["action_mask"].tolist() == [0, 1, 1, 0]  # top-left: only down and right
    assert env.spec.max_episode_steps == 100


def test_walking_to_the_goal_gives_one_and_terminates():
    env = make()
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(RIGHT)
    assert (obs, reward, terminated) == (1, 0.0, False)
    obs, reward, terminated, truncated, info = env.step(RIGHT)
    assert (obs, reward, terminated) == (2, 0.0, False)
    assert info["action_mask"].tolist() == [1, 1, 0, 0]
    obs, reward, terminated, truncated, info = env.step(DOWN)
    assert (obs, reward, terminated, truncated) == (5, 1.0, True, False)
    assert info["is_success"] is True


def test_move_off_grid_stays_and_walls_block():
    env = make(layout=["S#", "FG"])
    env.reset(seed=0)
    obs, *_ = env.step(UP)
    assert obs == 0
    obs, *_ = env.step(RIGHT)  # into the wall
    assert obs == 0
    obs, _, _, _, info = env.step(LEFT)
    assert obs == 0 and info["action_mask"].tolist() == [0, 1, 0, 0]


def test_holes_terminate_with_hole_reward_and_steps_cost():
    env = make(layout=["SH", "FG"], step_reward=-0.1, hole_reward=-1.0)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(RIGHT)
    assert (reward, terminated, info["is_success"]) == (-1.0, True, False)
    env.reset()
    _, reward, terminated, _, _ = env.step(DOWN)
    assert (reward, terminated) == (-0.1, False)


def test_transition_model_matches_step_and_sums_to_one():
    env = make(layout=["SFF", "FHF", "FFG"], slip_probability=0.3)
    model = env.unwrapped.P
    for actions in model.values():
        for outcomes in actions.values():
            assert sum(p for p, *_ in outcomes) == pytest.approx(1.0)
    # slipping: empirical next-state frequencies match P from the centre-left cell (state 3)
    counts = np.zeros(9)
    env.reset(seed=1)
    for _ in range(4000):
        env.unwrapped.s = 3
        obs, *_ = env.step(RIGHT)
        counts[obs] += 1
    expected = np.zeros(9)
    for p, nxt, *_ in model[3][RIGHT]:
        expected[nxt] += p
    assert expected[4] == pytest.approx(0.7)  # intended move, into the hole
    assert np.abs(counts / counts.sum() - expected).max() < 0.03


def test_seeded_slippery_runs_are_reproducible():
    def rollout(seed):
        env = make(layout=["SFFF", "FHFH", "FFFG"], slip_probability=0.5)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        trace = []
        for _ in range(200):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            trace.append((obs, reward))
            if terminated or truncated:
                env.reset()
        return trace

    assert rollout(3) == rollout(3)
    assert rollout(3) != rollout(4)


def test_render_modes():
    env = make(render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.splitlines()[0] == "A F F"
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (128, 192, 3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"layuot": ["SG"]}, "valid keys: layout"),
        ({"layout": ["SG", "F"]}, "equal length"),
        ({"layout": ["SX"]}, "unknown cell"),
        ({"layout": ["FG"]}, "exactly one start"),
        ({"layout": ["SF"]}, "goal"),
        ({"slip_probability": 1.5}, "slip_probability"),
        ({"layout": "SFG"}, "list of row strings"),
    ],
)
def test_bad_config_is_a_clear_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GridWorldEnv(**kwargs)


def test_bad_render_mode_is_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        GridWorldEnv(render_mode="human")
