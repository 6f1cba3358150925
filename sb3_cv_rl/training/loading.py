"""Loading trained models without running anyone's code.

An SB3 ``model.zip`` keeps part of its metadata (the policy class, schedules, spaces) as
cloudpickle, and ``DQN.load`` unpickles it: a downloaded zip can run any code. A model that
this package trained sits in a run folder whose ``config.yaml`` (safe YAML) holds every
setting that built it, so :func:`load_model` rebuilds the learner from that file and reads only
the zip's weights, with ``torch.load(weights_only=True)`` (SB3's ``set_parameters``), and its
plain JSON fields. A zip without such a config is refused unless ``trust_pickle=True``.
Q-tables (``.npz``) are read with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml
from gymnasium import spaces

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training import algorithms, runs

#: What SB3 writes for a field that only unpickling can read.
PICKLED = ":serialized:"
#: Plain JSON fields of an SB3 zip that are copied onto the rebuilt learner.
PLAIN_FIELDS = ("num_timesteps", "_total_timesteps", "_n_updates", "_n_calls", "_episode_num", "exploration_rate",
                "_current_progress_remaining")
TRUST_HINT = "pass --trust-pickle (trust_pickle=True in Python) only if you trust the file"


def locate_model(target: Path) -> tuple[Path | None, Path]:
    """(run folder or None, model file) for a run folder or a model file.

    A run folder gives its ``best_model.zip`` where the run kept one, else ``model.zip`` or
    ``qtable.npz``; a model file's folder is its run folder when a ``config.yaml`` is beside it.
    """
    if target.is_dir():
        for name in (algorithms.BEST_MODEL_FILE, *algorithms.MODEL_FILES.values()):
            if (target / name).is_file():
                return target, target / name
        raise UsageError(f"{target} holds no model.zip or qtable.npz; is it a run folder made by train.py?")
    if not target.exists():
        raise UsageError(f"{target} does not exist; pass a run folder made by train.py or its model file")
    run_dir = target.parent if (target.parent / runs.CONFIG_FILE).is_file() else None
    return run_dir, target


def read_run_config(run_dir: Path | None) -> dict[str, Any]:
    """The run's ``config.yaml`` (safe YAML), or ``{}`` without a run folder."""
    if run_dir is None:
        return {}
    try:
        config = runs.read_config(run_dir)
    except (OSError, yaml.YAMLError) as error:
        raise UsageError(f"cannot read {run_dir / runs.CONFIG_FILE}: {error}") from None
    return config if isinstance(config, dict) else {}


def read_zip_data(path: Path) -> dict[str, Any]:
    """The ``data`` member of an SB3 zip as plain JSON: pickled fields stay base64 text."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as error:
        raise UsageError(f"cannot load {path}: {type(error).__name__}: {error}; is it a model written by "
                         "train.py?") from None
    if not isinstance(data, dict):
        raise UsageError(f"cannot load {path}: its data is not a JSON object; is it an SB3 model?")
    return data


def space_description(space: spaces.Space) -> dict[str, Any]:
    """What identifies a space in an SB3 zip's readable fields: its type, shape, dtype and size."""
    return {"type": type(space).__name__, "shape": list(space.shape) if space.shape is not None else None,
            "dtype": str(space.dtype) if space.dtype is not None else None,
            "n": int(space.n) if isinstance(space, spaces.Discrete) else None,
            "spaces": repr(space.spaces) if isinstance(space, spaces.Dict) else None}


def recorded_space(entry: Any) -> dict[str, Any] | None:
    """:func:`space_description` of a space as SB3's zip describes it in readable fields (the
    pickle beside them is not read); None where the entry says too little."""
    if not isinstance(entry, dict) or not isinstance(entry.get(":type:"), str):
        return None
    type_name = entry[":type:"].rsplit(".", 1)[-1].rstrip("'>")
    shape = entry.get("_shape")
    n = entry.get("n")
    return {"type": type_name, "shape": list(shape) if isinstance(shape, list) else None,
            "dtype": entry.get("dtype") if isinstance(entry.get("dtype"), str) else None,
            "n": int(n) if isinstance(n, (int, str)) and str(n).isdigit() else None,
            "spaces": entry.get("spaces") if type_name == "Dict" else None}


def as_sb3_sees_it(space: spaces.Space) -> spaces.Space:
    """The space an SB3 model records for an env's space: channel-last images (and such keys of
    a Dict) transposed to channel-first, as its ``VecTransposeImage`` does."""
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
    from stable_baselines3.common.vec_env import VecTransposeImage

    def one(part: spaces.Space) -> spaces.Space:
        if is_image_space(part) and not is_image_space_channels_first(part):  # type: ignore[arg-type]
            return VecTransposeImage.transpose_space(part)  # type: ignore[arg-type]
        return part

    if isinstance(space, spaces.Dict):
        return spaces.Dict({key: one(part) for key, part in space.spaces.items()})
    return one(space)


def check_spaces(path: Path, env_id: str, recorded: dict[str, Any], env: gym.Env) -> None:
    """One line naming both spaces where the model's and the env's differ."""
    for key, env_space in (("observation_space", env.observation_space), ("action_space", env.action_space)):
        expected = recorded.get(key)
        if expected is not None and expected != space_description(as_sb3_sees_it(env_space)):
            raise UsageError(f"{path} was trained on {key.replace('_', ' ')} {describe(expected)}, but {env_id} has "
                             f"{env_space}; play it on the env it was trained on")


def describe(description: dict[str, Any]) -> str:
    if description["type"] == "Discrete":
        return f"Discrete({description['n']})"
    if description["type"] == "Dict":
        return f"Dict({description['spaces']})"
    return f"{description['type']}(shape {tuple(description['shape'] or ())}, {description['dtype']})"


def load_model(path: str | Path, env: gym.Env | None = None, trust_pickle: bool = False,
               device: str = "auto") -> Any:
    """A trained model (SB3 ``model.zip`` or ``qtable.npz``), loaded without unpickling.

    :param path: a run folder written by ``train.py`` (its ``best_model.zip`` where it kept one)
        or a model file.
    :param env: the env the model will play (default: the run's env from ``config.yaml``).
    :param trust_pickle: load a zip with SB3's own ``load``, which unpickles its metadata and so
        can run code: only for files you trust. Needed for zips without a run folder's config.
    :param device: torch device.
    :raises UsageError: a missing or unreadable file, a zip that only unpickling can read (and
        ``trust_pickle`` is False), or spaces that differ between the model and ``env``.
    """
    return load_learner(Path(path), env=env, trust_pickle=trust_pickle, device=device)[1]


def load_learner(target: Path, env: gym.Env | None = None, trust_pickle: bool = False, device: str = "auto",
                 env_id: str | None = None) -> tuple[str, Any]:
    """(algo, model) for :func:`load_model`; ``env_id`` names ``env`` in messages."""
    run_dir, path = locate_model(target)
    config = read_run_config(run_dir)
    env_id = env_id or config.get("env_id") or "the env"
    if path.suffix == ".npz":
        try:
            from sb3_cv_rl.tabular import QLearner

            return "qlearning", QLearner.load(path, env=env)
        except ValueError as error:
            raise UsageError(f"cannot load {path}: {str(error).splitlines()[0]}") from None
    data = read_zip_data(path)
    recorded = {key: recorded_space(data.get(key)) for key in ("observation_space", "action_space")}
    if env is None and config.get("env_id"):
        from sb3_cv_rl.training.env_factory import make_env

        env = make_env(config["env_id"], config.get("env_kwargs") or {})
    if env is not None:
        check_spaces(path, env_id, recorded, env)
    if trust_pickle:
        return "dqn", _load_trusted(path, device)
    if config.get("algo") != "dqn" or not isinstance(config.get("hyperparams"), dict) or env is None:
        raise UsageError(f"{path} has no run folder config.yaml to rebuild it from, and its metadata can only be "
                         f"read by unpickling, which can run code; {TRUST_HINT}")
    model = algorithms.build_learner("dqn", env, config["hyperparams"], int(config.get("seed", 0)), device,
                                     config.get("policy"), double_q=bool(config.get("double_q", False)))
    load_weights(model, path, device, data)
    return "dqn", model


def load_weights(model: Any, path: Path, device: str, data: dict[str, Any] | None = None) -> None:
    """Load an SB3 zip's weights (``torch.load(weights_only=True)``, through SB3's
    ``set_parameters``) and its plain JSON fields (:data:`PLAIN_FIELDS`, ``data`` when already
    read) into a learner rebuilt with the same settings.

    :raises UsageError: weights whose names or shapes do not fit the learner.
    """
    try:
        model.set_parameters(str(path), exact_match=True, device=device)
    except Exception as error:  # shapes or names that do not fit the rebuilt policy
        raise UsageError(f"cannot load {path}: its weights do not fit the learner its config.yaml describes "
                         f"({type(error).__name__}: {str(error).splitlines()[0]})") from None
    data = read_zip_data(path) if data is None else data
    for field in PLAIN_FIELDS:
        if isinstance(data.get(field), (int, float)):
            setattr(model, field, data[field])


def _load_trusted(path: Path, device: str) -> Any:
    """SB3's own load, which unpickles the zip's metadata."""
    from stable_baselines3 import DQN

    try:
        return DQN.load(path, env=None, device=device)
    except Exception as error:  # a corrupt or foreign file fails in many ways inside zipfile/torch
        first_line = str(error).splitlines()[0] if str(error) else ""
        raise UsageError(f"cannot load {path}: {type(error).__name__}: {first_line}; "
                         "is it a model written by train.py?") from None
