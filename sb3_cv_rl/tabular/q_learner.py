"""A hand-written tabular Q-learner with Stable-Baselines3's interface."""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_cv_rl.atomic_write import write_bytes_atomic
from sb3_cv_rl.tabular.exploration import make_schedule

#: ``callback(locals(), globals())`` after each step; returning ``False`` stops training,
#: the convention of SB3's function callbacks.
StepCallback = Callable[[dict[str, Any], dict[str, Any]], Any]

FORMAT_VERSION = 1


class QLearner:
    """Tabular Q-learning with ε-greedy exploration, for Discrete×Discrete environments.

    The update after each step is
    ``Q[s, a] += α (r + γ (1 - terminated) max Q[s'] - Q[s, a])``: an episode cut by the time
    limit (``truncated``) still bootstraps, only a real end of the episode does not.

    :param env: a Gymnasium env (or id) with Discrete observation and action spaces.
    :param learning_rate: step size α (at the first visit when ``learning_rate_decay`` > 0).
    :param learning_rate_decay: exponent ω of a per-pair step size
        ``α / n(s, a)**ω``, where ``n(s, a)`` counts the updates of that pair; 0 keeps α
        constant. Values in (0.5, 1] converge on stochastic envs.
    :param gamma: discount factor.
    :param exploration: "exponential" (per episode) or "linear" (per timestep).
    :param exploration_initial_eps: ε at the start.
    :param exploration_final_eps: ε at the end (the floor of the exponential schedule).
    :param exploration_decay: rate of the exponential schedule, per episode.
    :param exploration_fraction: share of training over which the linear schedule falls.
    :param seed: seeds the env's first reset and the learner's random draws.
    :param verbose: 1 prints a line per 10% of training.
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        learning_rate: float = 0.1,
        learning_rate_decay: float = 0.0,
        gamma: float = 0.99,
        exploration: str = "exponential",
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.01,
        exploration_decay: float = 1e-3,
        exploration_fraction: float = 0.5,
        seed: int | None = None,
        verbose: int = 0,
    ) -> None:
        if not 0.0 < learning_rate <= 1.0:
            raise ValueError(f"learning_rate must be in (0, 1], got {learning_rate}")
        if learning_rate_decay < 0:
            raise ValueError(f"learning_rate_decay must be >= 0, got {learning_rate_decay}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        self.learning_rate = float(learning_rate)
        self.learning_rate_decay = float(learning_rate_decay)
        self.gamma = float(gamma)
        self.exploration = exploration
        self.exploration_initial_eps = float(exploration_initial_eps)
        self.exploration_final_eps = float(exploration_final_eps)
        self.exploration_decay = float(exploration_decay)
        self.exploration_fraction = float(exploration_fraction)
        self.schedule = make_schedule(
            exploration, self.exploration_initial_eps, self.exploration_final_eps,
            self.exploration_decay, self.exploration_fraction,
        )
        self.seed = seed
        self.verbose = verbose
        self.rng = np.random.default_rng(seed)
        self.env: gym.Env | None = None
        self.num_timesteps = 0
        self.num_episodes = 0
        #: the env id a loaded table was trained on (None for a fresh learner)
        self.saved_env_id: str | None = None
        self.exploration_rate = self.exploration_initial_eps
        self.q_table = np.zeros((0, 0))
        self.visits = np.zeros((0, 0), dtype=np.int64)
        self._state_offset = 0  # Discrete(n, start=k) spaces: table rows are obs - k
        self._action_offset = 0
        if env is not None:
            self.set_env(env)

    # -- setup -------------------------------------------------------------------------
    @staticmethod
    def check_spaces(env: gym.Env) -> None:
        """Raise ``ValueError`` unless both spaces are Discrete (saying why)."""
        obs_space, action_space = env.observation_space, env.action_space
        if not (isinstance(obs_space, spaces.Discrete) and isinstance(action_space, spaces.Discrete)):
            raise ValueError(
                "the tabular Q-learner needs Discrete observation and action spaces, got "
                f"observation {obs_space} and action {action_space}; use --algo dqn for this env"
            )

    def set_env(self, env: gym.Env | str) -> None:
        """Attach an env; a new table of zeros is made unless one of the right shape exists."""
        if isinstance(env, str):
            env = gym.make(env)
        self.check_spaces(env)
        observation_space, action_space = env.observation_space, env.action_space
        assert isinstance(observation_space, spaces.Discrete) and isinstance(action_space, spaces.Discrete)
        shape = (int(observation_space.n), int(action_space.n))
        if self.q_table.shape != shape:
            if self.q_table.size:
                raise ValueError(f"the Q-table has shape {self.q_table.shape}, the env needs {shape}")
            self.q_table = np.zeros(shape)
            self.visits = np.zeros(shape, dtype=np.int64)
        self._state_offset = int(observation_space.start)
        self._action_offset = int(action_space.start)
        self.env = env

    def get_env(self) -> gym.Env | None:
        return self.env

    # -- acting ------------------------------------------------------------------------
    def predict(
        self,
        observation: int | np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Greedy action(s) for observation(s), as SB3's ``predict``.

        :param observation: a state index, or an array of them (a batch).
        :param deterministic: True takes the lowest-index greedy action, so the same
            observation always gives the same action; False breaks ties at random.
        :return: ``(actions, None)``; actions has the shape of ``observation``.
        """
        states = np.asarray(observation, dtype=np.int64) - self._state_offset
        flat = states.reshape(-1)
        if deterministic:
            actions = self.q_table[flat].argmax(axis=1)
        else:
            rows = self.q_table[flat]
            noise = self.rng.random(rows.shape)  # a random order among tied greedy actions
            actions = np.lexsort((noise, -rows), axis=1)[:, 0] if rows.size else rows.argmax(axis=1)
        return actions.reshape(states.shape) + self._action_offset, None

    # -- learning ----------------------------------------------------------------------
    def _check_learn(self, total_timesteps: int) -> tuple[gym.Env, int]:
        """The attached env (there must be one) and ``total_timesteps`` as an int."""
        if self.env is None:
            raise ValueError("QLearner has no env: pass one to the constructor or call set_env()")
        if int(total_timesteps) < 1:
            raise ValueError(f"total_timesteps must be >= 1, got {total_timesteps}")
        return self.env, int(total_timesteps)

    def learn(
        self,
        total_timesteps: int,
        callback: StepCallback | None = None,
        callback_every: int = 1,
        progress_bar: bool = False,
        reset_num_timesteps: bool = True,
    ) -> QLearner:
        """Run ε-greedy Q-learning for ``total_timesteps`` environment steps.

        :param total_timesteps: number of env steps.
        :param callback_every: call ``callback`` after every this many steps only (syncing
            the table for it costs more than a tabular step).
        :param callback: called as ``callback(locals(), globals())`` after each step;
            returning False stops training early.
        :param progress_bar: show a tqdm progress bar.
        :param reset_num_timesteps: start the step and episode counters (and the
            exploration schedule) from zero.
        """
        env, total_timesteps = self._check_learn(total_timesteps)
        if reset_num_timesteps:
            self.num_timesteps = 0
            self.num_episodes = 0
        rng = self.rng
        # The inner loop works on Python lists: indexing a 4-float list is several times
        # faster than indexing a numpy row, and the loop is the learner's whole cost.
        q = self.q_table.tolist()
        visits = self.visits.tolist()
        n_actions = self.q_table.shape[1]
        s_off, a_off = self._state_offset, self._action_offset
        gamma, alpha0, omega = self.gamma, self.learning_rate, self.learning_rate_decay
        schedule, linear = self.schedule, self.exploration == "linear"

        def sync_tables() -> None:
            self.q_table[...] = q
            self.visits[...] = visits

        def greedy(row: list[float]) -> int:
            best = max(row)
            if row.count(best) == 1:
                return row.index(best)
            return int(rng.choice([a for a, value in enumerate(row) if value == best]))

        bar = None
        if progress_bar:
            from tqdm.auto import tqdm

            bar = tqdm(total=total_timesteps, unit="step", desc="Q-learning", mininterval=0.5)
        report_every = max(1, total_timesteps // 10)
        start = time.perf_counter()

        obs, _ = env.reset(seed=self.seed if self.num_episodes == 0 else None)
        state = int(obs) - s_off
        episode = self.num_episodes
        # as SB3's learn(reset_num_timesteps=False): a continued run's schedule goes on over
        # the steps done so far plus these
        done_before = self.num_timesteps
        horizon = done_before + total_timesteps
        epsilon = schedule(episode, done_before / horizon)
        uniform = rng.random
        try:
            for step in range(total_timesteps):
                row = q[state]
                action = int(rng.integers(n_actions)) if uniform() < epsilon else greedy(row)
                obs, reward, terminated, truncated, info = env.step(action + a_off)
                next_state = int(obs) - s_off
                reward = float(reward)
                target = reward if terminated else reward + gamma * max(q[next_state])
                count = visits[state][action] = visits[state][action] + 1
                alpha = alpha0 if omega == 0.0 else alpha0 / count**omega
                row[action] += alpha * (target - row[action])
                self.num_timesteps += 1
                state = next_state
                if terminated or truncated:
                    episode += 1
                    self.num_episodes = episode
                    obs, _ = env.reset()
                    state = int(obs) - s_off
                    epsilon = schedule(episode, (done_before + step + 1) / horizon)
                elif linear:
                    epsilon = schedule(episode, (done_before + step + 1) / horizon)
                self.exploration_rate = epsilon
                if bar is not None and (step + 1) % 1000 == 0:
                    bar.update(1000)
                if self.verbose and (step + 1) % report_every == 0:
                    print(
                        f"step {step + 1}/{total_timesteps}  episodes {episode}  "
                        f"eps {epsilon:.3f}  {time.perf_counter() - start:.1f}s"
                    )
                if callback is not None and (step + 1) % callback_every == 0:
                    sync_tables()
                    if callback(locals(), globals()) is False:
                        break
        finally:
            sync_tables()
            if bar is not None:
                bar.update(self.num_timesteps - done_before - bar.n)
                bar.close()
        return self

    # -- persistence -------------------------------------------------------------------
    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments that define this learner (without the env)."""
        return {
            "learning_rate": self.learning_rate,
            "learning_rate_decay": self.learning_rate_decay,
            "gamma": self.gamma,
            "exploration": self.exploration,
            "exploration_initial_eps": self.exploration_initial_eps,
            "exploration_final_eps": self.exploration_final_eps,
            "exploration_decay": self.exploration_decay,
            "exploration_fraction": self.exploration_fraction,
            "seed": self.seed,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Save the table and hyperparameters to ``path`` (``.npz`` added if missing), atomically.

        :return: the path written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        env_id = getattr(getattr(self.env, "spec", None), "id", None)
        meta = {
            "format_version": FORMAT_VERSION,
            "hyperparameters": self.hyperparameters(),
            "num_timesteps": self.num_timesteps,
            "num_episodes": self.num_episodes,
            "env_id": env_id,
        }
        buffer = io.BytesIO()
        np.savez(buffer, q_table=self.q_table, visits=self.visits, meta=np.array(json.dumps(meta)))
        return write_bytes_atomic(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike, env: gym.Env | str | None = None) -> QLearner:
        """Load a learner saved by :meth:`save`. The file is read with ``allow_pickle=False``:
        a Q-table file holds arrays and JSON only, so loading one cannot run code.

        :param path: the ``.npz`` file.
        :param env: optionally, an env to attach (its spaces must match the table).
        :raises ValueError: when the file is not a Q-table saved by this class.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                q_table = np.array(data["q_table"], dtype=float)
                visits: np.ndarray = np.array(data["visits"]) if "visits" in data else np.zeros(q_table.shape, np.int64)
                meta = json.loads(str(data["meta"]))
        except FileNotFoundError:
            raise
        except Exception as error:  # zip, key or JSON errors: all mean "not our file"
            raise ValueError(f"{path} is not a Q-table saved by QLearner.save ({error})") from error
        if q_table.ndim != 2:
            raise ValueError(f"{path}: q_table must be 2-D, got shape {q_table.shape}")
        learner = cls(None, **meta["hyperparameters"])
        learner.q_table = q_table
        learner.visits = visits
        learner.num_timesteps = int(meta.get("num_timesteps", 0))
        learner.num_episodes = int(meta.get("num_episodes", 0))
        learner.saved_env_id = meta.get("env_id")
        if env is not None:
            learner.set_env(env)
        return learner
