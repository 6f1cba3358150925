"""SensorView: what the driving world's LIDAR and dashcam images show of traffic cars, and the
rules driver that reacts only to those (the rules-visible teacher)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, sighted_rules_driver
from sb3_cv_rl.envs.driving.visibility import SensorView
from sb3_cv_rl.training.demonstrations import build_teacher


def _ego_with_car_ahead(distance: float) -> gym.Env:
    """A driving env after reset, traffic car 0 put ``distance`` m ahead of the ego in its lane and
    every other car far away."""
    env = gym.make("sb3_cv_rl/Driving-v0", number_of_vehicles=2)
    env.reset(seed=0)
    world = env.unwrapped
    simulation = world._simulation
    ego, traffic = simulation.ego, simulation.traffic
    heading = ego.heading
    poses = traffic.poses.copy()
    poses[0] = (ego.x + distance * np.cos(heading), ego.y + distance * np.sin(heading), heading)
    poses[1] = (ego.x + 5_000.0, ego.y, 0.0)
    traffic.poses = poses
    simulation.history[-1] = traffic.corners()
    return env


def test_a_car_just_ahead_shows_in_both_images_and_a_far_one_in_neither():
    view = SensorView(_ego_with_car_ahead(10.0).unwrapped)
    near = view.seen([0])
    assert near.lidar_px > 0 and near.camera_px > 0
    assert view.seen([1]) == (0, 0)  # 5 km away
    assert view.shown([0, 1]) == [0]
    assert view.seen_each([[0], [1]]) == [near, (0, 0)]


def test_a_car_behind_the_ego_is_out_of_the_dashcam():
    seen = SensorView(_ego_with_car_ahead(-10.0).unwrapped).seen([0])
    assert seen.camera_px == 0 and seen.lidar_px > 0  # the LIDAR image has 12 m behind the ego


@pytest.mark.parametrize("name", ["rules-visible", "rules-visible-cautious", "rules-visible-yielding"])
def test_the_rules_visible_teachers_react_only_to_the_cars_their_images_show(name):
    teacher = build_teacher(name, _ego_with_car_ahead(10.0))
    assert isinstance(teacher, RulesDriver)
    assert teacher.sees is not None and teacher.sees([0, 1]) == [0]
    assert teacher.cautious == (name != "rules-visible")
    assert teacher.go_first == (name != "rules-visible-yielding")


def test_the_rules_visible_teacher_refuses_an_env_it_cannot_drive():
    with pytest.raises(ValueError, match="RulesDriver drives sb3_cv_rl/Driving-v0"):
        sighted_rules_driver(gym.make("CartPole-v1"))
