"""Per-env hyperparameter presets, kept as YAML data files in ``presets/``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import yaml

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.keys import reject_unknown_keys
from sb3_cv_rl.training.auxiliary import Auxiliary, parse_auxiliary
from sb3_cv_rl.training.demonstrations import Demonstrations, parse_demonstrations
from sb3_cv_rl.training.evaluation import SELECTION_FIGURES


@dataclass(frozen=True)
class TDSetting:
    """A setting of sb3-cv-rl's DQN learners (:class:`~sb3_cv_rl.policies.DoubleDQN` and those
    built on it) that SB3's own DQN lacks: a preset key, and the learner's argument of that name."""

    sb3_value: float  # what SB3's DQN does; any other value needs double_q, demonstrations or auxiliary
    accepts: Callable[[float], bool]
    expected: str  # the values accepted, for the error
    sets: str  # what it sets, for the error
    sb3_has: str  # what SB3's DQN has instead, for the errors


#: The TD settings a preset may give: the TD loss's Huber threshold and advantage learning's alpha.
TD_SETTINGS = {
    "huber_delta": TDSetting(1.0, lambda value: value > 0, "a number > 0", "the TD loss", "keeps 1"),
    "advantage_learning": TDSetting(0.0, lambda value: 0 <= value < 1, "a number in [0, 1)", "the TD targets",
                                    "has none"),
}


def sb3_td_settings() -> dict[str, float]:
    """Every TD setting at SB3's DQN's value."""
    return {key: setting.sb3_value for key, setting in TD_SETTINGS.items()}


#: Keys of a preset that configure the run rather than the learner's constructor.
RUN_KEYS = ("n_timesteps", "eval_episodes", "policy", "reward_scale", "double_q", *TD_SETTINGS, "eval_every",
            "eval_every_episodes", "choice_episodes", "checkpoint_every", "demonstrations", "auxiliary",
            "train_env_kwargs", "n_envs", "select_by")


#: The key of a preset entry that holds env constructor arguments (e.g. the driving world's
#: sensor ranges); ``--env-kwargs`` overrides them key by key. Not a ``--hyperparams`` key.
ENV_KWARGS_KEY = "env_kwargs"


@dataclass
class Preset:
    """A resolved preset: run settings plus the learner's keyword arguments."""

    algo: str
    env_id: str
    n_timesteps: int
    eval_episodes: int
    policy: str | None
    reward_scale: float = 1.0
    double_q: bool = False
    eval_every: int = 0
    eval_every_episodes: int = 10
    learner_kwargs: dict[str, Any] = field(default_factory=dict)
    checkpoint_every: int = 0
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    demonstrations: Demonstrations | None = None
    choice_episodes: int = 0
    auxiliary: Auxiliary | None = None
    #: env arguments for the training envs only, over ``env_kwargs`` (e.g. denser traffic to
    #: learn from); the evaluations play ``env_kwargs``
    train_env_kwargs: dict[str, Any] = field(default_factory=dict)
    #: parallel copies of the training env (``--n-envs`` overrides it); SB3's ``train_freq``
    #: counts steps of all of them at once
    n_envs: int = 1
    #: the figure that the best-model keeping and the model choice rank models by: the mean
    #: return, or the driving score of envs that report route completion and collisions
    select_by: str = "mean_return"
    #: every key of :data:`TD_SETTINGS` and its value: the TD loss's Huber threshold and
    #: advantage learning's alpha (SB3's DQN: 1 and 0)
    td_settings: dict[str, float] = field(default_factory=sb3_td_settings)


def preset_table(algo: str) -> dict[str, dict[str, Any]]:
    """Every entry of ``presets/<algo>.yaml`` (``default`` included)."""
    text = resources.files("sb3_cv_rl.training").joinpath("presets", f"{algo}.yaml").read_text()
    return yaml.safe_load(text)


def parse_assignments(pairs: list[str] | None, flag: str) -> dict[str, Any]:
    """``["key=value", ...]`` to a dict, each value parsed as a YAML scalar, list or mapping.

    YAML, never ``eval``: ``lr=1e-3`` is a float, ``net_arch=[64, 64]`` a list,
    ``policy_kwargs={net_arch: [64]}`` a dict, ``name=abc`` a string.
    """
    result: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, raw = pair.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{flag} expects key=value, got {pair!r}")
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError as error:
            problem = str(error).splitlines()[0]
            raise UsageError(f"{flag} {key}: cannot parse {raw!r} as a YAML value ({problem})") from None
        result[key.strip()] = _yaml_float(value)
    return result


def _yaml_float(value: Any) -> Any:
    """YAML 1.1 reads ``1e-3`` as a string; turn such strings into floats."""
    if isinstance(value, str):
        try:
            return float(value) if any(c in value for c in "eE.") and value.strip() else value
        except ValueError:
            return value
    if isinstance(value, list):
        return [_yaml_float(v) for v in value]
    if isinstance(value, dict):
        return {k: _yaml_float(v) for k, v in value.items()}
    return value


def resolve_preset(
    algo: str, env_id: str, overrides: dict[str, Any], valid_learner_keys: list[str]
) -> Preset:
    """The preset of ``env_id`` (over ``default``) with ``--hyperparams`` overrides applied.

    An entry's ``env_kwargs`` (a mapping) become the preset's :attr:`Preset.env_kwargs`, the
    env's arguments that ``--env-kwargs`` overrides; the ``default`` entry has none.

    :param valid_learner_keys: the learner constructor's arguments a user may set.
    :raises UsageError: an override names a key that is neither a run key nor a learner one.
    """
    table = preset_table(algo)
    run_keys = {key for key in RUN_KEYS if key in table["default"]}  # "policy" only where there is one
    valid = sorted(set(valid_learner_keys) | run_keys)
    reject_unknown_keys(overrides, valid, "--hyperparams key", f" for {algo}", error=UsageError)
    settings = {**table["default"], **table.get(env_id, {}), **overrides}
    settings = {key: _yaml_float(value) for key, value in settings.items()}
    env_kwargs = settings.pop(ENV_KWARGS_KEY, {})
    if not isinstance(env_kwargs, dict):
        raise UsageError(f"the {algo} preset of {env_id}: {ENV_KWARGS_KEY} must be a mapping, got {env_kwargs!r}")
    train_env_kwargs = parse_train_env_kwargs(settings.pop("train_env_kwargs", None))
    n_timesteps = settings.pop("n_timesteps")
    eval_episodes = settings.pop("eval_episodes")
    policy = settings.pop("policy", None)
    reward_scale = settings.pop("reward_scale", 1.0)
    if not isinstance(reward_scale, (int, float)) or isinstance(reward_scale, bool) or not reward_scale > 0:
        raise UsageError(f"reward_scale must be a number > 0, got {reward_scale!r}")
    double_q = settings.pop("double_q", False)
    if not isinstance(double_q, bool):
        raise UsageError(f"double_q must be true or false, got {double_q!r}")
    td_settings = {key: settings.pop(key, setting.sb3_value) for key, setting in TD_SETTINGS.items()}
    for key, value in td_settings.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not TD_SETTINGS[key].accepts(value):
            raise UsageError(f"{key} must be {TD_SETTINGS[key].expected}, got {value!r}")
    eval_every = settings.pop("eval_every", 0)
    eval_every_episodes = settings.pop("eval_every_episodes", 10)
    checkpoint_every = settings.pop("checkpoint_every", 0)
    choice_episodes = settings.pop("choice_episodes", 0)
    n_envs = settings.pop("n_envs", 1)
    if not isinstance(n_envs, int) or isinstance(n_envs, bool) or n_envs < 1:
        raise UsageError(f"n_envs must be an integer >= 1, got {n_envs!r}")
    select_by = settings.pop("select_by", "mean_return")
    if select_by not in SELECTION_FIGURES:
        raise UsageError(f"select_by must be one of {', '.join(SELECTION_FIGURES)}, got {select_by!r}")
    demonstrations = parse_demonstrations(settings.pop("demonstrations", None))
    auxiliary = parse_auxiliary(settings.pop("auxiliary", None))
    if auxiliary is not None and demonstrations is not None:
        raise UsageError("auxiliary and demonstrations cannot be combined: set one of them to null")
    for key, value in td_settings.items():
        setting = TD_SETTINGS[key]
        if value != setting.sb3_value and not (double_q or auxiliary or demonstrations):
            raise UsageError(f"{key}={value} sets {setting.sets} of sb3-cv-rl's DQN learners; SB3's own DQN "
                             f"{setting.sb3_has}: give double_q=true as well")
    for key, value in (("eval_every", eval_every), ("eval_every_episodes", eval_every_episodes),
                       ("checkpoint_every", checkpoint_every), ("choice_episodes", choice_episodes)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise UsageError(f"{key} must be an integer >= 0, got {value!r}")
    return Preset(algo, env_id, int(n_timesteps), int(eval_episodes), policy, float(reward_scale), double_q,
                  eval_every, max(1, eval_every_episodes), settings, checkpoint_every=checkpoint_every,
                  env_kwargs=env_kwargs, demonstrations=demonstrations, choice_episodes=choice_episodes,
                  auxiliary=auxiliary, train_env_kwargs=train_env_kwargs, n_envs=n_envs, select_by=select_by,
                  td_settings={key: float(value) for key, value in td_settings.items()})


def parse_train_env_kwargs(value: Any) -> dict[str, Any]:
    """A preset's ``train_env_kwargs`` (null: none) as a mapping; its keys are checked against
    the env when the run is planned."""
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(key, str) for key in value):
        raise UsageError(f"train_env_kwargs must be a mapping of the env's arguments, e.g. "
                         f"{{number_of_vehicles: 20}}, got {value!r}")
    return dict(value)
