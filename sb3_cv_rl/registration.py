"""Every ``gymnasium.register()`` call of the package, in one place.

Entry points are strings, so registering imports nothing heavy; registration is idempotent,
so importing the package twice (or calling :func:`register_envs` again) is harmless.
"""

from __future__ import annotations

from typing import Any

import gymnasium

NAMESPACE = "sb3_cv_rl"

# id -> keyword arguments of gymnasium.register (besides id)
ENV_SPECS: dict[str, dict[str, Any]] = {
    f"{NAMESPACE}/GridWorld-v0": dict(
        entry_point="sb3_cv_rl.envs.grid_world:GridWorldEnv",
        max_episode_steps=100,
    ),
    f"{NAMESPACE}/FrozenLake-v0": dict(
        # The book's configuration: Gymnasium's 4x4 map, deterministic moves, 100 steps.
        entry_point="gymnasium.envs.toy_text.frozen_lake:FrozenLakeEnv",
        kwargs={"map_name": "4x4", "is_slippery": False},
        max_episode_steps=100,
        reward_threshold=1.0,
    ),
    f"{NAMESPACE}/Driving-v0": dict(
        # The 2D driving world (pymunk + OpenCV) with gym-carla's sensors; DrivingConfig's
        # default max_time_episode is 1000.
        entry_point="sb3_cv_rl.envs.driving.env:DrivingEnv",
        max_episode_steps=1000,
    ),
    f"{NAMESPACE}/DrivingBook-v0": dict(
        # The same world with the book's gym-carla params (256-pixel sensors, 10 vehicles).
        entry_point="sb3_cv_rl.envs.driving.env:DrivingBookEnv",
        max_episode_steps=1000,
    ),
    f"{NAMESPACE}/Pong-v0": dict(
        # ALE/Pong-v5 (frame skip 4, sticky actions 0.25) through the book's preprocessing and
        # a 4-frame stack: (4, 80, 80) uint8. preprocessing="nature" gives (4, 84, 84).
        entry_point="sb3_cv_rl.envs.atari:PongEnv",
    ),
    f"{NAMESPACE}/Highway-v0": dict(
        # highway-env's scenarios (scenario="highway-fast-v0" by default) behind the driving
        # world's observation Dict; highway-env ends and truncates its own episodes.
        entry_point="sb3_cv_rl.envs.highway:HighwayAdapterEnv",
    ),
}


def register_envs() -> None:
    """Register every environment of the package; ids already registered are left alone."""
    for env_id, spec_kwargs in ENV_SPECS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, **spec_kwargs)


def registered_ids() -> list[str]:
    """The ids this package registers, in registration order."""
    return list(ENV_SPECS)
