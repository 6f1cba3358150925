"""The rules driver, the driving world's teacher: it drives its route, slows and stops for
contested intersections only, and refuses envs it cannot drive."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.envs.driving import rules_driver
from sb3_cv_rl.envs.driving.rules_driver import (
    Intersection,
    RulesDriver,
    crossing_traffic,
    next_intersection,
)
from sb3_cv_rl.envs.driving.vehicles import reservation_distance
from sb3_cv_rl.training.evaluation import evaluate


def test_the_rules_driver_drives_most_of_its_route_where_random_actions_do_not():
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    result = evaluate(RulesDriver(env), env, 3, seed=10_000)
    assert result.summary()["route_completion"] > 0.6  # random actions: about 0.03


def test_it_slows_and_stops_only_for_a_contested_intersection(monkeypatch):
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    env.reset(seed=0)
    driver = RulesDriver(env)
    moving = {"state": np.array([0.0, 0.0, 5.0, 0.0], np.float32)}  # in the lane centre at 5 m/s

    def ahead(distance, holders, asks_in):
        monkeypatch.setattr(rules_driver, "next_intersection", lambda world: Intersection(distance, 0, holders))
        monkeypatch.setattr(rules_driver, "crossing_traffic", lambda world, lane: {1: asks_in})
        return driver.predict(moving)[0] // 3  # 0 brake, 1 hold, 2 accelerate

    assert ahead(10.0, [], math.inf) == 2  # free: on to the cruise speed
    assert ahead(10.0, [0], math.inf) == 0  # held, 10 m ahead; stopping takes 12.5 m (+ 3)
    assert ahead(30.0, [0], math.inf) == 1  # held, far enough: hold the approach speed, 5 m/s
    assert ahead(30.0, [], 2.0) == 1  # a crossing car asks before the ego (4.4 s) could be on it
    assert ahead(30.0, [], 4.8) == 1  # the ego would be on it 4.2 s from now: within the 1 s margin
    assert ahead(30.0, [], 6.0) == 2  # ... or only after the ego is on it, plus the margin
    assert ahead(14.0, [], 0.0) == 0  # it asks now, and the ego can still stop: brake
    assert ahead(10.0, [], 0.0) == 2  # too late to stop, nobody holds it yet: go first
    assert ahead(50.0, [0], 0.0) == 2  # too far to matter yet
    assert RulesDriver(env, intersections=False).predict(moving)[0] // 3 == 2  # up to 7.9 m/s
    driver = RulesDriver(env, sees=lambda cars: [car for car in cars if car != 0])  # it cannot see car 0
    assert ahead(10.0, [0], math.inf) == 2  # held by car 0: on, as if free
    assert ahead(10.0, [0, 2], math.inf) == 0  # held by car 2 as well: brake
    assert ahead(14.0, [], 0.0) == 0  # crossing car 1 asks now: brake
    assert ahead(10.0, [0], 0.0) == 2  # ... too late to stop, and no car it sees holds it: go first


def _acceleration_for(monkeypatch):
    """``acceleration(driver, speed, distance, holders, asks_in)``: the class of acceleration
    (0 brake, 1 hold, 2 accelerate) ``driver`` picks at ``speed`` with the route's next
    intersection ``distance`` ahead, held by ``holders`` and asked for by a crossing car in
    ``asks_in`` seconds."""

    def acceleration(driver, speed, distance, holders, asks_in=math.inf):
        monkeypatch.setattr(rules_driver, "next_intersection", lambda world: Intersection(distance, 0, holders))
        monkeypatch.setattr(rules_driver, "crossing_traffic", lambda world, lane: {1: asks_in})
        return driver.predict({"state": np.array([0.0, 0.0, speed, 0.0], np.float32)})[0] // 3

    return acceleration


def test_the_cautious_driver_crosses_a_free_intersection_at_5_5_m_s(monkeypatch):
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    env.reset(seed=0)
    acceleration = _acceleration_for(monkeypatch)
    cautious, bold = RulesDriver(env, cautious=True), RulesDriver(env)
    assert rules_driver.CAUTIOUS_SPEED == 5.5
    assert [acceleration(cautious, v, 20.0, []) for v in (5.0, 5.5, 6.0)] == [2, 1, 0]  # free: to 5.5 m/s
    assert [acceleration(bold, v, 20.0, []) for v in (5.0, 5.5, 6.0)] == [2, 2, 2]  # free: on to 7.9 m/s
    assert acceleration(cautious, 7.9, 50.0, []) == 1  # no intersection within 40 m: cruise
    assert acceleration(cautious, 5.0, 10.0, [0]) == 0  # held: it stops, as the rules driver does
    assert acceleration(cautious, 5.0, 10.0, [], 0.0) == 2  # too late to stop, nobody holds it: go first


def test_the_yielding_driver_brakes_where_the_rules_driver_goes_first(monkeypatch):
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"])
    env.reset(seed=0)
    acceleration = _acceleration_for(monkeypatch)
    yielding, bold = RulesDriver(env, go_first=False), RulesDriver(env)
    assert acceleration(yielding, 5.0, 10.0, [], 0.0) == 0  # too late to stop, nobody holds it: brake all the same
    assert acceleration(bold, 5.0, 10.0, [], 0.0) == 2  # ... where the rules driver goes first
    assert acceleration(yielding, 5.0, 14.0, [], 0.0) == 0  # it can still stop: both brake
    assert acceleration(yielding, 5.0, 10.0, [0]) == 0  # held: both stop
    assert acceleration(yielding, 4.0, 30.0, [], 0.0) == 2  # contested, far: up to the approach speed, 5 m/s
    assert acceleration(yielding, 7.9, 20.0, [], math.inf) == 1  # free: it crosses as the rules driver does


def _ego_before_an_intersection(**kwargs):
    env = gym.make("sb3_cv_rl/Driving-v0", observations=["state"], **kwargs)
    obs, _ = env.reset(seed=0)
    world, driver = env.unwrapped, RulesDriver(env)
    conflicts = world._simulation.network.conflicts  # an intersection that other lanes cross
    while (ahead := next_intersection(world)) is None or ahead.distance <= 0 or not conflicts[ahead.lane]:
        obs, *_ = env.step(driver.predict(obs)[0])
    return world


def _crossing_connector(world, connector):
    """A connector that crosses or merges with ``connector`` from another lane."""
    network = world._simulation.network
    return next(lane for lane in sorted(network.conflicts[connector])
                if network.connector_entries[lane] != network.connector_entries[connector])


def test_next_intersection_names_the_cars_that_hold_it():
    world = _ego_before_an_intersection()
    network, traffic = world._simulation.network, world._simulation.traffic
    connector = next_intersection(world).lane
    crossing = _crossing_connector(world, connector)
    traffic.reserved[0], traffic.lane[0] = crossing, network.connector_entries[crossing]
    assert 0 in next_intersection(world).holders  # car 0 holds a connector that crosses the ego's
    traffic.reserved[0] = -1  # and now holds none, on a road lane
    assert 0 not in next_intersection(world).holders
    traffic.lane[0], traffic.reserved[0] = network.connector_entries[connector], connector
    assert 0 not in next_intersection(world).holders  # on the ego's lane, bound the same way: it follows


def test_the_crossing_traffic_asks_when_it_comes_within_its_reservation_distance():
    world = _ego_before_an_intersection(number_of_vehicles=1)
    network, traffic = world._simulation.network, world._simulation.traffic
    connector = next_intersection(world).lane
    own_entry = network.connector_entries[connector]
    crossing = _crossing_connector(world, connector)
    entry = network.connector_entries[crossing]
    traffic.lane[0], traffic.next_lane[0], traffic.reserved[0] = entry, crossing, -1
    traffic.speed[0], traffic.s[0] = 8.0, network.lane_lengths[entry] - 40.0  # 40 m before its lane's end
    assert crossing_traffic(world, connector) == {0: pytest.approx((40.0 - reservation_distance(8.0)) / 8.0)}
    traffic.s[0] = network.lane_lengths[entry] - 5.0  # at its stop line
    assert crossing_traffic(world, connector) == {0: 0.0}  # asking now
    traffic.reserved[0] = crossing  # it holds its connector: a holder, no longer on its way
    assert crossing_traffic(world, connector) == {}
    traffic.reserved[0], traffic.lane[0], traffic.next_lane[0] = -1, own_entry, connector
    assert crossing_traffic(world, connector) == {}  # behind the ego, on its lane


def test_it_refuses_an_env_it_cannot_drive():
    with pytest.raises(ValueError, match="RulesDriver drives sb3_cv_rl/Driving-v0"):
        RulesDriver(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="3 x 3 discrete actions"):
        RulesDriver(gym.make("sb3_cv_rl/Driving-v0", discrete=False))
