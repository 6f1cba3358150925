"""Building environments from an id and keyword arguments, with errors a user can act on."""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from gymnasium import spaces

import sb3_cv_rl  # noqa: F401  (registers the package's envs)
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.keys import reject_unknown_keys
from sb3_cv_rl.training.episode_log import EpisodeLog, RecordEpisodes, RecordVecEpisodes


def _register_optional_families() -> None:
    """Make ALE (Atari) and highway-env ids known, when those packages are installed."""
    for module_name in ("ale_py", "highway_env"):
        try:
            module = __import__(module_name)
        except ImportError:  # pragma: no cover - both are dependencies
            continue
        gym.register_envs(module)


def resolve_env_id(env_id: str) -> gym.envs.registration.EnvSpec:
    """The spec of ``env_id``; an unknown id is a :class:`UsageError` naming the closest ids."""
    try:
        return gym.spec(env_id)
    except gym.error.Error:
        pass
    _register_optional_families()
    try:
        return gym.spec(env_id)
    except gym.error.Error:
        known = list(gym.registry)
        close = difflib.get_close_matches(env_id, known, n=3, cutoff=0.5)
        if not close:  # compare without namespaces and versions, e.g. "frozenlake"
            lowered = {key.lower(): key for key in known}
            close = [lowered[k] for k in difflib.get_close_matches(env_id.lower(), list(lowered), n=3, cutoff=0.3)]
        hint = f"did you mean {', '.join(close)}?" if close else "run `sb3-cv-rl list-envs` for this package's ids"
        raise UsageError(f"unknown env id {env_id!r}; {hint}") from None


def entry_point_of(spec: gym.envs.registration.EnvSpec) -> Callable[..., gym.Env]:
    """The class or function that a spec's entry point names."""
    entry_point = spec.entry_point
    if isinstance(entry_point, str):
        module_name, _, attribute = entry_point.partition(":")
        entry_point = getattr(__import__(module_name, fromlist=[attribute]), attribute)
    assert entry_point is not None, f"{spec.id} has no entry point"
    return entry_point


def accepted_env_kwargs(spec: gym.envs.registration.EnvSpec) -> list[str] | None:
    """Keyword arguments the env's constructor accepts, or None when it takes ``**kwargs``."""
    parameters = inspect.signature(entry_point_of(spec)).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return None
    return [name for name in parameters if name not in ("self", "render_mode")]


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any], what: str = "--env-kwargs key") -> None:
    """Reject keys the env's constructor does not take, listing the ones it does (``what``:
    where the keys came from, for the message)."""
    spec = resolve_env_id(env_id)
    valid = accepted_env_kwargs(spec)
    if valid is None:
        return  # the env validates its own configuration (ValueError on an unknown key)
    reject_unknown_keys(env_kwargs, valid, what, f" for {env_id}", error=UsageError)


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, render_mode: str | None = None) -> gym.Env:
    """``gymnasium.make`` with the package's error messages.

    :param env_id: a registered id (this package's, Gymnasium's, ALE's or highway-env's).
    :param env_kwargs: keyword arguments for the env's constructor.
    :param render_mode: passed to the env when given.
    :raises UsageError: unknown id, unknown key or a value the env rejects.
    """
    env_kwargs = dict(env_kwargs or {})
    check_env_kwargs(env_id, env_kwargs)
    if render_mode is not None:
        env_kwargs["render_mode"] = render_mode
    try:
        return gym.make(env_id, **env_kwargs)
    except (ValueError, TypeError) as error:
        raise UsageError(f"cannot make {env_id} with {env_kwargs}: {error}") from error


def make_vec_env(
    env_id: str,
    env_kwargs: dict[str, Any] | None,
    n_envs: int,
    seed: int,
    episode_log: EpisodeLog | None = None,
    reward_scale: float = 1.0,
    wrapper: Callable[[gym.Env], gym.Env] | None = None,
):
    """An SB3 ``VecEnv`` of ``n_envs`` copies, each recording its episodes to ``episode_log``.

    An env class with a native vector version (``native_vec_env``, e.g.
    :class:`~sb3_cv_rl.envs.atari.PongEnv` with ``preprocessing="nature"``) runs that;
    every other env runs in SB3's ``DummyVecEnv``.

    :param reward_scale: the learner sees ``reward * reward_scale``; the episode log keeps the
        env's own rewards.
    :param wrapper: wraps each made env first (e.g. a preset's ``auxiliary`` label); Python envs
        only.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    env_kwargs = dict(env_kwargs or {})
    native = native_vec_env(env_id, env_kwargs, n_envs, seed)
    if native is not None:
        if wrapper is not None:
            native.close()
            raise UsageError(f"{env_id} with {env_kwargs} runs a native vector env, which takes no wrapper")
        if reward_scale != 1.0:
            native.close()
            raise UsageError(f"reward_scale applies to Python envs only; {env_id} with {env_kwargs} runs a "
                             "native vector env: leave reward_scale at 1")
        return VecMonitor(RecordVecEpisodes(native, episode_log) if episode_log is not None else native)

    def factory(rank: int) -> Callable[[], gym.Env]:
        def build() -> gym.Env:
            env = make_env(env_id, env_kwargs)
            if wrapper is not None:
                env = wrapper(env)
            if episode_log is not None:
                env = RecordEpisodes(env, episode_log)
            if reward_scale != 1.0:
                env = gym.wrappers.TransformReward(env, lambda reward: float(reward) * reward_scale)
            env = Monitor(env)
            env.reset(seed=seed + rank)
            env.action_space.seed(seed + rank)
            return env

        return build

    return DummyVecEnv([factory(rank) for rank in range(n_envs)])


def native_vec_env(env_id: str, env_kwargs: dict[str, Any], n_envs: int, seed: int):
    """The env class's own vector env (its ``native_vec_env(n_envs, seed, **env_kwargs)``, an SB3
    ``VecEnv``, or None where it has none for these kwargs); None for classes without one."""
    check_env_kwargs(env_id, env_kwargs)
    build = getattr(entry_point_of(resolve_env_id(env_id)), "native_vec_env", None)
    return None if build is None else build(n_envs, seed, **env_kwargs)


def space_kind(space: spaces.Space) -> str:
    """"discrete", "image", "dict" or "vector": what decides the learner and the policy."""
    if isinstance(space, spaces.Discrete):
        return "discrete"
    if isinstance(space, spaces.Dict):
        return "dict"
    if isinstance(space, spaces.Box) and len(space.shape) == 3 and space.dtype == "uint8":
        return "image"
    return "vector"
