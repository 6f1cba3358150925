"""sb3-cv-rl: Stable-Baselines3 environments and policies for RL from images and sensors.

Importing the package registers every environment under the ``sb3_cv_rl/`` namespace
(idempotently), so ``gymnasium.make("sb3_cv_rl/GridWorld-v0")`` works after
``import sb3_cv_rl`` or ``gymnasium.register_envs(sb3_cv_rl)``.
"""

from sb3_cv_rl.registration import register_envs

__version__ = "0.1.0"

register_envs()


def load_model(path, env=None, trust_pickle: bool = False, device: str = "auto"):
    """Load a model trained by this package without unpickling anything (see
    :func:`sb3_cv_rl.training.loading.load_model`): a run folder or its ``model.zip`` /
    ``best_model.zip`` / ``qtable.npz``. ``trust_pickle=True`` falls back to SB3's own load,
    which can run code from the file."""
    from sb3_cv_rl.training.loading import load_model as load

    return load(path, env=env, trust_pickle=trust_pickle, device=device)


__all__ = ["__version__", "load_model", "register_envs"]
