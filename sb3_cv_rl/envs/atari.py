"""Atari through frame-stacked wrappers: the book's Pong preprocessing, the standard "Nature"
pipeline, and :func:`make_atari_vec_env`, which runs either as an SB3 ``VecEnv``.

``sb3_cv_rl/Pong-v0`` is ``ALE/Pong-v5`` (frame skip 4, sticky actions 0.25: the dynamics of
the old ``PongDeterministic`` ids) through :class:`BookPreprocessing` and a 4-frame stack:
``Box(0, 255, (4, 80, 80), uint8)``, channel first, oldest frame first. The wrappers work on
any ALE game; the crop and background colour default to Pong's.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import AtariPreprocessing, FrameStackObservation
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

PREPROCESSINGS = ("book", "nature")
#: Pong's playing field: rows 34 to 193 (the score bar above and the bottom wall are cut).
PONG_ROWS = (34, -16)
#: Pong's brown background, which becomes 0.
PONG_BACKGROUND = (144, 72, 17)
FRAME_STACK = 4


class BookPreprocessing(gym.ObservationWrapper):
    """The book's preprocessing of an RGB Atari frame, kept as uint8.

    Rows ``rows[0]:rows[1]``, then every second row and column (Pong: 160×160 → 80×80).
    Pixels of the ``background`` colour become 0; every other pixel becomes the mean of its
    RGB, at least 1, so that nothing drawn on the field ever reads as background.

    :param env: an env with ``Box(0, 255, (H, W, 3), uint8)`` observations (ALE's ``rgb``).
    :param rows: first and end row of the crop, as a slice takes them.
    :param background: the RGB colour that becomes 0.
    """

    def __init__(self, env: gym.Env, rows: tuple[int, int] = PONG_ROWS,
                 background: tuple[int, int, int] = PONG_BACKGROUND) -> None:
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3
                and space.shape[2] == 3):
            raise ValueError(f"BookPreprocessing needs RGB uint8 frames (H, W, 3), got {space}; "
                             "make the ALE env with obs_type='rgb'")
        self.rows = slice(*rows)
        self.background = np.asarray(background, dtype=np.uint8)
        height = len(range(*self.rows.indices(space.shape[0])))
        shape = ((height + 1) // 2, (space.shape[1] + 1) // 2)
        if min(shape) < 1:
            raise ValueError(f"rows={rows} leave nothing of a {space.shape[0]}-row frame")
        self.observation_space = spaces.Box(0, 255, shape, np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        field = observation[self.rows][::2, ::2]
        # per colour plane, faster than reducing over the last axis (docs/performance.md)
        red, green, blue = field[..., 0], field[..., 1], field[..., 2]
        grey = np.maximum((red.astype(np.uint16) + green + blue) // 3, 1).astype(np.uint8)
        background_red, background_green, background_blue = self.background
        grey[(red == background_red) & (green == background_green) & (blue == background_blue)] = 0
        return grey


def check_preprocessing(preprocessing: str, rows: tuple[int, int] | None = None,
                        background: tuple[int, int, int] | None = None) -> None:
    """:raises ValueError: a ``preprocessing`` that is not one of :data:`PREPROCESSINGS`, or a
    crop (``rows``) or ``background`` given for ``"nature"``, which has neither."""
    if preprocessing not in PREPROCESSINGS:
        raise ValueError(f"preprocessing must be one of {', '.join(PREPROCESSINGS)}, got {preprocessing!r}")
    if preprocessing == "nature" and (rows is not None or background is not None):
        raise ValueError("rows= and background= set the book preprocessing's crop and background colour; "
                         "preprocessing='nature' has neither")


def make_atari_env(env_id: str = "ALE/Pong-v5", preprocessing: str = "book", render_mode: str | None = None,
                   *, rows: tuple[int, int] | None = None, background: tuple[int, int, int] | None = None,
                   **ale_kwargs: Any) -> gym.Env:
    """One ALE env through ``preprocessing`` and a 4-frame stack, channel first.

    - ``"book"``: frame skip 4, sticky actions 0.25 (ALE v5's defaults), then
      :class:`BookPreprocessing`; Pong gives ``(4, 80, 80)``. ``reset`` fills the stack with
      the first frame.
    - ``"nature"``: the standard pipeline of SB3's ``AtariWrapper`` and ale-py's vector env:
      up to 30 no-op starts, frame skip 4 with max-pooling over the last two frames,
      84×84 grayscale; ``(4, 84, 84)``. After ``reset`` the older frames are zeros.

    :param rows: ``"book"``'s crop (default :data:`PONG_ROWS`); see :class:`BookPreprocessing`.
    :param background: ``"book"``'s background colour (default :data:`PONG_BACKGROUND`).
    :param ale_kwargs: passed to ``gymnasium.make`` (e.g. ``repeat_action_probability``).
    :raises ValueError: an unknown ``preprocessing``, or ``rows``/``background`` with ``"nature"``.
    """
    check_preprocessing(preprocessing, rows, background)
    import ale_py

    gym.register_envs(ale_py)
    env: gym.Env
    if preprocessing == "book":
        env = BookPreprocessing(gym.make(env_id, render_mode=render_mode, **ale_kwargs),
                                rows=PONG_ROWS if rows is None else rows,
                                background=PONG_BACKGROUND if background is None else background)
        padding = "reset"
    else:
        # AtariPreprocessing skips frames itself, so ALE must not
        env = gym.make(env_id, render_mode=render_mode, **{"frameskip": 1, **ale_kwargs})
        env = AtariPreprocessing(env, noop_max=30, frame_skip=4, screen_size=84, grayscale_obs=True)
        padding = "zero"  # as ale-py's vector env and SB3's VecFrameStack
    return FrameStackObservation(env, FRAME_STACK, padding_type=padding)


class PongEnv(gym.Wrapper):
    """``sb3_cv_rl/Pong-v0``: Pong through :func:`make_atari_env` (the book's preprocessing
    by default).

    :param preprocessing: ``"book"`` (80×80) or ``"nature"`` (84×84).
    :param render_mode: ``"rgb_array"`` renders ALE's full colour frame.
    """

    def __init__(self, preprocessing: str = "book", render_mode: str | None = None) -> None:
        super().__init__(make_atari_env("ALE/Pong-v5", preprocessing, render_mode=render_mode))

    @staticmethod
    def native_vec_env(n_envs: int, seed: int, preprocessing: str = "book") -> VecEnv | None:
        """ale-py's C++ vector env for ``preprocessing="nature"`` (what ``train.py --n-envs N``
        runs); None for ``"book"``, whose preprocessing only the Python wrappers do."""
        return native_or_none("ALE/Pong-v5", n_envs, seed) if preprocessing == "nature" else None


def ale_game(env_id: str) -> str:
    """The ROM name of an ALE id (``"ALE/Pong-v5"`` → ``"pong"``), as ale-py's vector env takes it.

    :raises ValueError: an id that is not an ALE game.
    """
    import ale_py

    gym.register_envs(ale_py)
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        raise ValueError(f"{env_id!r} is not a registered env id; ALE ids look like 'ALE/Pong-v5'") from None
    game = (spec.kwargs or {}).get("game")
    if not isinstance(game, str):
        raise ValueError(f"{env_id!r} is not an ALE game id (its spec names no 'game'); e.g. 'ALE/Pong-v5'")
    return game


class AtariVecEnvAdapter(VecEnv):
    """ale-py's native ``AtariVectorEnv`` (preprocessing and frame stacking in C++ threads) as
    an SB3 ``VecEnv``.

    ale-py resets a finished env in the same step (``autoreset_mode="SameStep"``) and returns
    the episode's last observation in ``info["final_obs"]``; here it becomes
    ``infos[i]["terminal_observation"]``, where SB3 looks for it. A time-limit end (ALE's
    ``max_num_frames_per_episode``) that is not also a game over sets
    ``infos[i]["TimeLimit.truncated"]``. ale-py's info, a dict of arrays, becomes one dict per env.

    :param vector_env: an ``ale_py.vector_env.AtariVectorEnv`` made with
        ``autoreset_mode="SameStep"`` and ``batch_size`` equal to ``num_envs``.
    """

    def __init__(self, vector_env: Any) -> None:
        from gymnasium.vector import AutoresetMode

        if vector_env.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"AtariVecEnvAdapter needs autoreset_mode='SameStep', got {vector_env.autoreset_mode}")
        if vector_env.batch_size != vector_env.num_envs:
            raise ValueError("AtariVecEnvAdapter steps every env at once: batch_size must equal num_envs")
        self.vector_env = vector_env
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = None
        if any(seed is not None for seed in self._seeds):
            # ale-py takes one seed per env; an env without one gets -1 (random)
            # ale-py takes seeds below 2**31 (SB3 draws them up to 2**32)
            seeds = np.array([-1 if seed is None else seed % 2**31 for seed in self._seeds], dtype=np.int64)
        observations, infos = self.vector_env.reset(seed=seeds)
        self.reset_infos = self._split_infos(infos)
        self._reset_seeds()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None, "step_async must come before step_wait"
        observations, rewards, terminated, truncated, info = self.vector_env.step(self._actions)
        dones = terminated | truncated
        infos = self._split_infos(info)
        final_observations = info.get("final_obs")
        for env in np.flatnonzero(dones):
            infos[env]["terminal_observation"] = final_observations[env]
            infos[env]["TimeLimit.truncated"] = bool(truncated[env] and not terminated[env])
        return observations, rewards.astype(np.float32), dones, infos

    def _split_infos(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        return [{key: values[env] for key, values in info.items() if key != "final_obs"}
                for env in range(self.num_envs)]

    def close(self) -> None:
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.vector_env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"the native Atari vector env has no per-env attribute {attr_name!r} to set")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        raise AttributeError(f"the native Atari vector env has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def native_atari_vec_env(env_id: str = "ALE/Pong-v5", n_envs: int = 8, seed: int | None = 0,
                         num_threads: int = 0, **ale_kwargs: Any) -> AtariVecEnvAdapter:
    """ale-py's C++ vector env with the "nature" pipeline of :func:`make_atari_env` (30 no-op
    starts, frame skip 4 with max-pooling, 84×84 grayscale, 4 frames, sticky actions 0.25,
    rewards unclipped, no FIRE on reset), as an SB3 ``VecEnv``."""
    from ale_py.vector_env import AtariVectorEnv

    settings: dict[str, Any] = dict(
        repeat_action_probability=0.25, img_height=84, img_width=84, grayscale=True, stack_num=FRAME_STACK,
        frameskip=4, maxpool=True, noop_max=30, reward_clipping=False, use_fire_reset=False,
    )
    settings.update(ale_kwargs)
    vector_env = AtariVectorEnv(ale_game(env_id), n_envs, num_threads=num_threads, autoreset_mode="SameStep",
                                **settings)
    adapter = AtariVecEnvAdapter(vector_env)
    if seed is not None:
        adapter.seed(seed)
    return adapter


def native_or_none(env_id: str, n_envs: int, seed: int | None) -> AtariVecEnvAdapter | None:
    """:func:`native_atari_vec_env`, or None with a warning where this ale-py build has no
    native vector env (``ale_py.vector_env``), so that callers fall back to the Python wrappers."""
    try:
        import ale_py.vector_env  # noqa: F401
    except ImportError as error:
        warnings.warn(f"ale-py's native vector env is not available ({error}); running the Python "
                      "wrappers in SB3's DummyVecEnv instead", stacklevel=3)
        return None
    return native_atari_vec_env(env_id, n_envs, seed)


def make_atari_vec_env(env_id: str = "ALE/Pong-v5", n_envs: int = 8, seed: int | None = 0,
                       preprocessing: str = "book", native: bool = True,
                       wrapper: Callable[[gym.Env], gym.Env] | None = None, *,
                       rows: tuple[int, int] | None = None,
                       background: tuple[int, int, int] | None = None) -> VecEnv:
    """``n_envs`` copies of an ALE game through ``preprocessing`` and a 4-frame stack, as an SB3
    ``VecEnv``.

    ``"nature"`` runs ale-py's C++ vector env (:func:`native_atari_vec_env`); ``"book"``,
    ``native=False``, or an ale-py build without the native vector env (with a warning), runs
    :func:`make_atari_env`'s Python wrappers in SB3's ``DummyVecEnv``, each copy seeded
    ``seed + rank`` and wrapped by ``wrapper`` when given (e.g. SB3's ``Monitor``).
    ``rows`` and ``background`` set the book preprocessing's crop and background colour for
    games other than Pong (:func:`make_atari_env`).

    :raises ValueError: an unknown ``preprocessing``, ``rows``/``background`` with ``"nature"``,
        ``n_envs < 1``, or an id that is not ALE's.
    """
    check_preprocessing(preprocessing, rows, background)
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    if preprocessing == "nature" and native:
        if wrapper is not None:
            raise ValueError("wrapper= wraps the Python envs; the native vector env has none: pass native=False")
        adapter = native_or_none(env_id, n_envs, seed)
        if adapter is not None:
            return adapter
    from stable_baselines3.common.vec_env import DummyVecEnv

    ale_game(env_id)  # a clear error before any env is built

    def factory(rank: int) -> Callable[[], gym.Env]:
        def build() -> gym.Env:
            env = make_atari_env(env_id, preprocessing, rows=rows, background=background)
            if wrapper is not None:
                env = wrapper(env)
            if seed is not None:
                env.reset(seed=seed + rank)
                env.action_space.seed(seed + rank)
            return env

        return build

    return DummyVecEnv([factory(rank) for rank in range(n_envs)])
