"""sb3-cv-rl: Stable-Baselines3 environments and policies for RL from images and sensors.

Importing the package registers every environment under the ``sb3_cv_rl/`` namespace
(idempotently), so ``gymnasium.make("sb3_cv_rl/GridWorld-v0")`` works after
``import sb3_cv_rl`` or ``gymnasium.register_envs(sb3_cv_rl)``.
"""

from sb3_cv_rl.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__", "register_envs"]
