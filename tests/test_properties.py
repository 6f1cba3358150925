"""Property-based tests (hypothesis) of the driving world's and the grid world's settings: every
invalid value is a ValueError naming its key, and every valid configuration makes an env whose
first 50 random steps stay inside its spaces."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sb3_cv_rl  # noqa: F401  (registers the envs)
from sb3_cv_rl.envs.driving import DrivingConfig
from sb3_cv_rl.envs.grid_world import GridWorldConfig

NOT_A_NUMBER = st.sampled_from([math.nan, math.inf, -math.inf, "fast", None, True])


def ints_outside(low: int, high: int) -> st.SearchStrategy:
    """Integers just outside [low, high] and beyond, non-integral numbers, and non-numbers."""
    return st.one_of(st.sampled_from([low - 1, high + 1]), st.integers(max_value=low - 1),
                     st.integers(min_value=high + 1),
                     st.floats(low, high).filter(lambda value: value != int(value)), st.just(True), st.just("3"))


def numbers_outside(low: float, high: float, low_open: bool = False, high_open: bool = False) -> st.SearchStrategy:
    """Numbers just outside the range and beyond (an open bound is itself outside), and non-numbers."""
    edges = [low if low_open else math.nextafter(low, -math.inf), high if high_open else math.nextafter(high, math.inf)]
    below = st.floats(max_value=low, allow_nan=False, allow_infinity=False, exclude_max=not low_open)
    above = st.floats(min_value=high, allow_nan=False, allow_infinity=False, exclude_min=not high_open)
    return st.one_of(st.sampled_from(edges), below, above, NOT_A_NUMBER)


# key -> (invalid values, valid values kept small so that the env stays quick to build and step)
DRIVING: dict[str, tuple[st.SearchStrategy, st.SearchStrategy]] = {
    "number_of_vehicles": (ints_outside(0, 60), st.integers(0, 12)),
    "number_of_walkers": (ints_outside(0, 40), st.integers(0, 4)),
    "display_size": (ints_outside(16, 2048), st.integers(16, 128)),
    "max_past_step": (ints_outside(1, 10), st.integers(1, 10)),
    "dt": (numbers_outside(0.0, 1.0, low_open=True), st.floats(0.02, 1.0)),
    "max_time_episode": (ints_outside(1, 10**7), st.integers(1, 500)),
    "max_waypt": (ints_outside(1, 100), st.integers(1, 100)),
    "obs_size": (ints_outside(36, 1024), st.integers(36, 96)),
    "out_lane_thres": (numbers_outside(0.0, 10.0, low_open=True), st.floats(0.1, 10.0)),
    "desired_speed": (numbers_outside(0.0, 30.0, low_open=True), st.floats(0.5, 30.0)),
    "route_length": (numbers_outside(0.0, 1e5, low_open=True), st.floats(5.0, 2000.0)),
    "waypoint_spacing": (numbers_outside(0.0, 50.0, low_open=True), st.floats(0.5, 50.0)),
    "max_speed": (numbers_outside(0.0, 30.0, low_open=True), st.floats(0.5, 30.0)),
    "physics_substeps": (ints_outside(1, 20), st.integers(1, 4)),
    "traffic_speed": (numbers_outside(0.0, 20.0, low_open=True), st.floats(0.5, 20.0)),
    "camera_fov": (numbers_outside(0.0, 170.0, low_open=True, high_open=True), st.floats(10.0, 169.0)),
    "lidar_rays": (ints_outside(8, 4096), st.integers(8, 720)),
    "lidar_scan_beams": (ints_outside(1, 4096), st.integers(1, 480)),
    "lidar_scan_range": (numbers_outside(0.0, 200.0, low_open=True), st.floats(1.0, 200.0)),
    "town": (st.text(max_size=8).filter(lambda text: text not in ("grid", "loop", "random", "Town03")),
             st.sampled_from(["grid", "loop", "random", "Town03"])),
    "task_mode": (st.text(max_size=8).filter(lambda text: text not in ("random", "fixed")),
                  st.sampled_from(["random", "fixed"])),
    "lidar_backend": (st.text(max_size=8).filter(lambda text: text not in ("numpy", "pymunk")),
                      st.sampled_from(["numpy", "pymunk"])),
    "discrete": (st.sampled_from([0, 1, "yes", None]), st.booleans()),
    "observations": (st.sampled_from([(), ("camera", "camera"), ("radar",), "camera"]),
                     st.lists(st.sampled_from(["camera", "lidar", "birdeye", "lidar_scan", "state", "route"]),
                              min_size=1, max_size=6, unique=True).map(tuple)),
}

invalid_driving = st.one_of([st.tuples(st.just(key), invalid) for key, (invalid, _) in DRIVING.items()])
valid_driving = st.fixed_dictionaries({}, optional={key: valid for key, (_, valid) in DRIVING.items()})


@settings(max_examples=600, deadline=None)
@given(invalid_driving)
def test_every_invalid_driving_value_is_a_value_error_naming_its_key(case):
    key, value = case
    with pytest.raises(ValueError, match=rf"\b{key}\b"):
        DrivingConfig(**{key: value})


def inside(space: gym.Space, value) -> bool:
    if isinstance(space, gym.spaces.Dict):
        return all(inside(space[key], value[key]) for key in space.spaces)
    return space.contains(value) and np.isfinite(np.asarray(value, dtype=float)).all()


def random_steps_stay_inside(env: gym.Env, steps: int = 50, seed: int = 0) -> None:
    observation, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    assert inside(env.observation_space, observation)
    for _ in range(steps):
        observation, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert inside(env.observation_space, observation) and math.isfinite(reward)
        if terminated or truncated:
            observation, _ = env.reset()
            assert inside(env.observation_space, observation)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_driving, st.integers(0, 2**16))
def test_every_valid_driving_configuration_steps_inside_its_spaces(kwargs, seed):
    random_steps_stay_inside(gym.make("sb3_cv_rl/Driving-v0", **kwargs), seed=seed)


CELLS = "SFGH#"
layouts = st.integers(1, 4).flatmap(lambda width: st.lists(
    st.text(alphabet="FGH#", min_size=width, max_size=width), min_size=1, max_size=4)).map(list)


def with_start_and_goal(rows: list[str]) -> list[str]:
    cells = [list(row) for row in rows]
    cells[0][0] = "S"
    if not any("G" in row for row in cells[1:]) and "G" not in cells[0][1:]:
        cells[-1][-1] = "G" if (len(cells) > 1 or len(cells[0]) > 1) else "S"
    return ["".join(row) for row in cells]


valid_layouts = layouts.map(with_start_and_goal).filter(lambda rows: any("G" in row for row in rows))
GRID_INVALID = st.one_of(
    st.tuples(st.just("slip_probability"), numbers_outside(0.0, 1.0)),
    st.tuples(st.just("step_reward"), NOT_A_NUMBER),
    st.tuples(st.just("goal_reward"), NOT_A_NUMBER),
    st.tuples(st.just("hole_reward"), NOT_A_NUMBER),
    st.tuples(st.just("layout"), st.one_of(
        st.just([]), st.just("SFG"), st.just(["SF", "G"]),  # empty, a string, ragged rows
        valid_layouts.map(lambda rows: [row.replace("S", "F") for row in rows]),  # no start
        valid_layouts.map(lambda rows: [row.replace("G", "F") for row in rows]),  # no goal
        valid_layouts.map(lambda rows: [rows[0][:-1] + "x", *rows[1:]] if len(rows[0]) > 1 else ["Sx"]))),
)


@settings(max_examples=300, deadline=None)
@given(GRID_INVALID)
def test_every_invalid_grid_world_value_is_a_value_error_naming_its_key(case):
    key, value = case
    with pytest.raises(ValueError, match=rf"\b{key}\b"):
        GridWorldConfig.from_kwargs(**{key: value})


@settings(max_examples=100, deadline=None)
@given(valid_layouts, st.floats(0.0, 1.0), st.floats(-1.0, 1.0), st.integers(0, 2**16))
def test_every_valid_grid_world_steps_inside_its_spaces(layout, slip, step_reward, seed):
    random_steps_stay_inside(gym.make("sb3_cv_rl/GridWorld-v0", layout=layout, slip_probability=slip,
                                      step_reward=step_reward), seed=seed)
