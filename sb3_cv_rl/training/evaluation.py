"""Deterministic evaluation of any learner with SB3's ``predict`` on a plain Gymnasium env."""

from __future__ import annotations

import copy
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

#: CARLA leaderboard's infraction penalties for collisions: its driving score multiplies an
#: episode's route completion by the penalty of each infraction. Collisions with pedestrians
#: and with vehicles by name; any other collision (kerb, building) is a static one.
COLLISION_PENALTIES = {"walker": 0.50, "vehicle": 0.60}
STATIC_COLLISION_PENALTY = 0.65

#: The figures of a driving evaluation's summary beside the mean return, with their names in
#: the printed lines.
DRIVING_FIGURES = (("route_completion", "route"), ("collision_rate", "collisions"), ("driving_score", "driving score"))

#: What the best-model keeping and the model choice may rank models by (preset key ``select_by``).
SELECTION_FIGURES = ("mean_return", "driving_score")


def driving_score(route_completion: float, collision: Any) -> float:
    """An episode's driving score, as CARLA's leaderboard counts it: the route completion times
    the penalty of the collision that ended it (``collision``: False, True, or what was hit)."""
    if not collision:
        return route_completion
    penalty = COLLISION_PENALTIES.get(collision, STATIC_COLLISION_PENALTY) if isinstance(collision, str) \
        else STATIC_COLLISION_PENALTY
    return route_completion * penalty


@dataclass
class EvaluationResult:
    """Per-episode figures of an evaluation, and their summaries."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    successes: list[bool] = field(default_factory=list)
    route_completions: list[float] = field(default_factory=list)
    collisions: list[bool] = field(default_factory=list)
    driving_scores: list[float] = field(default_factory=list)
    ends: list[str] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def episodes(self) -> int:
        return len(self.returns)

    def summary(self) -> dict[str, Any]:
        """``mean_return``, ``std_return`` and, where the env defines them, ``success_rate``,
        ``route_completion``, ``collision_rate`` and ``driving_score`` (:func:`driving_score`,
        where it reports both route completion and collisions); ``episode_ends``, how many episodes ended
        which way (:func:`episode_end`), the most frequent first."""
        result: dict[str, Any] = {
            "eval_episodes": self.episodes,
            "mean_return": float(np.mean(self.returns)) if self.returns else None,
            "std_return": float(np.std(self.returns)) if self.returns else None,
            "mean_length": float(np.mean(self.lengths)) if self.lengths else None,
        }
        if self.successes:
            result["success_rate"] = float(np.mean(self.successes))
        if self.route_completions:
            result["route_completion"] = float(np.mean(self.route_completions))
        if self.collisions:
            result["collision_rate"] = float(np.mean(self.collisions))
        if self.driving_scores:
            result["driving_score"] = float(np.mean(self.driving_scores))
        if self.ends:
            counts = Counter(self.ends).items()
            result["episode_ends"] = dict(sorted(counts, key=lambda item: (-item[1], item[0])))
        return result


def figures_text(summary: dict[str, Any]) -> str:
    """An evaluation's figures in words: ``mean return R ± S`` and, where the summary has them,
    success, route completion, collision rate and driving score."""
    parts = [f"mean return {summary['mean_return']:.3f} ± {summary['std_return']:.3f}"]
    for key, label in (("success_rate", "success"), *DRIVING_FIGURES):
        if summary.get(key) is not None:
            parts.append(f"{label} {summary[key]:.3f}")
    return ", ".join(parts)


class RandomAgent:
    """SB3's ``predict`` over uniformly random actions (``action_space.sample()``), for
    recording an env without a model and as a benchmark baseline."""

    def __init__(self, action_space: gym.Space) -> None:
        self.action_space = action_space

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[Any, None]:
        return self.action_space.sample(), None


class EpsilonGreedy:
    """SB3's ``predict`` of ``model``, with a uniformly random action (``action_space.sample()``)
    in place of the model's at each step with probability ``epsilon``: the ε-greedy evaluation of
    the DQN papers (ε = 0.05 on Atari), and the drives a DQN learner makes at its final ε.

    :param seed: seeds the coin and the random actions, so that a seeded evaluation repeats.
    :raises ValueError: ``epsilon`` outside [0, 1].
    """

    def __init__(self, model: Any, action_space: gym.Space, epsilon: float, seed: int | None = None) -> None:
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
        self.model, self.epsilon = model, epsilon
        self.random = RandomAgent(copy.deepcopy(action_space))
        self.random.action_space.seed(seed)
        self.coin = np.random.default_rng(seed)

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[Any, Any]:
        if self.coin.random() < self.epsilon:
            return self.random.predict(observation)
        return self.model.predict(observation, deterministic=deterministic)


def grid_map(env: gym.Env) -> np.ndarray | None:
    """The cell map ``desc`` of a toy_text grid whose states are its cells (FrozenLake, the
    grid world), or None for any other env (Taxi's ``desc`` is a picture, not its states)."""
    unwrapped = env.unwrapped
    desc = getattr(unwrapped, "desc", None)
    space = env.observation_space
    if desc is None or not isinstance(space, gym.spaces.Discrete) or np.asarray(desc).size != space.n:
        return None
    return np.asarray(desc)


def episode_success(env: gym.Env, info: dict[str, Any], terminated: bool) -> bool | None:
    """Whether an episode that just ended succeeded, or None when the env does not say.

    ``info["is_success"]`` where the env reports it; for toy_text maps (FrozenLake and the
    grid world, which keep their map in ``desc``) reaching a ``G`` cell.
    """
    if "is_success" in info:
        return bool(info["is_success"])
    desc = grid_map(env)
    if desc is not None and hasattr(env.unwrapped, "s"):
        return bool(terminated and desc.ravel()[int(env.unwrapped.s)] == b"G")
    return None


def episode_end(info: dict[str, Any], terminated: bool, success: bool | None) -> str:
    """How an episode that just ended ended: ``"collision: KIND"`` where ``info["collision"]``
    names what was hit (``"collision"`` where it is only True), ``"success"``, ``"time limit"``
    (truncated), or ``"terminated"`` (any other end the env decides: in the driving world, the
    ego out of its lane)."""
    collision = info.get("collision")
    if collision:
        return f"collision: {collision}" if isinstance(collision, str) else "collision"
    if success:
        return "success"
    return "terminated" if terminated else "time limit"


def evaluate(
    model: Any,
    env: gym.Env,
    n_episodes: int,
    seed: int | None = None,
    deterministic: bool = True,
    record_episodes: int = 0,
    progress_bar: bool = False,
) -> EvaluationResult:
    """Play ``n_episodes`` with ``model.predict`` and collect returns, lengths and successes.

    :param model: anything with SB3's ``predict(obs, deterministic=...)``.
    :param env: a single (not vectorised) env, built like the training env.
    :param seed: seeds the first reset; later episodes continue the env's random stream.
    :param record_episodes: keep ``env.render()`` frames of the first this many episodes
        (the env must have ``render_mode="rgb_array"``).
    """
    result = EvaluationResult()
    bar = None
    if progress_bar:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_episodes, unit="episode", desc="evaluating", mininterval=0.5)
    for episode in range(n_episodes):
        obs, info = env.reset(seed=seed if episode == 0 else None)
        recording = episode < record_episodes
        if recording:
            result.frames.append(np.asarray(env.render()))
        episode_return, length = 0.0, 0
        while True:
            action, _ = model.predict(obs, deterministic=deterministic)
            if isinstance(env.action_space, gym.spaces.Discrete):
                action = int(np.asarray(action).reshape(-1)[0])
            obs, reward, terminated, truncated, info = env.step(action)
            episode_return += float(reward)
            length += 1
            if recording:
                result.frames.append(np.asarray(env.render()))
            if terminated or truncated:
                break
        result.returns.append(episode_return)
        result.lengths.append(length)
        success = episode_success(env, info, terminated)
        if success is not None:
            result.successes.append(success)
        if "route_completion" in info:
            result.route_completions.append(float(info["route_completion"]))
        if "collision" in info:
            result.collisions.append(bool(info["collision"]))
            if "route_completion" in info:
                result.driving_scores.append(driving_score(float(info["route_completion"]), info["collision"]))
        result.ends.append(episode_end(info, terminated, success))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return result
