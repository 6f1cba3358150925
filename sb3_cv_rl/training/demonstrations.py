"""A preset's ``demonstrations``: a teacher drives first, and DQN learns from its drives as well
as its own (:class:`~sb3_cv_rl.policies.DQfD`).

The preset entry is a mapping::

    demonstrations:
      teacher: rules          # a name of TEACHERS
      steps: 20000            # env steps the teacher drives (apart from n_timesteps)
      pretrain_steps: 10000   # gradient steps on the demonstrations before the learner acts
      fraction: 0.25          # share of every batch drawn from the demonstrations
      margin: 0.8             # DQfD's large margin, in the learner's reward units
      margin_weight: 1.0      # the large-margin loss's weight beside the TD loss

The teacher's episodes are seeded ``seed + DEMO_SEED_OFFSET``, apart from the training,
evaluation and best-model episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.keys import preset_mapping


def _from_rules_driver(name: str, **kwargs: Any) -> Callable[[], Any]:
    """A ``TEACHERS`` entry: ``name`` of :mod:`~sb3_cv_rl.envs.driving.rules_driver`, with
    ``kwargs`` bound, imported when a run asks for it, so that importing the presets does not
    import the driving world."""

    def load() -> Any:
        from sb3_cv_rl.envs.driving import rules_driver

        teacher = getattr(rules_driver, name)
        return partial(teacher, **kwargs) if kwargs else teacher

    return load


#: The teachers a preset may name, each a function that gives its class (or factory); a teacher
#: is built as ``Teacher(env)`` on the unwrapped env and acts through ``predict(obs)``.
TEACHERS: dict[str, Callable[[], Any]] = {
    "rules": _from_rules_driver("RulesDriver"),
    "rules-visible": _from_rules_driver("sighted_rules_driver"),
    "rules-visible-cautious": _from_rules_driver("sighted_rules_driver", cautious=True),
    "rules-visible-yielding": _from_rules_driver("sighted_rules_driver", cautious=True, go_first=False),
}
#: The teacher's episodes are seeded apart from training's (0), evaluation's and best-model's.
DEMO_SEED_OFFSET = 30_000


@dataclass(frozen=True)
class Demonstrations:
    """A preset's ``demonstrations`` entry, checked."""

    teacher: str
    steps: int
    pretrain_steps: int = 0
    fraction: float = 0.25
    margin: float = 0.8
    margin_weight: float = 1.0

    def learner_kwargs(self) -> dict[str, float]:
        """The :class:`~sb3_cv_rl.policies.DQfD` arguments these settings give."""
        return {"demo_fraction": self.fraction, "margin": self.margin, "margin_weight": self.margin_weight}


def parse_demonstrations(value: Any) -> Demonstrations | None:
    """A preset's ``demonstrations`` value: None (or absent) for none, else a mapping.

    :raises UsageError: not a mapping, an unknown key or teacher, or a value out of range.
    """
    fields = ("teacher", "steps", "pretrain_steps", "fraction", "margin", "margin_weight")
    value = preset_mapping(value, "demonstrations", fields, error=UsageError)
    if value is None:
        return None
    teacher = value.get("teacher")
    if teacher not in TEACHERS:
        raise UsageError(f"demonstrations.teacher={teacher!r} is not a teacher; valid: {', '.join(TEACHERS)}")
    for key in ("steps", "pretrain_steps"):
        number = value.get(key, 0)
        if isinstance(number, bool) or not isinstance(number, int) or number < (1 if key == "steps" else 0):
            raise UsageError(f"demonstrations.{key} must be a whole number >= {1 if key == 'steps' else 0}, "
                             f"got {number!r}")
    for key in ("fraction", "margin", "margin_weight"):
        number = value.get(key, getattr(Demonstrations, key))
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not number >= 0 \
                or (key == "fraction" and not number < 1):
            bounds = "in [0, 1)" if key == "fraction" else ">= 0"
            raise UsageError(f"demonstrations.{key} must be a number {bounds}, got {number!r}")
    return Demonstrations(**{key: value[key] for key in fields if key in value})


def build_teacher(name: str, env: Any) -> Any:
    """The teacher ``name`` (the class that ``TEACHERS[name]()`` gives) built on ``env``.

    :raises UsageError: the teacher cannot drive this env.
    """
    try:
        return TEACHERS[name]()(env)
    except ValueError as error:
        raise UsageError(f"demonstrations.teacher={name!r}: {error}") from None


def collect_demonstrations(model: Any, vec_env: Any, demonstrations: Demonstrations) -> None:
    """Let the teacher drive ``vec_env`` (one env) for ``demonstrations.steps`` steps, into a
    new replay buffer of the model's buffer class and arguments, set as ``model.demo_buffer``.
    The env is wrapped as the model wraps its own (channel-last images transposed), so the
    teacher's transitions are stored as the learner's are; the teacher sees those observations.
    """
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_cv_rl.policies.dqfd import add_transitions

    if vec_env.num_envs != 1:
        raise UsageError(f"demonstrations are driven in one env, got a VecEnv of {vec_env.num_envs}")
    teacher = build_teacher(demonstrations.teacher, vec_env.envs[0])
    vec_env = BaseAlgorithm._wrap_env(vec_env, verbose=0, monitor_wrapper=False)
    if vec_env.observation_space != model.observation_space:
        raise UsageError(f"demonstrations: the env's observations {vec_env.observation_space} are not the "
                         f"learner's {model.observation_space}")
    buffer = type(model.replay_buffer)(demonstrations.steps + 1, model.observation_space, model.action_space,
                                       device=model.device, n_envs=1, **model.replay_buffer_kwargs)
    obs = vec_env.reset()
    for _ in range(demonstrations.steps):
        single = {key: value[0] for key, value in obs.items()} if isinstance(obs, dict) else obs[0]
        actions = np.array([teacher.predict(single)[0]])
        new_obs, rewards, dones, infos = vec_env.step(actions)
        add_transitions(buffer, obs, new_obs, actions, rewards, dones, infos)
        obs = new_obs
    model.demo_buffer = buffer
