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

    def seen_each(self, groups: list[list[int]]) -> list[Seen]:
        """The pixels of the LIDAR and dashcam images that each group of traffic cars changes:
        the scene is rendered once as it is and once without each group."""
        scene = self.world._make_scene()
        sensors = (self.lidar, self.camera)
        images = [sensor.observe(scene) for sensor in sensors]
        history = list(scene.vehicle_history)[:-1]
        seen = []
        for cars in groups:
            moved = scene.vehicle_corners.copy()
            moved[cars] += FAR_AWAY
            without = Scene(scene.config, scene.world, scene.raster, scene.ego, [*history, moved],
                            scene.walker_xy, scene.route, scene.progress, scene.state, scene.walls)
            seen.append(Seen(*(int(np.any(image != sensor.observe(without), axis=2).sum())
                               for sensor, image in zip(sensors, images, strict=True))))
        return seen

    def seen(self, cars: list[int]) -> Seen:
        """The pixels of the LIDAR and dashcam images that the traffic cars ``cars`` change."""
        return self.seen_each([cars])[0]

    def shown(self, cars: list[int]) -> list[int]:
        """The traffic cars of ``cars`` that the LIDAR or the dashcam image shows."""
        return [car for car, seen in zip(cars, self.seen_each([[car] for car in cars]), strict=True) if sum(seen)]
