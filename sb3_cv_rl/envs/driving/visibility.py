"""What the driving world's sensors show of some traffic cars: the LIDAR image and the dashcam
image of the scene beside the same images with those cars taken out, so that buildings, other
cars and the sensors' reach hide them as they do in the observation. The rules driver that
reacts only to the cars its observation shows uses it
(:func:`~sb3_cv_rl.envs.driving.rules_driver.sighted_rules_driver`), and so does
``benchmarks/driving_collisions.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sb3_cv_rl.envs.driving.env import DrivingEnv
from sb3_cv_rl.envs.driving.sensors import CameraSensor, LidarSensor, Scene

FAR_AWAY = 10_000.0  # [m] where a car taken out of a scene goes


class Seen(NamedTuple):
    """How many pixels of each image a set of traffic cars changes."""

    lidar_px: int
    camera_px: int


class SensorView:
    """The LIDAR image and the dashcam of a driving env (``env.unwrapped``), as its config
    makes them, to render its scene with and without some cars."""

    def __init__(self, world: DrivingEnv) -> None:
        self.world = world
        self.lidar, self.camera = LidarSensor(world.config), CameraSensor(world.config)

    def seen(self, cars: list[int]) -> Seen:
        """The pixels of the LIDAR and dashcam images that the traffic cars ``cars`` change."""
        scene = self.world._make_scene()
        moved = scene.vehicle_corners.copy()
        moved[cars] += FAR_AWAY
        without = Scene(scene.config, scene.world, scene.raster, scene.ego, [*list(scene.vehicle_history)[:-1], moved],
                        scene.walker_xy, scene.route, scene.progress, scene.state, scene.walls)
        return Seen(*(int(np.any(sensor.observe(scene) != sensor.observe(without), axis=2).sum())
                      for sensor in (self.lidar, self.camera)))

    def shows(self, car: int) -> bool:
        """Whether the LIDAR or the dashcam image shows traffic car ``car``."""
        return sum(self.seen([car])) > 0
