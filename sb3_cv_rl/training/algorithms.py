"""The learners ``train.py`` can pick, how each is built, saved and loaded."""

from __future__ import annotations

import inspect
import os
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.tabular import QLearner
from sb3_cv_rl.training.env_factory import space_kind
from sb3_cv_rl.training.presets import TD_SETTINGS

ALGOS = ("qlearning", "dqn")
MODEL_FILES = {"qlearning": "qtable.npz", "dqn": "model.zip"}
#: The best model of the periodic evaluations (preset key ``eval_every``), beside the last one.
BEST_MODEL_FILE = "best_model.zip"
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
    parameters = inspect.signature(learner_class(algo)).parameters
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


def named_classes() -> dict[str, type]:
    """Classes a preset or ``--hyperparams`` may name as strings (YAML holds no classes):
    ``features_extractor_class`` inside ``policy_kwargs`` and ``replay_buffer_class``."""
    from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
    from stable_baselines3.common.torch_layers import CombinedExtractor, FlattenExtractor, NatureCNN

    from sb3_cv_rl.policies import ImageExtractor, LeanDictReplayBuffer, LeanReplayBuffer, MultiSensorExtractor

    return {cls.__name__: cls for cls in (MultiSensorExtractor, ImageExtractor, CombinedExtractor, NatureCNN,
                                           FlattenExtractor,
                                           LeanDictReplayBuffer, LeanReplayBuffer, DictReplayBuffer, ReplayBuffer)}


def _resolve_class(value: Any, key: str) -> Any:
    if not isinstance(value, str):
        return value
    classes = named_classes()
    if value not in classes:
        raise UsageError(f"{key}={value!r} is not a class this package knows; valid: {', '.join(classes)}")
    return classes[value]


def dqn_kwargs(learner_kwargs: dict[str, Any], observation_space: gym.spaces.Space) -> dict[str, Any]:
    """The preset's DQN arguments as DQN takes them: class names resolved, the learning-rate
    schedule built, and :class:`~sb3_cv_rl.policies.LeanDictReplayBuffer` for Dict
    observations unless the preset names another buffer."""
    kwargs = dict(learner_kwargs)
    if "learning_rate" in kwargs:
        kwargs["learning_rate"] = learning_rate_schedule(kwargs["learning_rate"])
    if isinstance(observation_space, gym.spaces.Dict):
        kwargs.setdefault("replay_buffer_class", "LeanDictReplayBuffer")
    if "replay_buffer_class" in kwargs:
        kwargs["replay_buffer_class"] = _resolve_class(kwargs["replay_buffer_class"], "replay_buffer_class")
        _check_lean_buffer(kwargs["replay_buffer_class"], observation_space)
    _route_n_steps(kwargs)
    if isinstance(kwargs.get("policy_kwargs"), dict) and "features_extractor_class" in kwargs["policy_kwargs"]:
        policy_kwargs = dict(kwargs["policy_kwargs"])
        policy_kwargs["features_extractor_class"] = _resolve_class(
            policy_kwargs["features_extractor_class"], "policy_kwargs.features_extractor_class")
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def _check_lean_buffer(buffer_class: Any, observation_space: gym.spaces.Space) -> None:
    """The lean buffers store one kind of space each: Dicts (LeanDictReplayBuffer) or Boxes
    (LeanReplayBuffer)."""
    from sb3_cv_rl.policies import LeanDictReplayBuffer, LeanReplayBuffer

    if not (isinstance(buffer_class, type) and issubclass(buffer_class, LeanDictReplayBuffer)):
        return
    wanted = LeanDictReplayBuffer if isinstance(observation_space, gym.spaces.Dict) else LeanReplayBuffer
    if buffer_class is not wanted:
        raise UsageError(f"replay_buffer_class={buffer_class.__name__} cannot store a "
                         f"{type(observation_space).__name__} observation space; use {wanted.__name__}")


def _route_n_steps(kwargs: dict[str, Any]) -> None:
    """``n_steps`` (n-step returns) where the buffer takes it: SB3 builds its own
    ``NStepReplayBuffer`` for Box observations (which keeps next observations apart), the lean
    buffers take ``n_steps`` and ``gamma`` themselves."""
    from sb3_cv_rl.policies import LeanDictReplayBuffer

    n_steps = kwargs.get("n_steps", 1)
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise UsageError(f"n_steps must be a whole number >= 1, got {n_steps!r}")
    if n_steps == 1:
        return
    buffer_class = kwargs.get("replay_buffer_class")
    if isinstance(buffer_class, type) and issubclass(buffer_class, LeanDictReplayBuffer):
        del kwargs["n_steps"]
        kwargs["replay_buffer_kwargs"] = {**dict(kwargs.get("replay_buffer_kwargs") or {}), "n_steps": n_steps,
                                          "gamma": kwargs.get("gamma", 0.99)}
    elif buffer_class is not None:
        raise UsageError(f"n_steps={n_steps} needs SB3's own buffer, LeanReplayBuffer or LeanDictReplayBuffer; "
                         f"{buffer_class.__name__} computes one-step returns")
    elif kwargs.get("optimize_memory_usage"):
        raise UsageError(f"n_steps={n_steps} with optimize_memory_usage: SB3's NStepReplayBuffer keeps "
                         "next observations apart; add optimize_memory_usage=false, or "
                         "replay_buffer_class=LeanReplayBuffer to store each observation once")


def check_dqn_values(kwargs: dict[str, Any]) -> None:
    """Refuse, before anything is written, values that SB3 would only reject (or misuse) mid-run.

    :raises UsageError: naming the key and its value.
    """
    def number(key: str) -> float | None:
        value = kwargs.get(key)
        if value is None or isinstance(value, str):  # absent, or a schedule checked elsewhere
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UsageError(f"{key} must be a number, got {value!r}")
        return float(value)

    buffer_size = number("buffer_size")
    if buffer_size is not None and (buffer_size < 1 or buffer_size != int(buffer_size)):
        raise UsageError(f"buffer_size must be a whole number >= 1, got {kwargs['buffer_size']!r}")
    batch_size = number("batch_size")
    if batch_size is not None and (batch_size < 1 or batch_size != int(batch_size)):
        raise UsageError(f"batch_size must be a whole number >= 1, got {kwargs['batch_size']!r}")
    if batch_size is not None and buffer_size is not None and batch_size > buffer_size:
        raise UsageError(f"batch_size={int(batch_size)} is larger than buffer_size={int(buffer_size)}; "
                         "a batch is drawn from the buffer")
    learning_rate = number("learning_rate")
    if learning_rate is not None and not learning_rate > 0:
        raise UsageError(f"learning_rate must be > 0, got {kwargs['learning_rate']!r}")
    for key in ("gamma", "exploration_initial_eps", "exploration_final_eps", "tau"):
        value = number(key)
        if value is not None and not 0.0 <= value <= 1.0:
            raise UsageError(f"{key} must be in [0, 1], got {kwargs[key]!r}")
    for key in ("learning_starts", "gradient_steps"):
        value = number(key)
        if value is not None and value < 0 and not (key == "gradient_steps" and value == -1):
            raise UsageError(f"{key} must be >= 0, got {kwargs[key]!r}")
    for key in ("target_update_interval", "exploration_fraction"):
        value = number(key)
        if value is not None and not value > 0:
            raise UsageError(f"{key} must be > 0, got {kwargs[key]!r}")


def replay_memory(kwargs: dict[str, Any], observation_space: gym.spaces.Space,
                  action_space: gym.spaces.Space) -> tuple[int, str]:
    """Bytes the replay buffer of these (resolved) DQN arguments will take, and its class name
    (with its n-step returns, where it has them)."""
    from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

    from sb3_cv_rl.policies import LeanDictReplayBuffer, replay_memory_bytes

    buffer_class = kwargs.get("replay_buffer_class") or (NStepReplayBuffer if kwargs.get("n_steps", 1) > 1
                                                         else ReplayBuffer)
    twice = not (issubclass(buffer_class, LeanDictReplayBuffer) or kwargs.get("optimize_memory_usage", False))
    size = int(kwargs.get("buffer_size", 1_000_000))
    n_steps = max(kwargs.get("n_steps", 1), dict(kwargs.get("replay_buffer_kwargs") or {}).get("n_steps", 1))
    name = buffer_class.__name__ + (f" with {n_steps}-step returns" if n_steps > 1 else "")
    return replay_memory_bytes(observation_space, action_space, size, observations_twice=twice), name


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except ImportError:
        return None


def build_learner(
    algo: str, env: Any, learner_kwargs: dict[str, Any], seed: int, device: str, policy: str | None,
    double_q: bool = False, demonstrations: Any = None, auxiliary: Any = None,
    td_settings: dict[str, float] | None = None,
) -> Any:
    """A fresh learner; a value the learner rejects becomes a :class:`UsageError`.

    :param double_q: DQN with Double-DQN targets (:class:`~sb3_cv_rl.policies.DoubleDQN`).
    :param demonstrations: a preset's :class:`~sb3_cv_rl.training.demonstrations.Demonstrations`:
        DQfD (:class:`~sb3_cv_rl.policies.DQfD`, Double-DQN targets) with its arguments.
    :param auxiliary: a preset's :class:`~sb3_cv_rl.training.auxiliary.Auxiliary`:
        :class:`~sb3_cv_rl.policies.AuxiliaryDQN` (Double-DQN targets), its buffer keeping the
        training env's labels.
    :param td_settings: keys of :data:`~sb3_cv_rl.training.presets.TD_SETTINGS` and their values,
        for those three learners (for plain SB3 DQN, a value other than SB3's is a
        :class:`UsageError`).
    """
    try:
        if algo == "qlearning":
            return QLearner(env, seed=seed, **learner_kwargs)
        from stable_baselines3 import DQN

        from sb3_cv_rl.policies import AuxiliaryDQN, DoubleDQN, DQfD

        single = env.envs[0] if hasattr(env, "envs") else env
        kwargs = dqn_kwargs(learner_kwargs, single.observation_space)
        learner = DoubleDQN if double_q else DQN
        if demonstrations is not None:
            learner = DQfD
            kwargs.update(demonstrations.learner_kwargs())
        if auxiliary is not None:
            learner = AuxiliaryDQN
            kwargs.update(auxiliary.learner_kwargs())
            kwargs["replay_buffer_kwargs"] = {**dict(kwargs.get("replay_buffer_kwargs") or {}),
                                              "label_key": auxiliary.info_key}
        for key, value in (td_settings or {}).items():
            if learner is not DQN:
                kwargs[key] = value
            elif value != TD_SETTINGS[key].sb3_value:
                raise ValueError(f"{key}={value} needs double_q=true (SB3's own DQN {TD_SETTINGS[key].sb3_has})")
        return learner(policy_for(single, policy), env, seed=seed, device=device, verbose=0, **kwargs)
    except (TypeError, ValueError, AssertionError) as error:
        raise UsageError(f"cannot build {algo} with {learner_kwargs}: {error}") from error


def save_learner(algo: str, model: Any, run_dir: Path) -> Path:
    """Save into ``run_dir`` atomically (temporary name, then rename)."""
    path = run_dir / MODEL_FILES[algo]
    if algo == "qlearning":
        return model.save(path)
    return save_sb3_model(model, path)


def save_sb3_model(model: Any, path: Path) -> Path:
    """``model.save(path)`` atomically (a temporary name in the same folder, then a rename),
    deflate-compressed: SB3 stores its zip's members uncompressed, and a Pong DQN's weights
    and Adam moments (20.4 MB) deflate to about 15.6 MB. Plain ``DQN.load`` reads it: the
    replay buffer's class and arguments are left out (the buffer itself never is saved here),
    so a zip trained with ``LeanReplayBuffer`` loads where only SB3 is installed, with SB3's
    default buffer. ``--resume`` loads weights into a learner built from the preset."""
    # SB3 appends ".zip" to a name without it, so the temporary names keep the suffix
    stored = path.parent / f".tmp-{os.getpid()}-stored-{path.name}"
    deflated = path.parent / f".tmp-{os.getpid()}-{path.name}"
    try:
        model.save(stored, exclude=["replay_buffer_class", "replay_buffer_kwargs"])
        with zipfile.ZipFile(stored) as source, \
                zipfile.ZipFile(deflated, "w", zipfile.ZIP_DEFLATED, compresslevel=6) as target:
            for member in source.infolist():
                target.writestr(member.filename, source.read(member))
        os.replace(deflated, path)
    finally:
        for temporary in (stored, deflated):
            temporary.unlink(missing_ok=True)
    return path
