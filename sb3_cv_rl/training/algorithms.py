"""The learners ``train.py`` can pick, how each is built, saved and loaded."""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Any

import gymnasium as gym

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.tabular import QLearner
from sb3_cv_rl.training.env_factory import space_kind

ALGOS = ("qlearning", "dqn")
MODEL_FILES = {"qlearning": "qtable.npz", "dqn": "model.zip"}
POLICY_BY_SPACE = {"vector": "MlpPolicy", "discrete": "MlpPolicy", "image": "CnnPolicy", "dict": "MultiInputPolicy"}

# Constructor arguments the run sets itself, so --hyperparams may not.
_MANAGED = {"self", "env", "policy", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"}


def is_tabular(env: gym.Env) -> bool:
    return space_kind(env.observation_space) == "discrete" and isinstance(env.action_space, gym.spaces.Discrete)


def choose_algo(requested: str, env: gym.Env, env_id: str) -> str:
    """Resolve ``auto``; check that an explicit choice fits the env's spaces."""
    if requested == "auto":
        return "qlearning" if is_tabular(env) else "dqn"
    if requested == "qlearning" and not is_tabular(env):
        raise UsageError(
            f"--algo qlearning needs Discrete observation and action spaces, but {env_id} has "
            f"observation {env.observation_space} and action {env.action_space}; use --algo dqn"
        )
    if requested == "dqn" and not isinstance(env.action_space, gym.spaces.Discrete):
        raise UsageError(f"--algo dqn needs a Discrete action space, but {env_id} has {env.action_space}")
    return requested


def learner_class(algo: str) -> type:
    if algo == "qlearning":
        return QLearner
    from stable_baselines3 import DQN

    return DQN


def learner_keys(algo: str) -> list[str]:
    """Constructor arguments of the learner that ``--hyperparams`` may set."""
    parameters = inspect.signature(learner_class(algo).__init__).parameters
    return [name for name in parameters if name not in _MANAGED]


def policy_for(env: gym.Env, policy: str | None) -> str:
    if policy in (None, "auto"):
        return POLICY_BY_SPACE[space_kind(env.observation_space)]
    return policy


def learning_rate_schedule(value: Any) -> Any:
    """A preset's ``learning_rate``: a number, or ``"linear:START"`` / ``"linear:START:END"``
    for a rate that falls linearly over training (SB3's ``LinearSchedule``)."""
    if not isinstance(value, str):
        return value
    kind, _, bounds = value.partition(":")
    try:
        numbers = [float(part) for part in bounds.split(":")] if bounds else []
    except ValueError:
        numbers = []
    if kind != "linear" or len(numbers) not in (1, 2):
        raise UsageError(f"learning_rate {value!r} is not a number, 'linear:START' or 'linear:START:END'")
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(numbers[0], numbers[1] if len(numbers) == 2 else 0.0, 1.0)


def build_learner(
    algo: str, env: Any, learner_kwargs: dict[str, Any], seed: int, device: str, policy: str | None
) -> Any:
    """A fresh learner; a value the learner rejects becomes a :class:`UsageError`."""
    try:
        if algo == "qlearning":
            return QLearner(env, seed=seed, **learner_kwargs)
        from stable_baselines3 import DQN

        single = env.envs[0] if hasattr(env, "envs") else env
        kwargs = dict(learner_kwargs)
        if "learning_rate" in kwargs:
            kwargs["learning_rate"] = learning_rate_schedule(kwargs["learning_rate"])
        return DQN(policy_for(single, policy), env, seed=seed, device=device, verbose=0, **kwargs)
    except (TypeError, ValueError, AssertionError) as error:
        raise UsageError(f"cannot build {algo} with {learner_kwargs}: {error}") from error


def save_learner(algo: str, model: Any, run_dir: Path) -> Path:
    """Save into ``run_dir`` atomically (temporary name, then rename)."""
    path = run_dir / MODEL_FILES[algo]
    if algo == "qlearning":
        return model.save(path)
    # SB3 appends ".zip" to a name without it, so the temporary name keeps the suffix
    temporary = run_dir / f".tmp-{os.getpid()}-{path.name}"
    model.save(temporary)
    os.replace(temporary, path)
    return path


def load_learner(path: Path, env: gym.Env | None = None, device: str = "auto") -> tuple[str, Any]:
    """Load a ``qtable.npz`` or an SB3 ``model.zip``; a bad file is a :class:`UsageError`."""
    if not path.is_file():
        raise UsageError(f"model file {path} does not exist; pass a run folder made by train.py or its model file")
    try:
        if path.suffix == ".npz":
            return "qlearning", QLearner.load(path, env=env)
        from stable_baselines3 import DQN

        return "dqn", DQN.load(path, env=None, device=device)
    except Exception as error:  # a corrupt or foreign file fails in many ways inside zipfile/torch
        raise UsageError(f"cannot load {path}: {type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}; "
                         "is it a model written by train.py?") from None
