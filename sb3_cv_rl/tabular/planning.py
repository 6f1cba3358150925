"""Exact dynamic programming on a toy_text transition model ``env.unwrapped.P``.

``P[state][action]`` is a list of ``(probability, next_state, reward, terminated)`` tuples,
the format of Gymnasium's FrozenLake, CliffWalking, Taxi and of
:class:`sb3_cv_rl.envs.grid_world.GridWorldEnv`. These give the ground truth that the
tabular learner is tested against.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def transition_arrays(env: gym.Env | Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense arrays of a toy_text model.

    :param env: an environment whose ``unwrapped`` has ``P`` (or the ``P`` dict itself).
    :return: ``(T, R, D)``, each of shape (n_states, n_actions, n_states): transition
        probability, expected reward of the transition, and probability that it terminates.
    """
    model = _model_of(env)
    n_states = len(model)
    n_actions = len(model[0])
    T = np.zeros((n_states, n_actions, n_states))
    R = np.zeros((n_states, n_actions, n_states))
    D = np.zeros((n_states, n_actions, n_states))
    for state, actions in model.items():
        for action, outcomes in actions.items():
            for probability, next_state, reward, terminated in outcomes:
                T[state, action, next_state] += probability
                R[state, action, next_state] += probability * reward
                D[state, action, next_state] += probability * float(terminated)
    # R and D hold probability-weighted sums; turn them into per-transition expectations.
    with np.errstate(invalid="ignore", divide="ignore"):
        R = np.where(T > 0, R / T, 0.0)
        D = np.where(T > 0, D / T, 0.0)
    return T, R, D


def _model_of(env: gym.Env | Any) -> dict:
    if isinstance(env, dict):
        return env
    unwrapped = getattr(env, "unwrapped", env)
    model = getattr(unwrapped, "P", None)
    if model is None:
        raise ValueError(
            f"{type(unwrapped).__name__} has no transition model `P`; planning needs a toy_text "
            "style env such as FrozenLake or sb3_cv_rl/GridWorld-v0"
        )
    return model


def _backup(T: np.ndarray, R: np.ndarray, D: np.ndarray, V: np.ndarray, gamma: float) -> np.ndarray:
    """One Bellman backup: Q[s, a] = sum_s' T (R + gamma (1 - done) V[s'])."""
    return np.einsum("ijk,ijk->ij", T, R + gamma * (1.0 - D) * V[None, None, :])


def value_iteration(
    env: gym.Env | Any,
    gamma: float = 0.99,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
    horizon: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal state and action values by value iteration.

    Terminal transitions do not bootstrap, so absorbing goal and hole states have value 0.

    :param env: an env with a toy_text model ``P``.
    :param gamma: discount factor in [0, 1].
    :param tol: stop when no value changes by more than this in a sweep.
    :param max_iterations: upper bound on sweeps.
    :param horizon: when given, exactly this many sweeps: ``V`` is then the best return
        within ``horizon`` steps (with ``gamma=1`` on FrozenLake: the best success
        probability under a time limit of ``horizon`` steps).
    :return: ``(V, Q)`` of shapes (n_states,) and (n_states, n_actions).
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    T, R, D = transition_arrays(env)
    V = np.zeros(T.shape[0])
    if horizon is not None:
        Q = _backup(T, R, D, V, gamma)
        for _ in range(horizon):
            Q = _backup(T, R, D, V, gamma)
            V = Q.max(axis=1)
        return V, Q
    for _ in range(max_iterations):
        Q = _backup(T, R, D, V, gamma)
        new_V = Q.max(axis=1)
        delta = np.max(np.abs(new_V - V))
        V = new_V
        if delta < tol:
            break
    return V, _backup(T, R, D, V, gamma)


def policy_evaluation(
    env: gym.Env | Any,
    policy: np.ndarray,
    gamma: float = 0.99,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
    return_history: bool = False,
) -> np.ndarray | tuple[np.ndarray, list[np.ndarray]]:
    """State values of a fixed policy by iterative policy evaluation (synchronous sweeps).

    :param env: an env with a toy_text model ``P``.
    :param policy: either actions of shape (n_states,) or action probabilities of shape
        (n_states, n_actions).
    :param gamma: discount factor in [0, 1].
    :param tol: stop when no value changes by more than this in a sweep.
    :param max_iterations: upper bound on sweeps (set it to reproduce the first k sweeps).
    :param return_history: also return the value table after each sweep (index 0 is the
        all-zero start), as in the book's iteration-by-iteration tables.
    :return: ``V`` of shape (n_states,), and the history list when asked.
    """
    T, R, D = transition_arrays(env)
    n_states, n_actions = T.shape[:2]
    policy = np.asarray(policy)
    if policy.shape == (n_states,):
        probabilities = np.zeros((n_states, n_actions))
        probabilities[np.arange(n_states), policy.astype(int)] = 1.0
    elif policy.shape == (n_states, n_actions):
        probabilities = policy.astype(float)
    else:
        raise ValueError(
            f"policy must have shape ({n_states},) or ({n_states}, {n_actions}), got {policy.shape}"
        )
    V = np.zeros(n_states)
    history = [V.copy()]
    for _ in range(max_iterations):
        new_V = np.sum(probabilities * _backup(T, R, D, V, gamma), axis=1)
        delta = np.max(np.abs(new_V - V))
        V = new_V
        history.append(V.copy())
        if delta < tol:
            break
    return (V, history) if return_history else V


def greedy_policy(Q: np.ndarray) -> np.ndarray:
    """The greedy action of each state (lowest index among ties)."""
    return np.asarray(Q).argmax(axis=1)
