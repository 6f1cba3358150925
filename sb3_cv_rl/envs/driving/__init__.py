"""The 2D driving world: ``sb3_cv_rl/Driving-v0`` and ``sb3_cv_rl/DrivingBook-v0``.

A pymunk town with traffic, seen through gym-carla's sensors (dashcam, LIDAR image, state
vector), fast enough to train the book's self-driving DQN on a laptop CPU.

Modules: ``config`` (settings, the book's params), ``road`` (lanes, intersections, towns),
``route`` (the ego's route planner), ``geometry`` (angles, boxes, distances, rays, the cell
grid), ``world`` (the pymunk space, collisions, LIDAR rays), ``vehicles`` (bicycle model,
traffic, walkers), ``simulation`` (the world, traffic, walkers and ego stepped together),
``sensors`` (one class per observation key), ``rendering`` (OpenCV drawing, the render
panel), ``env`` (the Gymnasium envs: simulate, observe, reward, ends).
"""

from sb3_cv_rl.envs.driving.config import BOOK_PARAMS, CARLA_ONLY_KEYS, DrivingConfig
from sb3_cv_rl.envs.driving.env import INFO_KEYS, DrivingBookEnv, DrivingEnv

__all__ = ["BOOK_PARAMS", "CARLA_ONLY_KEYS", "DrivingBookEnv", "DrivingConfig", "DrivingEnv", "INFO_KEYS"]
