"""``RulesDriver``: a hand-written driver of the driving world that reads the simulator's own
state. It is no agent one could deploy (it knows where every traffic car is going), but the
reference a learner is measured against and the teacher whose drives a learner may start from
(``train.py``'s ``demonstrations``, :class:`~sb3_cv_rl.policies.DQfD`).

It steers on the lane error and holds 7.9 m/s, just under the speed where the reward's
``r_fast`` starts. Within 40 m of an intersection it looks at the crossing traffic: the
intersection is contested when a traffic car holds a conflicting connector, or will ask for one
before the ego could be on its own (traffic gives way to an ego already on a connector). For a
contested intersection it slows to 5 m/s and stops before it, or, if it can no longer stop and
no car holds one yet, accelerates to get onto its connector first. It brakes for the car ahead
in its lane. ``sees=`` limits the cars it reacts to, e.g. to those its observation shows;
``cautious=True`` crosses free intersections at 5.5 m/s too, which leaves time to stop for a car
that shows only late; ``go_first=False`` never accelerates onto a contested intersection: it
brakes for every car that contests it, so that its action no longer flips from braking to
accelerating at the distance it could last stop, a distance its images hardly show.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from sb3_cv_rl.envs.driving.vehicles import reservation_distance

CRUISE_SPEED, APPROACH_SPEED = 7.9, 5.0  # [m/s]
CAUTIOUS_SPEED = 5.5  # [m/s] the cautious driver's speed through a free intersection
LOOK_AHEAD = 40.0  # [m] before an intersection, where the driver starts to watch its traffic
SAFETY_MARGIN = 1.0  # [s] the ego should be on its connector this long before a crossing car asks
STOP_MARGIN = 3.0  # [m] the driver brakes this much before it would have to


class Intersection(NamedTuple):
    """The route's next intersection, as :func:`next_intersection` finds it."""

    distance: float  # [m] along the route to its connector lane; <= 0 while the ego is on it
    lane: int  # the route's connector lane through it
    holders: list[int]  # traffic cars (indices) that hold or drive a conflicting connector


def next_intersection(world: Any) -> Intersection | None:
    """The route's next connector lane (an intersection's lane) within 3 lanes of the ego, and
    the traffic cars that hold (have reserved) or drive a connector that conflicts with it
    (none: the intersection is free); None if there is no connector that close. Cars on the lane
    the ego comes by are not holders: they follow the ego or drive ahead of it.

    :param world: the driving env (``env.unwrapped``).
    """
    simulation, route, progress = world._simulation, world._route, world._progress
    network, traffic = simulation.network, simulation.traffic
    index = route.next_connector(progress, lanes_ahead=3)
    if index is None:
        return None
    lane = route.lanes[index]
    conflicts, own_entry = network.conflicts[lane] | {lane}, network.connector_entries[lane]
    cars = enumerate(zip(traffic.reserved.tolist(), traffic.lane.tolist(), strict=True))
    holders = [car for car, (held, car_lane) in cars if car_lane != own_entry
               and (held in conflicts or (network.is_connector[car_lane] and car_lane in conflicts))]
    return Intersection(route.lane_offsets[index] - progress, lane, holders)


def crossing_traffic(world: Any, lane: int) -> dict[int, float]:
    """The traffic cars bound for a connector that conflicts with ``lane`` and holding none yet,
    each with the seconds until it asks for it, at its present speed (0: it is asking now). Cars
    that hold one are :func:`next_intersection`'s holders; cars on the lane the ego comes by are
    behind it and do not count.

    :param world: the driving env (``env.unwrapped``).
    :param lane: a connector lane of the ego's route.
    """
    network, traffic = world._simulation.network, world._simulation.traffic
    conflicts, own_entry = network.conflicts[lane] | {lane}, network.connector_entries[lane]
    cars = zip(traffic.lane.tolist(), traffic.s.tolist(), traffic.speed.tolist(), traffic.reserved.tolist(),
               traffic.next_lane.tolist(), strict=True)
    return {car: max(network.lane_length_list[car_lane] - s - reservation_distance(speed), 0.0) / max(speed, 0.5)
            for car, (car_lane, s, speed, held, bound) in enumerate(cars)
            if network.is_road_lane[car_lane] and car_lane != own_entry and held < 0 and bound in conflicts}


def contesting_cars(world: Any, ahead: Intersection, speed: float, acceleration: float) -> list[int]:
    """The traffic cars that contest the intersection ``ahead`` of an ego at ``speed``: its
    holders, and the crossing cars that will ask for a conflicting connector less than
    ``SAFETY_MARGIN`` after the ego could be on its own, accelerating at ``acceleration``."""
    distance = max(ahead.distance, 0.0)
    reach = (math.sqrt(speed * speed + 2 * acceleration * distance) - speed) / acceleration  # [s]
    coming = [car for car, asks_in in crossing_traffic(world, ahead.lane).items() if asks_in < reach + SAFETY_MARGIN]
    return ahead.holders + coming


def contested_ahead(world: Any, speed: float, acceleration: float) -> tuple[Intersection | None, list[int]]:
    """The route's next intersection if it lies within ``LOOK_AHEAD`` (None otherwise, or while
    the ego is on it), and the traffic cars that contest it (:func:`contesting_cars`) for an ego
    at ``speed`` that could accelerate at ``acceleration``: what the rules driver watches."""
    ahead = next_intersection(world)
    if ahead is None or not 0 < ahead.distance < LOOK_AHEAD:
        return None, []
    return ahead, contesting_cars(world, ahead, speed, acceleration)


class RulesDriver:
    """``predict`` of the rules driver, SB3's signature: the discrete action for an observation
    whose ``state`` key is the driving world's state vector (the intersections come from the
    simulator itself).

    :param env: a ``sb3_cv_rl/Driving-v0`` env with discrete actions (wrappers allowed).
    :param intersections: False: ignore intersections (no slowing, no waiting), a lane keeper
        that brakes only for the car ahead in its lane.
    :param sees: of the traffic cars (indices) that contest an intersection, those the driver
        may react to, e.g. only those its observation shows; None: all of them.
    :param cautious: True: cross an intersection it finds free at ``CAUTIOUS_SPEED`` (5.5 m/s)
        instead of cruising speed, so that a car it does not see yet, and will have to stop for
        when it does, finds it slow enough to stop.
    :param go_first: False: brake for a contested intersection also when it is too late to stop
        before it, instead of accelerating to be on its connector before the crossing car asks.
    """

    def __init__(self, env: gym.Env, intersections: bool = True,
                 sees: Callable[[list[int]], list[int]] | None = None, cautious: bool = False,
                 go_first: bool = True) -> None:
        world: Any = env.unwrapped
        config: Any = getattr(world, "config", None)
        if not hasattr(world, "_simulation") or not getattr(config, "discrete", False) \
                or len(config.discrete_acc) != 3 or len(config.discrete_steer) != 3:
            raise ValueError(f"RulesDriver drives sb3_cv_rl/Driving-v0 with its 3 x 3 discrete actions "
                             f"(brake, hold, accelerate x left, straight, right), got {env}")
        self.world = world
        self.n_steer = len(config.discrete_steer)
        self.braking, self.acceleration = -config.discrete_acc[0], config.discrete_acc[2]  # [m/s^2]
        self.intersections, self.sees, self.cautious, self.go_first = intersections, sees, cautious, go_first

    def target_speed(self, speed: float) -> tuple[float, bool]:
        """The speed to hold for the intersection ahead, and whether to brake for it now."""
        if not self.intersections:
            return CRUISE_SPEED, False
        ahead, cars = contested_ahead(self.world, speed, self.acceleration)
        if ahead is None:
            return CRUISE_SPEED, False
        if self.sees is not None and cars:
            cars = self.sees(cars)
        if not cars:
            return CAUTIOUS_SPEED if self.cautious else CRUISE_SPEED, False
        stopping = speed * speed / (2 * self.braking)
        if set(cars) & set(ahead.holders) or ahead.distance > stopping or not self.go_first:
            return APPROACH_SPEED, ahead.distance < stopping + STOP_MARGIN
        return math.inf, False  # too late to stop and no car holds it yet: be on the connector first

    def predict(self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[int, None]:
        lateral, minus_delta_yaw, speed, vehicle_front = (float(v) for v in np.asarray(obs["state"]).ravel()[-4:])
        steer_command = 1.5 * minus_delta_yaw - 0.5 * lateral  # positive steers right
        steer = 2 if steer_command > 0.1 else (0 if steer_command < -0.1 else 1)  # of (-0.3, 0, 0.3)
        target, stop = self.target_speed(speed)
        if vehicle_front > 0.5 or stop or speed > target + 0.1:
            accelerate = 0  # of (brake, hold, accelerate)
        else:
            accelerate = 1 if speed > target - 0.2 else 2
        return accelerate * self.n_steer + steer, None


def sighted_rules_driver(env: gym.Env, cautious: bool = False, go_first: bool = True) -> RulesDriver:
    """The rules driver that reacts at intersections only to the traffic cars that the env's
    LIDAR or dashcam image shows (:class:`~sb3_cv_rl.envs.driving.visibility.SensorView`): what
    a driver with perfect perception of the observation's images, and no memory, can do.
    ``cautious``, ``go_first``: :class:`RulesDriver`'s."""
    from sb3_cv_rl.envs.driving.visibility import SensorView

    # RulesDriver refuses an env it cannot drive before the sensors are built
    driver = RulesDriver(env, cautious=cautious, go_first=go_first)
    driver.sees = SensorView(driver.world).shown
    return driver
