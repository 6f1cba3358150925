"""``RulesDriver``: a hand-written driver of the driving world that reads the simulator's own
state. It is no agent one could deploy (it knows where every traffic car is going), but the
reference a learner is measured against and the teacher whose drives a learner may start from
(``train.py``'s ``demonstrations``, :class:`~sb3_cv_rl.policies.DQfD`).

It steers on the lane error, holds 7.5 m/s, slows to 5 m/s within 25 m of an intersection, and
brakes for the car ahead in its lane and for an intersection that a traffic car holds or drives
through while the ego could still stop before it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

CRUISE_SPEED, APPROACH_SPEED, APPROACH_DISTANCE = 7.5, 5.0, 25.0  # [m/s], [m/s], [m]


def next_intersection(world: Any) -> tuple[float | None, list[int]]:
    """The route's next connector lane (an intersection's lane) within 3 lanes of the ego:
    its distance along the route (<= 0 while the ego is on it; None if there is none) and the
    traffic cars (indices) that hold (have reserved) or drive a connector that conflicts with
    it; none: the intersection is free.

    :param world: the driving env (``env.unwrapped``).
    """
    simulation, route, progress = world._simulation, world._route, world._progress
    network, traffic = simulation.network, simulation.traffic
    position = route.position_at(progress)
    for index in range(position, min(position + 3, len(route.lanes))):
        lane = route.lanes[index]
        if not network.is_connector[lane]:
            continue
        conflicts = network.conflicts[lane] | {lane}
        cars = enumerate(zip(traffic.reserved.tolist(), traffic.lane.tolist(), strict=True))
        holders = [car for car, (held, car_lane) in cars
                   if held in conflicts or (network.is_connector[car_lane] and car_lane in conflicts)]
        return route.lane_offsets[index] - progress, holders
    return None, []


class RulesDriver:
    """``predict`` of the rules driver, SB3's signature: the discrete action for an observation
    whose ``state`` key is the driving world's state vector (the intersections come from the
    simulator itself).

    :param env: a ``sb3_cv_rl/Driving-v0`` env with discrete actions (wrappers allowed).
    :param intersections: False: ignore intersections (no slowing, no waiting), a lane keeper
        that brakes only for the car ahead in its lane.
    """

    def __init__(self, env: gym.Env, intersections: bool = True) -> None:
        world: Any = env.unwrapped
        config: Any = getattr(world, "config", None)
        if not hasattr(world, "_simulation") or not getattr(config, "discrete", False) \
                or len(config.discrete_acc) != 3 or len(config.discrete_steer) != 3:
            raise ValueError(f"RulesDriver drives sb3_cv_rl/Driving-v0 with its 3 x 3 discrete actions "
                             f"(brake, hold, accelerate x left, straight, right), got {env}")
        self.world = world
        self.n_steer = len(world.config.discrete_steer)
        self.intersections = intersections

    def _intersection_ahead(self, speed: float) -> tuple[float | None, bool]:
        """Distance to the next intersection ahead, and whether it is busy close enough to
        matter (braking at 1 m/s^2 from ``speed``); (None, False) inside one or with none near."""
        distance, holders = next_intersection(self.world)
        if distance is None or distance <= 0:
            return None, False
        return distance, bool(holders) and distance < speed * speed / 2 + 3

    def predict(self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[int, None]:
        lateral, minus_delta_yaw, speed, vehicle_front = (float(v) for v in np.asarray(obs["state"]).ravel()[-4:])
        steer_command = 1.5 * minus_delta_yaw - 0.5 * lateral  # positive steers right
        steer = 2 if steer_command > 0.1 else (0 if steer_command < -0.1 else 1)  # of (-0.3, 0, 0.3)
        distance, busy = self._intersection_ahead(speed) if self.intersections else (None, False)
        target = APPROACH_SPEED if distance is not None and distance < APPROACH_DISTANCE else CRUISE_SPEED
        if vehicle_front > 0.5 or busy or speed > target + 0.1:
            accelerate = 0  # of (-1, 0, 1) m/s^2
        else:
            accelerate = 1 if speed > target - 0.2 else 2
        return accelerate * self.n_steer + steer, None
