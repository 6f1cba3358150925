"""The driving world's simulation: one town with its pymunk world, traffic, walkers and the ego
car, stepped together; and the static views of the town that the sensors draw from."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from sb3_cv_rl.envs.driving.config import DrivingConfig
from sb3_cv_rl.envs.driving.rendering import map_raster, walls_of
from sb3_cv_rl.envs.driving.road import RoadNetwork
from sb3_cv_rl.envs.driving.route import Route
from sb3_cv_rl.envs.driving.vehicles import CAR_LENGTH, EgoVehicle, Traffic, Walkers
from sb3_cv_rl.envs.driving.world import World

VEHICLE_FRONT_DISTANCE = 15.0  # [m] centre to centre, along the lane


class Simulation:
    """Everything that moves in one town.

    :param network: the town.
    :param config: the world's settings (traffic and walker counts, the ego's limits, the LIDAR's
        reach, pixel size, physics sub-steps).
    """

    def __init__(self, network: RoadNetwork, config: DrivingConfig) -> None:
        c = config
        self.network = network
        self.config = config
        # the pymunk LIDAR sees the bodies, so all within its range (Manhattan) must be synced
        pymunk_reach = (max(c.obs_range, c.lidar_scan_range) + 10.0) * math.sqrt(2)
        reach = pymunk_reach if c.lidar_backend == "pymunk" else 25.0
        self.world = World(network, c.number_of_vehicles, c.number_of_walkers, sync_radius=reach)
        self.raster = map_raster(network, c.metres_per_pixel)
        self.walls = walls_of(network)
        self.traffic = Traffic(network, c.number_of_vehicles, c.traffic_speed)
        self.walkers = Walkers(network, c.number_of_walkers)
        self.ego = EgoVehicle(0.0, 0.0, 0.0, max_speed=c.max_speed, max_steer_angle=c.max_steer_angle)
        #: outlines (N, 4, 2) of the traffic cars over the last ``max_past_step`` steps, oldest first
        self.history: deque[np.ndarray] = deque(maxlen=c.max_past_step)
        # the ego as an obstacle on its lane, for the traffic: lane, s, speed, length
        self._ego_obstacle = (np.zeros(1, np.int64), np.zeros(1), np.zeros(1), np.full(1, CAR_LENGTH))

    def start(self, pose: tuple[float, float, float], keep_clear: list[tuple[float, float]],
              rng: np.random.Generator) -> None:
        """The ego standing at ``pose``; traffic spawned away from it and from ``keep_clear``
        (points of its route ahead), walkers on their crossings."""
        x, y, heading = pose
        c = self.config
        self.ego = EgoVehicle(x, y, heading, max_speed=c.max_speed, max_steer_angle=c.max_steer_angle)
        self.traffic.spawn(rng, keep_clear=[(x, y), *keep_clear])
        self.walkers.spawn(rng)
        self.world.place(pose)
        self.history.clear()
        self.history.append(self.traffic.corners())

    def step(self, acceleration: float, steer: float, ego_lane: tuple[int, float, int],
             rng: np.random.Generator) -> str | None:
        """Advance the world by ``config.dt`` with the ego's controls; what the ego hit, or None.

        :param ego_lane: the ego's (lane, s along it, the route's lane before it, -1 none), which
            the traffic sees as an obstacle and whose connectors it leaves to the ego.
        """
        c, ego, traffic, walkers = self.config, self.ego, self.traffic, self.walkers
        ego.acceleration, ego.steer = acceleration, steer
        lane, lane_s, previous = ego_lane
        vehicle_from = traffic.poses.copy()
        vehicle_to = traffic.step(c.dt, rng, self._obstacles(lane, lane_s, ego.speed),
                                  self._held_by_ego(lane, lane_s, previous))
        walker_from = walkers.xy.copy()
        walker_to = walkers.step(c.dt, rng, traffic.lane, traffic.s, lane, lane_s)
        hit = self.world.step(ego, c.dt, c.physics_substeps, vehicle_from, vehicle_to, walker_from, walker_to)
        self.history.append(traffic.corners())
        return hit

    def _obstacles(self, lane: int, lane_s: float, speed: float) -> tuple[np.ndarray, ...]:
        """(lanes, s, speeds, lengths) of what the traffic must not drive into: the ego and the
        walkers on crossings."""
        ego_obstacle = self._ego_obstacle
        ego_obstacle[0][0], ego_obstacle[1][0], ego_obstacle[2][0] = lane, lane_s, speed
        if not self.walkers.count:
            return ego_obstacle
        return tuple(np.concatenate([e, w]) for e, w in zip(ego_obstacle, self.walkers.obstacles(), strict=True))

    def _held_by_ego(self, lane: int, lane_s: float, previous: int) -> set[int]:
        """The connectors the ego is on (including the one it is leaving, until its rear is
        clear): the traffic gives it the right of way there."""
        is_connector = self.network.is_connector
        held = {lane} if is_connector[lane] else set()
        if previous >= 0 and is_connector[previous] and lane_s < CAR_LENGTH:
            held.add(previous)
        return held

    def vehicle_front(self, route: Route, progress: float) -> float:
        """1.0 when a car or walker is in the route's lane at most 15 m ahead of ``progress``
        (centre to centre, measured along the lane)."""
        lanes, s = self.traffic.lane.tolist(), self.traffic.s.tolist()  # a few: plain Python
        if self.walkers.count:
            walker_lanes, walker_s = self.walkers.obstacles()[:2]
            lanes, s = lanes + walker_lanes.tolist(), s + walker_s.tolist()
        if not lanes:
            return 0.0
        position = route.position_at(progress)
        for p in range(position, min(position + 3, len(route.lanes))):
            offset = route.lane_offsets[p] - progress
            if offset > VEHICLE_FRONT_DISTANCE:
                break
            lane = route.lanes[p]
            for other_lane, other_s in zip(lanes, s, strict=True):
                if other_lane == lane and 0.0 < other_s + offset <= VEHICLE_FRONT_DISTANCE:
                    return 1.0
        return 0.0
