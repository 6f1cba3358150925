"""The rules driver, the driving world's teacher: it drives its route, waits for busy
intersections, and refuses envs it cannot drive."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, next_intersection
from sb3_cv_rl.training.evaluation import evaluate


def test_the_rules_driver_drives_most_of_its_route_where_random_actions_do_not():
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    result = evaluate(RulesDriver(env), env, 3, seed=10_000)
    assert result.summary()["route_completion"] > 0.6  # random actions: about 0.03


def test_it_brakes_for_a_busy_intersection_it_could_still_stop_before(monkeypatch):
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    env.reset(seed=0)
    driver = RulesDriver(env)
    moving = {"state": np.array([0.0, 0.0, 5.0, 0.0], np.float32)}  # in the lane centre at 5 m/s
    monkeypatch.setattr("sb3_cv_rl.envs.driving.rules_driver.next_intersection", lambda world: (10.0, [0]))
    assert driver.predict(moving)[0] // 3 == 0  # brake: 10 m ahead, stopping takes 12.5 m + 3
    monkeypatch.setattr("sb3_cv_rl.envs.driving.rules_driver.next_intersection", lambda world: (10.0, []))
    assert driver.predict(moving)[0] // 3 == 1  # free: hold the approach speed, 5 m/s
    assert RulesDriver(env, intersections=False).predict(moving)[0] // 3 == 2  # up to 7.5 m/s


def test_next_intersection_names_the_cars_that_hold_it():
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    obs, _ = env.reset(seed=0)
    world, driver = env.unwrapped, RulesDriver(env)
    while next_intersection(world)[0] is None or next_intersection(world)[0] <= 0:
        obs, *_ = env.step(driver.predict(obs)[0])
    route, network, traffic = world._route, world._simulation.network, world._simulation.traffic
    position = route.position_at(world._progress)
    connector = next(lane for lane in route.lanes[position:] if network.is_connector[lane])
    traffic.reserved[0], traffic.lane[0] = connector, route.lanes[position]  # car 0 holds the ego's connector
    assert 0 in next_intersection(world)[1]
    traffic.reserved[0] = -1  # and now holds none, on a road lane
    assert 0 not in next_intersection(world)[1]


def test_it_refuses_an_env_it_cannot_drive():
    with pytest.raises(ValueError, match="RulesDriver drives sb3_cv_rl/Driving-v0"):
        RulesDriver(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="3 x 3 discrete actions"):
        RulesDriver(gym.make("sb3_cv_rl/Driving-v0", discrete=False))
