"""What the simulator knows of the intersection ahead, as a label for training only.

A learner that is to stop for the traffic car about to cross its route has to pick that car
out of a handful of dashcam pixels. The simulator knows whether the intersection is contested
(:func:`~sb3_cv_rl.envs.driving.rules_driver.contesting_cars`, what the rules driver slows
for), so a learner may be asked to predict it from its images
(:class:`~sb3_cv_rl.policies.AuxiliaryDQN`): the label steers what its CNNs learn to see.
The label is never part of the observation, and a trained policy does not need it.

A label may also be an action: :class:`TeacherAction` gives the action a teacher (the rules
driver, or the one that reacts only to what the images show) would take on the observation, so
that a learner's Q-values can be taught to rank it first on every state the learner visits,
not only on the teacher's own drives.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, contested_ahead

#: The classes of ``info["intersection"]``: no intersection of the route within ``LOOK_AHEAD``
#: (40 m) ahead (or the ego is inside it), a free one, a contested one.
INTERSECTION_CLASSES = ("none", "free", "contested")
#: The classes of ``info["teacher_action"]``: the driving world's 3 x 3 discrete actions, in the
#: env's order (acceleration major: brake, hold, accelerate; steering minor: left, straight, right).
ACTION_CLASSES = tuple(f"{acc} {steer}" for acc in ("brake", "hold", "accelerate")
                       for steer in ("left", "straight", "right"))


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


class ObservationLabel(gym.Wrapper):
    """Adds ``info[key]``, the label of the observation returned with it (:meth:`label`), to
    every ``reset`` and ``step``: the shared mechanism of the labels below."""

    key: str

    def label(self, observation: Any) -> int:
        raise NotImplementedError

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        return observation, {**info, self.key: self.label(observation)}

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, {**info, self.key: self.label(observation)}


class IntersectionLabel(ObservationLabel):
    """Adds ``info["intersection"]`` (:func:`intersection_label` of the observation returned with
    it) to every ``reset`` and ``step`` of a ``sb3_cv_rl/Driving-v0`` env.

    :raises ValueError: the env is not the driving world.
    """

    key = "intersection"

    def __init__(self, env: gym.Env) -> None:
        if not hasattr(env.unwrapped, "_simulation"):
            raise ValueError(f"IntersectionLabel labels sb3_cv_rl/Driving-v0 envs, got {env}")
        super().__init__(env)

    def label(self, observation: Any) -> int:
        return intersection_label(self.env.unwrapped)


class TeacherAction(ObservationLabel):
    """Adds ``info["teacher_action"]`` to every ``reset`` and ``step`` of a ``sb3_cv_rl/Driving-v0``
    env: the discrete action (an index of :data:`ACTION_CLASSES`) that ``teacher`` takes on the
    observation returned with it. The teacher reads the world only; the env's actions are the
    learner's own.

    :param teacher: builds the teacher from the env, e.g. ``RulesDriver`` or
        :func:`~sb3_cv_rl.envs.driving.rules_driver.sighted_rules_driver`.
    :raises ValueError: the env is not the driving world with 3 x 3 discrete actions and a
        ``state`` key, which the teacher steers by.
    """

    key = "teacher_action"

    def __init__(self, env: gym.Env, teacher: Callable[[gym.Env], Any] = RulesDriver) -> None:
        built = teacher(env)  # RulesDriver refuses an env it cannot drive
        spaces = getattr(env.observation_space, "spaces", {})
        if "state" not in spaces:
            raise ValueError(f"TeacherAction needs the observation's 'state' key, which the teacher steers by; "
                             f"got the keys {sorted(spaces)}")
        super().__init__(env)
        self.teacher = built

    def label(self, observation: Any) -> int:
        return int(self.teacher.predict(observation)[0])
