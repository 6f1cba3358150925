"""What the simulator knows of the intersection ahead, as a label for training only.

A learner that is to stop for the traffic car about to cross its route has to pick that car
out of a handful of dashcam pixels. The simulator knows whether the intersection is contested
(:func:`~sb3_cv_rl.envs.driving.rules_driver.contesting_cars`, what the rules driver slows
for), so a learner may be asked to predict it from its images
(:class:`~sb3_cv_rl.policies.AuxiliaryDQN`): the label steers what its CNNs learn to see.
The label is never part of the observation, and a trained policy does not need it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_cv_rl.envs.driving.rules_driver import contested_ahead

#: The classes of ``info["intersection"]``: no intersection of the route within ``LOOK_AHEAD``
#: (40 m) ahead (or the ego is inside it), a free one, a contested one.
INTERSECTION_CLASSES = ("none", "free", "contested")


def intersection_label(world: Any) -> int:
    """The class (an index of :data:`INTERSECTION_CLASSES`) of the route's next intersection:
    contested where a traffic car holds a conflicting connector or will ask for one less than
    a second after the ego could be on its own, accelerating at the env's largest acceleration
    (the rules driver's test, :func:`~sb3_cv_rl.envs.driving.rules_driver.contested_ahead`).

    :param world: the driving env (``env.unwrapped``), after ``reset``.
    """
    config = world.config
    acceleration = max(config.discrete_acc) if config.discrete else config.continuous_accel_range[1]  # [m/s^2]
    ahead, cars = contested_ahead(world, float(world._simulation.ego.speed), acceleration)
    return 0 if ahead is None else 2 if cars else 1


class IntersectionLabel(gym.Wrapper):
    """Adds ``info["intersection"]`` (:func:`intersection_label` of the observation returned with
    it) to every ``reset`` and ``step`` of a ``sb3_cv_rl/Driving-v0`` env.

    :raises ValueError: the env is not the driving world.
    """

    def __init__(self, env: gym.Env) -> None:
        if not hasattr(env.unwrapped, "_simulation"):
            raise ValueError(f"IntersectionLabel labels sb3_cv_rl/Driving-v0 envs, got {env}")
        super().__init__(env)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        return observation, {**info, "intersection": intersection_label(self.env.unwrapped)}

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "intersection": intersection_label(self.env.unwrapped)}
        return observation, reward, terminated, truncated, info
